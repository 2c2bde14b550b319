"""
The node's solve-and-publish step: one accepted input in, shape / tip_pose / markers out.

``ShapePublisher`` infers each tendon's direction of motion (``DirectionTracker``), solves
warm-started from the previous answer, and publishes the answer as serialized CDR
(``ros_convert.*_from_result(..., serialized=True)``). It counts solves, failures and
outputs, and times them for diagnostics. ``tip_pose`` is published for every solve;
``shape``, ``shape_markers`` and ``tip_jacobian`` only while something subscribes to them
(a volatile output nobody hears costs nothing), and the markers at most at
``markers.max_rate``.
"""
import math
import time

import numpy as np
from softarm_model.model import solve, Status
from softarm_model.model.directions import DirectionTracker
from softarm_model.ros import convert as ros_convert
from softarm_model.ros.diagnostics import Window


class Outputs:
    """The node's output publishers, and whether each has a listener right now."""

    def __init__(self, tip, shape, markers, always=False, frames=None):
        """
        Keep the rclpy publishers; ``always``: publish even unheard (transient-local).

        ``frames``: the ``tf.TipFrames`` of /tf (None: no /tf).
        """
        self.tip, self.shape, self.markers = tip, shape, markers
        self.always = always
        self.frames = frames

    def heard(self, publisher):
        """Return True if a message on ``publisher`` would reach someone."""
        return self.always or publisher.get_subscription_count() > 0


class ShapePublisher:
    """Solve each accepted input and publish the answer; count and time it."""

    def __init__(self, params, settings, outputs, log, goals=None):
        """Publish to ``outputs``, log with ``log(level, key, text)``, feed ``goals``."""
        self.params = params
        self.settings = settings
        self.outputs = outputs
        self.goals = goals
        self._log = log
        self.tracker = DirectionTracker(params.direction_threshold, len(params.arm_tendons))
        self.previous = None            # last OK SolveResult (warm start)
        self.counts = dict.fromkeys(('solved', 'failed', 'published', 'superseded', 'inactive',
                                     'out_of_range'), 0)
        self.window = {'solve': Window(), 'output': Window()}
        self.window_failures = {}
        self.window_out_of_range = 0
        self.last_result = None         # (status, iterations, residual, tensions, directions)
        self._last_markers = -math.inf

    def retune(self, params, settings):
        """Take new live values; a new model drops the warm start."""
        self.settings = settings
        if params != self.params:
            self.params = params
            self.tracker.threshold = params.direction_threshold
            self.previous = None

    def new_period(self):
        """Start a diagnostics period."""
        self.window_failures = {}
        self.window_out_of_range = 0
        for window in self.window.values():
            window.reset()

    def directions(self, tensions):
        """Feed the direction tracker; return each tendon's direction (+1 pull, -1 release)."""
        return self.tracker.update(tensions)

    def solve_and_publish(self, tensions, directions, stamp):
        """Solve for ``tensions`` and publish the answer stamped ``stamp``; True if done."""
        params, settings = self.params, self.settings
        start = time.perf_counter()
        try:
            result = solve(params, tensions, directions=directions, initial=self.previous)
        except ValueError as err:       # validated input should never get here
            self._failed(f'error: {err}', 'error', tensions)
            return False
        solved = time.perf_counter()
        self.window['solve'].add(solved - start)
        self.counts['solved'] += 1
        status = int(result.status)
        self.last_result = (status, int(result.iterations), float(result.residual), tensions,
                            directions)
        if status != Status.OK:
            self.previous = None
            self._failed(result.message, Status(status).name.lower(), tensions)
            return False
        self.previous = result
        if bool(result.out_of_range):
            self.counts['out_of_range'] += 1
            self.window_out_of_range += 1
        out, frame = self.outputs, settings.frame_id
        out.tip.publish(ros_convert.tip_pose_from_result(result, stamp, frame, serialized=True))
        if out.frames is not None and settings.tf_enabled:
            out.frames.publish(result, stamp, frame)
        if out.heard(out.shape):
            out.shape.publish(ros_convert.path_from_result(
                result, stamp, frame, settings.path_points, serialized=True))
        if settings.markers_enabled and self._markers_due(settings.markers_max_rate) and \
                out.heard(out.markers):
            out.markers.publish(ros_convert.markers_from_result(
                result, params.tendon_offset, stamp, frame, settings.path_points,
                settings.markers_line_width, serialized=True, tendons=params.arm_tendons))
        if self.goals is not None:
            self.goals.on_shape(params, result, tensions, directions, settings.tendon_names)
        self.counts['published'] += 1
        self.window['output'].add(time.perf_counter() - solved)
        return True

    def unsolvable(self, params):
        """
        Return why ``params`` would answer nothing ('' if they can serve).

        New model values are tried on the last input (or the warm-up's) before they apply:
        values under which it does not solve, where the current ones do, are refused.
        """
        if params == self.params:
            return ''
        tensions = self._probe_tensions()
        directions = np.ones(len(tensions))
        new = solve(params, tensions, directions=directions)
        if new.ok or not solve(self.params, tensions, directions=directions).ok:
            return ''
        return (f'refused: with these values the input {np.asarray(tensions).tolist()} N does '
                f'not solve ({Status(int(new.status)).name.lower()}), as it does now; the '
                f'current values stay')

    def _probe_tensions(self):
        if self.last_result is not None:
            return np.asarray(self.last_result[3], dtype=float)
        tensions = np.zeros(len(self.params.arm_tendons))
        tensions[0] = 1.0
        return tensions

    def warm_up(self):
        """Compile the solver (numba, cached on disk) and the output path before input."""
        params = self.params
        result = solve(params, self._probe_tensions())
        if result.ok:
            ros_convert.tip_pose_from_result(result, 0, 'warm_up', serialized=True)
            ros_convert.path_from_result(result, 0, 'warm_up', serialized=True)
            ros_convert.markers_from_result(result, params.tendon_offset, 0, 'warm_up',
                                            serialized=True, tendons=params.arm_tendons)

    def _markers_due(self, max_rate):
        now = time.monotonic()
        if max_rate > 0 and now - self._last_markers < 1.0 / max_rate:
            return False
        self._last_markers = now
        return True

    def _failed(self, message, kind, tensions):
        self.counts['failed'] += 1
        self.window_failures[kind] = self.window_failures.get(kind, 0) + 1
        self._log('error', 'solve_failed',
                  f'solve failed for tensions {np.asarray(tensions).tolist()} N: {message}; '
                  f'nothing published for this input')
