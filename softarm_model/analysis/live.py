"""
The live feed's rules and alignment (issue 23): one input path for the node and replay.

Plain Python (no ROS). ``LiveFeed`` keeps a bounded history of (stamp, tensions,
directions) from the tension stream and, for each tracker sample (stamp, frame ok?, tip,
optional markers), either rejects it with a reason, counted in ``rejected``:

- ``frame``: the pose is not in the arm base frame;
- ``non_finite``: a coordinate is NaN or infinite;
- ``marker_count``: the markers are not as many as the params' (marker_points: all but the
  last, the tip; planar flange markers: ``marker_arc``); ``marker_problem`` says so in one
  line; the tip is still used, alone;
- ``duplicate``: the same stamp and content as the previous sample;
- ``stale``: older than the oldest tension kept, or more than ``max_age_s`` older than the
  newest tension;
- ``future``: newer than the newest tension by more than ``future_tolerance_s``; a sample
  newer by less waits (at most ``pending_max``) until a tension covers it;
- ``spike``: the estimator's gate (analysis.online: the innovation's Mahalanobis distance
  beyond its chi-square quantile), far from any plausible shape; the estimate is untouched;

or aligns it: the tensions linearly interpolated at the arm's stamp (``effects.arm_stamps``,
as ``analysis.recording.tensions_at``) and the tendon directions in force then (those of the
last tension sample at or before it, ``analysis.recording.directions_at``), and steps the
``OnlineEstimator`` with it (with no tracked parameters a ``ResidualScorer`` that only
scores the residual against the prediction the node serves: health, gate, no update).

``align`` (``tension`` and ``sample``) is cheap and causal: the node calls it in its
callbacks; ``step`` is the estimator's work: the node runs it on its own thread. ``feed``
does both for a whole recording, merged by stamp, as ``softarm replay --online`` does.
"""
from collections import deque
from dataclasses import dataclass

import numpy as np
from softarm_model.analysis.online import DEFAULT_SIGMA_M, ERROR_RATIO, GATE_PROBABILITY, \
    HEALTH_WINDOW_S, LEVELS, observe, online_run, OnlineEstimator, SIGMA_FLOOR_M, WARN_RATIO
from softarm_model.model import effects
from softarm_model.model.directions import DirectionTracker
from softarm_model.model.effects import arm_params

REASONS = ('frame', 'non_finite', 'marker_count', 'duplicate', 'stale', 'future', 'spike')
MAX_AGE_S = 1.0             # a sample more than this older than the newest tension is stale
FUTURE_TOLERANCE_S = 0.5    # a sample this much newer than the newest tension waits
HISTORY_S = 5.0             # tension history kept [s]
HISTORY_MAX = 20000         # ... and at most this many samples (1 kHz for 20 s)
PENDING_MAX = 64            # samples waiting for tensions to cover them


@dataclass(frozen=True)
class Aligned:
    """A tracker sample with the tensions and directions at its arm stamp."""

    stamp: float
    tensions: np.ndarray    # (tendons,) interpolated, as measured (not clipped)
    directions: np.ndarray  # (tendons,)
    tip: np.ndarray         # (3,)
    markers: np.ndarray     # (m, 3) or None


