"""Draw the README 3-D picture: the three-tendon module bending toward several azimuths."""
import math
import os
import sys

import numpy as np

from softarm_model.model import load_params, solve
from softarm_model.plots.shapes3d import plot_shapes3d

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def azimuth_tensions(azimuth, total=8.0):
    """Tensions (3,) whose moment points toward ``azimuth`` (two neighbouring tendons)."""
    angles = np.radians([0.0, 120.0, 240.0])
    k = int(azimuth // (2 * math.pi / 3)) % 3
    a, b = angles[k], angles[(k + 1) % 3] + (2 * math.pi if k == 2 else 0.0)
    # T_a e_a + T_b e_b parallel to e(azimuth): split by the sine rule.
    tensions = np.zeros(3)
    tensions[k] = total * math.sin(b - azimuth) / math.sin(b - a)
    tensions[(k + 1) % 3] = total * math.sin(azimuth - a) / math.sin(b - a)
    return tensions


def main(path=os.path.join(ROOT, 'docs', 'i_support_3t.png')):
    """Solve eight azimuths at one bending drive and plot them with their tendons."""
    params = load_params(os.path.join(ROOT, 'config', 'i_support_3t.yaml')).replace(nodes=61)
    azimuths = np.radians(np.arange(0.0, 360.0, 45.0))
    tensions = [azimuth_tensions(a) for a in azimuths]
    results = [solve(params, t) for t in tensions]
    labels = [f'{math.degrees(a):.0f} deg: ' + ', '.join(f'{v:.1f}' for v in t) + ' N'
              for a, t in zip(azimuths, tensions)]
    plot_shapes3d(results, labels, path, params,
                  title='I-Support module, three tendons (0, 120, 240 deg):\n'
                        'bending drive 8 N toward eight azimuths')
    print(f'wrote {path}')


if __name__ == '__main__':
    main(*sys.argv[1:])
