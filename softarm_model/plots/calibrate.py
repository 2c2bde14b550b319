"""Calibration figure like the paper's Fig. 8: per-trial EI and AE against tension, with laws."""
import matplotlib.pyplot as plt
from matplotlib.ticker import MaxNLocator
import numpy as np

from softarm_model.analysis.calibrate import Z95
from softarm_model.plots import save_figure


def _trial_points(ax, drives, values, cis, poor, label):
    drives, values = np.asarray(drives), np.asarray(values)
    lo = np.array([c[0] for c in cis])
    hi = np.array([min(c[1], 10 * v) for c, v in zip(cis, values)])
    err = np.stack([values - lo, hi - values])
    good = ~np.asarray(poor, bool)
    ax.errorbar(drives[good], values[good], yerr=err[:, good], fmt='o', ms=4, capsize=2,
                color='k', label=f'{label} per trial (95 %)')
    if np.any(~good):
        ax.errorbar(drives[~good], values[~good], yerr=err[:, ~good], fmt='o', ms=4,
                    capsize=2, mfc='none', color='0.5', label='poorly determined')


def _law_curve(ax, fit, base_law, label):
    lo, hi = fit.calibrated_range
    grid = np.linspace(lo, hi, 200)
    value, sd = fit.band(grid)
    ax.plot(grid, value, color='C0', label=f'fitted {label}, degree {fit.degree}')
    ax.fill_between(grid, value - Z95 * sd, value + Z95 * sd, color='C0', alpha=0.2,
                    label='95 % band')
    ax.plot(grid, base_law(grid), '--', color='C3', lw=1, label='before (--params)')


def plot_calibration(result, path):
    """Draw per-trial EI and AE with the fitted laws, and the held-out tip errors."""
    trials, fits = result.trials, result.trial_fits

    def poor(name):
        return [any(n.startswith(name) or 'solver' in n for n in f.poorly_determined)
                for f in fits]

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    for ax, name, drive, label, unit, eq in (
            (axes[0], 'EI', 'bend', 'bending drive |T1 - T2|', 'N m$^2$', 35),
            (axes[1], 'AE', 'axial', 'axial drive T1 + T2', 'N', 36)):
        key = name.lower()
        _trial_points(ax, [getattr(t, drive) for t in trials], [getattr(f, key) for f in fits],
                      [getattr(f, f'{key}_ci95') for f in fits], poor(name), name)
        _law_curve(ax, getattr(result, key), getattr(result.base, key), name)
        ax.set_xlabel(f'{label} [N]')
        ax.set_ylabel(f'{name} [{unit}]')
        ax.set_title(f'{name} vs T (eq. {eq})')
    ax = axes[1]
    shown = [f.ae for f, bad in zip(fits, poor('AE')) if not bad]
    top = max(shown + [float(np.max(result.ae.law(np.linspace(*result.ae.calibrated_range))))])
    ax.set_ylim(0, 1.6 * top)
    ax = axes[2]
    per = result.heldout['per_trial']
    index = np.arange(len(per))
    before = [1e3 * (p['before_rms_m'] or np.nan) for p in per]
    after = [1e3 * (p['after_rms_m'] or np.nan) for p in per]
    ax.bar(index - 0.2, before, 0.4, color='C3', label='before')
    ax.bar(index + 0.2, after, 0.4, color='C0', label='after (trial held out)')
    ax.axhline(1e3 * result.heldout['noise_floor_m'], color='k', lw=1, ls=':',
               label='noise floor')
    ax.set_xlabel('trial')
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel('tip error rms [mm]')
    ax.set_title('held-out tip error')
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    tag = 'SYNTHETIC DATA - ' if result.synthetic else ''
    fig.suptitle(f'{tag}stiffness calibration ({result.method}), cf. paper Fig. 8')
    save_figure(fig, path, 110)
