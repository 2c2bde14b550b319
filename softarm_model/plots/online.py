"""Online estimation figure (PNG, Agg): each tracked parameter with its 95 % band over time."""
import matplotlib.pyplot as plt
import numpy as np

from softarm_model.analysis.online import ERROR_RATIO, LEVELS, WARN_RATIO
from softarm_model.plots import legend, save_figure

Z95 = 1.959963984540054     # two-sided 95 % of a normal


def online_plot(run, path, start=0.0, settle_s=None):
    """
    Plot ``run`` (analysis.online.OnlineRun) to ``path``: one panel per parameter, and health.

    Each parameter's estimate with its 95 % band (estimate +- 1.96 sigma); the last panel the
    health ratio (running mean |innovation|^2 / noise floor^2) with the WARN and ERROR
    levels. Times from ``start`` [s]; ``settle_s`` marks the end of the settling time.
    """
    k = len(run.names)
    fig, axes = plt.subplots(k + 1, 1, figsize=(8, 2.4 * (k + 1)), sharex=True, squeeze=False)
    t = run.stamps - start
    for i, name in enumerate(run.names):
        ax = axes[i, 0]
        value, band = run.estimates[:, i], Z95 * run.sigmas[:, i]
        ax.fill_between(t, value - band, value + band, color='C0', alpha=0.25,
                        label='95 % band')
        ax.plot(t, value, color='C0', lw=1.2, label='online estimate')
        ax.set_ylabel(name)
        if run.at_bound[i]:
            ax.set_title(f'{name}: frozen at a bound', fontsize=9)
        legend(ax, loc='best', fontsize=8)
    ax = axes[k, 0]
    ax.semilogy(t, np.maximum(run.ratio, 1e-3), color='k', lw=1, label='health ratio')
    for level, ratio, color in ((LEVELS[1], WARN_RATIO, 'C1'), (LEVELS[2], ERROR_RATIO, 'C3')):
        ax.axhline(ratio, color=color, ls='--', lw=0.8, label=level)
    ax.set_ylabel('|r|^2 / floor^2')
    ax.set_xlabel('time [s]')
    legend(ax, loc='best', fontsize=8)
    if settle_s is not None:
        for row in axes[:, 0]:
            row.axvline(settle_s, color='0.5', ls=':', lw=0.8)
    axes[0, 0].set_title(f'online estimation over {t.size} tracker samples'
                         + (' (frozen: health)' if run.frozen else ''), fontsize=10)
    save_figure(fig, path, 110)
    return path
