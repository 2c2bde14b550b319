"""
The one robust rule for tracker data, shared by replay, discover and calibrate.

A magnetic tracker near metal gives spikes of 5-30 mm on about 1 % of its samples, dropouts
of a few seconds and repeated messages. The rule (docs/discover.md, "Tracker faults"):

- **Outliers**, decided per sample against its neighbours in time of the measured signal
  itself, never against the model: a spike is a sample far from its neighbours, while a
  model misfit, however fast, is a residual to explain. Each sample is compared with what
  its neighbours say it should be: the robust line (repeated median) through the
  ``NEIGHBOURS`` samples before it, the one through the ``NEIGHBOURS`` after it and the one
  through the ``ACROSS`` samples either side. Its deviation on an axis is the smallest of
  the three, or none if the sample lies between what comes before and after it (a step
  edge: inside the range of the two one-sided lines and the medians of the two sides). The
  scale is the robust scale of the deviations from the line across the sample (1.4826 x the
  median absolute deviation, per axis, floored at ``SCALE_FLOOR_M``, ``SCALE_FLOOR_RAD`` for
  the angle). A sample more than ``OUTLIER_K`` scales off on any axis of its position (or
  of its measured angle) is an outlier: it is excluded from every fit and score and counted
  as rejected ``outlier`` in the message account. The rule runs ``PASSES`` times, each
  leaving the outliers found so far out of the lines, so a cluster of 2-3 spikes does not
  hide itself. Neighbours are never taken across a dropout.
- **Duplicates**: a tracker message with the same stamp and the same content as the one
  before it is rejected as ``duplicate``.
- **Dropouts**: gaps in the tracker stream longer than ``DROPOUT_FACTOR`` median intervals
  (and ``DROPOUT_MIN_S``) are reported; nothing is invented inside them.
- A tracker stream (median interval below ``SPARSE_S``) with fewer than ``MIN_SAMPLES``
  usable samples after rejection, or with more than ``MAX_OUTLIER_FRACTION`` outliers, is
  an error. Sparse static data (one pose per trial, as Table I) are not screened.
"""
import dataclasses
from dataclasses import dataclass, field
import warnings

import numpy as np

OUTLIER_K = 5.0                # robust scales off that make a sample an outlier
SCALE_FLOOR_M = 1e-4           # floor on the robust scale [m]: a sample 0.5 mm off is no fault
SCALE_FLOOR_RAD = 1e-3         # floor on the robust scale of the measured angle [rad]
NEIGHBOURS = 5                 # samples on each side for the one-sided lines
ACROSS = 3                     # samples on each side for the line across a sample
LEVEL = 3                      # samples on each side whose median bounds a step edge
MIN_NEIGHBOURS = 3             # a line or median needs at least this many neighbours
PASSES = 3                     # each leaves the outliers found before out of the lines
CHUNK = 4096                   # samples per block of the vectorised fits (bounds memory)
MIN_SAMPLES = 50               # usable tracker samples a stream needs
MAX_OUTLIER_FRACTION = 0.20    # beyond this the tracker frame or setup is wrong
DROPOUT_FACTOR = 5.0           # a gap this many median intervals long is a dropout
DROPOUT_MIN_S = 0.25           # ... and at least this long [s]
SPARSE_S = 1.0                 # median interval above which data are static trials [s]


class TrackerFaultError(ValueError):
    """The tracker data are unusable under the robust rule; the message says why."""


def robust_scale(deviation, floor=SCALE_FLOOR_M):
    """Return the per-axis robust scale of ``deviation`` (n, d): 1.4826 MAD about 0."""
    deviation = np.asarray(deviation, dtype=float)
    finite = np.isfinite(deviation).all(axis=1)
    if not finite.any():
        return np.full(deviation.shape[1], floor)
    mad = np.median(np.abs(deviation[finite]), axis=0)
    return np.maximum(1.4826 * mad, floor)


def outlier_mask(deviation, scale=None, k=OUTLIER_K):
    """Return True where a sample of ``deviation`` (n, d) is ``k`` scales off on an axis."""
    deviation = np.asarray(deviation, dtype=float)
    scale = robust_scale(deviation) if scale is None else np.asarray(scale, dtype=float)
    with np.errstate(invalid='ignore'):
        return np.any(np.abs(deviation) > k * scale, axis=1)


