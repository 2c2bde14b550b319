"""
The node's controller side: ``tip_jacobian`` with each shape, ``tip_goal`` -> ``tension_setpoint``.

A small part the node owns (``ShapeNode`` calls it through three hooks): it publishes the
exact Jacobian of each solved shape (``model.jacobian``: rows x, y, phi, or in 3-D
x, y, z and the tip rotation rx, ry, rz) and, when
``goals.enabled``, answers each tip goal with the inverse statics (``model.inverse``),
warm-started from the previous answer. Goals outside the workspace get the nearest
reachable setpoint; bad goals are rejected and counted per reason. A 3-D goal is a tip
position (``goals.use_orientation``, a tip angle, serves planar files only).
"""
from dataclasses import replace
import math
import time

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from softarm_model.model.inverse import inverse, InverseStatus, TensionBounds
from softarm_model.model.jacobian import jacobian
from softarm_model.ros import convert as ros_convert
from softarm_model.ros.gate import Newest
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

# Its parameters (jacobian.enabled, goals.*) are rows of ros/parameters.py's TABLE.
GOAL_REJECT_REASONS = ('nan', 'wrong_frame', 'stale')
GOAL_DEPTH = 50             # tip_goal queue: goals arriving while one is solved, each answered


def jacobian_message(matrix, rows, tendon_names):
    """
    Return a Float64MultiArray of ``matrix`` (rows x tendons, row-major).

    ``layout.dim[0]`` labels the rows ('x,y,phi'), ``dim[1]`` the tendon names.
    """
    matrix = np.asarray(matrix, dtype=float)
    n_rows, n_cols = matrix.shape
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=','.join(rows), size=n_rows, stride=n_rows * n_cols),
        MultiArrayDimension(label=','.join(tendon_names), size=n_cols, stride=n_cols)]
    msg.data = matrix.ravel().tolist()
    return msg


def jacobian_from_message(msg):
    """Return (matrix, row names, tendon names) of a ``jacobian_message``."""
    rows, cols = msg.layout.dim[0], msg.layout.dim[1]
    matrix = np.asarray(msg.data, dtype=float).reshape(rows.size, cols.size)
    return matrix, tuple(rows.label.split(',')), tuple(cols.label.split(','))


def goal_target(msg, frame_id, now_ns, max_age, use_orientation):
    """
    Return (target (x, y, z), phi or None) of a PoseStamped goal, or raise RejectedInput.

    Reasons: ``nan`` (a non-finite field), ``wrong_frame``, ``stale`` (stamped more than
    ``max_age`` s before ``now_ns``).
    """
    p, q = msg.pose.position, msg.pose.orientation
    fields = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in fields):
        raise ros_convert.RejectedInput('nan', f'goal {fields} is not all finite')
    if msg.header.frame_id != frame_id:
        raise ros_convert.RejectedInput('wrong_frame', f'goal in {msg.header.frame_id!r}, '
                                                       f'expected {frame_id!r}')
    age = (now_ns - ros_convert.stamp_to_ns(msg.header.stamp)) * 1e-9
    if max_age > 0 and age > max_age:
        raise ros_convert.RejectedInput('stale', f'goal stamped {age:.3f} s ago (max_age '
                                                 f'{max_age} s)')
    phi = None
    if use_orientation:
        phi = 2.0 * math.atan2(q.z, q.w) if q.x == 0.0 and q.y == 0.0 else \
            math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    return (p.x, p.y, p.z), phi


def unsupported(params, use_orientation=False):
    """Return why the controller side cannot serve ``params`` ('' if it can)."""
    if params.spatial and use_orientation:
        return 'goals.use_orientation serves planar params files only (a tip angle phi)'
    return ''


def setpoint_message(tensions, tendon_names, stamp):
    """Return the JointState setpoint: tendon names, efforts = tensions [N], goal stamp."""
    msg = JointState(name=list(tendon_names), effort=[float(t) for t in tensions])
    msg.header.stamp = stamp
    return msg