class ResidualScorer(OnlineEstimator):
    """
    The estimator with nothing to track: the residual, its gate and the model health.

    ``step`` predicts with ``params`` (the shape the node serves), scores the residual
    against the noise floor as ``OnlineEstimator`` does and gates it; it never updates.
    Reasons: ``scored``, ``gated``, ``solver_failed``, ``not_finite``.
    """

    def __init__(self, params, *, sigma_m=DEFAULT_SIGMA_M, gate_probability=GATE_PROBABILITY,
                 health_window_s=HEALTH_WINDOW_S, warn_ratio=WARN_RATIO,
                 error_ratio=ERROR_RATIO, marker_arc=None, **_ignored):
        """Score against ``params``; the keywords are the estimator's."""
        from scipy.stats import chi2
        self.scalars, self.names, self.base = (), (), params
        sigma = np.broadcast_to(np.asarray(sigma_m, dtype=float), (3,)).copy()
        if not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
            raise ValueError(f'sigma_m must be finite and >= 0, got {sigma_m!r}')
        self.sigma_m = np.maximum(sigma, SIGMA_FLOOR_M)
        self.prior = self.prior_sigma = self.drift_rate = self.steps = np.zeros(0)
        self.bounds = np.zeros((0, 2))
        self.relinearise_every = 1
        self.gate_probability = float(gate_probability)
        self._chi2, self._gates = chi2, {}
        self.window_s = float(health_window_s)
        self.warn_ratio, self.error_ratio = float(warn_ratio), float(error_ratio)
        self.freeze_after_s = float('inf')
        self.tension_sigma_n = 0.0
        self.marker_arc = None if marker_arc is None else np.asarray(marker_arc, float)
        self.reset()

    def reset(self):
        """Forget the health window and the counts."""
        super().reset()
        self.counts = {'scored': 0, 'gated': 0, 'solver_failed': 0, 'not_finite': 0}

    def step(self, stamp, tensions, directions=None, measured_tip=None, measured_markers=None):
        """Score one sample against the prediction of ``params``; return the ``Step``."""
        stamp = float(stamp)
        tip_m = np.asarray(measured_tip, dtype=float).reshape(3)
        spec = self._markers_spec(measured_markers)
        y = tip_m if measured_markers is None else \
            np.concatenate([tip_m, np.ravel(np.asarray(measured_markers, dtype=float))])
        tip, points, result = observe(self._params, tensions, directions, spec, self._warm)
        if not result.ok:
            return self._skip(stamp, 'solver_failed', np.full(3, np.nan), np.nan)
        self._warm = result
        if not np.all(np.isfinite(y)):
            return self._skip(stamp, 'not_finite', tip, np.nan)
        predicted = tip if points is None else np.concatenate([tip, np.ravel(points)])
        v = y - predicted
        variances = np.tile(self.sigma_m ** 2, y.size // 3)
        d2 = float(np.sum(v * v / variances))
        health = self._health(stamp, float(v @ v) / float(np.sum(variances)), y.size)
        reason = 'gated' if d2 > self._gate(y.size) else 'scored'
        return self._finish(stamp, tip, tip_m - tip, d2, reason, health)


def marker_problem(got, want, defined=()):
    """
    Return the one line of a marker count mismatch ('' if the counts agree).

    ``got`` and ``want``: markers on /tracker/markers; ``defined``: the params' marker_points,
    the last of which is the tip the tracker pose carries (as replay counts them).
    """
    if got == want:
        return ''
    if defined:
        return (f'the tracker sends {got + 1} markers (the tip + {got} on /tracker/markers), '
                f'the params define {len(defined)} ({", ".join(m.name for m in defined)}): '
                f'the markers are not used, the tip pose is')
    return (f'the tracker sends {got} markers, the params have {want} (no marker_points): '
            f'the markers are not used, the tip pose is')


class LiveFeed:
    """The tracker input rules, the alignment with the tensions and the estimator step."""

    def __init__(self, params, names=(), *, sigma_m=DEFAULT_SIGMA_M, max_age_s=MAX_AGE_S,
                 future_tolerance_s=FUTURE_TOLERANCE_S, history_s=HISTORY_S,
                 history_max=HISTORY_MAX, pending_max=PENDING_MAX, marker_arc=None,
                 **estimator_options):
        """
        Track ``names`` of ``params`` (none: only score the residual).

        ``marker_arc``: arc positions of planar flange markers (their count is the one
        expected); params with marker_points expect those. ``estimator_options`` go to
        ``OnlineEstimator`` (freeze_after_s, prior_sigma, drift_rate, ...).
        """
        names = tuple(names)
        kind = OnlineEstimator if names else ResidualScorer
        args = (params, list(names)) if names else (params,)
        self.estimator = kind(*args, sigma_m=sigma_m, marker_arc=marker_arc,
                              **estimator_options)
        self.names = self.estimator.names
        self.max_age_s, self.future_tolerance_s = float(max_age_s), float(future_tolerance_s)
        self.history_s = float(history_s)
        self._tracker = DirectionTracker(params.direction_threshold, len(
            arm_params(params).tendon_names))
        self._stamps = deque(maxlen=int(history_max))
        self._values = deque(maxlen=int(history_max))
        self._directions = deque(maxlen=int(history_max))
        self._pending = deque()
        self.pending_max = int(pending_max)
        arm = arm_params(params)
        self._defined = arm.markers
        # marker_points: the last is the tip (the tracker pose), the others the PoseArray's.
        self.marker_count = len(arm.markers) - 1 if arm.markers else \
            (0 if marker_arc is None else len(marker_arc))
        self._params = params
        self._previous = None       # (stamp, tip bytes, markers bytes) of the last sample
        self.rejected = dict.fromkeys(REASONS, 0)
        self.counts = {'received': 0, 'aligned': 0, 'tensions': 0}
        self.problem = ''           # the latest marker count line

    # --- the tension stream ---------------------------------------------------------------

    def tension(self, stamp, tensions, directions=None):
        """
        Keep one tension sample (``directions``: the caller's, else tracked here).

        Return the waiting samples it covers, aligned (in stamp order).
        """
        stamp = float(stamp)
        values = np.asarray(tensions, dtype=float)
        if directions is None:
            directions = self._tracker.update(values)
        if self._stamps and stamp < self._stamps[-1]:     # a new time line: start again
            self._stamps.clear()
            self._values.clear()
            self._directions.clear()
        self._stamps.append(stamp)
        self._values.append(values)
        self._directions.append(np.asarray(directions, dtype=float))
        self.counts['tensions'] += 1
        while len(self._stamps) > 2 and self._stamps[1] < stamp - self.history_s:
            self._stamps.popleft()
            self._values.popleft()
            self._directions.popleft()
        ready = []
        while self._pending and self._pending[0][0] <= stamp:
            arm_stamp, sample = self._pending.popleft()
            ready.append(self._align(arm_stamp, *sample))
        return [a for a in ready if a is not None]

    # --- the tracker stream ---------------------------------------------------------------

    def arm_stamp(self, stamp):
        """Return the tension stamp the arm is at for tracker stamp ``stamp`` (clock effects)."""
        return float(effects.arm_stamps(self._params, np.array([float(stamp)]))[0])

    def sample(self, stamp, tip, markers=None, frame_ok=True):
        """
        Take one tracker sample; return it aligned ([] if rejected or waiting).

        ``tip`` (3,) and ``markers`` (m, 3) or None, in the arm base frame.
        """
        self.counts['received'] += 1
        stamp = float(stamp)
        tip = np.asarray(tip, dtype=float).reshape(3)
        if not frame_ok:
            return self._reject('frame')
        if markers is not None:
            markers = np.asarray(markers, dtype=float).reshape(-1, 3)
        if not np.all(np.isfinite(tip)) or not np.isfinite(stamp) or \
                (markers is not None and not np.all(np.isfinite(markers))):
            return self._reject('non_finite')
        if markers is not None and markers.shape[0] != self.marker_count:
            self.rejected['marker_count'] += 1
            self.problem = marker_problem(markers.shape[0], self.marker_count, self._defined)
            markers = None
        key = (stamp, tip.tobytes(), None if markers is None else markers.tobytes())
        if self._previous is not None and key == self._previous:
            return self._reject('duplicate')
        self._previous = key
        at = self.arm_stamp(stamp)
        if not self._stamps:
            return self._reject('stale')
        newest = self._stamps[-1]
        if at < self._stamps[0] or newest - at > self.max_age_s:
            return self._reject('stale')
        if at > newest:
            if at - newest > self.future_tolerance_s:
                return self._reject('future')
            if len(self._pending) >= self.pending_max:
                self._pending.popleft()
                self.rejected['future'] += 1
            self._pending.append((at, (stamp, tip, markers)))
            return []
        aligned = self._align(at, stamp, tip, markers)
        return [] if aligned is None else [aligned]

    def flush(self):
        """Count the samples still waiting for tensions as ``future`` (the recording ended)."""
        self.rejected['future'] += len(self._pending)
        self._pending.clear()

    def _reject(self, reason):
        self.rejected[reason] += 1
        return []

    def _align(self, at, stamp, tip, markers):
        stamps, values = self._stamps, self._values
        if not stamps or at < stamps[0]:
            self.rejected['stale'] += 1
            return None
        i = len(stamps) - 1
        while stamps[i] > at:
            i -= 1
        if stamps[i] == at or i == len(stamps) - 1:
            tensions = values[i].copy()
        else:
            xp = [stamps[i], stamps[i + 1]]
            tensions = np.array([np.interp(at, xp, [values[i][j], values[i + 1][j]])
                                 for j in range(values[i].size)])
        self.counts['aligned'] += 1
        return Aligned(stamp, tensions, self._directions[i].copy(), tip, markers)

    # --- the estimator --------------------------------------------------------------------

    def step(self, aligned):
        """Run the estimator on one aligned sample; return its ``Step`` (gated: ``spike``)."""
        step = self.estimator.step(aligned.stamp, np.maximum(aligned.tensions, 0.0),
                                   aligned.directions, aligned.tip, aligned.markers)
        if step.reason == 'gated':
            self.rejected['spike'] += 1
        return step

    def reset(self):
        """Reset the estimator (the prior, health, counts of the estimator)."""
        self.estimator.reset()

    @property
    def params(self):
        """Return the params with the current estimates."""
        return self.estimator.params

    def feed(self, tension_stamps, tensions, tracker_stamps, tip, markers=None):
        """
        Run a recording through the feed, merged by stamp; return the Steps in order.

        A tension and a tracker sample at the same arm stamp: the tension first (it covers
        the sample). What still waits at the end counts as ``future``.
        """
        steps = []
        arm = effects.arm_stamps(self._params, np.asarray(tracker_stamps, dtype=float))
        j, n = 0, len(tension_stamps)
        for i, t in enumerate(tracker_stamps):
            while j < n and tension_stamps[j] <= arm[i]:
                steps += [self.step(a) for a in self.tension(tension_stamps[j], tensions[j])]
                j += 1
            steps += [self.step(a) for a in self.sample(
                t, tip[i], None if markers is None else markers[i])]
        while j < n and self._pending:
            steps += [self.step(a) for a in self.tension(tension_stamps[j], tensions[j])]
            j += 1
        self.flush()
        return steps


def health_line(step, floor_m):
    """Return (level index, message) of a Step's health for diagnostics."""
    health = step.health
    level = LEVELS.index(health.level)
    return level, (f'{health.level}: residual {health.ratio:.2f}x the noise floor '
                   f'({floor_m * 1e3:.3g} mm) for {health.held_s:.1f} s over '
                   f'{health.samples} samples')


def run_from_steps(feed, steps, cpu_s=0.0):
    """Return the ``analysis.online.OnlineRun`` of ``steps`` (``feed.feed``'s answer)."""
    return online_run(feed.estimator, feed.names, steps, cpu_s)


def feed_recording(feed, recording, rows=None, use_markers=True):
    """
    Run ``recording`` through ``feed`` (its tracker samples ``rows``, default all).

    Return the ``OnlineRun``. Markers are used when they share the tracker stamps.
    """
    import time
    from softarm_model.analysis.replay import marker_arc_positions
    rows = np.arange(recording.tracker_stamps.size) if rows is None else np.asarray(rows)
    markers = None
    if use_markers and recording.markers is not None and recording.markers.shape[0] and \
            np.array_equal(recording.marker_stamps, recording.tracker_stamps):
        markers = recording.markers[rows]
        estimator = feed.estimator
        if not arm_params(estimator.base).markers and estimator.marker_arc is None:
            estimator.marker_arc = marker_arc_positions(
                arm_params(estimator.base).length, recording.markers.shape[1],
                recording.metadata.get('marker_arc_positions'))
            feed.marker_count = len(estimator.marker_arc)
    started = time.process_time()
    steps = feed.feed(recording.tension_stamps, recording.tensions,
                      recording.tracker_stamps[rows], recording.tip[rows], markers)
    return run_from_steps(feed, steps, time.process_time() - started)