def _nan_median(values, axis):
    """
    Return the median along ``axis`` ignoring NaN (NaN where none is finite).

    ``np.nanmedian``'s value, bit for bit, from one sort (NaN sorts last): its masked-array
    path costs about 3x as much on these small axes.
    """
    ordered = np.sort(values, axis=axis)
    count = np.expand_dims(np.count_nonzero(~np.isnan(values), axis=axis), axis)
    low = np.take_along_axis(ordered, np.maximum(count - 1, 0) // 2, axis)
    high = np.take_along_axis(ordered, np.minimum(count // 2, ordered.shape[axis] - 1), axis)
    return np.where(count == 0, np.nan, (low + high) / 2).squeeze(axis)


def _neighbours(stamps, values, segment, offsets):
    """
    Return the neighbours at ``offsets`` of every sample: times (n, k), values (n, k, d).

    Times are relative to the sample's. A neighbour outside the stream or across a dropout
    (another ``segment``) is NaN, as are the NaN entries of ``values``.
    """
    n = stamps.size
    pad = max(abs(o) for o in offsets)
    index = np.arange(n)[:, None] + pad + np.asarray(offsets)[None, :]
    times = np.pad(stamps, pad, constant_values=np.nan)[index] - stamps[:, None]
    same = np.pad(segment.astype(float), pad, constant_values=np.nan)[index] == \
        segment[:, None]
    near = np.pad(values, ((pad, pad), (0, 0)), constant_values=np.nan)[index]
    near[~same] = np.nan
    return times, near


def _line_at_sample(times, near):
    """
    Return the repeated-median line through ``near`` (n, k, d) at each sample's own time.

    Siegel's repeated median: the slope is the median over neighbours of the median slope
    to the others, the value the median of the neighbours moved along it; it stands while
    fewer than half the neighbours are spikes. NaN with fewer than ``MIN_NEIGHBOURS``.
    """
    k = times.shape[1]
    out = np.empty((near.shape[0], near.shape[2]))
    for lo in range(0, near.shape[0], CHUNK):
        t, x = times[lo:lo + CHUNK], near[lo:lo + CHUNK]
        span = (t[:, None, :] - t[:, :, None])[..., None]
        with np.errstate(divide='ignore', invalid='ignore'):
            slopes = (x[:, None, :, :] - x[:, :, None, :]) / span
        slopes[~np.isfinite(slopes)] = np.nan
        slopes[:, np.arange(k), np.arange(k)] = np.nan
        slope = _nan_median(_nan_median(slopes, 2), 1)
        out[lo:lo + CHUNK] = _nan_median(x - slope[:, None, :] * t[..., None], 1)
    out[np.count_nonzero(np.isfinite(near), axis=1) < MIN_NEIGHBOURS] = np.nan
    return out


def _side_level(near):
    """Return the median of the neighbours on one side, NaN with fewer than two."""
    level = _nan_median(near, 1)
    level[np.count_nonzero(np.isfinite(near), axis=1) < 2] = np.nan
    return level


def time_deviation(stamps, values, segment=None, neighbour=None):
    """
    Return (deviation, across) of each sample of ``values`` (n, d) from its neighbours.

    ``across`` is the deviation from the repeated-median line through the ``ACROSS``
    samples either side; ``deviation`` the smallest of it and those from the lines through
    the ``NEIGHBOURS`` samples before and after, and 0 on an axis where the sample lies
    between what comes before and after it (the range of the two one-sided lines and the
    medians of the two sides). NaN where no line can be drawn. Only the finite samples
    marked ``neighbour`` (default: all) are neighbours; ``segment`` (n,) ids the stretches
    between dropouts (default: one stretch).
    """
    stamps = np.asarray(stamps, dtype=float)
    values = np.asarray(values, dtype=float)
    segment = np.zeros(stamps.size, int) if segment is None else np.asarray(segment)
    near = values if neighbour is None else np.where(np.asarray(neighbour)[:, None], values,
                                                     np.nan)
    before = list(range(-NEIGHBOURS, 0))
    after = list(range(1, NEIGHBOURS + 1))
    around = list(range(-ACROSS, 0)) + list(range(1, ACROSS + 1))
    left, right = (_line_at_sample(*_neighbours(stamps, near, segment, o))
                   for o in (before, after))
    across = values - _line_at_sample(*_neighbours(stamps, near, segment, around))
    off = np.stack([values - left, values - right, across])
    size = np.where(np.isfinite(off), np.abs(off), np.inf)
    pick = np.argmin(size, axis=0)
    deviation = np.take_along_axis(off, pick[None], axis=0)[0]
    # A step edge: between the lines and the nearest levels before and after the sample.
    levels = [_side_level(_neighbours(stamps, near, segment, o)[1])
              for o in (before[-LEVEL:], after[:LEVEL])]
    bounds = np.stack([left, right] + levels)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        lo, hi = np.nanmin(bounds, axis=0), np.nanmax(bounds, axis=0)
    both = np.isfinite(bounds[[0, 2]]).any(axis=0) & np.isfinite(bounds[[1, 3]]).any(axis=0)
    deviation[both & (values >= lo) & (values <= hi)] = 0.0
    return deviation, across


def segments(stamps):
    """Return (n,) ids of the stretches of a stream between its dropouts."""
    stamps = np.asarray(stamps, dtype=float)
    if stamps.size < 2:
        return np.zeros(stamps.size, int)
    gaps = np.diff(stamps)
    return np.concatenate([[0], np.cumsum(gaps > _dropout_limit(gaps))])


def spike_mask(stamps, values, judged=None, floor=SCALE_FLOOR_M):
    """
    Return (outlier (n,), scale (d,)): the samples of ``values`` (n, d) far from neighbours.

    Only ``judged`` samples (default: all) can be outliers and set the scale; all finite
    samples are neighbours, except the outliers found by the passes before.
    """
    stamps = np.asarray(stamps, dtype=float)
    values = np.asarray(values, dtype=float)
    judged = np.ones(stamps.size, bool) if judged is None else np.asarray(judged, bool)
    segment = segments(stamps)
    outlier = np.zeros(stamps.size, bool)
    scale = np.full(values.shape[1], floor)
    for _ in range(PASSES):
        deviation, across = time_deviation(stamps, values, segment, ~outlier)
        rows = judged & np.isfinite(across).all(axis=1)
        scale = robust_scale(across[rows], floor) if rows.any() else scale
        outlier = judged & outlier_mask(deviation, scale)
    return outlier, scale


def duplicate_mask(stamps, tip, phi):
    """Return True for a tracker sample equal in stamp and content to the one before."""
    stamps = np.asarray(stamps, dtype=float)
    if stamps.size < 2:
        return np.zeros(stamps.size, bool)
    same = (np.diff(stamps) == 0) & np.all(np.diff(tip, axis=0) == 0, axis=1)
    dphi = np.diff(phi)
    same &= (dphi == 0) | (np.isnan(phi[1:]) & np.isnan(phi[:-1]))
    return np.concatenate([[False], same])


def dropouts(stamps, start=None):
    """Return the gaps of a stream longer than the dropout limit: [{start_s, length_s}]."""
    stamps = np.asarray(stamps, dtype=float)
    if stamps.size < 3:
        return []
    gaps = np.diff(stamps)
    origin = stamps[0] if start is None else start
    return [{'start_s': float(stamps[i] - origin), 'length_s': float(gaps[i])}
            for i in np.flatnonzero(gaps > _dropout_limit(gaps))]


def _dropout_limit(gaps):
    """Return the length above which a gap between tracker samples is a dropout [s]."""
    positive = gaps[gaps > 0]
    typical = float(np.median(positive)) if positive.size else 0.0
    return max(DROPOUT_FACTOR * typical, DROPOUT_MIN_S)


@dataclass(frozen=True)
class Screen:
    """What the robust rule decided for each tracker sample of a recording."""

    outlier: np.ndarray            # (n,) bool
    duplicate: np.ndarray          # (n,) bool
    scale_m: np.ndarray            # (3,) robust scale of the position's deviations [m]
    dropouts: list = field(default_factory=list)
    screened: bool = True          # False for sparse static data (not screened)
    scale_rad: float = float('nan')  # robust scale of the angle's deviations (NaN: unmeasured)

    @property
    def keep(self):
        """Return the mask of samples the analysis uses."""
        return ~(self.outlier | self.duplicate)

    def summary(self):
        """Return the JSON-ready account of the rule's decisions."""
        n = int(self.outlier.size)
        return {'rule': 'per-sample deviation of the measured pose from its neighbours in '
                        f'time (repeated-median lines through {NEIGHBOURS} samples before, '
                        f'{NEIGHBOURS} after, {ACROSS} either side; none between them) beyond '
                        f'{OUTLIER_K:g} robust scales (1.4826 MAD) on any axis; the model '
                        'is not used',
                'screened': self.screened, 'samples': n,
                'outliers': int(np.count_nonzero(self.outlier)),
                'outlier_fraction': float(np.mean(self.outlier)) if n else 0.0,
                'duplicates': int(np.count_nonzero(self.duplicate)),
                'scale_m': [float(v) for v in self.scale_m],
                'scale_rad': float(self.scale_rad) if np.isfinite(self.scale_rad) else None,
                'dropouts': self.dropouts,
                'dropout_s': float(sum(d['length_s'] for d in self.dropouts))}


def screen(stamps, tip, phi, residual, check=True):
    """
    Apply the rule to a tracker stream of positions ``tip`` (n, 3) and angles ``phi`` (n,).

    Outliers are judged on the measured ``tip`` (and ``phi`` where the tracker measures it:
    finite and not one constant value) against their neighbours in time; ``residual`` (n, 3),
    measured minus predicted, only says which samples are judged: one not finite (not
    predicted) is never an outlier, though it is still a neighbour. With ``check``, raise
    ``TrackerFaultError`` for an unusable stream.
    """
    stamps = np.asarray(stamps, dtype=float)
    tip = np.asarray(tip, dtype=float)
    phi = np.asarray(phi, dtype=float)
    residual = np.asarray(residual, dtype=float)
    n = stamps.size
    duplicate = duplicate_mask(stamps, tip, phi)
    sparse = n < 3 or float(np.median(np.diff(stamps))) > SPARSE_S
    finite = np.isfinite(residual).all(axis=1)
    outlier = np.zeros(n, bool)
    scale, scale_rad = np.full(tip.shape[1], np.nan), float('nan')
    if not sparse:
        rows = np.flatnonzero(~duplicate & np.isfinite(tip).all(axis=1))
        judged = finite[rows]
        if judged.any():
            mask, scale = spike_mask(stamps[rows], tip[rows], judged)
            outlier[rows] = mask
        angle = rows[np.isfinite(phi[rows])]
        measured = phi[angle]
        if angle.size > 2 and np.ptp(measured) > 0 and finite[angle].any():
            mask, (scale_rad,) = spike_mask(stamps[angle], np.unwrap(measured)[:, None],
                                            finite[angle], SCALE_FLOOR_RAD)
            outlier[angle] |= mask
    out = Screen(outlier=outlier, duplicate=duplicate, scale_m=scale,
                 dropouts=dropouts(stamps[~duplicate]), screened=not sparse,
                 scale_rad=float(scale_rad))
    if check and not sparse:
        check_usable(int(np.count_nonzero(finite & ~duplicate)),
                     int(np.count_nonzero(outlier)))
    return out


def check_usable(candidates, outliers):
    """Raise ``TrackerFaultError`` for too many outliers or too few usable samples."""
    fraction = outliers / candidates if candidates else 0.0
    if fraction > MAX_OUTLIER_FRACTION:
        raise TrackerFaultError(
            f'{100 * fraction:.0f} % of the tracker samples are outliers (more than '
            f'{100 * MAX_OUTLIER_FRACTION:.0f} %): check the tracker frame and its '
            'registration against softarm_base')
    if candidates - outliers < MIN_SAMPLES:
        raise TrackerFaultError(
            f'only {candidates - outliers} usable tracker samples after outlier rejection '
            f'(at least {MIN_SAMPLES} needed)')


def add_to_account(account, topic, rejected):
    """
    Move ``rejected`` ({reason: count}) of ``topic`` from used to rejected in ``account``.

    Returns a new account; used + sum(rejected) == read still holds.
    """
    out = dict(account, rejected=dict(account['rejected']))
    out['topics'] = {k: dict(v, rejected=dict(v['rejected']))
                     for k, v in account.get('topics', {}).items()}
    parts = [out] + ([out['topics'][topic]] if topic in out['topics'] else [])
    for part in parts:
        for reason, count in rejected.items():
            if count:
                part['used'] -= int(count)
                part['rejected'][reason] = part['rejected'].get(reason, 0) + int(count)
        part['rejected'] = dict(sorted(part['rejected'].items()))
    return out


def account_rejections(screen_result, usable=None):
    """Return the {reason: count} the rule adds to an account (among ``usable`` samples)."""
    usable = np.ones(screen_result.outlier.size, bool) if usable is None else usable
    return {'outlier': int(np.count_nonzero(screen_result.outlier & usable)),
            'duplicate': int(np.count_nonzero(screen_result.duplicate & usable))}


def screen_prediction(recording, prediction, account, topic):
    """
    Apply the rule to a replayed prediction; return (prediction, account, screen).

    The returned prediction marks rejected samples invalid (NaN pose); the account counts
    them as ``outlier`` / ``duplicate`` among the samples the prediction could use.
    """
    result = screen(recording.tracker_stamps, recording.tip, recording.tip_phi,
                    recording.tip - prediction.sensor)
    result = dataclasses.replace(result,
                                 dropouts=dropouts_within_cases(recording, result.dropouts))
    rejected = ~result.keep & prediction.valid
    account = add_to_account(account, topic, account_rejections(result, prediction.valid))
    return prediction.without(rejected), account, result


def dropouts_within_cases(recording, gaps):
    """
    Keep the gaps of a recording of static ``cases`` that fall inside a case.

    Between its cases such a recording has no tracker samples by design (docs/replay.md):
    those gaps are not dropouts. Other recordings keep every gap.
    """
    cases = recording.metadata.get('cases') or ()
    if not cases or not recording.tracker_stamps.size:
        return gaps
    origin = recording.tracker_stamps[0]
    spans = [(recording.start + float(c['start_s']), recording.start + float(c['end_s']))
             for c in cases]
    middle = [origin + g['start_s'] + 0.5 * g['length_s'] for g in gaps]
    return [g for g, t in zip(gaps, middle) if any(lo <= t <= hi for lo, hi in spans)]
