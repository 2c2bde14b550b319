"""Matplotlib figures (headless, Agg backend); imported only by commands that plot."""
import os

import matplotlib
from matplotlib.container import ErrorbarContainer
import numpy as np
from softarm_model.files import atomic_path
from softarm_model.names import BASE_FRAME

matplotlib.use('Agg')

STATIC_MS = 6           # marker size of a static case: a point with its error bar
STATIC_SHARE = 0.9      # holds holding this share of the samples: a recording of static cases
# Two predictions drawn over each other stay visible: the later one hollow / dashed on top.
SERIES = {'baseline': {'color': 'tab:orange', 'fmt': 's', 'mfc': 'none', 'ls': '-',
                       'lw': 1.8},
          'after': {'color': 'tab:green', 'fmt': 'x', 'mfc': None, 'ls': '--', 'lw': 0.9}}


def save_figure(fig, path, dpi):
    """Lay out, save ``fig`` to ``path`` whole or not at all (a full disk: no file), close it."""
    import matplotlib.pyplot as plt
    fig.tight_layout()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format=os.path.splitext(path)[1][1:] or 'png')
    finally:
        plt.close(fig)
    return path


def has_data(handle):
    """Return True when a legend handle (line, error bars, scatter) draws a finite point."""
    if isinstance(handle, ErrorbarContainer):
        handle = handle.lines[0]
    if hasattr(handle, 'get_xydata'):
        data = handle.get_xydata()
    elif hasattr(handle, 'get_offsets'):
        data = handle.get_offsets()
    else:
        return True
    data = np.asarray(data, dtype=float).reshape(-1, 2)
    return bool(np.isfinite(data).all(axis=1).any())


def legend(ax, **kwargs):
    """Add a legend of the labelled series that have data (none if no series has)."""
    pairs = [(h, label) for h, label in zip(*ax.get_legend_handles_labels()) if has_data(h)]
    if pairs:
        ax.legend(*zip(*pairs), **kwargs)


def static_points(ax, x, y, yerr=None, **kwargs):
    """Draw static cases as markers (STATIC_MS) with their error bars, never joined."""
    kwargs.setdefault('fmt', 'o')
    return ax.errorbar(x, y, yerr=yerr, ls='none', ms=STATIC_MS, capsize=2, elinewidth=0.8,
                       **kwargs)


def axis_label(axis, params=None, unit='mm'):
    """
    Label frame axis 'y' or 'z' with how each tendon pulls along it (angle from +y to +z).

    'toward <name>' when the axis is the tendon's direction (away from: opposite), else
    '<names> pull toward +y'.
    """
    text = f'{axis} [{unit}] ({BASE_FRAME}'
    if params is None:
        return text + ')'
    along = {}
    for name, tendon in zip(params.tendon_names, params.arm_tendons):
        c = np.cos(tendon.angle) if axis == 'y' else np.sin(tendon.angle)
        if abs(c) >= 0.99:
            along.setdefault('toward' if c > 0 else 'away from', []).append(name)
        elif abs(c) >= 0.1:
            along.setdefault(f'+{axis}' if c > 0 else f'-{axis}', []).append(name)
    parts = [f'{key} {", ".join(names)}' if key in ('toward', 'away from') else
             f'{", ".join(names)} pull{"s" if len(names) == 1 else ""} toward {key}'
             for key, names in along.items()]
    return '; '.join([text] + parts) + ')'
