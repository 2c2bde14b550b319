"""
The node's live loop (issue 23): the tracker in, model health, online estimates, tip_pose_cov.

The rules and the alignment are the core's (``analysis.live.LiveFeed``, shared with
``softarm replay --online``); this is the rclpy shell around it:

- subscribes ``/tracker/tip_pose`` (PoseStamped) and ``/tracker/markers`` (PoseArray),
  remappable (the names the node resolves them to); a markers message is used with the tip
  pose of the same stamp that follows it (markers first, as the bags record them), else
  the tip alone;
- those subscriptions live on a small node of their own, ``<node>_tracker`` (no parameter
  services, no rosout), spun by its own executor on the estimator thread (``softarm
  online``): the tension executor neither wakes for a tracker message nor carries its
  entities in its wait set. That executor is rclpy's ``EventsExecutor`` (public, in
  ``rclpy.experimental``): a ``SingleThreadedExecutor`` wake-up costs about 1 ms of
  interpreter time on this machine, as much as the estimator step it would serve;
- the tension callback only appends to the feed's history (microseconds); aligned samples
  go to a bounded newest-wins queue that the estimator thread works off, so the tension
  path never waits for the estimator;
- the thread delivers its own results: it swaps the served params (one reference, an
  immutable ``ArmParams``, which the next solve reads once) and publishes ``~/residual``,
  ``~/online_params`` (the newest, at most ``PARAMS_RATE_HZ``; a freeze at once) and
  ``tip_pose_cov`` itself (rcl publishers are thread-safe), so the
  executor, and with it the tension path, wakes for no estimator result;
- ``~/save_params`` and ``~/reset_online`` (std_srvs/Trigger).

``~/residual`` (geometry_msgs/PoseArray): header = the tracker sample's stamp and the
node's frame; ``poses[0].position`` = the measured tip minus the tip predicted before the
sample was seen (the shape served then), ``poses[1:]`` one per marker (measured minus
predicted); orientations identity. ``tip_pose_cov`` (PoseWithCovarianceStamped, at most
``COV_RATE_HZ``, while something subscribes to it): the tip pose of the served params at
the newest tensions, and the 3x3 position covariance of the tracked tip point
(``OnlineEstimator.tip_covariance``: the load-cell noise ``online.tension_noise`` to second
order and, online, the estimator's parameter covariance with the random walk since its last
update, through the Jacobians) plus ``COV_FLOOR_M`` squared on the diagonal (a planar arm's
z is 0 by construction) so that it is positive definite; the orientation is not estimated:
its variances are ``ORIENTATION_VARIANCE`` (rad^2, "unknown"), no cross terms. Model-form
error is not in it; the model health (residual against the noise floor) shows it.
"""
from collections import deque
import os
import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, PoseWithCovarianceStamped
import numpy as np
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from softarm_model.analysis.live import LiveFeed
from softarm_model.analysis.online import observe
from softarm_model.model import save_params
from softarm_model.names import MARKERS, TRACKER
from softarm_model.ros import convert as ros_convert
from softarm_model.ros import diagnostics as ros_diagnostics
from softarm_model.ros.diagnostics import fmt
from std_srvs.srv import Trigger
try:        # rclpy's executor in C++ (Jazzy 7.1.5 on): a wake-up costs microseconds, not ms
    from rclpy.experimental import EventsExecutor as TrackerExecutor
except ImportError:                         # an older rclpy
    from rclpy.executors import SingleThreadedExecutor as TrackerExecutor

QUEUE_MAX = 4               # aligned samples waiting for the estimator (newest wins)
COV_RATE_HZ = 10.0          # tip_pose_cov at most this often
PARAMS_RATE_HZ = 10.0       # ~/online_params at most this often (the newest; a freeze at once)
COV_FLOOR_M = 1e-6          # added to each position standard deviation's square [m]
ORIENTATION_VARIANCE = 1e6  # rad^2: orientation not estimated
STOPPED_S = 1.0             # no tracker sample for this long: open loop
HEALTH_LEVELS = {'OK': ros_diagnostics.OK, 'WARN': ros_diagnostics.WARN,
                 'ERROR': ros_diagnostics.ERROR}


def _seconds(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def _point(pose):
    p = pose.position
    return (p.x, p.y, p.z)


def _pose_at(xyz):
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in xyz)
    return pose


