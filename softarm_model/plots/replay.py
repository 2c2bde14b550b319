"""Replay figures (PNG, Agg): tip trajectory, tip error over time and against tension."""
import os

import matplotlib.pyplot as plt
import numpy as np

from softarm_model.analysis.replay import loading
from softarm_model.plots import save_figure


def _save(fig, path):
    save_figure(fig, path, 110)
    return path


def trajectory(recording, prediction, path):
    """Measured and predicted tip in the bending plane, base up, gravity down."""
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(recording.tip[:, 1], recording.tip[:, 0], '.', ms=2, alpha=0.5,
            label='measured (tracker)')
    ax.plot(prediction.sensor[:, 1], prediction.sensor[:, 0], '-', lw=1, color='C3',
            label='predicted (model)')
    ax.set_xlabel('y [m] (toward tendon_1)')
    ax.set_ylabel('x [m] (along gravity)')
    ax.invert_yaxis()
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title('Tip trajectory')
    return _save(fig, path)


def error_vs_time(recording, errors, path):
    """Tip error [mm] against time since the first sample."""
    fig, ax = plt.subplots(figsize=(7, 3))
    t = recording.tracker_stamps - recording.tracker_stamps[0]
    ax.plot(t, errors * 1e3, lw=0.8)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('tip error [mm]')
    ax.grid(True, alpha=0.3)
    ax.set_title('Tip error over time')
    return _save(fig, path)


def error_vs_tension(recording, prediction, errors, path):
    """
    Tip error against the more loaded tendon's tension, loading and unloading apart.

    Top: the 3-D error. Bottom: measured minus predicted y (toward tendon_1), whose sign
    separates the two branches when friction (eq. 1) makes loading and unloading differ.
    """
    tension, sign = loading(prediction.tensions, prediction.directions)
    signed = recording.tip[:, 1] - prediction.sensor[:, 1]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    for mask, label, color in ((sign > 0, 'loading (pulling in)', 'C0'),
                               (sign < 0, 'unloading (releasing)', 'C1')):
        keep = mask & np.isfinite(errors)
        top.plot(tension[keep], errors[keep] * 1e3, '.', ms=3, alpha=0.5, color=color,
                 label=label)
        bottom.plot(tension[keep], signed[keep] * 1e3, '.', ms=3, alpha=0.5, color=color)
    top.set_ylabel('tip error [mm]')
    bottom.set_ylabel('y measured - predicted [mm]')
    bottom.axhline(0.0, color='k', lw=0.6)
    bottom.set_xlabel('tension of the more loaded tendon [N]')
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    top.legend(fontsize=8)
    top.set_title('Tip error against tension (hysteresis: two branches)')
    return _save(fig, path)


def replay_plots(recording, prediction, errors, out_dir):
    """Write the three replay figures into ``out_dir``; return their paths."""
    return [trajectory(recording, prediction, os.path.join(out_dir, 'tip_trajectory.png')),
            error_vs_time(recording, errors, os.path.join(out_dir, 'tip_error_time.png')),
            error_vs_tension(recording, prediction, errors,
                             os.path.join(out_dir, 'tip_error_tension.png'))]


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
