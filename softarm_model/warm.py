"""
Compile every numba kernel once, so that the first start of a tool or node is quick.

``python -m softarm_model.warm`` (scripts/setup_env.sh runs it after installing): the
planar and 3-D solvers, single and batch, their Jacobians and the inverse. numba caches the
machine code on disk; later processes load it in about a second instead of compiling for
tens of seconds.
"""
import os
import sys
import time

import numpy as np

from softarm_model.model import ArmParams, load_params, solve
from softarm_model.model.inverse import inverse
from softarm_model.model.jacobian import jacobian

# The repository's 3-tendon file (an installed tree has it in share/, found by the node).
THREE_TENDONS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                             'config', 'i_support_3t.yaml')


def warm(params):
    """Run each compiled path of ``params`` once."""
    n = len(params.arm_tendons)
    tensions = np.linspace(2.0, 0.5, n)
    solve(params, tensions)
    solve(params, np.tile(tensions, (130, 1)))
    answer = jacobian(params, tensions)
    if answer.ok:
        inverse(params, answer.tip[:3] if params.spatial else answer.tip[:2])


def main():
    """Warm the planar and the 3-D kernels; print how long it took."""
    start = time.monotonic()
    warm(ArmParams())
    if os.path.isfile(THREE_TENDONS):
        warm(load_params(THREE_TENDONS))
    print(f'softarm: solver kernels compiled or loaded in {time.monotonic() - start:.1f} s',
          file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