class GoalServer:
    """The Jacobian publisher and the goal -> setpoint inverse of one ShapeNode."""

    def __init__(self, node, out_qos, event_callbacks=None, always=False):
        """
        Create ``tip_jacobian``, and ``tip_goal``/``tension_setpoint`` when enabled.

        ``always``: publish the Jacobian even with no subscriber (transient-local outputs).
        """
        self._node = node
        self._always = always
        kwargs = {} if event_callbacks is None else {'event_callbacks': event_callbacks}
        self.jacobian_pub = self.goal_sub = self.setpoint_pub = None
        self._previous = None           # last InverseResult (warm start), for _params
        self._params_seen = None
        self.counts = dict.fromkeys(('goals', 'reached', 'nearest', 'failed', 'superseded',
                                     'inactive'), 0)
        self.rejected = dict.fromkeys(GOAL_REJECT_REASONS, 0)
        self._window = {'nearest': 0, 'max_distance': 0.0, 'time_max': 0.0}
        self._last = None               # (status, distance, tensions)
        settings = node._settings
        reason = unsupported(node._params, settings.goals_use_orientation)
        if reason:
            if settings.goals_enabled:
                node.get_logger().error(f'goals.enabled refused: {reason}; the shape is '
                                        f'still published')
            return
        self.jacobian_pub = node.create_publisher(Float64MultiArray, 'tip_jacobian', out_qos,
                                                  **kwargs)
        if settings.goals_enabled:
            self.setpoint_pub = node.create_publisher(JointState, 'tension_setpoint', out_qos,
                                                      **kwargs)
            # Best effort matches any publisher; the depth keeps goals that arrive while
            # one is answered. The executor hands each to on_goal, which counts it; the
            # newest valid one is answered once no more are waiting (gate.Newest).
            goal_qos = QoSProfile(depth=GOAL_DEPTH, history=HistoryPolicy.KEEP_LAST,
                                  reliability=ReliabilityPolicy.BEST_EFFORT)
            self.goal_sub = node.create_subscription(
                PoseStamped, 'tip_goal', node._guard.wrap('the goal callback', self.on_goal),
                goal_qos,
                event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
            self._newest = Newest(lambda goal: self._answer(*goal))
            self._newest.trigger = node.create_guard_condition(
                node._guard.wrap('the goal queue', self._newest.on_guard)).trigger

    def warm_up(self):
        """Compile the sensitivity kernels (numba, cached on disk) before the first input."""
        if self.jacobian_pub is None:
            return
        params = self._node._params
        warm = jacobian(params, np.ones(len(self._node._settings.tendon_names)))
        if self.goal_sub is not None and warm.ok:
            # With the goals' bounds, so that a 3-D arm's restart table is solved here too.
            try:
                bounds = self._bounds(params)
            except ValueError:
                bounds = None           # refused again, and counted, at the first goal
            inverse(params, warm.tip[:3] if params.spatial else warm.tip[:2], bounds=bounds)

    def _bounds(self, params):
        """Return the goals' TensionBounds from the live parameters (ValueError if bad)."""
        high = self._value('goals.max_tension') or None
        return TensionBounds.for_params(params, self._value('goals.min_tension'), high)

    def _value(self, name):
        """Return the live value of node parameter ``name`` (from the node's Settings)."""
        return getattr(self._node._settings, name.replace('.', '_'))

    # --- hook: after each published shape -------------------------------------------------

    def on_shape(self, params, result, tensions, directions, tendon_names):
        """Publish the tip Jacobian of a solved shape (the solve is reused), if it is heard."""
        if self.jacobian_pub is None or not self._node._settings.jacobian_enabled:
            return
        if not self._always and self.jacobian_pub.get_subscription_count() == 0:
            return
        J = jacobian(params, tensions, directions=directions, result=result)
        if J.ok:
            self.jacobian_pub.publish(jacobian_message(J.matrix, J.rows, tendon_names))

    # --- goals ----------------------------------------------------------------------------

    def on_goal(self, msg):
        """Check and count a goal; the newest valid one of a burst is answered (gate.Newest)."""
        self._newest.take()
        if not self._node._active:      # a lifecycle node not active: counted, not answered
            self.counts['inactive'] += 1
            return
        checked = self._check(msg)
        if checked is not None and self._newest.offer(checked):
            self.counts['superseded'] += 1

    def _check(self, msg):
        node = self._node
        self.counts['goals'] += 1
        try:
            target, phi = goal_target(msg, node._settings.frame_id,
                                      node.get_clock().now().nanoseconds,
                                      self._value('goals.max_age'),
                                      self._value('goals.use_orientation'))
        except ros_convert.RejectedInput as err:
            self.rejected[err.reason] += 1
            node._throttled('warning', f'goal {err.reason}',
                            f'rejected tip goal ({err.reason}): {err.detail} '
                            f'[{self.rejected[err.reason]} so far]')
            return None
        return target, phi, msg.header.stamp

    def _answer(self, target, phi, stamp):
        node = self._node
        params = node._params
        settings = node._settings
        if unsupported(params, self._value('goals.use_orientation')):
            self.counts['failed'] += 1
            node._throttled('error', 'goal failed', f'tip goal {target}: '
                                                    f'{unsupported(params, True)}; no setpoint')
            return
        if params is not self._params_seen:
            self._params_seen, self._previous = params, None
        try:
            bounds = self._bounds(params)
        except ValueError as err:
            self.counts['failed'] += 1
            node._throttled('error', 'goal bounds', f'goal tension bounds: {err}')
            return
        start = time.perf_counter()
        if self._previous is not None and self._previous.tensions.size != len(bounds):
            self._previous = None
        try:
            answer = inverse(params, target if params_is_spatial(params) else target[:2],
                             phi=phi, bounds=bounds, initial=self._previous)
        except ValueError as err:       # a checked goal should never get here
            self.counts['failed'] += 1
            self._previous = None
            node._throttled('error', 'goal failed', f'tip goal {target}: {err}; no setpoint')
            return
        if not params_is_spatial(params) and target[2] != 0.0:
            answer = _with_z_error(answer, target[2])
        self._window['time_max'] = max(self._window['time_max'], time.perf_counter() - start)
        self._last = (answer.status, answer.distance, answer.tensions)
        if answer.status == InverseStatus.FAILED:
            self.counts['failed'] += 1
            self._previous = None
            node._throttled('error', 'goal failed', f'tip goal {target}: {answer.message}; '
                                                    f'no setpoint')
            return
        self._previous = answer
        if answer.status == InverseStatus.NEAREST:
            self.counts['nearest'] += 1
            self._window['nearest'] += 1
            self._window['max_distance'] = max(self._window['max_distance'], answer.distance)
        else:
            self.counts['reached'] += 1
        self.setpoint_pub.publish(setpoint_message(answer.tensions, settings.tendon_names,
                                                   stamp))

    # --- hook: diagnostics ----------------------------------------------------------------

    def statuses(self):
        """Return [the 'goals' DiagnosticStatus] when goals are enabled (else []); new period."""
        if self.goal_sub is None:
            return []
        node = self._node
        values = {**self.counts,
                  'rejected': sum(self.rejected.values())}
        values.update({f'rejected {reason}': n for reason, n in self.rejected.items()})
        values['nearest in period'] = self._window['nearest']
        values['nearest distance max in period [m]'] = self._window['max_distance']
        values['inverse time max in period [ms]'] = self._window['time_max'] * 1e3
        if self._last is not None:
            status, distance, tensions = self._last
            values.update({'last status': status.name, 'last distance [m]': distance,
                           'last setpoint [N]': np.asarray(tensions).tolist()})
        nearest = self._window['nearest']
        self._window = {'nearest': 0, 'max_distance': 0.0, 'time_max': 0.0}
        name = node.get_fully_qualified_name()
        level, message = DiagnosticStatus.OK, 'no goals yet'
        if self._last is not None:
            message = 'goals reached'
        if nearest:
            level = DiagnosticStatus.WARN
            message = (f'{nearest} goals outside the workspace in the last period: nearest '
                       f'setpoints sent (up to {values["nearest distance max in period [m]"]:.3g}'
                       f' m away)')
        return [DiagnosticStatus(level=level, name=f'{name}: goals', message=message,
                                 hardware_id=name,
                                 values=[_key_value(k, v) for k, v in values.items()])]


def params_is_spatial(params):
    """Return True for params of the 3-D model (tip z is a model output)."""
    return bool(params.spatial)


def _with_z_error(answer, z):
    """Add a goal's z offset to the distance: a planar arm's tip is at z = 0."""
    distance = math.hypot(answer.distance, z)
    status = answer.status
    if status == InverseStatus.REACHED and distance > 1e-9:
        status = InverseStatus.NEAREST
    return replace(answer, distance=distance, status=status)


def _key_value(key, value):
    text = f'{value:.6g}' if isinstance(value, float) else str(value)
    return KeyValue(key=key, value=text)
