"""``shape_node --help``: topics, the params file and the parameters, without starting ROS."""
import os
import textwrap

from softarm_model.names import NODE_SHAPE, NODE_TENSIONS, NODE_TIP_POSE
from softarm_model.ros.locate import package_prefix

TOPICS = (
    (NODE_TENSIONS, 'in', 'sensor_msgs/JointState: effort [N] by tendon_names'),
    ('<tendon_topics>', 'in', 'std_msgs/Float64, one per tendon (if tendon_topics is set)'),
    (NODE_SHAPE, 'out', 'nav_msgs/Path: centroidal curve, base to tip, in frame_id'),
    (NODE_TIP_POSE, 'out', 'geometry_msgs/PoseStamped: tip of the centroidal axis'),
    ('shape_markers', 'out', 'visualization_msgs/MarkerArray: backbone and tendon paths'),
    ('/diagnostics', 'out', 'diagnostic_msgs/DiagnosticArray: solver, input, model, qos'),
)
KEY_MODEL = ('length', 'tendon_offset', 'mass', 'nodes', 'mu', 'direction_threshold',
             'ei.coefficients', 'ae.coefficients')


def wants_help(argv):
    """Return True if ``-h`` / ``--help`` comes before any ``--ros-args`` in ``argv[1:]``."""
    args = list(argv[1:])
    if '--ros-args' in args:
        args = args[:args.index('--ros-args')]
    return '-h' in args or '--help' in args


def _params_file():
    prefix = package_prefix()
    if prefix is not None:
        return os.path.join(prefix, 'share', 'softarm_model', 'config', 'softarm.yaml')
    return 'config/softarm.yaml'


def help_text(node_parameters, model_names):
    """Return the usage text from the node's parameter table and the model's names."""
    lines = [
        'usage: shape_node [-h] [--lifecycle]',
        '                  [--ros-args --params-file FILE [-p NAME:=VALUE] [-r FROM:=TO] ...]',
        '',
        '--lifecycle: a managed node (configure, activate, deactivate, cleanup, shutdown',
        '  through the lifecycle services, e.g. ros2 lifecycle set); answers only while',
        '  active.',
        '',
        'The softarm_shape node: the predicted shape of a tendon-driven soft arm, live,',
        'from its tendon tensions. Outputs carry the stamp of the input they answer.',
        'Ctrl-C stops it (exit 0); a bad configuration stops it at startup (exit 1).',
        '',
        'params file (keyed /**/softarm_shape:, any namespace; softarm_shape: in the root one):',
        '  --ros-args --params-file FILE, for example the shipped one:',
        f'    {_params_file()}',
        '',
        'topics (relative names; remap with -r, e.g. -r tendon_tensions:=/softarm/'
        'tendon_tensions):',
    ]
    lines += [f'  {name:<17} {way:<4} {what}' for name, way, what in TOPICS]
    lines += ['', 'node parameters (default: description):']
    for name, (default, description, _, startup) in node_parameters.items():
        shown = 'unset' if not isinstance(default, (bool, int, float, str, list)) \
            else repr(default)
        text = f'{shown}: {description}' + (' [startup]' if startup else '')
        lines += textwrap.wrap(text, 96, initial_indent=f'  {name:<24} ',
                               subsequent_indent=' ' * 27)
    key = [n for n in KEY_MODEL if n in model_names]
    rest = ', '.join(n for n in model_names if n not in key)
    lines += ['', 'model parameters (all live; shared with every softarm command):']
    lines += textwrap.wrap(', '.join(key) + f'; also {rest}', 96, initial_indent='  ',
                           subsequent_indent='  ')
    lines += ['', '3-D arms (config/i_support_3t.yaml, config/soromox.yaml): tendons.*, body.*,',
              '  marker_points.* [startup]; JointState names = tendons.names, outputs with z',
              '  and the cross-section quaternion (docs/model3d.md)']
    lines += ['', 'example: shape_node --ros-args --params-file config/softarm.yaml '
              '-p mu:=0.08', '         -r tendon_tensions:=/softarm/tendon_tensions',
              'details: docs/node.md (installed in share/softarm_model/docs/)']
    return '\n'.join(lines)
