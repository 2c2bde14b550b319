"""Draw the reachable tip region over the tension bounds, with a few shapes."""
import sys

import numpy as np

from softarm_model.commands.common import add_params_argument, dump_json, params_from
from softarm_model.commands.inverse import add_bounds_arguments, bounds_from
from softarm_model.commands.outputs import check_output
from softarm_model.model import solve
from softarm_model.model.workspace import workspace, workspace3d

# One bending drive per pixel across the figure (6 in at 120 dpi, plots/workspace.py):
# more lines cannot show, they only cost solves.
MAX_LINES = 6 * 120


def add_arguments(parser):
    """Declare the options of ``softarm workspace``."""
    add_params_argument(parser)
    add_bounds_arguments(parser)
    parser.add_argument('--out', metavar='PNG', required=True, help='write the figure here')
    parser.add_argument('--lines', type=int, default=161,
                        help=f'bending drives swept (resolution, default 161; 3 to '
                             f'{MAX_LINES}, one per pixel across the figure)')
    parser.add_argument('--samples', type=int, default=21,
                        help='3-D arms: tensions per side of each face of the box (default 21)')
    parser.add_argument('--json', action='store_true',
                        help='print the boundary segments and extent as JSON')


def run(args):
    """Compute the workspace, draw it, print a summary."""
    check_output(args.out, directory=False)
    params = params_from(args)
    bounds = bounds_from(args, params)
    if not 3 <= args.lines <= MAX_LINES:
        raise ValueError(f'--lines must be 3 to {MAX_LINES} (one per pixel across the '
                         f'figure), got {args.lines}')
    if params.spatial:
        return _run3d(args, params, bounds)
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


def _run3d(args, params, bounds):
    if args.samples < 2:
        raise ValueError('--samples must be at least 2')
    ws = workspace3d(params, bounds=bounds, samples=args.samples)
    shapes = solve(params, ws.shapes)
    from softarm_model.plots.workspace import plot_workspace3d
    plot_workspace3d(ws, shapes, args.out, params.tendon_names)
    cloud = ws.points[ws.solved]
    low, high = cloud.min(axis=0), cloud.max(axis=0)
    unsolved = int(ws.solved.size - cloud.shape[0])
    summary = {'x_m': [low[0], high[0]], 'y_m': [low[1], high[1]], 'z_m': [low[2], high[2]],
               'bounds_n': {'minimum': list(bounds.minimum), 'maximum': list(bounds.maximum)},
               'tendons': list(params.tendon_names), 'surface_points': int(cloud.shape[0]),
               'whole_box': ws.whole_box, 'unsolved_points': unsolved,
               'unsolved': ws.unsolved, 'spacing_m': ws.spacing, 'figure': args.out}
    if args.json:
        dump_json(summary, sys.stdout, indent=1)
        print()
    else:
        print(f'workspace: x {low[0]:.4f} .. {high[0]:.4f} m, y {low[1]:.4f} .. {high[1]:.4f} m, '
              f'z {low[2]:.4f} .. {high[2]:.4f} m over tensions {bounds.minimum} .. '
              f'{bounds.maximum} N ({cloud.shape[0]} surface points); figure {args.out}')
        if unsolved:
            print(f'workspace: {unsolved} tension sets left blank: {ws.unsolved}')
    return 0
