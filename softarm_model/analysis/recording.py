"""
A recording as plain arrays, and the one prediction path from it (no ROS, no files).

Bag readers produce a ``Recording``; replay, discovery, calibration and the simulator all
predict through ``predict`` so that every tool applies the model and its effects the same
way.
"""
import dataclasses
from dataclasses import dataclass, field

import numpy as np

from softarm_model.model import effects, solve
from softarm_model.model.directions import infer_directions
from softarm_model.model.effects import arm_params, registration

PLATEAU_S = 0.2     # shortest plateau: a tension held flat within its noise band [s]
BAND_FLOOR_N = 0.03  # the narrowest noise band of a plateau [N]
TURN_SMOOTH_S = 0.3  # turning points are the peaks of tensions smoothed over this [s]


@dataclass(frozen=True)
class Recording:
    """
    Time series of one experiment, stamps in seconds (header stamps), sorted.

    ``tip`` is the tracker sensor position (x, y, z) in softarm_base and ``tip_phi`` its
    orientation angle about z; ``tip_quaternion`` (optional, (n, 4) x y z w) its full 3-D
    orientation. ``markers`` (optional) holds positions along the arm.
    """

    tension_stamps: np.ndarray          # (m,)
    tensions: np.ndarray                # (m, tendons) measured at the base [N]
    tracker_stamps: np.ndarray          # (n,)
    tip: np.ndarray                     # (n, 3) [m]
    tip_phi: np.ndarray                 # (n,) [rad]
    marker_stamps: np.ndarray = None    # (k,)
    markers: np.ndarray = None          # (k, n_markers, 3) [m]
    synthetic: bool = False
    description: str = ''
    metadata: dict = field(default_factory=dict)
    tip_quaternion: np.ndarray = None   # (n, 4) x y z w, 3-D trackers

    def __post_init__(self):
        """Check shapes and ordering (readers sort; this guards the arrays' contract)."""
        if self.tensions.ndim != 2 or self.tensions.shape[0] != self.tension_stamps.size or \
                not self.tensions.shape[1]:
            raise ValueError('tensions must have shape (len(tension_stamps), tendons)')
        if self.tip.shape != (self.tracker_stamps.size, 3) or \
                self.tip_phi.shape != self.tracker_stamps.shape:
            raise ValueError('tip must be (n, 3) and tip_phi (n,) for n tracker stamps')
        for name in ('tension_stamps', 'tracker_stamps'):
            stamps = getattr(self, name)
            if stamps.size > 1 and np.any(np.diff(stamps) < 0):
                raise ValueError(f'{name} must be sorted')

    @property
    def start(self):
        """Return the first stamp of the tension or tracker stream (0 when both are empty)."""
        firsts = [s[0] for s in (self.tension_stamps, self.tracker_stamps) if s.size]
        return min(firsts) if firsts else 0.0

    def subset(self, mask):
        """Return the recording restricted to the tracker samples where ``mask`` is True."""
        return Recording(self.tension_stamps, self.tensions, self.tracker_stamps[mask],
                         self.tip[mask], self.tip_phi[mask], self.marker_stamps, self.markers,
                         self.synthetic, self.description, self.metadata,
                         None if self.tip_quaternion is None else self.tip_quaternion[mask])


def tensions_at(recording, stamps, series=None):
    """
    Tensions linearly interpolated at ``stamps``; also the mask of stamps inside coverage.

    ``series``: a tension series at the recording's tension stamps to interpolate instead
    of the measured one (the lagged tensions of ``effects.arm_history``).
    """
    ts = recording.tension_stamps
    series = recording.tensions if series is None else series
    inside = (stamps >= ts[0]) & (stamps <= ts[-1]) if ts.size else np.zeros(stamps.shape, bool)
    out = np.empty((stamps.size, series.shape[1]))
    for j in range(series.shape[1]):
        out[:, j] = np.interp(stamps, ts, series[:, j]) if ts.size else np.nan
    return out, inside


