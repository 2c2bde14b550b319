"""Calibration stage 1: static holds summarised as trials (tracker and marker outliers out)."""
from dataclasses import dataclass
import math

import numpy as np

from softarm_model.analysis import robust
from softarm_model.analysis.calibrate.common import CalibrationError, MIN_SCATTER_M, ROBUST_MIN, \
    SEM_FLOOR_M
from softarm_model.analysis.holds import find_holds
from softarm_model.analysis.recording import directions_at
from softarm_model.analysis.replay import marker_arc_positions
from softarm_model.model import effects


@dataclass(frozen=True)
class Trial:
    """
    One static hold summarised for calibration (tracker and marker outliers removed).

    ``noise`` is the tracker's per-axis scatter pooled over every hold of the recording
    (one hold's own scatter from a few samples is itself too uncertain to weigh it by);
    the standard error of the hold's mean tip is noise / sqrt(samples).
    """

    recording: int             # index of the recording it came from
    start: float               # hold span on the tension clock [s]
    end: float
    tensions: np.ndarray       # (tendons,) mean measured tensions [N]
    tension_sem: np.ndarray    # (tendons,) standard error of those means [N]
    directions: np.ndarray     # (tendons,) directions in force (+1 pulling, -1 releasing)
    bend: float                # bending drive |T1 - T2| on the arm [N]
    axial: float               # axial drive T1 + T2 on the arm [N]
    tracker_index: np.ndarray  # inlier tracker samples (indices into the recording)
    outliers: int              # tracker samples rejected as outliers
    tip: np.ndarray            # (3,) mean tracker position [m]
    tip_scatter: np.ndarray    # (3,) per-axis standard deviation of this hold's inliers [m]
    noise: np.ndarray          # (3,) pooled per-axis tracker scatter of the recording [m]
    markers: np.ndarray = None         # (k, 2) mean marker positions [m] or None
    marker_noise: np.ndarray = None    # (k, 2) pooled marker scatter [m]
    marker_samples: int = 0
    marker_arc: np.ndarray = None      # (k,) undeformed arc positions X of the markers [m]

    @property
    def samples(self):
        """Return the number of inlier tracker samples."""
        return int(self.tracker_index.size)

    @property
    def tip_sem(self):
        """Return the standard error of the mean tip (x, y) [m]."""
        return np.maximum(self.noise[:2] / math.sqrt(max(self.samples, 1)), SEM_FLOOR_M)

    def data(self):
        """Return the fitted observations (tip x, y, then markers) and their standard errors."""
        values, sem = [self.tip[:2]], [self.tip_sem]
        if self.markers is not None:
            values.append(self.markers.ravel())
            sem.append(np.maximum(self.marker_noise.ravel() /
                                  math.sqrt(max(self.marker_samples, 1)), SEM_FLOOR_M))
        return np.concatenate(values), np.concatenate(sem)


def _robust_summary(samples, outlier_sigma):
    """
    Mean, scatter and inlier mask of ``samples`` (n, d), rejecting > outlier_sigma MADs.

    The rule of ``analysis.robust`` with the hold's median pose as the smooth reference.
    Fewer than ROBUST_MIN samples cannot tell an outlier from the rest: all are kept.
    """
    inlier = np.ones(samples.shape[0], bool)
    if samples.shape[0] >= ROBUST_MIN:
        deviation = samples - np.median(samples, axis=0)
        inlier = ~robust.outlier_mask(deviation, robust.robust_scale(deviation, MIN_SCATTER_M),
                                      outlier_sigma)
    kept = samples[inlier]
    scatter = kept.std(axis=0, ddof=1) if kept.shape[0] > 1 else np.zeros(samples.shape[1])
    return kept.mean(axis=0), scatter, inlier


def _pooled(scatters, counts):
    """Pooled standard deviation from per-group scatters and sample counts."""
    dof = np.maximum(np.asarray(counts, dtype=float) - 1, 0)
    if not dof.sum():
        return np.zeros(np.shape(scatters)[1:])
    var = np.tensordot(dof, np.asarray(scatters) ** 2, axes=1) / dof.sum()
    return np.sqrt(var)


def _markers_in(rec, hold, params, min_samples, outlier_sigma):
    """Robust mean marker positions (k, 2) in a hold, their scatter and count, or Nones."""
    if rec.markers is None or rec.marker_stamps is None:
        return None, None, 0
    m_arm = effects.arm_stamps(params, rec.marker_stamps)
    index = np.flatnonzero((m_arm >= hold.start) & (m_arm <= hold.end))
    if index.size < min_samples:
        return None, None, 0
    xy = rec.markers[index][..., :2]
    mean, spread, kept = _robust_summary(xy.reshape(index.size, -1), outlier_sigma)
    return mean.reshape(-1, 2), spread.reshape(-1, 2), int(np.count_nonzero(kept))


