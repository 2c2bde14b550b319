"""Figures of ``softarm discover`` (headless, Agg): residuals, tip traces, diagnostics."""
import os

import matplotlib.pyplot as plt
import numpy as np

from softarm_model.analysis.residuals import hold_means
from softarm_model.plots import legend, save_figure, SERIES, static_points, STATIC_SHARE


def _title(result, text):
    label = 'SYNTHETIC' if result.details['synthetic'] else 'MEASURED'
    return f'{text} ({label} data)'


def _save(fig, result, title, path):
    fig.suptitle(_title(result, title), fontsize=10)
    save_figure(fig, path, 110)
    return path


def _static(samples):
    """Return True when the holds hold STATIC_SHARE of the samples (static cases)."""
    return samples.size > 0 and float(np.mean(samples.hold >= 0)) >= STATIC_SHARE


def _hold_stats(values, samples):
    """Mean, standard deviation and sample count of ``values`` (n, k) over each hold."""
    means, counts = hold_means(values, samples)
    squares = hold_means(np.asarray(values, dtype=float).reshape(samples.size, -1) ** 2,
                         samples)[0]
    return means, np.sqrt(np.maximum(squares - means ** 2, 0.0)), counts


def _marker(name):
    """Point style of prediction ``name`` (SERIES): colour, marker, face."""
    style = SERIES[name]
    return {key: style[key] for key in ('color', 'fmt', 'mfc')}


def _line(name):
    """Line style of prediction ``name`` (SERIES): the later one dashed and thinner."""
    style = SERIES[name]
    return {key: style[key] for key in ('color', 'ls', 'lw')}


def _cloud(ax, x, y, static, name, label=None):
    """Per-sample values: static cases as points (STATIC_MS), else 1.5 px dots."""
    if static:
        static_points(ax, x, y, label=label, **_marker(name))
    else:
        ax.plot(x, y, '.', ms=3 if name == 'baseline' else 1.5, alpha=0.5,
                color=SERIES[name]['color'], label=label)


def plot_residual_vs_tension(result, path):
    """Residual x and y [mm] against the bending drive, loading and unloading apart."""
    samples = result.samples
    static = _static(samples)
    fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
    names = [e.name for e in result.selected_effects]
    rows = (('baseline', result.baseline), ('after: ' + (', '.join(names) or 'no effect'),
                                            result.after))
    drive_h = hold_means(samples.drive, samples)[0][:, 0]
    load_h = hold_means(samples.loading, samples)[0][:, 0] > 0.5
    for r, (label, predicted) in enumerate(rows):
        resid = (result.measured - predicted) * 1e3
        means, spread, counts = _hold_stats(resid, samples)
        for a, axis in enumerate('xy'):
            ax = axes[r, a]
            for mask, colour, name in ((samples.loading, 'tab:red', 'loading'),
                                       (~samples.loading, 'tab:blue', 'unloading')):
                if not static:
                    ax.plot(samples.drive[mask], resid[mask, a], '.', ms=1.5, alpha=0.25,
                            color=colour)
                hold = (counts > 0) & (load_h == (name == 'loading'))
                static_points(ax, drive_h[hold], means[hold, a], yerr=spread[hold, a],
                              color=colour, mec='k', mew=0.5, label=f'{name} (hold means)')
            ax.axhline(0.0, color='k', lw=0.6)
            ax.set_ylabel(f'{axis} residual [mm]')
            ax.set_title(f'{label}: {axis}', fontsize=9)
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel('bending drive T1 - T2 [N]')
    legend(axes[0, 0], fontsize=7)
    return _save(fig, result, 'Residual (measured - predicted) against tension', path)


