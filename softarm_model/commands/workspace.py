"""Draw the reachable tip region over the tension bounds, with a few shapes."""
import sys

import numpy as np

from softarm_model.commands.common import add_params_argument, dump_json, params_from
from softarm_model.commands.inverse import add_bounds_arguments, bounds_from
from softarm_model.model import solve
from softarm_model.model.workspace import workspace


def add_arguments(parser):
    """Declare the options of ``softarm workspace``."""
    add_params_argument(parser)
    add_bounds_arguments(parser)
    parser.add_argument('--out', metavar='PNG', required=True, help='write the figure here')
    parser.add_argument('--lines', type=int, default=161,
                        help='bending drives swept (resolution, default 161)')
    parser.add_argument('--json', action='store_true',
                        help='print the boundary segments and extent as JSON')


def run(args):
    """Compute the workspace, draw it, print a summary."""
    params = params_from(args)
    bounds = bounds_from(args, params)
    if args.lines < 3:
        raise ValueError('--lines must be at least 3')
    ws = workspace(params, bounds=bounds, lines=args.lines)
    shapes = solve(params, ws.shapes)
    from softarm_model.plots.workspace import plot_workspace
    plot_workspace(ws, shapes, args.out)
    corners = ws.triangles.reshape(-1, 2)
    low, high = corners.min(axis=0), corners.max(axis=0)
    summary = {'x_m': [low[0], high[0]], 'y_m': [low[1], high[1]],
               'bounds_n': {'minimum': list(bounds.minimum), 'maximum': list(bounds.maximum)},
               'boundary_segments': ws.segments.tolist(), 'figure': args.out}
    if args.json:
        dump_json(summary, sys.stdout, indent=1)
        print()
    else:
        print(f'workspace: x {low[0]:.4f} .. {high[0]:.4f} m, y {low[1]:.4f} .. {high[1]:.4f} m '
              f'over tensions {bounds.minimum} .. {bounds.maximum} N; figure {args.out}')
    return 0 if np.isfinite(corners).all() else 2
