"""
The node's parameters: one table, the ``Settings`` made from it, coercion and validation.

Plain Python (no ROS), so it is tested without a graph. ``TABLE`` holds every node
parameter once: name, type, default, range, description, and whether it is read at startup
only (topics, QoS, timers) or live. ``ShapeNode`` declares from it, ``Settings`` (frozen)
has one field per row, and ``shape_node --help`` prints it. The model's parameters are
``model.params.PARAMETERS``; ``declarations`` joins both for the node.
"""
from dataclasses import field, make_dataclass
import math

from softarm_model.files import load_yaml_text
from softarm_model.model import ArmParams, MODEL_PARAMETER_NAMES, to_ros_parameters
from softarm_model.model.inputs import FUTURE_TOLERANCE_S, NEGATIVE_TOLERANCE_N
from softarm_model.model.params import PARAMETERS as MODEL_PARAMETERS
from softarm_model.names import BASE_FRAME, TENDON_NAMES

QOS_CHOICES = {
    'reliability': ('reliable', 'best_effort'),
    'history': ('keep_last', 'keep_all'),
    'durability': ('volatile', 'transient_local'),
}
TYPES = ('bool', 'int', 'double', 'string', 'string_array', 'double_array', 'int_array')
# What the node can serve within ANSWER_BUDGET_S per answer on 2 cores (measured: a cold
# 3-D solve ~5 us per node, a planar one ~1 us; a 2000-pose 3-D shape and markers ~5 ms).
# The model accepts more (offline tools); the node refuses more, with the reason.
ANSWER_BUDGET_S = 0.01
NODES_MAX = 1001
PATH_POINTS_MAX = 2000
SHOOTING_STEPS_MAX = 100 * NODES_MAX    # nodes x max_iterations: a failing solve's work
INPUT_DEPTH_MAX = 100000                # keep_all inputs are served as keep_last of this


def type_problem(kind, value):
    """Return why ``value`` is not of parameter type ``kind`` ('' if it is)."""
    scalar = {'bool': (bool,), 'int': (int,), 'double': (float,), 'string': (str,)}
    if kind.endswith('_array'):
        if not isinstance(value, (list, tuple)):
            return f'a list of {kind[:-6]}, got {value!r}'
        problems = [type_problem(kind[:-6], v) for v in value]
        return next((p for p in problems if p), '')
    wanted = scalar[kind]
    if not isinstance(value, wanted) or (kind != 'bool' and isinstance(value, bool)):
        return f'a {kind}, got {value!r}'
    return ''


class Spec(tuple):
    """One parameter: (name, type, default, range, description, startup)."""

    __slots__ = ()

    def __new__(cls, name, kind, default, value_range, description, startup=False):
        """Check the row: a known type and a default (None: unset) of that type."""
        if kind not in TYPES:
            raise ValueError(f'{name}: unknown type {kind!r}')
        if default is not None and type_problem(kind, default):
            raise ValueError(f'{name}: default {default!r} is not a {kind}')
        return super().__new__(cls, (name, kind, default, value_range, description, startup))

    name = property(lambda self: self[0])
    kind = property(lambda self: self[1])
    default = property(lambda self: self[2])
    value_range = property(lambda self: self[3])
    description = property(lambda self: self[4])
    startup = property(lambda self: self[5])

    @property
    def field(self):
        """Return the ``Settings`` field name ('markers.max_rate' -> 'markers_max_rate')."""
        return self.name.replace('.', '_')


