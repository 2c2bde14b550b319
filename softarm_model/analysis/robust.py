"""
The one robust rule for tracker data, shared by replay, discover and calibrate.

A magnetic tracker near metal gives spikes of 5-30 mm on about 1 % of its samples, dropouts
of a few seconds and repeated messages. The rule (docs/discover.md, "Tracker faults"):

- **Outliers**, decided per sample: the sample's deviation from a smooth reference (the
  model's prediction with the slow part of the residual removed by a running median over
  ``SMOOTH_S``, or a static hold's median pose) is compared with the robust scale of those
  deviations (1.4826 x the median absolute deviation, per axis, floored at ``SCALE_FLOOR_M``).
  A sample more than ``OUTLIER_K`` scales off on any axis is an outlier: it is excluded
  from every fit and score and counted as rejected ``outlier`` in the message account.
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

import numpy as np

OUTLIER_K = 5.0                # robust scales off that make a sample an outlier
SCALE_FLOOR_M = 1e-4           # floor on the robust scale [m]: a sample 0.5 mm off is no fault
SMOOTH_S = 0.5                 # running-median window for the slow part of a residual [s]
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


def running_median(stamps, values, window_s=SMOOTH_S):
    """Return the centred running median of ``values`` (n, d) over ``window_s``."""
    values = np.asarray(values, dtype=float)
    n = values.shape[0]
    if n < 3:
        return values.copy()
    dt = float(np.median(np.diff(stamps))) or 1.0
    half = max(1, int(round(window_s / dt / 2)))
    padded = np.pad(values, ((half, half), (0, 0)), mode='edge')
    view = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1, axis=0)
    return np.nanmedian(view, axis=-1)


def high_frequency(stamps, residual, window_s=SMOOTH_S):
    """Return the residual minus its running median (what a smooth reference leaves)."""
    residual = np.asarray(residual, dtype=float)
    return residual - running_median(stamps, residual, window_s)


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
    limit = max(DROPOUT_FACTOR * float(np.median(gaps[gaps > 0])) if np.any(gaps > 0)
                else 0.0, DROPOUT_MIN_S)
    origin = stamps[0] if start is None else start
    return [{'start_s': float(stamps[i] - origin), 'length_s': float(gaps[i])}
            for i in np.flatnonzero(gaps > limit)]


@dataclass(frozen=True)
class Screen:
    """What the robust rule decided for each tracker sample of a recording."""

    outlier: np.ndarray            # (n,) bool
    duplicate: np.ndarray          # (n,) bool
    scale_m: np.ndarray            # (d,) robust scale of the high-frequency residual
    dropouts: list = field(default_factory=list)
    screened: bool = True          # False for sparse static data (not screened)

    @property
    def keep(self):
        """Return the mask of samples the analysis uses."""
        return ~(self.outlier | self.duplicate)

    def summary(self):
        """Return the JSON-ready account of the rule's decisions."""
        n = int(self.outlier.size)
        return {'rule': 'per-sample deviation from the smoothed model residual beyond '
                        f'{OUTLIER_K:g} robust scales (1.4826 MAD) on any axis',
                'screened': self.screened, 'samples': n,
                'outliers': int(np.count_nonzero(self.outlier)),
                'outlier_fraction': float(np.mean(self.outlier)) if n else 0.0,
                'duplicates': int(np.count_nonzero(self.duplicate)),
                'scale_m': [float(v) for v in self.scale_m],
                'dropouts': self.dropouts,
                'dropout_s': float(sum(d['length_s'] for d in self.dropouts))}


def screen(stamps, tip, phi, residual, check=True):
    """
    Apply the rule to a tracker stream: ``residual`` (n, 3) is measured minus predicted.

    Samples whose residual is not finite (not predicted) are neither outliers nor used
    here. With ``check``, raise ``TrackerFaultError`` for an unusable stream.
    """
    stamps = np.asarray(stamps, dtype=float)
    residual = np.asarray(residual, dtype=float)
    n = stamps.size
    duplicate = duplicate_mask(stamps, tip, phi)
    sparse = n < 3 or float(np.median(np.diff(stamps))) > SPARSE_S
    finite = np.isfinite(residual).all(axis=1)
    outlier = np.zeros(n, bool)
    scale = np.full(residual.shape[1] if residual.ndim == 2 else 3, np.nan)
    if not sparse:
        rows = np.flatnonzero(finite & ~duplicate)
        if rows.size >= 3:
            deviation = high_frequency(stamps[rows], residual[rows])
            scale = robust_scale(deviation)
            outlier[rows] = outlier_mask(deviation, scale)
    out = Screen(outlier=outlier, duplicate=duplicate, scale_m=scale,
                 dropouts=dropouts(stamps[~duplicate]), screened=not sparse)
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
