"""Static cases of a 3-D recording (its metadata cases or its holds) and their prediction."""
from dataclasses import dataclass

import numpy as np

from softarm_model.analysis import robust
from softarm_model.analysis.holds import find_holds
from softarm_model.analysis.recording import directions_at, tensions_at
from softarm_model.model import solve
from softarm_model.model.effects import arm_params, sensor_pose

TIP = 'tip'                 # the one marker of params without marker_points: the tip tracker


@dataclass(frozen=True)
class Case:
    """One static case: tracker sample indices, tensions and the measured markers."""

    name: str
    index: np.ndarray       # tracker samples of the case
    tensions: np.ndarray    # (tendons,) [N]
    samples: np.ndarray     # (n, markers, 3): the PoseArray markers, then the tip tracker
    mean: np.ndarray        # (markers, 3)
    directions: np.ndarray = None   # (tendons,) of a hold; None: pulling (static cases)
    outliers: int = 0               # tracker samples the robust rule excluded
    session: str = None             # the recording session (metadata case ``session``)


def case_index(recording):
    """Tracker sample indices of each case in the metadata ``cases``: [(name, index)]."""
    t = recording.tracker_stamps - recording.start
    out = []
    for case in recording.metadata.get('cases') or ():
        idx = np.flatnonzero((t >= case['start_s']) & (t <= case['end_s']))
        if idx.size:
            out.append((str(case.get('name', case.get('case'))), idx))
    return out


def case_sessions(recording):
    """Return {case name: session} of the metadata ``cases`` that name their session."""
    return {str(c.get('name', c.get('case'))): str(c['session'])
            for c in recording.metadata.get('cases') or () if c.get('session') is not None}


def sessions_of(cases):
    """Return the sessions of ``cases`` in order of appearance (None: a case without)."""
    return list(dict.fromkeys(c.session for c in cases))


def marker_names(params):
    """Return the names of the fitted points: the params' markers, or the tip tracker."""
    return [m.name for m in arm_params(params).markers] or [TIP]


def from_holds(recording):
    """Return True when the recording lists no static cases: its holds are the cases."""
    return not recording.metadata.get('cases')


def hold_cases(recording, params):
    """Return the static holds of a time-series recording as ``Case`` s (at least 3)."""
    arm = arm_params(params)
    count = _tracked_count(recording, arm, max(len(arm.markers), 1), 'to fit the holds')
    cases = []
    for hold in find_holds(recording):
        idx, samples, outliers = _screened_samples(recording, hold.tracker_index, count)
        if not idx.size:
            continue
        middle = np.array([0.5 * (hold.start + hold.end)]) - params.time_offset
        directions = directions_at(recording, middle, params.direction_threshold,
                                   lag_free=True)[0]
        cases.append(Case(f'hold{len(cases) + 1}', idx, np.maximum(hold.tensions, 0.0),
                          samples, samples.mean(axis=0), directions.astype(float), outliers))
    if len(cases) < 3:
        raise ValueError(f'the recording has {len(cases)} static holds with tracker samples; '
                         f'at least 3 are needed to fit a 3-D arm on its holds')
    return _usable(cases)


def _tracked_count(recording, arm, expected, purpose):
    """Return the bag's tracked points (tip + markers); ValueError unless ``expected``."""
    count = 1 + (recording.markers.shape[1] if recording.markers is not None else 0)
    if count != expected:
        raise ValueError(f'the bag has {count} markers (tip tracker + {count - 1} on '
                         f'/tracker/markers), the params define {len(arm.markers)}')
    if count > 1 and not np.array_equal(recording.marker_stamps, recording.tracker_stamps):
        raise ValueError(f'the markers must share the tip tracker stamps {purpose}')
    return count


def _finite_samples(recording, idx, count):
    """Return the tracker indices whose markers and tip are all finite, and those points."""
    samples = np.concatenate([recording.markers[idx], recording.tip[idx, None]], axis=1) \
        if count > 1 else recording.tip[idx, None]
    keep = np.all(np.isfinite(samples), axis=(1, 2))
    return idx[keep], samples[keep]


def _screened_samples(recording, idx, count):
    """
    Return the finite samples of a case less its outliers: (indices, points, outliers).

    The robust rule of ``analysis.robust``, with the case's median pose as the smooth
    reference (a static case does not move), on every coordinate of every marker.
    """
    idx, samples = _finite_samples(recording, idx, count)
    if idx.size < 3:
        return idx, samples, 0
    outlier = robust.outlier_mask((samples - np.median(samples, axis=0)).reshape(idx.size, -1))
    return idx[~outlier], samples[~outlier], int(np.count_nonzero(outlier))


def _usable(cases):
    """Return ``cases``; TrackerFaultError when the rule leaves too little (robust.py)."""
    outliers = sum(c.outliers for c in cases)
    robust.check_usable(sum(c.index.size for c in cases) + outliers, outliers)
    return cases


def rejected(cases):
    """Return the {reason: count} of tracker samples the cases excluded."""
    return {'outlier': int(sum(c.outliers for c in cases))}


def static_cases(recording, params):
    """Return the ``Case`` list of a static recording (ValueError when it has none)."""
    if from_holds(recording):
        return hold_cases(recording, params)
    arm = arm_params(params)
    if not arm.markers:
        raise ValueError('the params define no markers (marker_points): nothing to fit')
    count = _tracked_count(recording, arm, len(arm.markers), 'in a static recording')
    found = case_index(recording)
    if len(found) < 3:
        raise ValueError(f'the recording lists {len(found)} static cases with tracker samples '
                         f'in its metadata (cases); at least 3 are needed')
    sessions = case_sessions(recording)
    cases = []
    for name, idx in found:
        idx, samples, outliers = _screened_samples(recording, idx, count)
        if not idx.size:
            continue
        tensions, _ = tensions_at(recording, recording.tracker_stamps[idx[idx.size // 2:][:1]])
        cases.append(Case(name, idx, np.maximum(tensions[0], 0.0), samples,
                          samples.mean(axis=0), outliers=outliers,
                          session=sessions.get(name)))
    return _usable(cases)


def predict_cases(params, tensions, directions=None):
    """Predicted markers (cases, markers, 3): defined markers, the last as the tip tracker."""
    arm = arm_params(params)
    result = solve(arm, np.asarray(tensions, dtype=float), directions=directions)
    if result.markers is None or not arm.markers:
        points = np.array(result.sensor, dtype=float)[:, None]
    else:
        points = np.array(result.markers, dtype=float)
        points[:, -1] = result.sensor
    # A converged shape farther out than twice the arm is a non-physical branch.
    wild = np.any(np.linalg.norm(points, axis=-1) > 2.0 * arm.length, axis=1)
    points[~result.ok | wild] = np.nan
    return sensor_pose(params, points, None)[0]    # the tracker frame (tracker_registration)
