"""Predicted centroidal curves of a 3-D arm, with its tendons."""
import matplotlib.pyplot as plt
import numpy as np

from softarm_model.plots import save_figure


def tendon_paths(result, params):
    """Return one (nodes, 3) path per tendon: centroid + d(s) R (0, cos, sin), to its anchor."""
    paths = []
    for tendon in params.arm_tendons:
        keep = result.X <= tendon.anchor + 1e-12
        radial = np.array([0.0, np.cos(tendon.angle), np.sin(tendon.angle)])
        offset = tendon.offset_at(result.X[keep])[:, None] * \
            (result.rotation[keep] @ radial)
        centre = np.stack([result.x, result.y, result.z], axis=-1)[keep]
        paths.append(centre + offset)
    return paths


def plot_shapes3d(results, labels, path, params, title='Predicted shapes (3-D)'):
    """
    Draw centroidal curves (and each one's tendons, thin) hanging from the base at the top.

    Axes: y and z horizontal, x (the undeformed axis, along gravity) pointing down.
    """
    fig = plt.figure(figsize=(6.4, 6.4))
    ax = fig.add_subplot(projection='3d')
    for result, label in zip(results, labels):
        line, = ax.plot(result.y, result.z, -result.x, lw=2.5, label=label)
        for tendon in tendon_paths(result, params):
            ax.plot(tendon[:, 1], tendon[:, 2], -tendon[:, 0], lw=0.5, color=line.get_color(),
                    alpha=0.35)
        ax.plot([result.y[-1]], [result.z[-1]], [-result.x[-1]], 'o', ms=3,
                color=line.get_color())
    reach = params.length
    ax.set_xlim(-0.6 * reach, 0.6 * reach)
    ax.set_ylim(-0.6 * reach, 0.6 * reach)
    ax.set_zlim(-1.05 * reach, 0.05 * reach)
    ax.set_box_aspect((1.2, 1.2, 1.1))
    ax.set_xlabel('y [m]')
    ax.set_ylabel('z [m]')
    ax.set_zlabel('-x [m] (gravity down)')
    ax.legend(fontsize=7, loc='upper left')
    ax.set_title(title)
    save_figure(fig, path, 120)
