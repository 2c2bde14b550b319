"""
The ``softarm_shape`` node: the arm's predicted shape, live, from tendon tensions.

A thin rclpy shell over ``softarm_model.model.solve``: messages become arrays in
``ros_convert``, the core solves, and the answer goes back out as ``shape`` (Path),
``tip_pose`` (PoseStamped), ``shape_markers`` (MarkerArray) and ``/diagnostics``.
A params file with a ``tendons:`` list (docs/model3d.md) runs the 3-D model: JointState
carries one tension per listed tendon, and the outputs are 3-D (positions with z, the
section quaternion). Each callback takes every pending input (so none is lost for
counting or direction inference), keeps the newest valid one, and solves only that: the
node skips to the newest input instead of building a backlog.
"""
from dataclasses import dataclass
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from softarm_model.model import (ArmParams, from_ros_parameters, MODEL_PARAMETER_NAMES,
                                 read_ros_parameters, solve, Status, to_ros_parameters)
from softarm_model.model.directions import DirectionTracker
from softarm_model.model.inputs import FUTURE_TOLERANCE_S, NEGATIVE_TOLERANCE_N, TENDON_NAMES
from softarm_model.model.params import _BODY_KEYS, _MARKER_KEYS, _TENDON_KEYS
from softarm_model.model.params import PARAMETERS as MODEL_PARAMETERS
from softarm_model.ros import convert as ros_convert
from softarm_model.ros import goals as ros_goals
from softarm_model.ros.convert import REJECT_REASONS, RejectedInput
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray
import yaml

NODE_NAME = 'softarm_shape'
LOG_THROTTLE_S = 5.0        # at most one log line per rejection reason (or failure) per period
MAX_DRAIN = 10000           # inputs taken per callback at most, so outputs keep flowing

QOS_CHOICES = {
    'reliability': ('reliable', 'best_effort'),
    'history': ('keep_last', 'keep_all'),
    'durability': ('volatile', 'transient_local'),
}

# Node parameters: name -> (default, description, range, startup). A default given as a
# Parameter.Type declares the parameter unset (statically typed). Startup parameters are
# read once (topics, QoS, timer): setting one to another value is rejected with a reason,
# setting it to its current value is accepted, so the whole params file can be re-loaded.
NODE_PARAMETERS = {
    'frame_id': ('softarm_base', 'frame of every output', None, False),
    'tendon_names': (list(TENDON_NAMES),
                     'JointState names of tendon 1 (+y side) and tendon 2 (3-D files: the '
                     'tendons.names list, which this may only repeat)', None, False),
    'tendon_topics': (Parameter.Type.STRING_ARRAY,
                      'std_msgs/Float64 topics, one per tendon in tendon order; unset or '
                      'empty: one sensor_msgs/JointState on tendon_tensions', None, True),
    'path_points': (0, 'poses in shape, evenly spaced in arc length (0: one per solver '
                       'node)', (0, 100000), False),
    'markers.enabled': (True, 'publish shape_markers', None, False),
    'markers.max_rate': (30.0, 'shape_markers rate limit [Hz] (0: every output)',
                         (0.0, 100000.0), False),
    'markers.line_width': (0.004, 'tendon line width [m] (backbone: twice this)',
                           (0.0, 1.0), False),
    'diagnostics_period': (1.0, 'period of /diagnostics [s]', (0.01, 3600.0), True),
    'input_timeout': (1.0, 'no valid input for this long [s] makes diagnostics WARN '
                           '(0: never)', (0.0, 3600.0), False),
    'negative_tolerance': (NEGATIVE_TOLERANCE_N, 'tensions in [-tolerance, 0) are taken as '
                           '0 [N] (load-cell noise at slack); more negative ones are rejected',
                           (0.0, 100.0), False),
    'stamp_reset_count': (50, 'this many consecutive inputs stamped before the last one '
                              'accept the new time line (0: never)', (0, 1000000), False),
    'stamp_future_tolerance': (FUTURE_TOLERANCE_S, 'inputs stamped more than this after the '
                               'node clock are rejected as stamp_future [s] (0: never)',
                               (0.0, 1e9), False),
    'stamp_jump': (1.0, 'an input stamped more than this before the last one starts a new '
                        'time line at once [s] (0: never)', (0.0, 1e9), False),
    'qos.input.reliability': ('best_effort', 'tension subscriptions: reliable | best_effort',
                              None, True),
    'qos.input.history': ('keep_last', 'tension subscriptions: keep_last | keep_all', None,
                          True),
    'qos.input.depth': (1, 'tension subscriptions: history depth', (1, 1000000), True),
    'qos.output.reliability': ('reliable', 'output publishers: reliable | best_effort', None,
                               True),
    'qos.output.history': ('keep_last', 'output publishers: keep_last | keep_all', None,
                           True),
    'qos.output.depth': (1, 'output publishers: history depth', (1, 1000000), True),
    'qos.output.durability': ('volatile', 'output publishers: volatile | transient_local',
                              None, True),
}