def covariance_6x6(position_cov):
    """Return the 36 row-major values: the 3x3 position block and unknown orientation."""
    cov = np.zeros((6, 6))
    cov[:3, :3] = np.asarray(position_cov, dtype=float) + np.eye(3) * COV_FLOOR_M ** 2
    cov[3:, 3:] = np.eye(3) * ORIENTATION_VARIANCE
    return [float(v) for v in cov.ravel()]


class OnlineLoop:
    """The tracker subscriptions, the estimator thread, its outputs, services and statuses."""

    def __init__(self, node, publisher, params, settings, guard, log):
        """
        Create the interfaces on ``node`` and start the estimator thread.

        ``publisher``: the ShapePublisher whose ``params`` the estimates replace;
        ``guard``: the CallbackGuard; ``log``: the throttled log.
        """
        self._node, self._guard, self._log = node, guard, log
        self._publisher = publisher
        self.settings = settings
        self._lock = threading.Lock()           # the estimator: its thread vs the services
        self._feed_lock = threading.Lock()      # the tension history: both threads
        self._queue = deque()
        self._stop = False
        self._generation = 0
        self.counts = {'superseded': 0, 'stopped': 0, 'frozen': 0}
        self._latest = None                     # (stamp msg, tensions, directions)
        self._markers = None                    # (stamp, frame ok, positions)
        self._last_sample = None                # monotonic time of the last tracker sample
        self._stopped = False
        self._last_step = None
        self._said_frozen = False
        self._status_due = 0.0                  # monotonic time ~/online_params may go again
        self._status_pending = None             # the newest step not yet in ~/online_params
        self.feed = None
        self.served = params
        self._build(params, settings)
        wrap = guard.wrap
        sensor = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                            reliability=ReliabilityPolicy.BEST_EFFORT)
        # Resolved by the node (its remappings), used as they are by the tracker node.
        topics = [node.resolve_topic_name(name) for name in (TRACKER, MARKERS)]
        self._tracker = Node(f'{node.get_name()}_tracker', namespace=node.get_namespace(),
                             context=node.context, use_global_arguments=False,
                             start_parameter_services=False, enable_rosout=False)
        self._subs = [
            self._tracker.create_subscription(PoseStamped, topics[0], wrap(
                'the tracker callback', self._on_tip), sensor),
            self._tracker.create_subscription(PoseArray, topics[1], wrap(
                'the markers callback', self._on_markers), sensor)]
        self._executor = TrackerExecutor(context=node.context)
        self._executor.add_node(self._tracker)
        self._residual_pub = node.create_publisher(PoseArray, '~/residual', 10)
        self._params_pub = node.create_publisher(DiagnosticStatus, '~/online_params', 10)
        self._cov_pub = node.create_publisher(PoseWithCovarianceStamped, 'tip_pose_cov', 10)
        self._services = [
            node.create_service(Trigger, '~/save_params',
                                wrap('the save_params service', self._save,
                                     lambda err, req, resp: self._failed(resp, err))),
            node.create_service(Trigger, '~/reset_online',
                                wrap('the reset_online service', self._reset,
                                     lambda err, req, resp: self._failed(resp, err)))]
        self._thread = threading.Thread(target=self._run, name='softarm online', daemon=True)
        self._thread.start()

    # --- configuration --------------------------------------------------------------------

    def _build(self, params, settings):
        """Build the feed (the estimator) for ``params`` and ``settings``; keep the history."""
        old = self.feed
        feed = LiveFeed(params, tuple(settings.online_parameters),
                        sigma_m=settings.online_tracker_noise,
                        freeze_after_s=settings.online_freeze_after_s,
                        max_age_s=settings.online_max_age_s)
        with self._lock, self._feed_lock:
            if old is not None:     # the tension history and the counts go on
                feed._stamps, feed._values, feed._directions = \
                    old._stamps, old._values, old._directions
                feed.rejected, feed.counts = old.rejected, old.counts
            self.feed = feed
            self._generation += 1
            self._queue.clear()
        self.served = params
        self._last_step = None
        self._said_frozen = False
        self._status_pending = None

    def retune(self, params, settings):
        """Take new parameter values: a new model or online setup starts the estimator anew."""
        old = self.settings
        self.settings = settings
        keys = ('online_parameters', 'online_tracker_noise', 'online_freeze_after_s',
                'online_max_age_s')
        if params != self.feed.estimator.base or \
                any(getattr(old, k) != getattr(settings, k) for k in keys):
            self._build(params, settings)
            return True
        return False

    # --- inputs (the executor thread) -----------------------------------------------------

    def tension(self, stamp, tensions, directions):
        """Keep one accepted tension input (the tension callback: no estimator work)."""
        self._latest = (stamp, tensions, directions)
        with self._feed_lock:
            aligned = self.feed.tension(_seconds(stamp), tensions, directions)
        if aligned:                 # samples that waited for these tensions
            self._offer(aligned)
            self._executor.wake()   # the estimator thread works them off now

    def _on_markers(self, msg):
        frame = msg.header.frame_id.lstrip('/')
        self._markers = (_seconds(msg.header.stamp), frame in (self.settings.frame_id, ''),
                         np.array([_point(p) for p in msg.poses], dtype=float).reshape(-1, 3))

    def _on_tip(self, msg):
        self._last_sample = time.monotonic()
        if self._stopped:
            self._stopped = False
            self._node.get_logger().info('tracker samples again: closed loop')
        stamp = _seconds(msg.header.stamp)
        frame_ok = msg.header.frame_id.lstrip('/') in (self.settings.frame_id, '')
        markers = None
        if self._markers is not None and self._markers[0] == stamp:
            _, markers_ok, markers = self._markers
            frame_ok = frame_ok and markers_ok
        with self._feed_lock:
            feed = self.feed
            before = feed.rejected['marker_count']
            aligned = feed.sample(stamp, _point(msg.pose), markers, frame_ok)
        self._offer(aligned)
        if feed.rejected['marker_count'] != before:
            self._log('warning', 'marker_count', feed.problem)

    def _offer(self, aligned):
        if not aligned:
            return
        with self._lock:
            for item in aligned:
                if len(self._queue) >= QUEUE_MAX:
                    self._queue.popleft()
                    self.counts['superseded'] += 1
                self._queue.append((self._generation, item))

    # --- the estimator thread -------------------------------------------------------------

    def _run(self):
        next_cov = 0.0
        while not self._stop:
            try:        # a tracker callback, a wake() for a waiting sample, or the timeout
                self._executor.spin_once(timeout_sec=1.0 / COV_RATE_HZ)
            except Exception as err:        # noqa: B902 -- shut down, or counted
                if self._stop or not self._node.context.ok():
                    return
                self._guard.record('the tracker executor', err)
            with self._lock:        # the newest estimates, once they are due
                self._publish_status()
            while not self._stop:
                with self._lock:
                    item = self._queue.popleft() if self._queue else None
                cov_due = time.monotonic() >= next_cov
                if item is None and not cov_due:
                    break
                try:
                    result = self._work(item, cov_due)
                    if result is not None:
                        if result[3] is not None:
                            next_cov = time.monotonic() + 1.0 / COV_RATE_HZ
                        self._deliver(*result)
                except Exception as err:    # noqa: B902 -- counted, the thread goes on
                    if self._stop:
                        return              # the node is being destroyed
                    self._guard.record('the online estimator', err)
                if item is None:
                    break

    def _work(self, item, cov_due):
        """Step the estimator on ``item`` (None: none waiting); return the result to post."""
        step = markers = cov_msg = None
        latest = self._latest
        heard = cov_due and latest is not None and self._cov_pub.get_subscription_count() > 0
        with self._lock:
            feed, generation = self.feed, self._generation
            if item is not None and item[0] == generation:
                aligned = item[1]
                if aligned.markers is not None:
                    markers = self._marker_residual(feed, aligned)
                step = feed.step(aligned)
            params = feed.params
            if heard:
                # The served params' tip: the load cells' noise (to second order) and the
                # estimates' covariance with the random walk since their last update.
                stamp, tensions, directions = latest
                position = feed.estimator.tip_covariance(
                    tensions, directions, _seconds(stamp), self.settings.online_tension_noise)
                if np.all(np.isfinite(position)):
                    cov_msg = (stamp, tensions, directions, position)
        if step is None and cov_msg is None:
            return None
        return generation, step, markers, cov_msg, params

    def _marker_residual(self, feed, aligned):
        spec = feed.estimator._markers_spec(aligned.markers)
        _, points, _ = observe(feed.params, np.maximum(aligned.tensions, 0.0),
                               aligned.directions, spec)
        return None if points is None else aligned.markers - points

    # --- results (the estimator thread) ---------------------------------------------------

    def _deliver(self, generation, step, markers, cov, params):
        with self._lock:                # a reset or rebuild meanwhile: the result is stale
            if generation != self._generation:
                return
            if step is not None:
                self._on_step(step, markers, params)
        if cov is not None:
            self._publish_cov(*cov)

    def _on_step(self, step, markers, params):
        self._last_step = step
        frame = self.settings.frame_id
        if self.feed.names and params is not self.served:
            self.served = params
            self._publisher.params = params     # one reference: the next solve uses it
        msg = PoseArray()
        msg.header = ros_convert.header(ros_convert.stamp_from_ns(int(round(step.stamp * 1e9))),
                                        frame)
        msg.poses = [_pose_at(step.residual)] + \
            ([] if markers is None else [_pose_at(m) for m in markers])
        self._residual_pub.publish(msg)
        if self.feed.names:
            frozen = step.frozen or any(step.at_bound)
            self._status_pending = step
            if frozen != self._said_frozen:     # a freeze goes out at once
                self._status_due = 0.0
            self._publish_status()
        if step.frozen or any(step.at_bound):
            if not self._said_frozen:
                self._said_frozen = True
                self.counts['frozen'] += 1
                self._node.get_logger().warning(
                    f'online estimates frozen: {self._frozen_reason(step)}; the node keeps '
                    f'serving with them')

    def _publish_status(self):
        """Publish the newest step's ``~/online_params`` if one waits and it is due."""
        step = self._status_pending
        if step is None or time.monotonic() < self._status_due:
            return
        self._status_pending = None
        self._status_due = time.monotonic() + 1.0 / PARAMS_RATE_HZ
        self._params_pub.publish(self._params_status(step))

    def _frozen_reason(self, step):
        estimator = self.feed.estimator
        if estimator.frozen_reason:
            return estimator.frozen_reason
        bound = [n for n, b in zip(self.feed.names, step.at_bound) if b]
        return f'{", ".join(bound)} reached a bound' if bound else ''

    def _params_status(self, step):
        values = []
        for name, value, sigma in zip(self.feed.names, step.estimate, step.sigma):
            values += [KeyValue(key=name, value=fmt(float(value))),
                       KeyValue(key=f'{name}.sigma', value=fmt(float(sigma)))]
        frozen = bool(step.frozen or any(step.at_bound))
        values.append(KeyValue(key='frozen', value=str(frozen).lower()))
        if frozen:
            values.append(KeyValue(key='frozen_reason', value=self._frozen_reason(step)))
        level = ros_diagnostics.WARN if frozen else HEALTH_LEVELS[step.health.level]
        return DiagnosticStatus(level=bytes([level]), name=f'{self._node.get_name()}: online',
                                message='frozen' if frozen else step.health.level,
                                hardware_id=self._node.get_fully_qualified_name(),
                                values=values)

    def _publish_cov(self, stamp, tensions, directions, position):
        result = self._publisher.previous
        msg = PoseWithCovarianceStamped()
        msg.header = ros_convert.header(stamp, self.settings.frame_id)
        if result is not None:
            msg.pose.pose = ros_convert.tip_pose_from_result(result, stamp, 'x').pose
        msg.pose.covariance = covariance_6x6(position)
        self._cov_pub.publish(msg)

    # --- services -------------------------------------------------------------------------

    def _save(self, request, response):
        path = os.path.abspath(self.settings.online_save_path)
        with self._lock:
            params, estimates = self.feed.params, self.feed.estimator.estimates() \
                if self.feed.names else {}
        header = ''.join(f'# online estimate {k}: {v!r}\n' for k, v in estimates.items())
        try:
            save_params(params, path, header=header)
        except OSError as err:
            response.success, response.message = False, f'cannot write {path}: {err}'
            return response
        response.success, response.message = True, path
        self._node.get_logger().info(f'online params saved to {path}')
        return response

    def _reset(self, request, response):
        with self._lock:
            self.feed.reset()
            self._generation += 1
            self._queue.clear()
            params = self.feed.params
        self.served = params
        self._publisher.params = params
        self._last_step = None
        self._said_frozen = False
        self._status_pending = None
        response.success = True
        response.message = 'online estimator reset to the prior' if self.feed.names else \
            'online estimation is off (online.parameters empty); health reset'
        return response

    def _failed(self, response, err):
        response.success, response.message = False, f'{type(err).__name__}: {err}'
        return response

    # --- diagnostics ----------------------------------------------------------------------

    def statuses(self):
        """Return the diagnostics.Status of the model health, online and tracker sections."""
        S = ros_diagnostics.Status
        step, feed = self._last_step, self.feed
        floor = float(np.linalg.norm(feed.estimator.sigma_m))
        since = None if self._last_sample is None else time.monotonic() - self._last_sample
        health = {'tracker stopped (count)': self.counts['stopped'],
                  'noise floor [mm]': floor * 1e3}
        if since is None:
            model = S(ros_diagnostics.OK, 'model health', 'no tracker', health)
        elif since > STOPPED_S:
            if not self._stopped:
                self._stopped = True
                self.counts['stopped'] += 1
                health['tracker stopped (count)'] = self.counts['stopped']
                self._node.get_logger().warning('tracker stopped: open loop with the last '
                                                'estimates')
            health['since last tracker sample [s]'] = since
            model = S(ros_diagnostics.WARN, 'model health',
                      'tracker stopped: open loop with the last estimates', health)
        elif step is None:
            model = S(ros_diagnostics.OK, 'model health', 'tracker seen, no sample aligned yet',
                      health)
        else:
            h = step.health
            health.update({'level': h.level, 'ratio to floor': h.ratio, 'held [s]': h.held_s,
                           'window samples': h.samples,
                           'last residual [mm]': float(np.linalg.norm(step.residual)) * 1e3})
            model = S(HEALTH_LEVELS[h.level], 'model health',
                      f'{h.level}: residual {h.ratio:.2f}x the noise floor for {h.held_s:.1f} s',
                      health)
        values = {'parameters': list(feed.names)}
        if not feed.names:
            online = S(ros_diagnostics.OK, 'online', 'off (online.parameters empty)', values)
        else:
            estimator = feed.estimator
            for name, value, sigma in zip(feed.names, estimator.x,
                                          np.sqrt(np.diag(estimator.P))):
                values[name] = float(value)
                values[f'{name}.sigma'] = float(sigma)
            values.update({f'samples {k}': n for k, n in estimator.counts.items()})
            frozen = estimator.frozen or bool(np.any(estimator.at_bound))
            values['frozen'] = frozen
            if frozen:
                reason = estimator.frozen_reason or ', '.join(
                    f'{n} reached a bound' for n, b in zip(feed.names, estimator.at_bound) if b)
                values['frozen_reason'] = reason
                online = S(ros_diagnostics.WARN, 'online', f'frozen: {reason}; serving the '
                                                           f'frozen estimates', values)
            else:
                online = S(ros_diagnostics.OK, 'online', ', '.join(
                    f'{n} {v:.6g}' for n, v in zip(feed.names, estimator.x)), values)
        counts = {**feed.counts, 'superseded (estimator busy)': self.counts['superseded']}
        counts.update({f'rejected {k}': n for k, n in feed.rejected.items()})
        if feed.problem and feed.rejected['marker_count']:
            counts['marker problem'] = feed.problem
            tracker = S(ros_diagnostics.WARN, 'tracker', feed.problem, counts)
        elif since is None:
            tracker = S(ros_diagnostics.OK, 'tracker', 'no tracker sample yet', counts)
        else:
            rejected = sum(feed.rejected.values())
            tracker = S(ros_diagnostics.OK, 'tracker', f'{feed.counts["aligned"]} samples '
                                                       f'aligned, {rejected} rejected', counts)
        return [model, online, tracker]

    def close(self):
        """Stop the estimator thread and destroy the tracker node."""
        self._stop = True
        try:
            self._executor.wake()
        except Exception:                   # noqa: B902 -- the context is already shut down
            pass
        self._thread.join(timeout=2.0)
        if not self._thread.is_alive():
            self._executor.shutdown(timeout_sec=0.0)
            self._tracker.destroy_node()
