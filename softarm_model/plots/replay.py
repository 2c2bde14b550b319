"""Replay figures (PNG, Agg): tip trajectory, tip error over time and against tension."""
import os

import matplotlib.pyplot as plt
import numpy as np

from softarm_model.analysis.cases import case_index
from softarm_model.analysis.holds import find_holds
from softarm_model.analysis.replay import loading
from softarm_model.names import BASE_FRAME
from softarm_model.plots import axis_label, legend, save_figure, static_points, STATIC_SHARE


def _save(fig, path):
    save_figure(fig, path, 110)
    return path


def static_cases(recording):
    """
    Return the static cases [(name, tracker indices)] of ``recording``, [] for a time series.

    The file's ``cases``, else its holds when they hold STATIC_SHARE of the samples.
    """
    named = case_index(recording)
    if named:
        return named
    holds = find_holds(recording)
    if sum(h.samples for h in holds) < STATIC_SHARE * recording.tracker_stamps.size:
        return []
    return [(f'hold {k + 1}', h.tracker_index) for k, h in enumerate(holds)]


def case_stats(values, cases):
    """Mean and standard deviation (k, ...) of ``values`` over each case's samples."""
    values = np.asarray(values, dtype=float)
    return (np.array([np.nanmean(values[idx], axis=0) for _, idx in cases]),
            np.array([np.nanstd(values[idx], axis=0) for _, idx in cases]))


def projections(recording):
    """Frame axes to draw against x: y, and z when the tip moves out of the x-y plane."""
    z = recording.tip[:, 2]
    moves = np.isfinite(z).any() and np.nanmax(np.abs(z)) > 1e-4
    return ('y', 'z') if moves else ('y',)


def _track(ax, a, recording, prediction, cases):
    """One projection (frame axis ``a`` against x) of the measured and predicted tip."""
    meas, pred = recording.tip * 1e3, prediction.sensor * 1e3
    if cases:
        m, m_std = case_stats(meas, cases)
        p = case_stats(pred, cases)[0]
        static_points(ax, m[:, a], m[:, 0], yerr=m_std[:, 0], xerr=m_std[:, a],
                      color='C0', label='measured (case mean, std)')
        static_points(ax, p[:, a], p[:, 0], fmt='x', color='C3', mew=1.5,
                      label='predicted (model)')
    else:
        ax.plot(meas[:, a], meas[:, 0], '.', ms=2, alpha=0.5, label='measured (tracker)')
        ax.plot(pred[:, a], pred[:, 0], '-', lw=1, color='C3', label='predicted (model)')


def trajectory(recording, prediction, path, params=None):
    """Measured and predicted tip, base up, gravity down: x-y, and x-z for a 3-D motion."""
    axes_names = projections(recording)
    cases = static_cases(recording)
    fig, axes = plt.subplots(1, len(axes_names), figsize=(5 * len(axes_names), 5),
                             squeeze=False)
    for ax, name in zip(axes[0], axes_names):
        _track(ax, 'xyz'.index(name), recording, prediction, cases)
        ax.set_xlabel(axis_label(name, params), fontsize=8)
        ax.set_ylabel(f'x [mm] ({BASE_FRAME}, along gravity)')
        ax.set_aspect('equal', adjustable='datalim')
        ax.invert_yaxis()
        ax.grid(True, alpha=0.3)
    legend(axes[0, 0], fontsize=8)
    fig.suptitle('Tip trajectory' + (f' ({len(cases)} static cases)' if cases else ''))
    return _save(fig, path)


def error_vs_time(recording, errors, path):
    """Tip error [mm] against time since the first sample (static cases: one point each)."""
    fig, ax = plt.subplots(figsize=(7, 3))
    t = recording.tracker_stamps - recording.tracker_stamps[0]
    cases = static_cases(recording)
    if cases:
        e, e_std = case_stats(errors * 1e3, cases)
        static_points(ax, case_stats(t, cases)[0], e, yerr=e_std, color='C0')
    else:
        ax.plot(t, errors * 1e3, lw=0.8)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('tip error [mm]')
    ax.grid(True, alpha=0.3)
    ax.set_title('Tip error over time')
    return _save(fig, path)


