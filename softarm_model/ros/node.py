"""
The ``softarm_shape`` node: the arm's predicted shape, live, from tendon tensions.

A thin rclpy shell over plain-Python parts: ``parameters`` (the one table of node
parameters and ``Settings``), ``gate`` (the input checks, counted per reason),
``publisher`` (solve and publish ``shape`` (Path), ``tip_pose`` (PoseStamped),
``shape_markers`` (MarkerArray)), ``tf`` (``softarm_tip`` on /tf), ``diagnostics``
(``/diagnostics``), ``guard`` (the last line behind every callback) and ``param_services``
(set_parameters applied whole or not at all). ``ShapeServer`` is the work, ``ShapeNode``
the plain node and ``lifecycle.ShapeLifecycleNode`` the managed one. A params file with a
``tendons:`` list (docs/model3d.md) runs the 3-D model: JointState carries one tension per
listed tendon, and the outputs are 3-D. Each input is taken by the executor, checked, and
answered in its callback; with the default depth-1 input QoS, DDS keeps only the newest
input while the node is busy, so a burst never becomes a backlog.
"""
import os
import signal
import sys
import threading
import time

if __name__ == '__main__' or os.path.basename(sys.argv[0]) == 'shape_node':
    # The shape_node program: SIGTERM during the slow imports below is a clean stop too.
    from softarm_model.console import exit_0_on_sigterm
    exit_0_on_sigterm()

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from softarm_model.console import quiet_when_stdout_closes, stop_on_signals, stopped
from softarm_model.files import read_yaml
from softarm_model.model import (from_ros_parameters, MODEL_PARAMETER_NAMES,
                                 read_ros_parameters)
from softarm_model.model.params import _BODY_KEYS, _MARKER_KEYS, _TENDON_KEYS
from softarm_model.model.params import PARAMETERS as MODEL_PARAMETERS  # noqa: F401
from softarm_model.names import NODE_NAME, NODE_SHAPE, NODE_TENSIONS, NODE_TIP_POSE
from softarm_model.ros import diagnostics as ros_diagnostics
from softarm_model.ros import goals as ros_goals
from softarm_model.ros.diagnostics import fmt as _fmt
from softarm_model.ros.gate import InputGate, Newest, REJECT_REASONS, Throttle  # noqa: F401
from softarm_model.ros.guard import CallbackGuard
from softarm_model.ros.online import OnlineLoop
from softarm_model.ros.param_services import ParameterServices
from softarm_model.ros.parameters import (coerce, declarations,  # noqa: F401
                                          INPUT_DEPTH_MAX, NODE_PARAMETERS, online_problem,
                                          PARAMETER_NAMES, proposal, QOS_CHOICES, same,
                                          serving_problem, Settings, STARTUP_NAMES,
                                          tendon_names_problem)
from softarm_model.ros.publisher import Outputs, ShapePublisher
from softarm_model.ros.tf import TipFrames
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray
LIFECYCLE_FLAG = '--lifecycle'   # shape_node --lifecycle: a managed node (ros/lifecycle.py)
LOG_THROTTLE_S = 5.0        # at most one log line per rejection reason (or failure) per period
_TYPES = {'bool': Parameter.Type.BOOL, 'int': Parameter.Type.INTEGER,
          'double': Parameter.Type.DOUBLE, 'string': Parameter.Type.STRING,
          'string_array': Parameter.Type.STRING_ARRAY,
          'double_array': Parameter.Type.DOUBLE_ARRAY,
          'int_array': Parameter.Type.INTEGER_ARRAY}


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


def _descriptor(spec):
    description = spec.description
    if spec.startup:
        description += ' (read at startup: restart the node to change it)'
    descriptor = ParameterDescriptor(name=spec.name, description=description)
    if spec.value_range is not None and spec.kind in ('int', 'double'):
        low, high = spec.value_range
        if spec.kind == 'int':
            descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
        else:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    return descriptor


def _status_message(status, name):
    return DiagnosticStatus(
        level=bytes([status.level]), name=f'{name}: {status.section}', message=status.message,
        hardware_id=name,
        values=[KeyValue(key=key, value=_fmt(value)) for key, value in status.values.items()])


def _short(policy):
    return policy.name.lower()


def _warned(statuses, section, message):
    """Return ``statuses`` with the one of ``section`` turned WARN with ``message``."""
    return [s._replace(level=ros_diagnostics.WARN, message=message) if s.section == section
            else s for s in statuses]


def _refusal(err, parameters):
    """Refuse a parameter change whose check failed unexpectedly, naming why."""
    return SetParametersResult(successful=False, reason=f'internal error: '
                                                        f'{type(err).__name__}: {err}')