S = Spec
TABLE = (
    S('frame_id', 'string', BASE_FRAME, None, 'frame of every output'),
    S('tendon_names', 'string_array', list(TENDON_NAMES), None,
      'JointState names of tendon 1 (+y side) and tendon 2 (3-D files: the tendons.names '
      'list, which this may only repeat)'),
    S('tendon_topics', 'string_array', [], None,
      'std_msgs/Float64 topics, one per tendon in tendon order; unset or empty: one '
      'sensor_msgs/JointState on tendon_tensions', True),
    S('path_points', 'int', 0, (0, PATH_POINTS_MAX),
      f'poses in shape, evenly spaced in arc length (0: one per solver node; at most '
      f'{PATH_POINTS_MAX}, what an answer within {ANSWER_BUDGET_S * 1e3:g} ms affords)'),
    S('markers.enabled', 'bool', True, None, 'publish shape_markers'),
    S('tf.enabled', 'bool', True, None,
      'publish softarm_base -> softarm_tip (and softarm_<marker> of a 3-D file) on /tf'),
    S('markers.max_rate', 'double', 30.0, (0.0, 100000.0),
      'shape_markers rate limit [Hz] (0: every output)'),
    S('markers.line_width', 'double', 0.004, (0.0, 1.0),
      'tendon line width [m] (backbone: twice this)'),
    S('diagnostics_period', 'double', 1.0, (0.01, 3600.0), 'period of /diagnostics [s]', True),
    S('input_timeout', 'double', 1.0, (0.0, 3600.0),
      'no valid input for this long [s] makes diagnostics WARN (0: never)'),
    S('negative_tolerance', 'double', NEGATIVE_TOLERANCE_N, (0.0, 100.0),
      'tensions in [-tolerance, 0) are taken as 0 [N] (load-cell noise at slack); more '
      'negative ones are rejected'),
    S('stamp_reset_count', 'int', 50, (0, 1000000),
      'this many consecutive inputs stamped before the last one accept the new time line '
      '(0: never)'),
    S('stamp_future_tolerance', 'double', FUTURE_TOLERANCE_S, (0.0, 1e9),
      'inputs stamped more than this after the node clock are rejected as stamp_future [s] '
      '(0: never)'),
    S('stamp_jump', 'double', 1.0, (0.0, 1e9),
      'an input stamped more than this before the last one starts a new time line at once '
      '[s] (0: never)'),
    S('qos.input.reliability', 'string', 'best_effort',
      QOS_CHOICES['reliability'], 'tension subscriptions: reliable | best_effort', True),
    S('qos.input.history', 'string', 'keep_last', QOS_CHOICES['history'],
      f'tension subscriptions: keep_last | keep_all (served as keep_last of '
      f'{INPUT_DEPTH_MAX}: the newest input is answered, the others are superseded)', True),
    S('qos.input.depth', 'int', 1, (1, INPUT_DEPTH_MAX), 'tension subscriptions: history depth',
      True),
    S('qos.output.reliability', 'string', 'reliable', QOS_CHOICES['reliability'],
      'output publishers: reliable | best_effort', True),
    S('qos.output.history', 'string', 'keep_last', QOS_CHOICES['history'],
      'output publishers: keep_last | keep_all', True),
    S('qos.output.depth', 'int', 1, (1, 1000000), 'output publishers: history depth', True),
    S('qos.output.durability', 'string', 'volatile', QOS_CHOICES['durability'],
      'output publishers: volatile | transient_local', True),
    # the controller side (ros/goals.py, issue 14)
    S('jacobian.enabled', 'bool', True, None,
      'publish tip_jacobian (d tip / dT) with each shape'),
    S('goals.enabled', 'bool', False, None,
      'subscribe tip_goal and publish tension_setpoint', True),
    S('goals.max_age', 'double', 0.5, (0.0, 3600.0),
      'goals stamped longer ago than this are rejected [s] (0: no check)'),
    S('goals.use_orientation', 'bool', False, None,
      'also reach the goal orientation (tip angle phi)'),
    S('goals.min_tension', 'double', 0.0, (0.0, 1000.0),
      'minimum pretension of every tendon in setpoints [N]'),
    S('goals.max_tension', 'double', 0.0, (0.0, 1000.0),
      'maximum tension of every tendon in setpoints [N] (0: the upper end of the AE law '
      'calibrated range)'),
    # the live loop (ros/online.py, issue 23)
    S('online.parameters', 'string_array', [], None,
      'scalar parameters the online estimator tracks from /tracker/tip_pose (e.g. ei_scale, '
      'tendon_bias.tendon_1; empty: off, the residual and health are still watched)'),
    S('online.tracker_noise', 'double', 0.0005, (0.0, 1.0),
      'tracker noise per axis [m]: the noise floor of the model health and the estimator'),
    S('online.tension_noise', 'double', 0.03, (0.0, 100.0),
      'load-cell noise per tendon [N] carried into tip_pose_cov'),
    S('online.freeze_after_s', 'double', 5.0, (0.0, 3600.0),
      'health ERROR for longer than this [s] freezes the estimates'),
    S('online.max_age_s', 'double', 1.0, (0.0, 3600.0),
      'tracker samples older than the newest tension by more than this are stale [s]'),
    S('online.save_path', 'string', 'softarm_online_params.yaml', None,
      'where ~/save_params writes the params with the online estimates'),
)
del S
SPECS = {spec.name: spec for spec in TABLE}
STARTUP_NAMES = tuple(spec.name for spec in TABLE if spec.startup)
PARAMETER_NAMES = tuple(MODEL_PARAMETER_NAMES) + tuple(SPECS)
# The older view: name -> (default, description, numeric range, startup); None: unset.
NODE_PARAMETERS = {s.name: (s.default, s.description,
                            None if s.kind == 'string' else s.value_range, s.startup)
                   for s in TABLE}


