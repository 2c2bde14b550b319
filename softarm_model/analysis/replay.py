"""
Replay statistics: how well the model predicts a recording (arrays in, dicts out).

The paper's Table I compares measured and predicted tips at static tensions; Fig. 10 the
shape along the arm. Here: error statistics over every tracker sample, a table per static
hold, the shape error at the markers, and the message account completed with what the
prediction could not use.
"""
from dataclasses import dataclass

import numpy as np

from softarm_model.analysis.recording import predict, Prediction, register
from softarm_model.model.effects import arm_params

MAX_GAP_PERIODS = 5.0       # tensions interpolated over a longer gap: the pose is rejected


@dataclass(frozen=True)
class GappedPrediction(Prediction):
    """A ``Prediction`` with ``gap`` (n,): poses rejected as ``tension_gap``."""

    gap: np.ndarray = None


def tension_gaps(tension_stamps, stamps, max_periods=MAX_GAP_PERIODS):
    """
    Return True where ``stamps`` fall in a tension gap longer than ``max_periods`` periods.

    The period is the median spacing of ``tension_stamps`` [s]; a stamp equal to a tension
    stamp needs no interpolation and is never in a gap. ``max_periods`` 0: no gaps.
    """
    ts = np.asarray(tension_stamps, dtype=float)
    stamps = np.asarray(stamps, dtype=float)
    if not max_periods or ts.size < 2:
        return np.zeros(stamps.shape, bool)
    spacing = np.diff(ts)
    limit = max_periods * float(np.median(spacing))
    right = np.clip(np.searchsorted(ts, stamps, side='left'), 1, ts.size - 1)
    exact = ts[np.clip(np.searchsorted(ts, stamps), 0, ts.size - 1)] == stamps
    return (spacing[right - 1] > limit) & ~exact & (stamps > ts[0]) & (stamps < ts[-1])


def without_gaps(recording, prediction, time_offset=0.0, max_periods=MAX_GAP_PERIODS,
                 stamps=None):
    """Return ``prediction`` with the poses inside a tension gap made invalid (and NaN)."""
    stamps = recording.tracker_stamps if stamps is None else stamps
    gap = tension_gaps(recording.tension_stamps, np.asarray(stamps) - time_offset,
                       max_periods) & prediction.covered
    kept = prediction.without(gap)
    return GappedPrediction(**{k: getattr(kept, k) for k in Prediction.__dataclass_fields__},
                            gap=gap)


def outside_calibrated(prediction):
    """Return how many valid poses evaluate a stiffness law outside its calibrated range."""
    result = prediction.result
    flags = getattr(result, 'out_of_range', None)
    if result is None or flags is None:
        return 0
    flags = np.broadcast_to(np.asarray(flags, bool), (int(np.count_nonzero(
        prediction.covered)),))
    return int(np.count_nonzero(flags & prediction.valid[prediction.covered]))


def error_stats(errors):
    """Mean, RMS, 95th percentile and max of the finite ``errors`` (None when empty)."""
    errors = np.asarray(errors, dtype=float)
    errors = errors[np.isfinite(errors)]
    if not errors.size:
        return {'mean': None, 'rms': None, 'p95': None, 'max': None}
    return {'mean': float(errors.mean()), 'rms': float(np.sqrt(np.mean(errors ** 2))),
            'p95': float(np.percentile(errors, 95)), 'max': float(errors.max())}


def scale_stats(stats, factor):
    """Return ``stats`` with every value multiplied by ``factor`` (unit changes)."""
    return {k: (None if v is None else v * factor) for k, v in stats.items()}


def tip_errors(measured, predicted):
    """3-D distance between measured and predicted positions (..., 3) [m]."""
    return np.linalg.norm(np.asarray(measured) - np.asarray(predicted), axis=-1)


def angle_errors(measured, predicted):
    """Absolute angle difference wrapped to [0, pi] [rad]."""
    diff = np.asarray(measured) - np.asarray(predicted)
    return np.abs(np.angle(np.exp(1j * diff)))


