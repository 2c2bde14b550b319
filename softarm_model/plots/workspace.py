"""The reachable tip region (planar: in the bending plane; 3-D: a surface), with shapes."""
from matplotlib.collections import LineCollection, PolyCollection
import matplotlib.pyplot as plt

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


def plot_workspace3d(ws, shapes, path, names):
    """Draw a Workspace3D's sampled surface (one sheet per box face) and ``shapes``."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection='3d')
    colors = plt.get_cmap('tab10')
    for f, sheet in enumerate(ws.points):
        k, end = divmod(f, 2)
        label = f'{names[k]} at its {"maximum" if end else "minimum"}'
        ax.plot_surface(sheet[..., 1], sheet[..., 2], sheet[..., 0], color=colors(k),
                        alpha=0.25 if end else 0.45, linewidth=0, label=label)
    for i, tensions in enumerate(ws.shapes):
        label = ', '.join(f'{t:g}' for t in tensions) + ' N'
        ax.plot(shapes.y[i], shapes.z[i], shapes.x[i], lw=1.5, color='k' if i == 0 else None,
                label=label)
    ax.scatter([0], [0], [0], color='k', marker='s', label='base')
    ax.set_xlabel('y [m]')
    ax.set_ylabel('z [m]')
    ax.set_zlabel('x [m] (along gravity)')
    ax.invert_zaxis()
    ax.legend(fontsize=6, loc='upper left')
    ax.set_title('Tip workspace over the tension bounds (box faces)')
    save_figure(fig, path, 120)
