"""The reachable tip region in the bending plane, with a few shapes."""
from matplotlib.collections import LineCollection, PolyCollection
import matplotlib.pyplot as plt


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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