class ShapeServer:
    """
    The shape node's work, for a plain ``Node`` (``ShapeNode``) or a lifecycle one.

    ``_setup`` declares the parameters, builds the model and creates the interfaces;
    inputs are answered while ``_active`` (always for the plain node; between activate and
    deactivate for ``ros.lifecycle.ShapeLifecycleNode``).
    """

    _active = True

    def _setup(self, own_parameter_services=True):
        """
        Declare parameters, build the model, create the interfaces, warm the solver up.

        Raises ValueError (or an rclpy ParameterException) for an invalid configuration.
        """
        spatial = self._declare_spatial()
        self._values = self._declare_parameters(spatial.get('tendons.names'))
        self._values.update(spatial)
        problem = serving_problem(self._values)
        if problem:
            raise ValueError(problem)
        self._params = from_ros_parameters(self._values)
        self._settings = settings = Settings.for_params(self._values, self._params)
        self._throttled = Throttle(self.get_logger(), LOG_THROTTLE_S)
        self._said_no_clock = False
        self._guard = CallbackGuard(self._throttled, alive=self.context.ok)
        guard = self._guard.wrap
        if own_parameter_services:
            ParameterServices(self, self._guard)
        self._gate = InputGate(settings, self._throttled)

        out_qos = qos_profile(settings.qos_output_reliability, settings.qos_output_history,
                              settings.qos_output_depth, settings.qos_output_durability)
        # keep_all would queue without bound when inputs outpace the solver; the node answers
        # the newest anyway, so it keeps the newest INPUT_DEPTH_MAX (gate.Newest).
        keep_all = settings.qos_input_history == 'keep_all'
        in_qos = qos_profile(settings.qos_input_reliability, 'keep_last',
                             INPUT_DEPTH_MAX if keep_all else settings.qos_input_depth)
        # No QoS-event handlers: each would be one more waitable on every executor wake-up
        # (about 10 us each, at up to 1 kHz). Incompatible peers are found by the 1 Hz
        # check in diagnostics instead (_qos_problems), which also shows them there.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._tip_pub = self.create_publisher(PoseStamped, NODE_TIP_POSE, out_qos,
                                              event_callbacks=quiet)
        self._shape_pub = self.create_publisher(Path, NODE_SHAPE, out_qos, event_callbacks=quiet)
        self._markers_pub = self.create_publisher(MarkerArray, 'shape_markers', out_qos,
                                                  event_callbacks=quiet)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10,
                                               event_callbacks=quiet)
        outputs = Outputs(self._tip_pub, self._shape_pub, self._markers_pub,
                          always=settings.qos_output_durability == 'transient_local',
                          frames=TipFrames(self, self._params.markers or ()))
        self._goals = ros_goals.GoalServer(self, out_qos, quiet, always=outputs.always)
        self._publisher = ShapePublisher(self._params, settings, outputs, self._throttled,
                                         self._goals)
        self._diagnostics = ros_diagnostics.Diagnostics(self._gate, self._publisher,
                                                        self._guard)
        # The live loop (ros/online.py): tracker in, health, online estimates, tip_pose_cov.
        self._online = OnlineLoop(self, self._publisher, self._params, settings, self._guard,
                                  self._throttled)
        # Depth 1 keep-last (the default): DDS keeps only the newest input while the node
        # is busy, so each is answered in its callback. A deeper history could queue, so
        # there the newest of the inputs waiting together is answered (gate.Newest).
        self._newest = None
        if settings.qos_input_history == 'keep_all' or settings.qos_input_depth > 1:
            self._newest = Newest(lambda item: self._publisher.solve_and_publish(*item))
            self._newest.trigger = self.create_guard_condition(
                guard('the input queue', self._newest.on_guard)).trigger
        events = SubscriptionEventCallbacks(use_default_callbacks=False)
        topics = settings.tendon_topics or ()
        if topics:
            if len(topics) != len(settings.tendon_names):
                raise ValueError(f'tendon_topics must list one topic per tendon '
                                 f'{list(settings.tendon_names)}, got {list(topics)}')
            self._inputs = [self.create_subscription(
                Float64, topic, guard(f'the {topic} callback',
                                      lambda msg, i=i: self._on_tension(i, msg)),
                in_qos, event_callbacks=events) for i, topic in enumerate(topics)]
        else:
            self._inputs = [self.create_subscription(
                JointState, NODE_TENSIONS, guard('the tension callback', self._on_joint_state),
                in_qos, event_callbacks=events)]
        self._parameter_callbacks = (
            guard('the parameter coercion', self._coerce_parameters,
                  lambda err, parameters: parameters),
            guard('the parameter check', self._validate_parameters, _refusal),
            guard('the parameter update', self._apply_parameters))
        self.add_pre_set_parameters_callback(self._parameter_callbacks[0])
        self.add_on_set_parameters_callback(self._parameter_callbacks[1])
        self.add_post_set_parameters_callback(self._parameter_callbacks[2])
        # On the steady clock: with use_sim_time and no /clock yet, ROS time stands still,
        # and the diagnostics must still say so.
        self._diag_timer = self.create_timer(settings.diagnostics_period,
                                             guard('the diagnostics timer',
                                                   self._publish_diagnostics),
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._start_warm_up()
        source = ', '.join(sub.topic_name for sub in self._inputs)
        self.get_logger().info(f'solving the shape from {source}; publishing '
                               f'{self._shape_pub.topic_name}, {self._tip_pub.topic_name} and '
                               f'{self._markers_pub.topic_name} in {settings.frame_id}')

    def destroy_node(self):
        """Stop the online estimator's thread, then destroy the node."""
        online = getattr(self, '_online', None)
        if online is not None:
            online.close()
        return super().destroy_node()

    @property
    def _counts(self):
        """Every count of the node (gate and publisher), as one dict."""
        return {**self._gate.counts, **self._publisher.counts}

    @property
    def _rejected(self):
        """Rejected inputs per reason."""
        return self._gate.rejected

    # --- parameters -----------------------------------------------------------------------

    def _declare_parameters(self, tendon_list=None):
        # Every row of the tables (model, then node), declared once; tendon_names defaults
        # to the file's tendons.names (a 3-D arm), else the planar pair.
        values, self._types = {}, {}
        for spec in declarations(tendon_list):
            empty = spec.default is None or (isinstance(spec.default, list) and not spec.default)
            default = _TYPES[spec.kind] if empty else spec.default
            parameter = self.declare_parameter(spec.name, default, _descriptor(spec))
            if parameter.type_ == Parameter.Type.NOT_SET and spec.default is not None:
                # An empty list: typed, and set, so that get_parameters answers for it.
                parameter = Parameter(spec.name, _TYPES[spec.kind], [])
                self.set_parameters([parameter])
            values[spec.name] = parameter.value
            self._types[spec.name] = spec.kind
        return values

    def _declare_spatial(self):
        """
        Declare the 3-D arm keys the params file gives (docs/model3d.md); return their values.

        ``tendons.names`` and ``marker_points.names`` name the per-item keys; ``body.*`` is
        a fixed set. All are read at startup (``proposal`` refuses changing them) and typed
        by the file; ``from_ros_parameters`` judges the values.
        """
        values, self._spatial_names = {}, []
        description = '3-D arm (docs/model3d.md; read at startup: restart the node to change it)'

        def declare(name):
            descriptor = ParameterDescriptor(name=name, description=description,
                                             dynamic_typing=True)
            value = self.declare_parameter(name, None, descriptor).value
            self._spatial_names.append(name)
            if value is None:           # not given: no unset parameter to dump or get
                self.undeclare_parameter(name)
            else:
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
        # Lossless fixes before validation (parameters.coerce), typed by the table.
        fixed = []
        for parameter in parameters:
            kind = self._types.get(parameter.name)
            if kind in ('double', 'double_array') and parameter.type_ != _TYPES[kind]:
                value = coerce(kind, parameter.value)
                if value is not parameter.value:
                    parameter = Parameter(parameter.name, _TYPES[kind], value)
            fixed.append(parameter)
        return fixed

    def _proposal(self, parameters):
        changes = [(p.name, None if p.type_ == Parameter.Type.NOT_SET else p.value)
                   for p in parameters]
        values = proposal(self._values, changes, self._spatial_names)
        params = from_ros_parameters(values)
        return values, params, Settings.for_params(values, params)

    def _validate_parameters(self, parameters):
        # Validate the proposal merged with the current values; get_parameter would still
        # return the old values here.
        try:
            _, params, _ = self._proposal(parameters)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        problem = self._publisher.unsolvable(params)
        if problem:
            return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters):
        old = self._values
        self._values, self._params, self._settings = self._proposal(parameters)
        self._gate.settings = self._settings
        self._publisher.retune(self._params, self._settings)
        if self._online.retune(self._params, self._settings):
            if self._settings.online_parameters:
                self.get_logger().info(f'online estimator (re)started for '
                                       f'{", ".join(self._settings.online_parameters)}')
        else:                           # the same model: the estimates stay served
            self._publisher.params = self._online.served
        changed = ', '.join(f'{name}={_fmt(self._values[name])}' for name in
                            dict.fromkeys(p.name for p in parameters)
                            if name in old and not same(old[name], self._values[name]))
        if changed:
            self.get_logger().info(f'parameters updated: {changed}')

    # --- warm-up --------------------------------------------------------------------------

    def _start_warm_up(self):
        """Compile (or load) the solver in a thread; diagnostics say so while it runs."""
        self._warm = threading.Event()
        self._warm_started = time.monotonic()
        self._held = None               # the newest input that came while warming up
        self._ready = self.create_guard_condition(
            self._guard.wrap('the warm-up end', self._answer_held))
        threading.Thread(target=self._warm_up, name='softarm warm-up', daemon=True).start()

    def _warm_up(self):
        self.get_logger().info('warming up: compiling the solver (numba; about 40 s the first '
                               'time after an install, a few seconds once cached)')
        try:
            self._publisher.warm_up()
            self._goals.warm_up()
        except Exception as err:        # noqa: B902 -- the solver compiles on first use instead
            self._guard.record('the warm-up', err)
        finally:
            self._warm.set()
        self.get_logger().info(f'ready: solver warm after '
                               f'{time.monotonic() - self._warm_started:.1f} s')
        try:
            self._ready.trigger()
        except Exception:               # noqa: B902 -- the node was destroyed meanwhile
            pass

    def _answer_held(self):
        held, self._held = self._held, None
        if held is not None:
            self._publisher.solve_and_publish(*held)

    # --- input ----------------------------------------------------------------------------

    def _on_joint_state(self, msg):
        if self._newest is not None:
            self._newest.take()
        stamp = msg.header.stamp
        taken = self._gate.joint_state(msg.name, msg.effort, (stamp.sec, stamp.nanosec),
                                       self.get_clock().now().nanoseconds,
                                       (len(msg.position), len(msg.velocity)))
        if taken is not None:
            self._answer(taken[0], stamp)

    def _on_tension(self, index, msg):
        if self._newest is not None:
            self._newest.take()
        now = self.get_clock().now()
        taken = self._gate.tension(index, msg.data, now.nanoseconds)
        if taken is not None:
            self._answer(taken[0], now.to_msg())

    def _answer(self, tensions, stamp):
        # The direction tracker sees every accepted input, answered or superseded.
        publisher = self._publisher
        if not self._active:            # a lifecycle node not active: counted, not answered
            publisher.counts['inactive'] += 1
            return
        item = (tensions, publisher.directions(tensions), stamp)
        self._online.tension(stamp, tensions, item[1])
        if not self._warm.is_set():     # answered when the warm-up ends (_answer_held)
            if self._held is not None:
                publisher.counts['superseded'] += 1
            self._held = item
        elif self._newest is None:
            publisher.solve_and_publish(*item)
        elif self._newest.offer(item):
            publisher.counts['superseded'] += 1

    # --- diagnostics ----------------------------------------------------------------------

    def _publish_diagnostics(self):
        now = self.get_clock().now()
        name = self.get_fully_qualified_name()
        problems = list(self._qos_problems())
        for topic, peer, reason in problems:
            self._throttled('warning', f'qos {topic} {peer}',
                            f'{peer} cannot talk to {topic}: {reason}')
        statuses = self._diagnostics.statuses(now.nanoseconds, self._settings, self._params,
                                              problems)
        if not self._warm.is_set():
            waited = time.monotonic() - self._warm_started
            statuses = _warned(statuses, 'solver', f'warming up: compiling the solver '
                                                   f'({waited:.0f} s so far)')
        if now.nanoseconds == 0 and self.get_parameter('use_sim_time').value:
            if not self._said_no_clock:     # once: the diagnostics keep saying it
                self._said_no_clock = True
                self.get_logger().warning(
                    'use_sim_time is true and no /clock has arrived: input stamps are not '
                    'checked against the clock (play with `softarm play --clock` or `ros2 bag '
                    'play --clock`)')
            statuses = _warned(statuses, 'input',
                               'use_sim_time: no /clock yet (softarm play --clock)')
        msg = DiagnosticArray()
        msg.header.stamp = now.to_msg()
        statuses += self._online.statuses()
        msg.status = [_status_message(s, name) for s in statuses] + self._goals.statuses()
        self._diag_pub.publish(msg)

    def _qos_problems(self):
        """Yield (topic, peer, reason) for discovered endpoints that cannot talk to ours."""
        ends = [(pub, self.get_subscriptions_info_by_topic, True) for pub in
                (self._tip_pub, self._shape_pub, self._markers_pub)]
        ends += [(sub, self.get_publishers_info_by_topic, False) for sub in self._inputs]
        for ours, peers_of, publishing in ends:
            kind = ours.msg_type
            our_type = f'{kind.__module__.split(".")[0]}/msg/{kind.__name__}'
            mine = ours.qos_profile
            for info in peers_of(ours.topic_name):
                peer = f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                if info.topic_type != our_type:
                    yield ours.topic_name, peer, f'type {info.topic_type}, not {our_type}'
                    continue
                pub, sub = (mine, info.qos_profile) if publishing else (info.qos_profile, mine)
                reason = ros_diagnostics.incompatibility(
                    (_short(pub.reliability), _short(pub.durability)),
                    (_short(sub.reliability), _short(sub.durability)))
                if reason:
                    yield ours.topic_name, peer, reason


