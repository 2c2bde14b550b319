"""The reachable tip region (planar: in the bending plane; 3-D: a surface), with shapes."""
from matplotlib.collections import LineCollection, PolyCollection
import matplotlib.pyplot as plt
import numpy as np

from softarm_model.plots import save_figure


def plot_workspace(ws, shapes, path):
    """Draw ``ws`` (a Workspace) and the curves of ``shapes`` (a batch SolveResult)."""
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.add_collection(PolyCollection(ws.triangles[..., ::-1], facecolors='0.82',
                                     edgecolors='none', label='reachable tip'))
    ax.add_collection(LineCollection(ws.segments[..., ::-1], colors='tab:red', linewidths=1.0,
                                     label='boundary'))
    for i, tensions in enumerate(ws.shapes):
        label = ', '.join(f'{t:g}' for t in tensions) + ' N'
        ax.plot(shapes.y[i], shapes.x[i], lw=1.2, label=label)
    ax.plot([0], [0], 'ks', ms=5, label='base')
    ax.set_xlabel('y [m] (toward tendon_1)')
    ax.set_ylabel('x [m] (along gravity)')
    ax.autoscale()
    ax.invert_yaxis()
    ax.set_aspect('equal')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc='upper right')
    ax.set_title('Tip workspace over the tension bounds')
    save_figure(fig, path, 120)


def _sheet(ax, sheet, color, alpha, label, ls='-'):
    """Draw tips sampled on a grid in (y, z, x): a surface (2-D grid), a line (1-D), points."""
    y, z, x = sheet[..., 1], sheet[..., 2], sheet[..., 0]
    if sheet.ndim == 3:
        ax.plot_surface(y, z, x, color=color, alpha=alpha, linewidth=0, label=label)
    elif sheet.ndim == 2:
        ax.plot(y, z, x, color=color, lw=1.5, ls=ls, label=label)
    else:
        ax.scatter(y.ravel(), z.ravel(), x.ravel(), s=2, color=color, alpha=alpha, label=label)


def _faces(ax, ws, names, colors):
    """Draw the box faces (3+ tendons), one colour per tendon; paler at its maximum."""
    for f, sheet in enumerate(ws.points):
        k, end = divmod(f, 2)
        label = f'{names[k]} at its {"maximum" if end else "minimum"}'
        _sheet(ax, sheet, colors(k), 0.25 if end else 0.45, label)


def _whole_box(ws, ax, names, colors):
    """Draw the tips of the whole box (1-2 tendons) and its edges (a tendon at a bound)."""
    grid = ws.points[0]
    _sheet(ax, grid, '0.6', 0.5, 'every tension ' + ('pair' if grid.ndim == 3 else 'set'))
    for k in range(2 if grid.ndim == 3 else 0):
        for end, name, ls in ((0, 'minimum', '-'), (-1, 'maximum', '--')):
            _sheet(ax, np.take(grid, end, axis=k), colors(k), 1.0,
                   f'{names[k]} at its {name}', ls)


def plot_workspace3d(ws, shapes, path, names):
    """
    Draw a Workspace3D and ``shapes``: box faces for 3+ tendons, the whole set for 1-2.

    Two tendons reach a surface (every tension pair), drawn grey with its edges coloured.
    """
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection='3d')
    colors = plt.get_cmap('tab10')
    if ws.whole_box:
        _whole_box(ws, ax, names, colors)
    else:
        _faces(ax, ws, names, colors)
    for i, tensions in enumerate(ws.shapes):
        label = ', '.join(f'{t:g}' for t in tensions) + ' N'
        ax.plot(shapes.y[i], shapes.z[i], shapes.x[i], lw=1.5,
                color=colors(len(names) + i - 1) if i else 'k', label=label)
    ax.scatter([0], [0], [0], color='k', marker='s', label='base')
    ax.set_xlabel('y [m]')
    ax.set_ylabel('z [m]')
    ax.set_zlabel('x [m] (along gravity)')
    ax.invert_zaxis()
    ax.legend(fontsize=6, loc='upper left')
    ax.set_title(_title3d(ws))
    save_figure(fig, path, 120)


def _title3d(ws):
    """Say what the figure samples, and how many tension sets the solver left blank."""
    text = ('Tip workspace: every tension pair (2 tendons: a surface)' if ws.whole_box else
            'Tip workspace over the tension bounds (box faces)')
    blank = int(ws.solved.size - ws.solved.sum())
    return text + (f'\n{blank} unresolved tension sets left blank' if blank else '')
