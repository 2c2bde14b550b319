"""Figures of ``softarm discover`` (headless, Agg): residuals, tip traces, diagnostics."""
import os

import matplotlib.pyplot as plt
import numpy as np

from softarm_model.analysis.residuals import hold_means
from softarm_model.plots import save_figure


def _title(result, text):
    label = 'SYNTHETIC' if result.details['synthetic'] else 'MEASURED'
    return f'{text} ({label} data)'


def _save(fig, result, title, path):
    fig.suptitle(_title(result, title), fontsize=10)
    save_figure(fig, path, 110)
    return path


def plot_residual_vs_tension(result, path):
    """Residual x and y [mm] against the bending drive, loading and unloading apart."""
    samples = result.samples
    fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
    names = [e.name for e in result.selected_effects]
    rows = (('baseline', result.baseline), ('after: ' + (', '.join(names) or 'no effect'),
                                            result.after))
    for r, (label, predicted) in enumerate(rows):
        resid = (result.measured - predicted) * 1e3
        means, counts = hold_means(resid, samples)
        drive_h = hold_means(samples.drive, samples)[0][:, 0]
        load_h = hold_means(samples.loading, samples)[0][:, 0] > 0.5
        for a, axis in enumerate('xy'):
            ax = axes[r, a]
            for mask, colour, name in ((samples.loading, 'tab:red', 'loading'),
                                       (~samples.loading, 'tab:blue', 'unloading')):
                ax.plot(samples.drive[mask], resid[mask, a], '.', ms=1.5, alpha=0.25,
                        color=colour)
                hold = (counts > 0) & (load_h == (name == 'loading'))
                ax.plot(drive_h[hold], means[hold, a], 'o', ms=5, color=colour,
                        mec='k', mew=0.5, label=f'{name} (hold means)')
            ax.axhline(0.0, color='k', lw=0.6)
            ax.set_ylabel(f'{axis} residual [mm]')
            ax.set_title(f'{label}: {axis}', fontsize=9)
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel('bending drive T1 - T2 [N]')
    axes[0, 0].legend(fontsize=7)
    return _save(fig, result, 'Residual (measured - predicted) against tension', path)


def plot_tip_traces(result, path):
    """Measured tip x(t), y(t) with the baseline and updated predictions."""
    t = result.stamps - result.stamps[0]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for a, axis in enumerate('xy'):
        ax = axes[a]
        ax.plot(t, result.measured[:, a] * 1e3, '.', ms=1.5, color='0.5', label='measured')
        ax.plot(t, result.baseline[:, a] * 1e3, '-', lw=0.8, color='tab:orange',
                label='baseline')
        ax.plot(t, result.after[:, a] * 1e3, '-', lw=0.8, color='tab:green', label='after')
        ax.set_ylabel(f'tip {axis} [mm]')
        ax.grid(True, alpha=0.3)
    ax = axes[2]
    for label, predicted, colour in (('baseline', result.baseline, 'tab:orange'),
                                     ('after', result.after, 'tab:green')):
        error = np.linalg.norm(result.measured - predicted, axis=1) * 1e3
        ax.plot(t, error, '.', ms=1.5, color=colour, alpha=0.5, label=label)
    floor = result.noise_floor_m
    if floor:
        ax.axhline(floor * 1e3, color='k', ls='--', lw=0.8, label='noise floor (RMSE)')
    ax.set_ylabel('tip error [mm]')
    ax.set_xlabel('time [s]')
    ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc='best')
    ax.legend(fontsize=7, loc='best')
    return _save(fig, result, 'Tip traces before and after', path)


def plot_diagnostics(result, path):
    """Hold-mean residual over time, residual against tip velocity, autocorrelation."""
    samples = result.samples
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    t_h = hold_means(samples.stamps, samples)[0][:, 0] - result.stamps[0]
    for label, predicted, colour in (('baseline', result.baseline, 'tab:orange'),
                                     ('after', result.after, 'tab:green')):
        resid = (result.measured - predicted) * 1e3
        means, counts = hold_means(resid, samples)
        ok = counts > 0
        axes[0].plot(t_h[ok], np.linalg.norm(means[ok], axis=1), 'o-', ms=3, color=colour,
                     label=label)
        speed = np.linalg.norm(samples.velocity, axis=1) * 1e3
        along = np.sum(resid[:, :2] * samples.velocity, axis=1) / \
            np.maximum(np.linalg.norm(samples.velocity, axis=1), 1e-12)
        axes[1].plot(speed, along, '.', ms=1.5, alpha=0.3, color=colour, label=label)
        centred = resid[:, :2] - resid[:, :2].mean(axis=0)
        lags = np.arange(0, min(60, max(samples.size // 4, 2)))
        var = np.sum(centred ** 2)
        acf = [np.sum(centred[:centred.shape[0] - k] * centred[k:]) / var for k in lags]
        axes[2].plot(lags, acf, '-', color=colour, label=label)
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
        ax.legend(fontsize=7)
    return _save(fig, result, 'Residual diagnostics', path)


def plot_all(result, directory):
    """Write every discover figure into ``directory``; return their paths."""
    return [plot_residual_vs_tension(result, os.path.join(directory, 'residual_vs_tension.png')),
            plot_tip_traces(result, os.path.join(directory, 'tip_traces.png')),
            plot_diagnostics(result, os.path.join(directory, 'diagnostics.png'))]