class ShapeNode(ShapeServer, Node):
    """Subscribe tendon tensions, solve the shape, publish shape, tip pose and markers."""

    def __init__(self, **kwargs):
        """
        Declare parameters, build the model, create the interfaces, warm the solver up.

        ``kwargs`` go to ``rclpy.node.Node`` (namespace, parameter_overrides, context, ...).
        Raises ValueError (or an rclpy ParameterException) for an invalid configuration.
        """
        super().__init__(NODE_NAME, **{'start_parameter_services': False, **kwargs})
        self._setup(own_parameter_services=not kwargs.get('start_parameter_services'))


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
        if namespace.strip('/') and _root_only(path, name):
            return (f'params file {path}: its "{name}:" section applies to /{name} only, not '
                    f'to {namespace.rstrip("/")}/{name}: key it "/**/{name}:" (any '
                    f'namespace)')
        empty = [key for key, value in values.items() if value is None]
        if empty:
            return f'params file {path}: {empty[0]} has no value'
        try:
            params = from_ros_parameters(values)
        except (ValueError, TypeError) as err:
            return f'params file {path}: {str(err).splitlines()[0]}'
        problem = tendon_names_problem(values.get('tendon_names'), params) or \
            serving_problem(values) or online_problem(values.get('online.parameters'), params)
        if problem:
            return f'params file {path}: {problem}'
    return ''


