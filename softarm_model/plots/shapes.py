"""Predicted centroidal curves in the bending plane."""
import matplotlib.pyplot as plt

from softarm_model.plots import save_figure


def plot_shapes(results, labels, path, title='Predicted centroidal curves', measured=None,
                measured_label='measured'):
    """
    Draw centroidal curves in the bending plane, base at the top, gravity down.

    ``measured`` is an optional (n, 2) array of measured tip positions (x, y) to overlay.
    """
    fig, ax = plt.subplots(figsize=(5, 6))
    for result, label in zip(results, labels):
        ax.plot(result.y, result.x, label=label)
        ax.plot(result.y[-1], result.x[-1], 'o', ms=3, color=ax.lines[-1].get_color())
    if measured is not None:
        ax.plot(measured[:, 1], measured[:, 0], 'kx', ms=6, label=measured_label)
    ax.set_xlabel('y [m] (toward tendon_1)')
    ax.set_ylabel('x [m] (along gravity)')
    ax.invert_yaxis()
    ax.set_aspect('equal')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(title)
    save_figure(fig, path, 120)