def check(spec, value):
    """Return why ``value`` is not valid for ``spec`` ('' if it is): type, range, choices."""
    if value is None:
        return '' if spec.startup and spec.default is None else f'{spec.name} cannot be unset'
    problem = type_problem(spec.kind, value)
    if problem:
        return f'{spec.name} must be {problem}'
    if spec.value_range is None:
        return ''
    if spec.kind == 'string':
        return '' if value in spec.value_range else \
            f'{spec.name} must be one of {spec.value_range}, got {value!r}'
    low, high = spec.value_range
    if not (low <= value <= high) or (isinstance(value, float) and math.isnan(value)):
        return f'{spec.name} must be in [{low}, {high}], got {value!r}'
    return ''


def coerce(kind, value):
    """
    Return ``value`` as parameter type ``kind`` where that is lossless, else unchanged.

    An integer for a double (`ros2 param set mu 0`), and the strings rclpy's YAML loader
    makes of floats like 1e-10 or of lists of them (`ros2 param load`).
    """
    try:
        if kind == 'double' and not isinstance(value, bool) and isinstance(value, (int, str)):
            return float(value)
        if kind == 'double_array' and not isinstance(value, str) and \
                all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            return [float(v) for v in value]        # a list or array('q') of integers
        if kind == 'double_array' and isinstance(value, str):
            items = load_yaml_text(value, 'value')
            if isinstance(items, list) and not any(isinstance(v, bool) for v in items):
                return [float(v) for v in items]
    except (TypeError, ValueError):
        pass
    return value


def _post_init(self):
    """Check each field against its table row, then what the table cannot express."""
    for spec in TABLE:
        value = getattr(self, spec.field)
        if isinstance(value, list):
            value = tuple(value)
            object.__setattr__(self, spec.field, value)
        problem = check(spec, list(value) if isinstance(value, tuple) else value)
        if problem:
            raise ValueError(problem)
    if not self.frame_id:
        raise ValueError('frame_id must not be empty')
    names, count = self.tendon_names, self.tendon_count
    if len(names) != count or len(set(names)) != count or not all(names):
        raise ValueError(f'tendon_names must be {count} distinct non-empty names, got '
                         f'{list(names)}')
    if self.path_points == 1:
        raise ValueError(f'path_points must be 0 or >= 2, got {self.path_points}')


def _from_values(cls, values, tendon_count=len(TENDON_NAMES)):
    """Build from flat parameter values (missing keys keep their defaults)."""
    given = {spec.field: coerce(spec.kind, values[spec.name]) for spec in TABLE
             if spec.name in values}
    return cls(**given, tendon_count=tendon_count)


def _for_params(cls, values, params):
    """Build for ``params``: its tendon count, and tendon_names equal to its tendon list."""
    problem = tendon_names_problem(values.get('tendon_names'), params) or \
        online_problem(values.get('online.parameters'), params)
    if problem:
        raise ValueError(problem)
    return cls.from_values(values, len(params.arm_tendons))


def _default(spec):
    value = spec.default
    return field(default=tuple(value) if isinstance(value, list) else value)


# The node's settings, every table row a field ('.' -> '_'), validated on construction.
Settings = make_dataclass(
    'Settings', [(spec.field, object, _default(spec)) for spec in TABLE] +
    [('tendon_count', int, field(default=len(TENDON_NAMES)))],
    frozen=True, namespace={'__post_init__': _post_init,
                            'from_values': classmethod(_from_values),
                            'for_params': classmethod(_for_params)})
