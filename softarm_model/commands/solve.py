"""Solve the arm shape for one pair of tendon tensions."""
import sys

from softarm_model.commands.common import add_params_argument, dump_json, params_from
from softarm_model.model import solve, Status


def add_arguments(parser):
    """Declare the options of ``softarm solve``."""
    parser.add_argument('--t1', type=float, required=True, help='tendon_1 tension [N]')
    parser.add_argument('--t2', type=float, default=0.0, help='tendon_2 tension [N]')
    parser.add_argument('--releasing', choices=('none', 't1', 't2', 'both'), default='none',
                        help='tendons being released (friction sign, eq. 1); default: pulling')
    add_params_argument(parser)
    parser.add_argument('--json', action='store_true', help='print the whole curve as JSON')
    parser.add_argument('--plot', metavar='PNG', help='draw the shape to this PNG file')


def result_dict(result):
    """Return the CONTRACT.md JSON form of a single SolveResult."""
    curve = {name: getattr(result, name) for name in
             ('X', 'x', 'y', 'phi', 'N', 'M', 'Q', 'lam', 'T1', 'T2')}
    x, y, phi = result.tip
    return {'status': Status(int(result.status)).name.lower(),
            'message': result.message,
            'iterations': int(result.iterations),
            'tip_residual': float(result.residual),
            'tip': {'x': x, 'y': y, 'phi': phi},
            'curve': curve,
            'warnings': list(result.warnings)}


def run(args):
    """Solve, print, optionally plot; exit code 2 if the solver did not converge."""
    params = params_from(args)
    releasing = {'none': (), 't1': (0,), 't2': (1,), 'both': (0, 1)}[args.releasing]
    directions = [-1.0 if i in releasing else 1.0 for i in range(2)]
    result = solve(params, [args.t1, args.t2], directions=directions)
    if args.json:
        dump_json(result_dict(result), sys.stdout, indent=1)
        print()
    else:
        status = Status(int(result.status)).name.lower()
        x, y, phi = result.tip
        print(f'T1={args.t1:g} N T2={args.t2:g} N  tip x={x:.6f} m y={y:.6f} m '
              f'phi={phi:.6f} rad  status={status} iterations={int(result.iterations)}')
        for warning in result.warnings:
            print(f'warning: {warning}', file=sys.stderr)
    if args.plot:
        from softarm_model.plots.shapes import plot_shapes
        plot_shapes([result], [f'T1={args.t1:g} N, T2={args.t2:g} N'], args.plot)
    if not result.ok:
        print(f'softarm solve: error: {result.message}', file=sys.stderr)
        return 2
    return 0