NODE_PARAMETERS.update(ros_goals.NODE_PARAMETERS)     # tip_jacobian, tip_goal (issue 14)
STARTUP_NAMES = tuple(name for name, spec in NODE_PARAMETERS.items() if spec[3])
PARAMETER_NAMES = tuple(MODEL_PARAMETER_NAMES) + tuple(NODE_PARAMETERS)


@dataclass(frozen=True)
class Settings:
    """The node's own live settings (everything but the model), validated."""

    frame_id: str = 'softarm_base'
    tendon_names: tuple = ('tendon_1', 'tendon_2')
    path_points: int = 0
    markers_enabled: bool = True
    markers_max_rate: float = 30.0
    line_width: float = 0.004
    input_timeout: float = 1.0
    negative_tolerance: float = NEGATIVE_TOLERANCE_N
    stamp_reset_count: int = 50
    stamp_future_tolerance: float = FUTURE_TOLERANCE_S
    stamp_jump: float = 1.0
    tendon_count: int = len(TENDON_NAMES)   # the arm's (params.arm_tendons)

    def __post_init__(self):
        """Check what the parameter descriptors cannot express."""
        if not self.frame_id:
            raise ValueError('frame_id must not be empty')
        names = tuple(self.tendon_names)
        count = self.tendon_count
        if len(names) != count or len(set(names)) != count or not all(names):
            raise ValueError(f'tendon_names must be {count} distinct non-empty names, got '
                             f'{list(names)}')
        object.__setattr__(self, 'tendon_names', names)
        if self.path_points == 1 or self.path_points < 0:
            raise ValueError(f'path_points must be 0 or >= 2, got {self.path_points}')

    @classmethod
    def from_values(cls, values, tendon_count=len(TENDON_NAMES)):
        """Build from flat parameter values (missing keys keep their defaults)."""
        keys = {'frame_id': 'frame_id', 'tendon_names': 'tendon_names',
                'path_points': 'path_points', 'markers.enabled': 'markers_enabled',
                'markers.max_rate': 'markers_max_rate', 'markers.line_width': 'line_width',
                'input_timeout': 'input_timeout', 'negative_tolerance': 'negative_tolerance',
                'stamp_reset_count': 'stamp_reset_count',
                'stamp_future_tolerance': 'stamp_future_tolerance', 'stamp_jump': 'stamp_jump'}
        return cls(**{field: values[name] for name, field in keys.items() if name in values},
                   tendon_count=tendon_count)

    @classmethod
    def for_params(cls, values, params):
        """Build for ``params``: its tendon count, and tendon_names equal to its tendon list."""
        problem = tendon_names_problem(values.get('tendon_names'), params)
        if problem:
            raise ValueError(problem)
        return cls.from_values(values, len(params.arm_tendons))


def tendon_names_problem(names, params):
    """Return why ``tendon_names`` contradicts the params' ``tendons:`` list ('' if not)."""
    if not params.tendons or names is None or list(names) == list(params.tendon_names):
        return ''
    return (f'tendon_names {list(names)} contradicts tendons.names '
            f'{list(params.tendon_names)}: drop tendon_names or list the same names in the '
            f'same order')


def qos_profile(reliability, history, depth, durability='volatile'):
    """Return a QoSProfile from the short names of the qos.* parameters."""
    for policy, value in (('reliability', reliability), ('history', history),
                          ('durability', durability)):
        if value not in QOS_CHOICES[policy]:
            raise ValueError(f'qos {policy} must be one of {QOS_CHOICES[policy]}, '
                             f'got {value!r}')
    return QoSProfile(reliability=ReliabilityPolicy.get_from_short_key(reliability),
                      history=HistoryPolicy.get_from_short_key(history), depth=depth,
                      durability=DurabilityPolicy.get_from_short_key(durability))


def _descriptor(name, description, value_range, startup=False):
    if startup:
        description += ' (read at startup: restart the node to change it)'
    descriptor = ParameterDescriptor(name=name, description=description)
    if value_range is not None:
        low, high = value_range
        if isinstance(low, int) and isinstance(high, int):
            descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
        else:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    return descriptor


