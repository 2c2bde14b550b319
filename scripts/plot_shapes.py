"""Draw the README picture: predicted shapes for the seed paper's Table I tensions."""
import sys

import numpy as np

from softarm_model.model import ArmParams, solve
from softarm_model.plots.shapes import plot_shapes

TABLE_I_TENSIONS = (2.73, 3.47, 6.69, 6.94, 7.43, 7.93, 9.66, 10.9)
# Table I of the seed paper: measured tips x_exp, y_exp [m] (real data).
TABLE_I_MEASURED = np.array([(0.1439, 0.0296), (0.1409, 0.0343), (0.1332, 0.0662),
                             (0.1324, 0.0629), (0.1318, 0.0643), (0.1252, 0.0671),
                             (0.1243, 0.0768), (0.1210, 0.0800)])


def main(path='docs/shapes.png'):
    """Solve every Table I tension (tendon_1 only) and plot the centroidal curves."""
    params = ArmParams(nodes=61)
    results = [solve(params, [t, 0.0]) for t in TABLE_I_TENSIONS]
    labels = [f'T1 = {t:g} N' for t in TABLE_I_TENSIONS]
    plot_shapes(results, labels, path, title='I-Support module, Table I tensions',
                measured=TABLE_I_MEASURED, measured_label='measured tips (paper, Table I)')
    print(f'wrote {path}')


if __name__ == '__main__':
    main(*sys.argv[1:])
