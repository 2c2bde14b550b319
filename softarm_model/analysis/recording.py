"""
A recording as plain arrays, and the one prediction path from it (no ROS, no files).

Bag readers produce a ``Recording``; replay, discovery, calibration and the simulator all
predict through ``predict`` so that every tool applies the model and its effects the same
way.
"""
from dataclasses import dataclass, field

import numpy as np

from softarm_model.model import solve
from softarm_model.model.directions import infer_directions


@dataclass(frozen=True)
class Recording:
    """
    Time series of one experiment, stamps in seconds (header stamps), sorted.

    ``tip`` is the tracker sensor position (x, y, z) in softarm_base and ``tip_phi`` its
    orientation angle about z. ``markers`` (optional) holds positions along the arm.
    """

    tension_stamps: np.ndarray          # (m,)
    tensions: np.ndarray                # (m, 2) measured at the base [N]
    tracker_stamps: np.ndarray          # (n,)
    tip: np.ndarray                     # (n, 3) [m]
    tip_phi: np.ndarray                 # (n,) [rad]
    marker_stamps: np.ndarray = None    # (k,)
    markers: np.ndarray = None          # (k, n_markers, 3) [m]
    synthetic: bool = False
    description: str = ''
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        """Check shapes and ordering (readers sort; this guards the arrays' contract)."""
        if self.tensions.shape != (self.tension_stamps.size, 2):
            raise ValueError('tensions must have shape (len(tension_stamps), 2)')
        if self.tip.shape != (self.tracker_stamps.size, 3) or \
                self.tip_phi.shape != self.tracker_stamps.shape:
            raise ValueError('tip must be (n, 3) and tip_phi (n,) for n tracker stamps')
        for name in ('tension_stamps', 'tracker_stamps'):
            stamps = getattr(self, name)
            if stamps.size > 1 and np.any(np.diff(stamps) < 0):
                raise ValueError(f'{name} must be sorted')

    def subset(self, mask):
        """Return the recording restricted to the tracker samples where ``mask`` is True."""
        return Recording(self.tension_stamps, self.tensions, self.tracker_stamps[mask],
                         self.tip[mask], self.tip_phi[mask], self.marker_stamps, self.markers,
                         self.synthetic, self.description, self.metadata)


def tensions_at(recording, stamps):
    """Tensions linearly interpolated at ``stamps``; also the mask of stamps inside coverage."""
    ts = recording.tension_stamps
    inside = (stamps >= ts[0]) & (stamps <= ts[-1]) if ts.size else np.zeros(stamps.shape, bool)
    out = np.empty((stamps.size, 2))
    for j in range(2):
        out[:, j] = np.interp(stamps, ts, recording.tensions[:, j]) if ts.size else np.nan
    return out, inside


def directions_at(recording, stamps, threshold):
    """Tendon directions in force at ``stamps``: those of the last tension sample before."""
    series = infer_directions(recording.tensions, threshold)
    index = np.clip(np.searchsorted(recording.tension_stamps, stamps, side='right') - 1,
                    0, max(series.shape[0] - 1, 0))
    return series[index]


@dataclass(frozen=True)
class Prediction:
    """Model output at tracker stamps: ``sensor`` (n, 3), ``phi`` (n,), the solve result."""

    sensor: np.ndarray
    phi: np.ndarray
    valid: np.ndarray       # inside tension coverage and solver OK
    covered: np.ndarray     # inside tension coverage
    tensions: np.ndarray    # measured tensions used (n, 2)
    directions: np.ndarray  # (n, 2)
    result: object          # SolveResult of the covered samples


def predict(params, recording, stamps=None, initial=None):
    """
    Predict the tracker sensor pose at ``stamps`` (default: the tracker stamps).

    Applies every effect in ``params``: the clock offset here (a pose stamped t shows the arm
    at tension stamp t - time_offset), the others inside ``solve``.
    """
    stamps = recording.tracker_stamps if stamps is None else np.asarray(stamps, dtype=float)
    arm_stamps = stamps - params.time_offset
    tensions, covered = tensions_at(recording, arm_stamps)
    # A slack tendon reads noise around zero; the arm never sees a push (cf. solve's bias).
    tensions = np.maximum(tensions, 0.0)
    directions = directions_at(recording, arm_stamps, params.direction_threshold)
    sensor = np.full((stamps.size, 3), np.nan)
    phi = np.full(stamps.size, np.nan)
    valid = np.zeros(stamps.size, bool)
    result = None
    if np.any(covered):
        result = solve(params, tensions[covered], directions=directions[covered],
                       initial=initial)
        sensor[covered, :2] = result.sensor
        sensor[covered, 2] = 0.0
        phi[covered] = result.phi[:, -1]
        valid[covered] = result.ok
        sensor[~valid] = np.nan
        phi[~valid] = np.nan
    return Prediction(sensor, phi, valid, covered, tensions, directions, result)
