"""Find the tendon tensions that put the tip at a target (inverse statics)."""
import math
import sys

import numpy as np

from softarm_model.commands.common import (add_params_argument, CommandError, dump_json,
                                           params_from)
from softarm_model.commands.common import finite_float
from softarm_model.model.inverse import inverse, InverseStatus, TensionBounds
from softarm_model.model.jacobian import tendon_count
from softarm_model.model.params import read_ros_parameters
from softarm_model.model.solver import solve


def add_arguments(parser):
    """Declare the options of ``softarm inverse``."""
    parser.add_argument('--x', type=finite_float, required=True, help='target tip x [m]')
    parser.add_argument('--y', type=finite_float, required=True, help='target tip y [m]')
    parser.add_argument('--z', type=finite_float, help='target tip z [m] (3-D arms)')
    parser.add_argument('--phi', type=finite_float, help='target tip angle [rad] (optional)')
    parser.add_argument('--direction', type=finite_float, nargs=3, metavar=('TX', 'TY', 'TZ'),
                        help='target tip direction (3-D arms, optional; normalised)')
    add_bounds_arguments(parser)
    add_params_argument(parser)
    parser.add_argument('--json', action='store_true', help='print the answer as JSON')


def add_bounds_arguments(parser):
    """Add ``--min-tension`` and ``--max-tension`` (shared with ``softarm workspace``)."""
    parser.add_argument('--min-tension', type=finite_float, default=0.0, metavar='N',
                        help='minimum pretension per tendon [N] (default 0)')
    parser.add_argument('--max-tension', type=finite_float, metavar='N',
                        help='maximum tension per tendon [N] (default: the upper end of the '
                             'AE law calibrated range)')


def bounds_from(args, params):
    """Return the TensionBounds of ``--min-tension``/``--max-tension`` for ``params``."""
    for name in ('min_tension', 'max_tension'):
        value = getattr(args, name)
        if value is not None and not math.isfinite(value):
            raise CommandError(f'--{name.replace("_", "-")} must be finite')
    return TensionBounds.for_params(params, args.min_tension, args.max_tension)


def tendon_names(args, params):
    """Return the tendon names from the params file's ``tendon_names`` (default tendon_1, ...)."""
    if params.spatial:
        return list(params.tendon_names)
    names = None
    if args.params:
        names = read_ros_parameters(args.params).get('tendon_names')
    n = tendon_count(params)
    if not names or len(names) != n:
        names = [f'tendon_{i + 1}' for i in range(n)]
    return list(names)


def answer_dict(answer, names, params=None):
    """Return the CONTRACT.md JSON form of an InverseResult (3-D: tip x, y, z, qw..qz)."""
    tip = answer.tip
    if params is not None and params.spatial:
        pose = solve(params, answer.tensions).tip if answer.ok else np.full(7, np.nan)
        tip = dict(zip(('x', 'y', 'z', 'qw', 'qx', 'qy', 'qz'), (float(v) for v in pose)))
    return {'status': answer.status.name,
            'tensions': dict(zip(names, (float(t) for t in answer.tensions))),
            'tip': tip,
            'distance_m': answer.distance,
            'angle_error_rad': answer.angle_error,
            'target': answer.target,
            'iterations': answer.iterations,
            'message': answer.message}


def run(args):
    """Solve the inverse and print it; exit code 2 if it FAILED."""
    params = params_from(args)
    bounds = bounds_from(args, params)
    if params.spatial and args.z is None:
        raise CommandError('a 3-D params file needs --z (target x, y, z)')
    target = [args.x, args.y] + ([args.z] if args.z is not None else [])
    answer = inverse(params, target, phi=args.phi, direction=args.direction, bounds=bounds)
    names = tendon_names(args, params)
    if args.json:
        dump_json(answer_dict(answer, names, params), sys.stdout, indent=1)
        print()
    else:
        tensions = ' '.join(f'{n}={t:.6f} N' for n, t in zip(names, answer.tensions))
        tip = ' '.join(f'{k}={v:.6f}' for k, v in answer.tip.items())
        print(f'{answer.status.name}: {tensions}  tip {tip}  distance={answer.distance:.3g} m')
        if answer.status != InverseStatus.REACHED:
            print(f'note: {answer.message}', file=sys.stderr)
    if answer.status == InverseStatus.FAILED:
        print(f'softarm inverse: error: {answer.message}', file=sys.stderr)
        return 2
    return 0