def _trace(ax, result, a, static):
    """Measured tip coordinate ``a`` [mm] over time with both predictions."""
    samples = result.samples
    t = result.stamps - result.stamps[0]
    if static:
        t_h = hold_means(samples.stamps, samples)[0][:, 0] - result.stamps[0]
        means, spread, counts = _hold_stats(result.measured[:, a] * 1e3, samples)
        ok = counts > 0
        static_points(ax, t_h[ok], means[ok, 0], yerr=spread[ok, 0], color='0.4',
                      label='measured (hold mean, std)')
        for name in ('baseline', 'after'):
            pred = hold_means(getattr(result, name)[:, a] * 1e3, samples)[0][ok, 0]
            static_points(ax, t_h[ok], pred, label=name, **_marker(name))
        return
    ax.plot(t, result.measured[:, a] * 1e3, '.', ms=1.5, color='0.5', label='measured')
    for name in ('baseline', 'after'):
        ax.plot(t, getattr(result, name)[:, a] * 1e3, label=name, **_line(name))


def plot_tip_traces(result, path):
    """Measured tip x(t), y(t) with the baseline and updated predictions."""
    t = result.stamps - result.stamps[0]
    static = _static(result.samples)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for a, axis in enumerate('xy'):
        _trace(axes[a], result, a, static)
        axes[a].set_ylabel(f'tip {axis} [mm]')
        axes[a].grid(True, alpha=0.3)
    ax = axes[2]
    for name in ('baseline', 'after'):
        error = np.linalg.norm(result.measured - getattr(result, name), axis=1) * 1e3
        _cloud(ax, t, error, static, name, label=name)
    floor = result.noise_floor_m
    if floor:
        ax.axhline(floor * 1e3, color='k', ls='--', lw=0.8, label='noise floor (RMSE)')
    ax.set_ylabel('tip error [mm]')
    ax.set_xlabel('time [s]')
    ax.grid(True, alpha=0.3)
    legend(axes[0], fontsize=7, loc='best')
    legend(ax, fontsize=7, loc='best')
    return _save(fig, result, 'Tip traces before and after', path)


def plot_diagnostics(result, path):
    """Hold-mean residual over time, residual against tip velocity, autocorrelation."""
    samples = result.samples
    static = _static(samples)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    t_h = hold_means(samples.stamps, samples)[0][:, 0] - result.stamps[0]
    for name in ('baseline', 'after'):
        resid = (result.measured - getattr(result, name)) * 1e3
        means, counts = hold_means(resid, samples)
        ok = counts > 0
        static_points(axes[0], t_h[ok], np.linalg.norm(means[ok], axis=1), label=name,
                      **_marker(name))
        speed = np.linalg.norm(samples.velocity, axis=1) * 1e3
        along = np.sum(resid[:, :2] * samples.velocity, axis=1) / \
            np.maximum(np.linalg.norm(samples.velocity, axis=1), 1e-12)
        _cloud(axes[1], speed, along, static, name, label=name)
        centred = resid[:, :2] - resid[:, :2].mean(axis=0)
        lags = np.arange(0, min(60, max(samples.size // 4, 2)))
        var = np.sum(centred ** 2)
        acf = [np.sum(centred[:centred.shape[0] - k] * centred[k:]) / var for k in lags]
        axes[2].plot(lags, acf, label=name, **_line(name))
    axes[0].set_xlabel('time [s]')
    axes[0].set_ylabel('|hold-mean residual| [mm]')
    axes[0].set_title('static error per hold', fontsize=9)
    axes[1].set_xlabel('predicted tip speed [mm/s]')
    axes[1].set_ylabel('residual along the motion [mm]')
    axes[1].set_title('rate dependence (time_offset)', fontsize=9)
    axes[2].set_xlabel('lag [samples]')
    axes[2].set_ylabel('autocorrelation (x, y)')
    axes[2].set_title('autocorrelation', fontsize=9)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        legend(ax, fontsize=7)
    return _save(fig, result, 'Residual diagnostics', path)


def plot_all(result, directory):
    """Write every discover figure into ``directory``; return their paths."""
    return [plot_residual_vs_tension(result, os.path.join(directory, 'residual_vs_tension.png')),
            plot_tip_traces(result, os.path.join(directory, 'tip_traces.png')),
            plot_diagnostics(result, os.path.join(directory, 'diagnostics.png'))]
