"""Solve the arm shape for one set of tendon tensions."""
import sys

from softarm_model.commands.common import add_params_argument, CommandError, dump_json, \
    params_from
from softarm_model.commands.common import finite_float
from softarm_model.commands.outputs import check_output
from softarm_model.model import solve, Status


def add_arguments(parser):
    """Declare the options of ``softarm solve``."""
    parser.add_argument('--t1', type=finite_float, help='tendon_1 tension [N] (planar files)')
    parser.add_argument('--t2', type=finite_float, default=None, help='tendon_2 tension [N]')
    parser.add_argument('--tensions', metavar='A,B,...',
                        help="tensions [N], one per tendon in the params file's order")
    parser.add_argument('--releasing', default='none', metavar='WHICH',
                        help='tendons being released (friction sign, eq. 1): none, t1, t2, '
                             'both, all, or tendon names separated by commas; default: '
                             'pulling')
    add_params_argument(parser)
    parser.add_argument('--json', action='store_true', help='print the whole curve as JSON')
    parser.add_argument('--plot', metavar='PNG', help='draw the shape to this PNG file')


def result_dict(result, params=None):
    """Return the CONTRACT.md JSON form of a single SolveResult (planar or 3-D)."""
    common = {'status': Status(int(result.status)).name.lower(),
              'message': result.message,
              'iterations': int(result.iterations),
              'tip_residual': float(result.residual)}
    if not result.spatial:
        curve = {name: getattr(result, name) for name in
                 ('X', 'x', 'y', 'phi', 'N', 'M', 'Q', 'lam', 'T1', 'T2')}
        x, y, phi = result.tip
        return {**common, 'tip': {'x': x, 'y': y, 'phi': phi}, 'curve': curve,
                'warnings': list(result.warnings)}
    tip = dict(zip(('x', 'y', 'z', 'qw', 'qx', 'qy', 'qz'), result.tip))
    curve = {'X': result.X, 'x': result.x, 'y': result.y, 'z': result.z}
    curve.update(zip(('qw', 'qx', 'qy', 'qz'), result.quaternion.T))
    curve.update({'N': result.N, 'lam': result.lam, 'M': result.M,
                  'T': {name: result.T[:, k] for k, name in enumerate(result.tendon_names)}})
    out = {**common, 'tip': tip, 'curve': curve}
    if result.markers is not None and params is not None:
        out['markers'] = [{'name': m.name, 'x': p[0], 'y': p[1], 'z': p[2]}
                          for m, p in zip(params.markers, result.markers)]
    out['warnings'] = list(result.warnings)
    return out


def _tensions(args, names):
    if args.tensions is not None:
        if args.t1 is not None or args.t2 is not None:
            raise CommandError('give --tensions or --t1/--t2, not both')
        try:
            values = [float(v) for v in args.tensions.split(',')]
        except ValueError:
            raise CommandError(f'--tensions must be numbers separated by commas, got '
                               f'{args.tensions!r}') from None
        if len(values) != len(names):
            raise CommandError(f'--tensions needs {len(names)} values, one per tendon '
                               f'({", ".join(names)}), got {len(values)}')
        return values
    if args.t1 is None:
        raise CommandError(f'give the tensions: --tensions (tendons {", ".join(names)}) or '
                           f'--t1 [--t2]')
    if len(names) > 2:
        raise CommandError(f'--t1/--t2 set two tendons; this file has {len(names)} '
                           f'({", ".join(names)}): give --tensions, one value per tendon in '
                           f'that order')
    if len(names) < 2 and args.t2 is not None:
        raise CommandError(f'this arm has one tendon ({names[0]}): use --tensions')
    return [args.t1, 0.0 if args.t2 is None else args.t2][:len(names)]


def _directions(args, names):
    which = args.releasing.strip()
    aliases = {'none': (), 't1': (0,), 't2': (1,), 'both': (0, 1),
               'all': tuple(range(len(names)))}
    if which in aliases:
        released = aliases[which]
        if any(i >= len(names) for i in released):
            raise CommandError(f'--releasing {which}: this arm has tendons '
                               f'{", ".join(names)}')
    else:
        released = []
        for name in which.split(','):
            if name not in names:
                raise CommandError(f'--releasing: unknown tendon {name!r} (tendons: '
                                   f'{", ".join(names)})')
            released.append(names.index(name))
    return [-1.0 if i in released else 1.0 for i in range(len(names))]


def run(args):
    """Solve, print, optionally plot; exit code 2 if the solver did not converge."""
    if args.plot:
        check_output(args.plot, directory=False, option='--plot')
    params = params_from(args)
    names = list(params.tendon_names)
    tensions = _tensions(args, names)
    result = solve(params, tensions, directions=_directions(args, names))
    status = Status(int(result.status)).name.lower()
    if args.json:
        dump_json(result_dict(result, params), sys.stdout, indent=1)
        print()
    elif result.spatial:
        x, y, z, qw, qx, qy, qz = result.tip
        given = ' '.join(f'{n}={t:g} N' for n, t in zip(names, tensions))
        print(f'{given}  tip x={x:.6f} m y={y:.6f} m z={z:.6f} m q=({qw:.6f}, {qx:.6f}, '
              f'{qy:.6f}, {qz:.6f})  status={status} iterations={int(result.iterations)}')
    else:
        x, y, phi = result.tip
        print(f'T1={tensions[0]:g} N T2={tensions[1]:g} N  tip x={x:.6f} m y={y:.6f} m '
              f'phi={phi:.6f} rad  status={status} iterations={int(result.iterations)}')
    if not args.json:
        for warning in result.warnings:
            print(f'warning: {warning}', file=sys.stderr)
    if args.plot:
        label = ', '.join(f'{n}={t:g} N' for n, t in zip(names, tensions))
        if result.spatial:
            from softarm_model.plots.shapes3d import plot_shapes3d
            plot_shapes3d([result], [label], args.plot, params)
        else:
            from softarm_model.plots.shapes import plot_shapes
            plot_shapes([result], [f'T1={tensions[0]:g} N, T2={tensions[1]:g} N'], args.plot)
    if not result.ok:
        print(f'softarm solve: error: {result.message}', file=sys.stderr)
        return 2
    return 0