def trials_from_recordings(recordings, params, hold_options=None,
                           outlier_sigma=robust.OUTLIER_K,
                           min_samples=1, marker_arc=None, tracker_sigma=None, names=None):
    """
    Detect the holds of every recording and summarise each as a Trial.

    Tracker samples belong to a hold when their arm time (the clock effects,
    ``effects.arm_stamps``) lies in it. Markers sit at ``marker_arc`` [m], else at the recording's
    ``metadata['marker_arc_positions']``, else evenly spaced to the tip. ``names`` label
    the recordings in errors (e.g. bag paths). The tracker noise
    is ``tracker_sigma`` [m per axis] when given, else pooled from the holds. Returns
    (trials, skipped) where skipped lists {recording, start, end, reason}. Raises
    CalibrationError when a recording has no tension or no tracker data, or when the noise
    cannot be estimated (single-sample holds) and is not given.
    """
    trials, skipped = [], []
    for number, rec in enumerate(recordings):
        name = names[number] if names else f'recording {number}'
        if rec.tension_stamps.size < 3:
            raise CalibrationError(f'{name} has no tension samples (tendon_tensions): '
                                   'calibration needs the measured tensions')
        if rec.tracker_stamps.size == 0:
            raise CalibrationError(f'{name} has no tracker samples (tracker tip pose): '
                                   'calibration needs the measured tip')
        holds = find_holds(rec, **{'min_samples': 0, **(hold_options or {})})
        if not holds:
            continue
        arm_stamps = effects.arm_stamps(params, rec.tracker_stamps)
        middles = np.array([0.5 * (h.start + h.end) for h in holds])
        directions = directions_at(rec, middles, params.direction_threshold)
        # Repeated messages (same stamp and content) count once (analysis.robust).
        unique = ~robust.duplicate_mask(rec.tracker_stamps, rec.tip, rec.tip_phi)
        mine = []
        for hold, direction in zip(holds, directions):
            index = np.flatnonzero((arm_stamps >= hold.start) & (arm_stamps <= hold.end) &
                                   unique)
            if index.size < min_samples:
                skipped.append({'recording': number, 'start': hold.start, 'end': hold.end,
                                'reason': f'{index.size} tracker samples '
                                          f'(fewer than {min_samples})'})
                continue
            tip, scatter, inlier = _robust_summary(rec.tip[index], outlier_sigma)
            in_t = (rec.tension_stamps >= hold.start) & (rec.tension_stamps <= hold.end)
            measured = np.asarray(hold.tensions, dtype=float)
            arm = effects.arm_tensions(params, measured)
            markers, m_scatter, m_count = _markers_in(rec, hold, params, min_samples,
                                                      outlier_sigma)
            mine.append({
                'recording': number, 'start': hold.start, 'end': hold.end,
                'tensions': measured,
                'tension_sem': np.asarray(hold.tension_std) / math.sqrt(max(in_t.sum(), 1)),
                'directions': direction, 'bend': float(abs(arm[0] - arm[1])),
                'axial': float(arm.sum()), 'tracker_index': index[inlier],
                'outliers': int(index.size - inlier.sum()), 'tip': tip, 'tip_scatter': scatter,
                'markers': markers, 'marker_noise': m_scatter, 'marker_samples': m_count})
        if not mine:
            continue
        screened = sum(t['tracker_index'].size + t['outliers'] for t in mine
                       if t['tracker_index'].size + t['outliers'] >= ROBUST_MIN)
        if screened >= robust.MIN_SAMPLES:
            try:
                robust.check_usable(screened, sum(t['outliers'] for t in mine))
            except robust.TrackerFaultError as err:
                raise CalibrationError(f'{name}: {err}') from None
        with_markers = [t for t in mine if t['markers'] is not None]
        if len({t['markers'].shape for t in with_markers}) > 1:
            raise CalibrationError(f'{name}: the number of markers changes between holds')
        groups = [('tracker', mine, 'tip_scatter', lambda t: t['tracker_index'].size)]
        if with_markers:
            groups.append(('marker', with_markers, 'marker_noise',
                           lambda t: t['marker_samples']))
        noise = {}
        for kind, group, key, count in groups:
            if tracker_sigma is not None:
                noise[kind] = np.full(group[0][key].shape, float(tracker_sigma))
            elif sum(max(count(t) - 1, 0) for t in group):
                noise[kind] = _pooled([t[key] for t in group], [count(t) for t in group])
            else:
                raise CalibrationError(
                    f'{name}: every hold has a single {kind} sample, so the {kind} noise '
                    'cannot be estimated from the data; give it (--tracker-sigma)')
        noise, marker_noise = noise['tracker'], noise.get('marker')
        arc = None
        if with_markers:
            given = marker_arc if marker_arc is not None else \
                (rec.metadata or {}).get('marker_arc_positions')
            arc = marker_arc_positions(params.length, len(with_markers[0]['markers']), given)
        for t in mine:
            if t['markers'] is not None:
                t.update(marker_noise=marker_noise, marker_arc=arc)
            trials.append(Trial(noise=noise, **t))
    return trials, skipped