def rotation_errors(measured_xyzw, predicted_wxyz):
    """
    Angle of the rotation between two orientations [rad], in [0, pi].

    From the relative quaternion conj(q_m) q_p = (w, v): 2 atan2(|v|, |w|), exact near 0
    where 2 acos |w| loses half the digits.
    """
    measured = np.asarray(measured_xyzw, dtype=float)
    predicted = np.asarray(predicted_wxyz, dtype=float)
    wm, vm = measured[..., 3], measured[..., :3]
    wp, vp = predicted[..., 0], predicted[..., 1:]
    w = wm * wp + np.sum(vm * vp, axis=-1)
    v = wm[..., None] * vp - wp[..., None] * vm - np.cross(vm, vp)
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w))


def loading(tensions, directions):
    """
    Per sample: the more loaded tendon's tension, and +1 loading / -1 unloading.

    Loading means that tendon is being pulled in (direction +1 of eq. 1), so friction acts
    against it; unloading means it is being released.
    """
    tensions = np.asarray(tensions, dtype=float)
    dominant = np.argmax(tensions, axis=1)
    rows = np.arange(tensions.shape[0])
    return tensions[rows, dominant], np.asarray(directions)[rows, dominant]


def marker_arc_positions(length, n_markers, given=None):
    """Undeformed arc positions X of the markers: ``given``, or flanges at L*k/n, k=1..n."""
    if given is not None:
        arc = np.asarray(given, dtype=float)
        if arc.shape != (n_markers,) or np.any(arc < 0) or np.any(arc > length):
            raise ValueError(f'marker arc positions must be {n_markers} values in [0, L], '
                             f'got {given!r}')
        return arc
    return length * np.arange(1, n_markers + 1) / n_markers


def points_along(result, arc):
    """
    Return curve positions (n, len(arc), 3) of a batch SolveResult at arc positions ``arc``.

    Uses ``SolveResult.points_at`` (cubic Hermite with the exact tangents): between solver
    nodes it is as accurate as the integrator; z is 0 (planar model).
    """
    planar = result.points_at(arc)
    out = np.zeros(planar.shape[:-1] + (3,))
    out[..., :2] = planar
    return out


def predict_markers(params, recording, prediction=None):
    """
    Predict the markers of ``recording`` at their stamps, on the solved centroidal curve.

    Arc positions from the recording's ``marker_arc_positions`` metadata, else flanges at
    L*k/n. ``prediction`` (of the tracker stamps) is reused when the markers share them.
    Returns (arc (n_markers,), points (k, n_markers, 3), NaN where not predicted, and the
    ``Prediction`` at the marker stamps).
    """
    defined = arm_params(params).markers
    if defined:
        return _predict_defined(params, recording, prediction, defined)
    arc = marker_arc_positions(params.length, recording.markers.shape[1],
                               recording.metadata.get('marker_arc_positions'))
    same = prediction is not None and \
        np.array_equal(recording.marker_stamps, recording.tracker_stamps)
    at = prediction if same else predict(params, recording, stamps=recording.marker_stamps)
    points = np.full(recording.markers.shape, np.nan)
    if at.result is not None:
        points[at.covered] = points_along(at.result, arc)
        axes = 3 if at.result.spatial else 2
        points[at.covered, :, :axes] = register(params, points[at.covered, :, :axes])
    points[~at.valid] = np.nan
    return arc, points, at


def check_marker_count(params, recording):
    """Raise ValueError unless tip tracker + PoseArray markers match the params' markers."""
    defined = arm_params(params).markers
    got = 1 + (recording.markers.shape[1] if recording.markers is not None else 0)
    if defined and got != len(defined):
        raise ValueError(f'the bag has {got} markers (tip tracker + {got - 1} on '
                         f'/tracker/markers), the params define {len(defined)} '
                         f'({", ".join(m.name for m in defined)})')


def _predict_defined(params, recording, prediction, defined):
    """``predict_markers`` for markers defined in the params (their s and offsets)."""
    check_marker_count(params, recording)
    count = recording.markers.shape[1]
    arc = np.array([m.s for m in defined[:count]])
    same = prediction is not None and \
        np.array_equal(recording.marker_stamps, recording.tracker_stamps)
    at = prediction if same else predict(params, recording, stamps=recording.marker_stamps)
    points = np.full(recording.markers.shape, np.nan)
    if at.result is not None:
        if at.result.markers is None:
            raise ValueError('the params define markers but the solve returned none')
        points[at.covered] = register(params, at.result.markers[:, :count])
    points[~at.valid] = np.nan
    return arc, points, at


