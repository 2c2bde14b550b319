"""Matplotlib figures (headless, Agg backend); imported only by commands that plot."""
import os

import matplotlib
from softarm_model.files import atomic_path

matplotlib.use('Agg')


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