def _root_only(path, name):
    # rcl applies "name:" and "/name:" to the node in the root namespace only.
    doc = read_yaml(path, f'params file {path}') or {}
    return not any(key in ('/**', f'/**/{name}') for key in doc)


def _namespaced_section(path, name, namespace):
    # A section for this node under its namespace (or a wildcard one) that the package's
    # loader, which knows no namespace, does not look for.
    doc = read_yaml(path, f'params file {path}') or {}
    full = f'{namespace.rstrip("/")}/{name}'.lstrip('/')
    standard = ('/**', f'/**/{name}', name, f'/{name}')
    return isinstance(doc, dict) and any(
        isinstance(key, str) and key not in standard and key.strip('/') == full and
        isinstance(doc[key], dict) and doc[key].get('ros__parameters') for key in doc)


def main(args=None):
    """Run the node until Ctrl-C or SIGTERM; return the exit code (1 for a bad configuration)."""
    term, interrupt = stop_on_signals()     # rclpy.init's handler chains to them
    try:
        return quiet_when_stdout_closes(_run, args)
    finally:
        signal.signal(signal.SIGTERM, term)
        signal.signal(signal.SIGINT, interrupt)


def _run(args):
    from softarm_model.ros.usage import help_text, wants_help
    if wants_help(sys.argv if args is None else args):
        print(help_text(NODE_PARAMETERS, MODEL_PARAMETER_NAMES))
        return 0
    argv = list(sys.argv if args is None else args)
    problem = params_file_problem(argv)
    if problem:
        print(f'[ERROR] [{NODE_NAME}]: invalid configuration: {problem}', file=sys.stderr)
        return 1
    managed = LIFECYCLE_FLAG in argv[:argv.index('--ros-args') if '--ros-args' in argv else None]
    if managed:
        argv.remove(LIFECYCLE_FLAG)
    rclpy.init(args=argv)
    node = None
    try:
        try:
            if managed:     # configured, activated, ... by a lifecycle manager
                from softarm_model.ros.lifecycle import ShapeLifecycleNode
                node = ShapeLifecycleNode()
            else:
                node = ShapeNode()
        except (ValueError, ParameterException) as err:
            get_logger(NODE_NAME).error(f'invalid configuration: {err}')
            return 1
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:               # noqa: B902
        # SIGINT / SIGTERM shut the context down while a callback was publishing
        # ("publisher's context is invalid"), or its handler's exception surfaced from
        # rclpy's C++ as another one: that is a normal stop, not a failure.
        if rclpy.ok() and not stopped():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