def _branches(top, bottom, tension, sign, errors, signed, cases):
    """Error and signed y residual against tension, loading and unloading apart."""
    for mask, label, color in ((sign > 0, 'loading (pulling in)', 'C0'),
                               (sign < 0, 'unloading (releasing)', 'C1')):
        keep = mask & np.isfinite(errors)
        if cases:
            picked = [(n, idx[keep[idx]]) for n, idx in cases if keep[idx].any()]
            if not picked:
                continue
            t = case_stats(tension, picked)[0]
            e, e_std = case_stats(errors * 1e3, picked)
            d, d_std = case_stats(signed * 1e3, picked)
            static_points(top, t, e, yerr=e_std, color=color, label=label)
            static_points(bottom, t, d, yerr=d_std, color=color)
        elif keep.any():
            top.plot(tension[keep], errors[keep] * 1e3, '.', ms=3, alpha=0.5, color=color,
                     label=label)
            bottom.plot(tension[keep], signed[keep] * 1e3, '.', ms=3, alpha=0.5, color=color)


def error_vs_tension(recording, prediction, errors, path, params=None):
    """
    Tip error against the more loaded tendon's tension, loading and unloading apart.

    Top: the 3-D error. Bottom: measured minus predicted y, whose sign separates the two
    branches when friction (eq. 1) makes loading and unloading differ. Static cases: one
    point per case with its scatter.
    """
    tension, sign = loading(prediction.tensions, prediction.directions)
    signed = recording.tip[:, 1] - prediction.sensor[:, 1]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    _branches(top, bottom, tension, sign, errors, signed, static_cases(recording))
    top.set_ylabel('tip error [mm]')
    bottom.set_ylabel('y measured - predicted [mm]')
    bottom.set_title(axis_label('y', params), fontsize=8)
    bottom.axhline(0.0, color='k', lw=0.6)
    bottom.set_xlabel('tension of the more loaded tendon [N]')
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    legend(top, fontsize=8)
    top.set_title('Tip error against tension (hysteresis: two branches)')
    return _save(fig, path)


def replay_plots(recording, prediction, errors, out_dir, params=None):
    """Write the three replay figures into ``out_dir``; return their paths."""
    return [trajectory(recording, prediction, os.path.join(out_dir, 'tip_trajectory.png'),
                       params),
            error_vs_time(recording, errors, os.path.join(out_dir, 'tip_error_time.png')),
            error_vs_tension(recording, prediction, errors,
                             os.path.join(out_dir, 'tip_error_tension.png'), params)]


def body_shapes(recording, prediction, points, path, cases=None):
    """
    Measured markers against the predicted body (curve and markers), per static case.

    Two projections of softarm_base: x-y (bisector plane) and x-z, base up. One colour per
    case (``cases``: (name, tracker indices)); measured markers as circles, predicted as
    crosses on the predicted centroidal curve of the case's middle sample.
    """
    result = prediction.result
    fig, axes = plt.subplots(1, 2, figsize=(10, 5.5), sharey=True)
    covered = np.flatnonzero(prediction.covered)
    for k, (name, idx) in enumerate(cases or ()):
        color = f'C{k % 10}'
        mid = int(idx[idx.size // 2])
        row = np.searchsorted(covered, mid)
        meas = np.concatenate([np.nanmean(recording.markers[idx], axis=0),
                               np.nanmean(recording.tip[idx], axis=0)[None]])
        pred = np.concatenate([np.nanmean(points[idx], axis=0),
                               np.nanmean(prediction.sensor[idx], axis=0)[None]])
        for ax, axis in zip(axes, (1, 2)):
            if result is not None and row < covered.size and covered[row] == mid:
                curve = (result.y if axis == 1 else result.z)[row]
                ax.plot(curve * 1e3, result.x[row] * 1e3, '-', lw=1, color=color, alpha=0.7)
            ax.plot(meas[:, axis] * 1e3, meas[:, 0] * 1e3, 'o', mfc='none', color=color,
                    label=name if axis == 1 else None)
            ax.plot(pred[:, axis] * 1e3, pred[:, 0] * 1e3, 'x', color=color)
    for ax, label in zip(axes, ('y', 'z')):
        ax.set_xlabel(f'{label} [mm]')
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel('x [mm] (down the undeformed axis, gravity)')
    axes[0].invert_yaxis()
    axes[0].legend(fontsize=7, loc='lower left')
    fig.suptitle('Body shapes: measured markers (o), predicted markers (x) and axis (-)')
    return _save(fig, path)