class _Window:
    """Count, mean and max of a duration over one diagnostics period."""

    def __init__(self):
        self.reset()

    def reset(self):
        self.count, self.total, self.max, self.last = 0, 0.0, 0.0, math.nan

    def add(self, value):
        self.count += 1
        self.total += value
        self.max = max(self.max, value)
        self.last = value

    def mean(self):
        return self.total / self.count if self.count else math.nan


class ShapeNode(Node):
    """Subscribe tendon tensions, solve the shape, publish shape, tip pose and markers."""

    def __init__(self, **kwargs):
        """
        Declare parameters, build the model, create the interfaces, warm the solver up.

        ``kwargs`` go to ``rclpy.node.Node`` (namespace, parameter_overrides, context, ...).
        Raises ValueError (or an rclpy ParameterException) for an invalid configuration.
        """
        super().__init__(NODE_NAME, **kwargs)
        spatial = self._declare_spatial()
        self._values = self._declare_parameters(spatial.get('tendons.names'))
        self._values.update(spatial)
        self._params = from_ros_parameters(self._values)
        self._settings = Settings.for_params(self._values, self._params)
        self._tracker = DirectionTracker(self._params.direction_threshold,
                                         len(self._params.arm_tendons))
        self._previous = None           # last OK SolveResult (warm start)
        self._pending = None            # newest valid input not solved yet
        self._last_stamp_ns = None
        self._backwards_run = 0
        self._float_values = None
        self._counts = dict.fromkeys(('received', 'accepted', 'skipped', 'solved', 'failed',
                                      'published', 'out_of_range', 'time_resets'), 0)
        self._rejected = dict.fromkeys(REJECT_REASONS, 0)
        self._window = {'solve': _Window(), 'output': _Window()}
        self._window_counts = dict(self._counts, rejected=0)
        self._window_failures = {}
        self._window_out_of_range = 0
        self._window_start = time.monotonic()
        self._last_input = None         # (monotonic receipt time, stamp ns)
        self._last_result = None        # (status, iterations, residual, tensions, directions)
        self._last_log = {}
        self._last_markers = -math.inf
        self._tension_window = None     # per-tendon (min, max) of accepted tensions in period

        out_qos = qos_profile(*(self._values[f'qos.output.{key}'] for key in
                                ('reliability', 'history', 'depth', 'durability')))
        in_qos = qos_profile(*(self._values[f'qos.input.{key}'] for key in
                               ('reliability', 'history', 'depth')))
        # No QoS-event handlers: each would be one more waitable on every executor wake-up
        # (about 10 us each, at up to 1 kHz). Incompatible peers are found by the 1 Hz
        # check in diagnostics instead (_qos_status), which also shows them there.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._tip_pub = self.create_publisher(PoseStamped, 'tip_pose', out_qos,
                                              event_callbacks=quiet)
        self._shape_pub = self.create_publisher(Path, 'shape', out_qos, event_callbacks=quiet)
        self._markers_pub = self.create_publisher(MarkerArray, 'shape_markers', out_qos,
                                                  event_callbacks=quiet)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10,
                                               event_callbacks=quiet)
        events = SubscriptionEventCallbacks(use_default_callbacks=False)
        topics = self._values.get('tendon_topics') or []
        if topics:
            if len(topics) != len(self._settings.tendon_names):
                raise ValueError(f'tendon_topics must list one topic per tendon '
                                 f'{list(self._settings.tendon_names)}, got {list(topics)}')
            self._float_values = [None] * len(topics)
            self._inputs = [self.create_subscription(
                Float64, topic, lambda msg, i=i: self._on_tension(i, msg), in_qos,
                event_callbacks=events) for i, topic in enumerate(topics)]
        else:
            self._inputs = [self.create_subscription(JointState, 'tendon_tensions',
                                                     self._on_joint_state, in_qos,
                                                     event_callbacks=events)]
        self._goals = ros_goals.GoalServer(self, out_qos, quiet)
        self._warm_up()
        self.add_pre_set_parameters_callback(self._coerce_parameters)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._diag_timer = self.create_timer(self._values['diagnostics_period'],
                                             self._publish_diagnostics)
        source = ', '.join(sub.topic_name for sub in self._inputs)
        self.get_logger().info(f'solving the shape from {source}; publishing '
                               f'{self._shape_pub.topic_name}, {self._tip_pub.topic_name} and '
                               f'{self._markers_pub.topic_name} in {self._settings.frame_id}')

    # --- parameters -----------------------------------------------------------------------

    def _declare_parameters(self, tendon_list=None):
        # tendon_names defaults to the file's tendons.names (a 3-D arm), else the planar pair.
        defaults = to_ros_parameters(ArmParams())
        specs = [(name, defaults[name], *MODEL_PARAMETERS[name], False)
                 for name in MODEL_PARAMETER_NAMES]
        specs += [(name, *spec) for name, spec in NODE_PARAMETERS.items()]
        if tendon_list:
            specs = [(n, list(tendon_list), *rest) if n == 'tendon_names' else (n, d, *rest)
                     for n, d, *rest in specs]
        values, self._types = {}, {}
        for name, default, description, value_range, startup in specs:
            parameter = self.declare_parameter(
                name, default, _descriptor(name, description, value_range, startup))
            values[name] = parameter.value
            self._types[name] = default if isinstance(default, Parameter.Type) else \
                Parameter.Type.from_parameter_value(default)
        return values

    def _declare_spatial(self):
        """
        Declare the 3-D arm keys the params file gives (docs/model3d.md); return their values.

        ``tendons.names`` and ``marker_points.names`` name the per-item keys; ``body.*`` is
        a fixed set. All are read at startup (``_proposal`` refuses changing them) and typed
        by the file; ``from_ros_parameters`` judges the values.
        """
        values, self._spatial_names = {}, []
        description = '3-D arm (docs/model3d.md; read at startup: restart the node to change it)'

        def declare(name):
            descriptor = ParameterDescriptor(name=name, description=description,
                                             dynamic_typing=True)
            value = self.declare_parameter(name, None, descriptor).value
            self._spatial_names.append(name)
            if value is not None:
                values[name] = value
            return value

        for group, keys in (('tendons', _TENDON_KEYS), ('marker_points', _MARKER_KEYS)):
            names = declare(f'{group}.names')
            if isinstance(names, (list, tuple)):
                for item in dict.fromkeys(n for n in names if isinstance(n, str) and n):
                    for key in keys:
                        declare(f'{group}.{item}.{key}')
        for key in _BODY_KEYS:
            declare(f'body.{key}')
        self._spatial_names = frozenset(self._spatial_names)
        return values

    def _coerce_parameters(self, parameters):
        # Lossless fixes before validation: an integer for a double (`ros2 param set mu 0`),
        # and the strings rclpy's YAML loader makes of floats like 1e-10 (`ros2 param load`).
        return [_coerced(p, self._types.get(p.name)) for p in parameters]

    def _proposal(self, parameters):
        values = dict(self._values)
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            spatial = name in self._spatial_names
            if name not in PARAMETER_NAMES and not spatial:
                continue
            if name in STARTUP_NAMES or spatial:
                if not _same(value, values.get(name)):
                    raise ValueError(f'{name} is read at startup only: restart the node '
                                     f'with the new value')
                if value is None:           # an unset 3-D key, left unset
                    continue
            elif parameter.type_ == Parameter.Type.NOT_SET:
                raise ValueError(f'{name} cannot be unset')
            values[name] = value
        params = from_ros_parameters(values)
        return values, params, Settings.for_params(values, params)

    def _validate_parameters(self, parameters):
        # Validate the proposal merged with the current values; get_parameter would still
        # return the old values here.
        try:
            self._proposal(parameters)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters):
        old = self._values
        self._values, params, self._settings = self._proposal(parameters)
        if params != self._params:
            self._params = params
            self._tracker.threshold = params.direction_threshold
            self._previous = None
        changed = ', '.join(f'{name}={_fmt(self._values[name])}' for name in
                            dict.fromkeys(p.name for p in parameters)
                            if name in old and not _same(old[name], self._values[name]))
        if changed:
            self.get_logger().info(f'parameters updated: {changed}')

    # --- input ----------------------------------------------------------------------------

    def _on_joint_state(self, msg):
        self._take_joint_state(msg)
        for pending in self._drain(self._inputs[0]):
            self._take_joint_state(pending)
        self._solve_pending()

    def _on_tension(self, index, msg):
        self._take_tension(index, msg)
        for i, sub in enumerate(self._inputs):
            for pending in self._drain(sub):
                self._take_tension(i, pending)
        self._solve_pending()

    @staticmethod
    def _drain(subscription):
        """Yield the messages already waiting on ``subscription`` (oldest first)."""
        for _ in range(MAX_DRAIN):
            with subscription.handle:
                taken = subscription.handle.take_message(subscription.msg_type, False)
            if taken is None:
                return
            yield taken[0]

    def _take_joint_state(self, msg):
        self._counts['received'] += 1
        settings = self._settings
        try:
            now_ns = self.get_clock().now().nanoseconds
            tensions = ros_convert.tensions_from_joint_state(
                msg, settings.tendon_names, settings.negative_tolerance,
                reference_ns=now_ns or None,        # sim time not started: no clock yet
                future_tolerance=settings.stamp_future_tolerance)
            stamp_ns = ros_convert.stamp_to_ns(msg.header.stamp)
            self._check_stamp(stamp_ns)
        except RejectedInput as err:
            self._reject(err)
            return
        self._accept(tensions, msg.header.stamp, stamp_ns)

    def _take_tension(self, index, msg):
        self._counts['received'] += 1
        try:
            value = ros_convert.check_tensions([msg.data],
                                               self._settings.negative_tolerance)[0]
        except RejectedInput as err:
            self._reject(err)
            return
        self._float_values[index] = value
        if any(v is None for v in self._float_values):
            self._counts['accepted'] += 1      # valid, but the other tendon is not known yet
            return
        now = self.get_clock().now()
        self._accept(np.array(self._float_values), now.to_msg(), now.nanoseconds)

    def _check_stamp(self, stamp_ns):
        if self._last_stamp_ns is None or stamp_ns >= self._last_stamp_ns:
            self._backwards_run = 0
            return
        self._backwards_run += 1
        reset, jump = self._settings.stamp_reset_count, self._settings.stamp_jump
        if jump and self._last_stamp_ns - stamp_ns > jump * 1e9:
            self._throttled('warning', 'time_jump',
                            f'input stamped {(self._last_stamp_ns - stamp_ns) * 1e-9:.3f} s '
                            f'before the last one: taking the new time line (controller '
                            f'restart or bag loop?)')
            self._counts['time_resets'] += 1
            self._backwards_run = 0
            return
        if reset and self._backwards_run >= reset:
            self.get_logger().warning(
                f'{reset} consecutive inputs stamped before the last one: taking the new '
                f'time line (controller restart or bag loop?)')
            self._counts['time_resets'] += 1
            self._backwards_run = 0
            return
        raise RejectedInput('stamp_backwards', f'stamp {stamp_ns * 1e-9:.9f} s is before the '
                                               f'last input {self._last_stamp_ns * 1e-9:.9f} s')

    def _reject(self, err):
        self._rejected[err.reason] += 1
        count = self._rejected[err.reason]
        self._throttled('warning', err.reason,
                        f'rejected input ({err.reason}): {err.detail} '
                        f'[{count} so far; the last good estimate stays]')

    def _throttled(self, level, key, text):
        # One throttle clock per (severity, key), and one logging call site per severity:
        # rclpy raises ValueError if one call site logs at two severities.
        now = time.monotonic()
        if now - self._last_log.get((level, key), -math.inf) < LOG_THROTTLE_S:
            return
        self._last_log[(level, key)] = now
        if level == 'error':
            self.get_logger().error(text)
        elif level == 'warning':
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _accept(self, tensions, stamp, stamp_ns):
        self._counts['accepted'] += 1
        self._last_stamp_ns = stamp_ns
        self._last_input = (time.monotonic(), stamp_ns)
        directions = self._tracker.update(tensions)
        window = self._tension_window
        if window is None:
            self._tension_window = (tensions.copy(), tensions.copy())
        else:
            np.minimum(window[0], tensions, out=window[0])
            np.maximum(window[1], tensions, out=window[1])
        if self._pending is not None:
            self._counts['skipped'] += 1
        self._pending = (tensions, directions, stamp)

    # --- solve and output -----------------------------------------------------------------

    def _solve_pending(self):
        if self._pending is None:
            return
        tensions, directions, stamp = self._pending
        self._pending = None
        params, settings = self._params, self._settings
        start = time.perf_counter()
        try:
            result = solve(params, tensions, directions=directions, initial=self._previous)
        except ValueError as err:       # validated input should never get here
            self._solve_failed(f'error: {err}', 'error', tensions)
            return
        solved = time.perf_counter()
        self._window['solve'].add(solved - start)
        self._counts['solved'] += 1
        self._last_result = (int(result.status), int(result.iterations),
                             float(result.residual), tensions, directions)
        if int(result.status) != Status.OK:
            self._previous = None
            self._solve_failed(result.message, Status(int(result.status)).name.lower(),
                               tensions)
            return
        self._previous = result
        if bool(result.out_of_range):
            self._counts['out_of_range'] += 1
            self._window_out_of_range += 1
        # Serialized twins of the ros_convert messages: same content, ~10x cheaper to build.
        frame = settings.frame_id
        self._tip_pub.publish(ros_convert.tip_pose_from_result(result, stamp, frame,
                                                               serialized=True))
        self._shape_pub.publish(ros_convert.path_from_result(
            result, stamp, frame, settings.path_points, serialized=True))
        if settings.markers_enabled and self._markers_due(settings.markers_max_rate):
            self._markers_pub.publish(ros_convert.markers_from_result(
                result, params.tendon_offset, stamp, frame, settings.path_points,
                settings.line_width, serialized=True, tendons=params.arm_tendons))
        self._goals.on_shape(params, result, tensions, directions, settings.tendon_names)
        self._counts['published'] += 1
        self._window['output'].add(time.perf_counter() - solved)

    def _markers_due(self, max_rate):
        now = time.monotonic()
        if max_rate > 0 and now - self._last_markers < 1.0 / max_rate:
            return False
        self._last_markers = now
        return True

    def _solve_failed(self, message, kind, tensions):
        self._counts['failed'] += 1
        self._window_failures[kind] = self._window_failures.get(kind, 0) + 1
        self._throttled('error', 'solve_failed',
                        f'solve failed for tensions {np.asarray(tensions).tolist()} N: '
                        f'{message}; nothing published for this input')

    def _warm_up(self):
        """Compile the solver (numba, cached on disk) and the output path before input."""
        tensions = np.zeros(len(self._params.arm_tendons))
        tensions[0] = 1.0
        result = solve(self._params, tensions)
        if result.ok:
            ros_convert.tip_pose_from_result(result, 0, 'warm_up', serialized=True)
            ros_convert.path_from_result(result, 0, 'warm_up', serialized=True)
            ros_convert.markers_from_result(result, self._params.tendon_offset, 0, 'warm_up',
                                            serialized=True, tendons=self._params.arm_tendons)

    # --- diagnostics ----------------------------------------------------------------------

    def _publish_diagnostics(self):
        now = self.get_clock().now()
        elapsed = max(time.monotonic() - self._window_start, 1e-9)
        msg = DiagnosticArray()
        msg.header.stamp = now.to_msg()
        msg.status = [self._solver_status(), self._input_status(now.nanoseconds, elapsed),
                      self._model_status(), self._qos_status(), *self._goals.statuses()]
        self._diag_pub.publish(msg)
        self._window_start = time.monotonic()
        self._window_counts = dict(self._counts, rejected=sum(self._rejected.values()))
        self._window_failures = {}
        self._window_out_of_range = 0
        self._tension_window = None
        for window in self._window.values():
            window.reset()

    def _status(self, section, level, message, values):
        name = self.get_fully_qualified_name()
        return DiagnosticStatus(
            level=level, name=f'{name}: {section}', message=message, hardware_id=name,
            values=[KeyValue(key=key, value=_fmt(value)) for key, value in values.items()])

    def _solver_status(self):
        solve_w, output_w = self._window['solve'], self._window['output']
        values = {'solves in period': solve_w.count,
                  'solve time last [ms]': solve_w.last * 1e3,
                  'solve time mean [ms]': solve_w.mean() * 1e3,
                  'solve time max [ms]': solve_w.max * 1e3,
                  'output time mean [ms]': output_w.mean() * 1e3,
                  'output time max [ms]': output_w.max * 1e3,
                  'solved': self._counts['solved'], 'failed': self._counts['failed'],
                  'published': self._counts['published'],
                  'skipped (newer input waiting)': self._counts['skipped']}
        if self._last_result is None:
            return self._status('solver', DiagnosticStatus.OK, 'no input yet', values)
        status, iterations, residual, tensions, directions = self._last_result
        values.update({'status': Status(status).name.lower(), 'iterations': iterations,
                       'tip residual [N m]': residual,
                       'tensions [N]': np.asarray(tensions).tolist(),
                       'directions': np.asarray(directions).astype(int).tolist()})
        for name, tension, direction in zip(self._settings.tendon_names, tensions, directions):
            values[f'{name} tension [N]'] = float(tension)
            values[f'{name} direction'] = 'pulling' if direction > 0 else 'releasing'
        if self._tension_window is not None:
            for name, low, high in zip(self._settings.tendon_names, *self._tension_window):
                values[f'{name} tension range in period [N]'] = [float(low), float(high)]
        if self._window_failures:
            failures = ', '.join(f'{k}: {n}' for k, n in sorted(self._window_failures.items()))
            return self._status('solver', DiagnosticStatus.ERROR,
                                f'solve failed in the last period ({failures}); nothing '
                                f'published for those inputs', values)
        if status != Status.OK:
            return self._status('solver', DiagnosticStatus.ERROR,
                                f'last solve failed: {Status(status).name.lower()}', values)
        return self._status('solver', DiagnosticStatus.OK, 'converged', values)

    def _input_status(self, now_ns, elapsed):
        counts, last = self._counts, self._window_counts
        rejected_total = sum(self._rejected.values())
        values = {'rate [Hz]': (counts['accepted'] - last['accepted']) / elapsed,
                  'received': counts['received'], 'accepted': counts['accepted'],
                  'rejected': rejected_total, 'time resets': counts['time_resets']}
        values.update({f'rejected {reason}': n for reason, n in self._rejected.items()})
        if self._last_input is None:
            values['rejected in period'] = rejected_total - last['rejected']
            level = DiagnosticStatus.WARN if rejected_total else DiagnosticStatus.OK
            return self._status('input', level, 'no valid input yet', values)
        since = time.monotonic() - self._last_input[0]
        values['input age [s]'] = (now_ns - self._last_input[1]) * 1e-9
        values['since last input [s]'] = since
        new_rejected = rejected_total - last['rejected']
        values['rejected in period'] = new_rejected
        timeout = self._settings.input_timeout
        if timeout and since > timeout:
            return self._status('input', DiagnosticStatus.WARN,
                                f'no valid input for {since:.1f} s', values)
        if new_rejected:
            return self._status('input', DiagnosticStatus.WARN,
                                f'rejected {new_rejected} inputs in the last period', values)
        return self._status('input', DiagnosticStatus.OK,
                            f'receiving at {values["rate [Hz]"]:.1f} Hz', values)

    def _incompatible_peers(self):
        """Yield (topic, peer, reason) for discovered endpoints that cannot talk to ours."""
        ends = [(pub, self.get_subscriptions_info_by_topic, True) for pub in
                (self._tip_pub, self._shape_pub, self._markers_pub)]
        ends += [(sub, self.get_publishers_info_by_topic, False) for sub in self._inputs]
        for ours, peers_of, publishing in ends:
            kind = ours.msg_type
            our_type = f'{kind.__module__.split(".")[0]}/msg/{kind.__name__}'
            for info in peers_of(ours.topic_name):
                peer = f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                if info.topic_type != our_type:
                    yield ours.topic_name, peer, f'type {info.topic_type}, not {our_type}'
                    continue
                pub, sub = (ours.qos_profile, info.qos_profile) if publishing else \
                    (info.qos_profile, ours.qos_profile)
                reason = _incompatibility(pub, sub)
                if reason:
                    yield ours.topic_name, peer, reason

    def _qos_status(self):
        problems = list(self._incompatible_peers())
        values = {f'{topic} <-> {peer}': reason for topic, peer, reason in problems}
        if not problems:
            return self._status('qos', DiagnosticStatus.OK,
                                'all matched endpoints compatible', values)
        for topic, peer, reason in problems:
            self._throttled('warning', f'qos {topic} {peer}',
                            f'{peer} cannot talk to {topic}: {reason}')
        return self._status('qos', DiagnosticStatus.WARN,
                            f'{len(problems)} endpoint(s) with incompatible QoS or type: '
                            f'no data flows to or from them', values)

    def _model_status(self):
        params = self._params
        values = {'model': 'spatial' if params.spatial else 'planar',
                  'tendons': list(self._settings.tendon_names)}
        if params.body is None:
            values.update({'ei calibrated range [N]': list(params.ei.calibrated_range),
                           'ae calibrated range [N]': list(params.ae.calibrated_range)})
        else:
            values['body'] = f'{params.body.kind} at stations {list(params.body.stations)} m'
        values.update({'outside calibrated range (solves)': self._counts['out_of_range'],
                       'outside calibrated range in period': self._window_out_of_range,
                       'mu': params.mu,
                       'direction_threshold [N]': params.direction_threshold})
        if self._window_out_of_range:
            return self._status('model', DiagnosticStatus.WARN,
                                'stiffness law evaluated outside its calibrated tension '
                                'range', values)
        return self._status('model', DiagnosticStatus.OK, 'within calibrated range', values)