def turning_directions(tensions, threshold, plateau=50, band=None, smooth=1):
    """
    Directions (n, tendons) that flip at the turning points, not ``threshold`` later.

    Offline, a reversal confirmed by ``infer_directions`` (the tension moved back by more
    than ``threshold``, so noise does not flip it) is dated back to the extreme it turned
    at: the physical arm's friction (eq. 1) follows the direction of motion, which changed
    there. The extreme is the peak of the tension smoothed over ``smooth`` samples (a
    centred mean, which does not move a peak); if its running median stays within ``band``
    of its extreme (default: 6x the sample noise, at least ``BAND_FLOOR_N``) for
    ``plateau`` samples or more, it was
    held there and turned at the end of the plateau. The node, causal, cannot look ahead
    and flips at the confirmation.
    """
    tensions = np.asarray(tensions, dtype=float)
    out = infer_directions(tensions, threshold)
    n = tensions.shape[0]
    for j in range(out.shape[1]):
        x = tensions[:, j]
        # Sample noise from second differences (motion does not inflate them).
        noise = 1.4826 * np.median(np.abs(np.diff(x, 2))) / np.sqrt(6) if n > 3 else 0.0
        smoothed = level = x
        if smooth > 1 and n > smooth:
            half = smooth // 2
            padded = np.pad(x, half, mode='edge')
            smoothed = np.convolve(padded, np.ones(2 * half + 1) / (2 * half + 1), 'valid')
            # A running median keeps a plateau's corners and ignores single noisy samples.
            level = np.median(np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1),
                              axis=1)
        tol = band if band is not None else max(6.0 * noise, BAND_FLOOR_N)
        flips = np.flatnonzero(np.diff(out[:, j])) + 1
        previous = 0
        for i in flips:
            # Pulling turned to releasing at a maximum, releasing to pulling at a minimum.
            sign = -1.0 if out[i, j] < 0 else 1.0
            segment = -sign * level[previous:i]
            near = segment >= segment.max() - tol
            last = int(np.flatnonzero(near)[-1])
            first = last
            while first > 0 and near[first - 1]:
                first -= 1
            if (tol == 0 and last > first) or \
                    _flat(smoothed[previous + first:previous + last + 1], plateau, tol):
                turn = last
            else:
                turn = int(np.argmax(-sign * smoothed[previous:i]))
            out[previous + turn + 1:i, j] = out[i, j]
            previous = i
    return out


_TURNING = {}


def _flat(run, shortest, band):
    """
    Tell a plateau from a smooth extreme, both within ``band`` of the extreme over ``run``.

    A smooth extreme is parabolic: its first and last quarters sit about 0.5 ``band``
    below the run's median; a held tension's quarters sit at its median.
    """
    n = run.size
    if n < max(shortest, 8):
        return False
    quarter = n // 4
    middle = np.median(run)
    return bool(abs(np.median(run[:quarter]) - middle) < band / 3 and
                abs(np.median(run[-quarter:]) - middle) < band / 3)


def directions_at(recording, stamps, threshold, lag_free=False):
    """
    Tendon directions in force at ``stamps``: those of the last tension sample before.

    ``lag_free`` dates each reversal back to its turning point (``turning_directions``).
    """
    if lag_free:
        # Analyses predict one recording many times: keep the last series (same arrays).
        key = (recording.tensions, recording.tension_stamps, float(threshold))
        cached = _TURNING.get('key')
        if cached is not None and cached[0] is key[0] and cached[1] is key[1] and \
                cached[2] == key[2]:
            series = _TURNING['series']
        else:
            ts = recording.tension_stamps
            dt = float(np.median(np.diff(ts))) if ts.size > 1 else 1.0
            series = turning_directions(recording.tensions, threshold,
                                        plateau=max(3, int(round(PLATEAU_S / dt))),
                                        smooth=max(1, int(round(TURN_SMOOTH_S / dt))))
            _TURNING.update(key=key, series=series)
    else:
        series = infer_directions(recording.tensions, threshold)
    index = np.clip(np.searchsorted(recording.tension_stamps, stamps, side='right') - 1,
                    0, max(series.shape[0] - 1, 0))
    return series[index]


def register(params, points):
    """
    Return ``points`` in the tracker frame: planar (..., 2) R(angle) p + (dx, dy), 3-D (..., 3).

    ``tracker_registration`` of ``params`` (model.effects.SensorFrame); identity otherwise.
    """
    points = np.asarray(points, dtype=float)
    return effects.EFFECTS['tracker_registration'].hook(
        registration(params), points, None if points.shape[-1] == 3 else 0.0)[0]