def markers_error(params, recording, prediction, points):
    """
    Per defined marker, in params order: name, mean, rms, max of the 3-D distance [m].

    The PoseArray carries the first markers, the tip tracker the last (``sensor``).
    """
    defined = arm_params(params).markers
    measured = [recording.markers[:, j] for j in range(points.shape[1])]
    predicted = [points[:, j] for j in range(points.shape[1])]
    out = []
    for j, marker in enumerate(defined):
        if j < len(measured):
            errors = tip_errors(measured[j], predicted[j])
        else:
            errors = tip_errors(recording.tip, prediction.sensor)[prediction.valid]
        stats = error_stats(errors)
        out.append({'name': marker.name, 'mean': stats['mean'], 'rms': stats['rms'],
                    'max': stats['max']})
    return out


def shape_stats(measured, predicted, length):
    """Shape error at the markers: overall statistics and RMS per marker [m]."""
    errors = tip_errors(measured, predicted)
    per_marker = [error_stats(errors[:, j])['rms'] for j in range(errors.shape[1])]
    stats = error_stats(errors)
    return {'error_m': stats, 'error_percent_length': scale_stats(stats, 100.0 / length),
            'per_marker_rms_m': per_marker, 'samples': int(np.isfinite(errors).any(1).sum())}


def hold_table(holds, measured, predicted, directions, start=0.0):
    """
    Rows like the paper's Table I, one per static hold with tracker samples.

    ``holds`` from ``analysis.holds.find_holds``; ``measured``/``predicted`` (n, 3) at the
    tracker stamps (NaN where not predicted); ``directions`` (n, 2) from the prediction.
    Each row gives the mean tensions, the mean measured and predicted tips and the norm of
    their difference (the paper's error norm).
    """
    rows = []
    for hold in holds:
        idx = hold.tracker_index
        idx = idx[np.all(np.isfinite(predicted[idx]), axis=1)]
        if not idx.size:
            continue
        meas, pred = measured[idx].mean(axis=0), predicted[idx].mean(axis=0)
        _, sign = loading(hold.tensions[None, :], directions[idx[:1]])
        rows.append({'start_s': float(hold.start - start), 'end_s': float(hold.end - start),
                     'tension_n': [float(t) for t in hold.tensions],
                     'direction': 'loading' if sign[0] > 0 else 'unloading',
                     'samples': int(idx.size),
                     'measured': {'x': float(meas[0]), 'y': float(meas[1])},
                     'predicted': {'x': float(pred[0]), 'y': float(pred[1])},
                     'error_m': float(np.linalg.norm(meas - pred)),
                     'sample_rms_m': error_stats(tip_errors(measured[idx],
                                                            predicted[idx]))['rms']})
    return rows


def complete_account(account, topic, covered, valid, gap=None):
    """
    Move the samples of ``topic`` that replay could not use from used to rejected.

    ``covered`` (n,) is True inside the tension coverage, ``valid`` where the solve also
    succeeded, ``gap`` where the tensions were interpolated over too long a gap. Returns a
    new account; used + sum(rejected) == read still holds.
    """
    covered, valid = np.asarray(covered, bool), np.asarray(valid, bool)
    gap = np.zeros(covered.shape, bool) if gap is None else np.asarray(gap, bool) & covered
    reasons = {'outside_tension_coverage': int(np.count_nonzero(~covered)),
               'tension_gap': int(np.count_nonzero(gap)),
               'solver_failed': int(np.count_nonzero(covered & ~gap & ~valid))}
    out = dict(account, rejected=dict(account['rejected']))
    out['topics'] = {k: dict(v, rejected=dict(v['rejected']))
                     for k, v in account.get('topics', {}).items()}
    parts = [out] + ([out['topics'][topic]] if topic in out['topics'] else [])
    for part in parts:
        for reason, count in reasons.items():
            if count:
                part['used'] -= count
                part['rejected'][reason] = part['rejected'].get(reason, 0) + count
        part['rejected'] = dict(sorted(part['rejected'].items()))
    return out