def _incompatibility(pub, sub):
    """
    Return why publisher QoS ``pub`` cannot serve subscription QoS ``sub`` ('' if it can).

    Only reliability and durability are compared: the node never sets deadlines or
    liveliness, and graph-discovered profiles spell "unset" differently from local ones.
    """
    reasons = []
    if pub.reliability == ReliabilityPolicy.BEST_EFFORT and \
            sub.reliability == ReliabilityPolicy.RELIABLE:
        reasons.append('best-effort publisher, reliable subscription')
    if pub.durability == DurabilityPolicy.VOLATILE and \
            sub.durability == DurabilityPolicy.TRANSIENT_LOCAL:
        reasons.append('volatile publisher, transient-local subscription')
    return '; '.join(reasons)


def _coerced(parameter, wanted):
    """Return ``parameter`` as a DOUBLE (array) if it is a lossless spelling of one."""
    kind = parameter.type_
    try:
        if wanted == Parameter.Type.DOUBLE and kind in (Parameter.Type.INTEGER,
                                                        Parameter.Type.STRING):
            return Parameter(parameter.name, wanted, float(parameter.value))
        if wanted == Parameter.Type.DOUBLE_ARRAY and kind == Parameter.Type.INTEGER_ARRAY:
            return Parameter(parameter.name, wanted, [float(v) for v in parameter.value])
        if wanted == Parameter.Type.DOUBLE_ARRAY and kind == Parameter.Type.STRING:
            items = yaml.safe_load(parameter.value)
            if isinstance(items, list) and not any(isinstance(v, bool) for v in items):
                return Parameter(parameter.name, wanted, [float(v) for v in items])
    except (TypeError, ValueError, yaml.YAMLError):
        pass
    return parameter