def solve_batch(params, tensions, directions, initial=None):
    """
    ``solve`` a batch; a sample whose warm-started solve fails is solved again cold.

    A warm start from a neighbour can, rarely, land on a non-physical branch where a cold
    start converges; a failure left after the retry is real.
    """
    result = solve(params, tensions, directions=directions, initial=initial)
    if result.status.ndim != 1:
        return result
    for i in np.flatnonzero(~result.ok):
        single = solve(params, tensions[i], directions=directions[i])
        if not single.ok:
            continue
        for f in dataclasses.fields(result):
            mine = getattr(result, f.name)
            if f.name != 'X' and isinstance(mine, np.ndarray) and mine.shape[:1] == \
                    result.status.shape:
                mine[i] = getattr(single, f.name)
    return result


@dataclass(frozen=True)
class Prediction:
    """
    Model output at tracker stamps: ``sensor`` (n, 3), ``phi`` (n,), the solve result.

    ``quaternion`` (n, 4) (w, x, y, z): a 3-D arm's tip orientation as the tracker sees it.
    """

    sensor: np.ndarray
    phi: np.ndarray
    valid: np.ndarray       # inside tension coverage and solver OK
    covered: np.ndarray     # inside tension coverage
    tensions: np.ndarray    # measured tensions used (n, tendons)
    directions: np.ndarray  # (n, tendons)
    result: object          # SolveResult of the covered samples
    quaternion: np.ndarray = None

    def without(self, rows):
        """Return a copy with the poses of ``rows`` (bool mask) invalid and NaN."""
        changed = {'valid': self.valid & ~rows}
        for name in ('sensor', 'phi', 'quaternion'):
            value = getattr(self, name)
            if value is not None:
                value = value.copy()
                value[rows] = np.nan
            changed[name] = value
        return dataclasses.replace(self, **changed)


def predict(params, recording, stamps=None, initial=None, lag_free=False, solved=None):
    """
    Predict the tracker sensor pose at ``stamps`` (default: the tracker stamps).

    Applies every effect in ``params`` through the registry (model.effects): the clock,
    history and sensor hooks and the registered tension hooks here, the field effects inside
    ``solve``. History effects (``viscoelastic_lag``) act on the recording's tension series
    before it is interpolated; ``Prediction.tensions`` and the directions stay the measured
    ones. ``lag_free``: tendon
    directions flip at the turning points (offline analysis), else as the node flips them.
    ``solved``: the solve of these stamps for params equal in ``effects.solve_inputs`` (a
    registration change alone), used instead of solving again.
    """
    stamps = recording.tracker_stamps if stamps is None else np.asarray(stamps, dtype=float)
    count = len(arm_params(params).tendon_names)
    if recording.tensions.shape[1] != count:
        raise ValueError(f'the recording has {recording.tensions.shape[1]} tensions per sample, '
                         f'the params {count} tendons {list(arm_params(params).tendon_names)}')
    arm_stamps = effects.arm_stamps(params, stamps)
    tensions, covered = tensions_at(recording, arm_stamps)
    # A slack tendon reads noise around zero; the arm never sees a push (cf. solve's bias).
    tensions = np.maximum(tensions, 0.0)
    history = effects.arm_history(params, recording.tension_stamps, recording.tensions)
    reaching = tensions if history is recording.tensions else \
        np.maximum(tensions_at(recording, arm_stamps, history)[0], 0.0)
    directions = directions_at(recording, arm_stamps, params.direction_threshold, lag_free)
    sensor = np.full((stamps.size, 3), np.nan)
    phi = np.full(stamps.size, np.nan)
    valid = np.zeros(stamps.size, bool)
    quaternion = None
    result = None
    if np.any(covered):
        result = solved if solved is not None else solve_batch(
            arm_params(params), effects.hooked_tensions(params, reaching[covered]),
            directions[covered], initial)
        if result.spatial:
            # Tip plus sensor_offset along the tip tangent, in 3-D, seen through the sensor
            # effects (tracker_registration); no planar angle.
            quaternion = np.full((stamps.size, 4), np.nan)
            sensor[covered], quaternion[covered] = effects.sensor_pose(
                params, result.sensor, result.quaternion[:, -1])
        else:
            # The tracker sees the sensor through the sensor effects (tracker_registration).
            sensor[covered, :2], phi[covered] = effects.sensor_pose(params, result.sensor,
                                                                    result.phi[:, -1])
            sensor[covered, 2] = 0.0
        valid[covered] = result.ok
        sensor[~valid] = np.nan
        phi[~valid] = np.nan
        if quaternion is not None:
            quaternion[~valid] = np.nan
    return Prediction(sensor, phi, valid, covered, tensions, directions, result, quaternion)