Settings.__doc__ = 'The node settings (one field per TABLE row, plus tendon_count), validated.'
Settings.__module__ = __name__


def tendon_names_problem(names, params):
    """Return why ``tendon_names`` contradicts the params' ``tendons:`` list ('' if not)."""
    if not params.tendons or names is None or list(names) == list(params.tendon_names):
        return ''
    return (f'tendon_names {list(names)} contradicts tendons.names '
            f'{list(params.tendon_names)}: drop tendon_names or list the same names in the '
            f'same order')


def online_problem(names, params):
    """Return why ``online.parameters`` cannot be tracked for ``params`` ('' if it can)."""
    if not names:
        return ''
    from softarm_model.analysis.online import trackable
    try:
        trackable(params, list(names))
    except ValueError as err:
        return f'online.parameters: {str(err).splitlines()[0]}'
    return ''


def model_kind(value):
    """Return the parameter type of a model parameter's default value."""
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'int'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    if isinstance(value, (list, tuple)):
        items = [model_kind(v) for v in value] or ['double']
        return f'{items[0]}_array'
    raise ValueError(f'no parameter type for {value!r}')


def declarations(tendon_list=None):
    """
    Return every parameter the node declares, model first, as ``Spec`` rows.

    ``tendon_list``: a 3-D file's ``tendons.names``, the default of ``tendon_names``.
    """
    defaults = to_ros_parameters(ArmParams())
    specs = []
    for name in MODEL_PARAMETER_NAMES:
        description, value_range = MODEL_PARAMETERS[name]
        if name == 'nodes':
            value_range = (value_range[0], NODES_MAX)
            description += (f' (the node serves at most {NODES_MAX}: an answer within '
                            f'{ANSWER_BUDGET_S * 1e3:g} ms)')
        specs.append(Spec(name, model_kind(defaults[name]), defaults[name], value_range,
                          description))
    for spec in TABLE:
        if spec.name == 'tendon_names' and tendon_list:
            spec = Spec(*spec[:2], list(tendon_list), *spec[3:])
        specs.append(spec)
    return specs


def serving_problem(values):
    """
    Return why the node cannot serve these flat parameter values in time ('' if it can).

    The model accepts finer grids than an answer within ``ANSWER_BUDGET_S`` affords; the
    node refuses them, and a failing solve's work (nodes x max_iterations) too.
    """
    nodes = values.get('nodes', ArmParams.nodes)
    iterations = values.get('max_iterations', ArmParams.max_iterations)
    if isinstance(nodes, int) and nodes > NODES_MAX:
        return (f'nodes must be at most {NODES_MAX} in the node (an answer within '
                f'{ANSWER_BUDGET_S * 1e3:g} ms), got {nodes}')
    if isinstance(nodes, int) and isinstance(iterations, int) and \
            nodes * iterations > SHOOTING_STEPS_MAX:
        return (f'nodes x max_iterations must be at most {SHOOTING_STEPS_MAX} in the node (a '
                f'failing solve would stall it), got {nodes} x {iterations}')
    return ''


def proposal(values, changes, spatial_names=frozenset()):
    """
    Return ``values`` updated by ``changes`` ((name, value) pairs), or raise ValueError.

    Startup parameters (and the 3-D keys in ``spatial_names``) may only be set to their
    current value; live ones may not be unset. Unknown names are ignored.
    """
    values = dict(values)
    for name, value in changes:
        spatial = name in spatial_names
        if name not in PARAMETER_NAMES and not spatial:
            continue
        if name in STARTUP_NAMES or spatial:
            if not same(value, values.get(name)):
                raise ValueError(f'{name} is read at startup only: restart the node with the '
                                 f'new value')
            if value is None:               # an unset 3-D key, left unset
                continue
        elif value is None:
            raise ValueError(f'{name} cannot be unset')
        values[name] = value
    problem = serving_problem(values)
    if problem:
        raise ValueError(problem)
    return values


def same(a, b):
    """Return True if two parameter values are equal (lists and arrays by items)."""
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)) or \
            hasattr(a, 'tolist') or hasattr(b, 'tolist'):
        return a is not None and b is not None and list(a) == list(b)
    return a == b