def _same(a, b):
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)) or \
            hasattr(a, 'tolist') or hasattr(b, 'tolist'):
        return a is not None and b is not None and list(a) == list(b)
    return a == b


def _fmt(value):
    if isinstance(value, float):
        return f'{value:.6g}'
    if hasattr(value, 'tolist'):
        value = value.tolist()
    return str(value)


def params_file_problem(args):
    """
    Return the one-line problem with the ``--params-file`` arguments in ``args`` ('' if none).

    Each file is read with the package's loader (``read_ros_parameters``): YAML syntax, a
    mapping of node names, a section for this node (an empty file or one keyed to another
    node is refused), no key without a value, and model values ``ArmParams`` accepts.
    Run before ``rclpy.init``, whose parser would raise an RCLError traceback instead.
    """
    args = list(args)
    name = next((a.split(':=', 1)[1] for a in args
                 if a.startswith(('__node:=', '__name:='))), NODE_NAME)
    namespace = next((a.split(':=', 1)[1] for a in args if a.startswith('__ns:=')), '/')
    files = [args[i + 1] for i, a in enumerate(args[:-1]) if a == '--params-file']
    for path in files:
        try:
            values = read_ros_parameters(path, name)
        except ValueError as err:
            if 'section' in str(err) and _namespaced_section(path, name, namespace):
                continue                    # /ns/softarm_shape: rclpy matches it
            return str(err).splitlines()[0]
        empty = [key for key, value in values.items() if value is None]
        if empty:
            return f'params file {path}: {empty[0]} has no value'
        try:
            params = from_ros_parameters(values)
        except (ValueError, TypeError) as err:
            return f'params file {path}: {str(err).splitlines()[0]}'
        problem = tendon_names_problem(values.get('tendon_names'), params)
        if problem:
            return f'params file {path}: {problem}'
    return ''


def _namespaced_section(path, name, namespace):
    # A section for this node under its namespace (or a wildcard one) that the package's
    # loader, which knows no namespace, does not look for.
    with open(path, encoding='utf-8') as stream:
        doc = yaml.safe_load(stream) or {}
    full = f'{namespace.rstrip("/")}/{name}'.lstrip('/')
    standard = ('/**', f'/**/{name}', name, f'/{name}')
    return isinstance(doc, dict) and any(
        isinstance(key, str) and key not in standard and key.strip('/') == full and
        isinstance(doc[key], dict) and doc[key].get('ros__parameters') for key in doc)


def main(args=None):
    """Run the node until Ctrl-C; return the exit code (1 for a bad configuration)."""
    from softarm_model.ros.usage import help_text, wants_help
    if wants_help(sys.argv if args is None else args):
        print(help_text(NODE_PARAMETERS, MODEL_PARAMETER_NAMES))
        return 0
    problem = params_file_problem(sys.argv if args is None else args)
    if problem:
        print(f'[ERROR] [{NODE_NAME}]: invalid configuration: {problem}', file=sys.stderr)
        return 1
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = ShapeNode()
        except (ValueError, ParameterException) as err:
            get_logger(NODE_NAME).error(f'invalid configuration: {err}')
            return 1
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
