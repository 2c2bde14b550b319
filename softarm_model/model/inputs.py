"""
The one input contract: which tension samples may reach the solver, and why others may not.

Pure functions (no ROS). ``shape_node`` (``ros/convert.py``), the bag reader
(``bag/recording_io.py``) and ``softarm replay --through-node`` all judge a tension sample
here, so live and offline give the same verdict with the same reason name. The reasons of
every tool form one vocabulary, ``REASONS`` (docs/reliability.md).

A sample is: the names of its tendons, their tensions [N] and a header stamp
(sec, nanosec). Tensions in ``[-negative_tolerance, 0)`` are load-cell noise at a slack
tendon and read as 0; the default, 0.15 N, is five sigma of a load cell that reads
0 +/- 0.03 N at slack. The tendon names (and so their number) come from the settings.
"""
import math

import numpy as np
from softarm_model.names import TENDON_NAMES

NEGATIVE_TOLERANCE_N = 0.15     # 5 sigma of a load cell at slack (0 +/- 0.03 N)
FUTURE_TOLERANCE_S = 1.0        # a stamp this far after the reference time is rejected

# Every rejection reason of every tool, with its meaning (the one vocabulary).
REASONS = {
    # one tension sample: ``check_tension_sample``, in the order checked
    'length_mismatch': 'names and values (or position/velocity) differ in number',
    'duplicate_name': 'a name appears twice',
    'unknown_name': 'a name that is not a configured tendon',
    'missing_name': 'a configured tendon is absent',
    'non_finite': 'a value is NaN or infinite',
    'negative': 'a tension below -negative_tolerance (a tendon cannot push)',
    'invalid_stamp': 'a header stamp with negative seconds or nanosec >= 1e9',
    'unstamped': 'a header stamp of zero',
    'stamp_future': 'a stamp more than the future tolerance after the reference time',
    # a live stream (shape_node)
    'stamp_backwards': 'a stamp before the last accepted one (reordered or repeated)',
    # a recorded stream (bag reader, replay, discover, calibrate)
    'undecodable': 'the message does not deserialize',
    'unreadable': 'lost in a damaged part of the file (--salvage)',
    'other_topic': 'a topic the tools do not read',
    'duplicate': 'the same stamp as an earlier message of its topic (the first is kept)',
    'wrong_frame': 'a frame other than the arm base frame',
    'invalid_quaternion': 'an orientation of (near) zero norm',
    'out_of_bounds': 'a tracker coordinate beyond any plausible arm (|x| > 1e3 m)',
    'marker_count_mismatch': 'a marker array with another count than most',
    'outside_tension_coverage': 'a pose before the first or after the last tension',
    'tension_gap': 'a pose whose tensions are interpolated over a gap longer than allowed',
    'solver_failed': 'the model did not converge for this sample',
    'outlier': 'a measurement far outside the rest (controller data)',
}

SAMPLE_REASONS = ('length_mismatch', 'duplicate_name', 'unknown_name', 'missing_name',
                  'non_finite', 'negative', 'invalid_stamp', 'unstamped', 'stamp_future')


class RejectedInput(ValueError):
    """An input that must not reach the solver; ``reason`` is a key of REASONS."""

    def __init__(self, reason, detail):
        """Record the reason code and a human-readable detail."""
        super().__init__(f'{reason}: {detail}')
        self.reason = reason
        self.detail = detail


def tendon_columns(names, tendon_names, lengths=()):
    """
    Return the index in ``names`` of each of ``tendon_names`` (the order to read values).

    ``lengths``: the number of values, then of any other per-name arrays that may also be
    empty (JointState position, velocity). Raises RejectedInput.
    """
    names = list(names)
    lengths = list(lengths)
    if lengths and (lengths[0] != len(names) or
                    any(n not in (0, len(names)) for n in lengths[1:])):
        raise RejectedInput('length_mismatch', f'{len(names)} names but value counts '
                                               f'{lengths}')
    index = {}
    for i, name in enumerate(names):
        if name in index:
            raise RejectedInput('duplicate_name', f'name {name!r} appears twice')
        index[name] = i
    unknown = [name for name in names if name not in tendon_names]
    if unknown:
        raise RejectedInput('unknown_name', f'unknown names {unknown}, expected '
                                            f'{list(tendon_names)}')
    missing = [name for name in tendon_names if name not in index]
    if missing:
        raise RejectedInput('missing_name', f'missing tendons {missing}')
    return [index[name] for name in tendon_names]


def value_reasons(values, negative_tolerance=NEGATIVE_TOLERANCE_N):
    """Return per row of ``values`` (k, n) [N] the reason ('' if valid): finite, >= -tol."""
    values = np.asarray(values, dtype=float)
    reasons = np.full(values.shape[0], '', dtype=object)
    with np.errstate(invalid='ignore'):
        negative = np.any(values < -negative_tolerance, axis=1)
    reasons[negative] = 'negative'
    reasons[~np.all(np.isfinite(values), axis=1)] = 'non_finite'
    return reasons


def stamp_reasons(sec, nanosec, reference_ns=None, future_tolerance=FUTURE_TOLERANCE_S):
    """
    Return per stamp the reason ('' if valid) and the stamps [ns] (int64).

    ``reference_ns``: the time a stamp may not exceed by more than ``future_tolerance``
    [s] (the node's clock, a bag's log times; None or a tolerance of 0: unchecked).
    """
    sec = np.asarray(sec, dtype=np.int64).ravel()
    nanosec = np.asarray(nanosec, dtype=np.int64).ravel()
    stamps = sec * 1_000_000_000 + nanosec
    reasons = np.full(sec.size, '', dtype=object)
    if reference_ns is not None and future_tolerance:
        ahead = stamps - np.asarray(reference_ns, dtype=np.int64)
        reasons[ahead > int(future_tolerance * 1e9)] = 'stamp_future'
    reasons[(sec == 0) & (nanosec == 0)] = 'unstamped'
    reasons[(sec < 0) | (nanosec >= 1_000_000_000) | (nanosec < 0)] = 'invalid_stamp'
    return reasons, stamps


def clip_noise(values):
    """Return ``values`` with the accepted noise below zero read as 0."""
    return np.maximum(np.asarray(values, dtype=float), 0.0)


def check_tension_sample(names, values, tendon_names=TENDON_NAMES,
                         negative_tolerance=NEGATIVE_TOLERANCE_N, *, stamp=None,
                         other_lengths=(), reference_ns=None,
                         future_tolerance=FUTURE_TOLERANCE_S):
    """
    Judge one tension sample; return (tensions in ``tendon_names`` order [N], stamp ns).

    ``stamp``: (sec, nanosec) or None (not checked; the stamp returned is None).
    Checks, in order: names (``tendon_columns``), values (``value_reasons``), stamp
    (``stamp_reasons``). Raises RejectedInput with the first failing reason.
    """
    values = list(values)
    columns = tendon_columns(names, tendon_names, [len(values), *other_lengths])
    # One sample: the rules of value_reasons and stamp_reasons in scalars (a live node
    # calls this up to 1000 times a second; numpy per sample costs about 0.1 ms).
    row = [float(values[i]) for i in columns]
    reason = ''
    if not all(math.isfinite(v) for v in row):
        reason = 'non_finite'
    elif any(v < -negative_tolerance for v in row):
        reason = 'negative'
    if reason:
        raise RejectedInput(reason, f'tensions {row} N: {REASONS[reason]}')
    stamp_ns = None
    if stamp is not None:
        sec, nanosec = int(stamp[0]), int(stamp[1])
        stamp_ns = sec * 1_000_000_000 + nanosec
        if sec < 0 or not 0 <= nanosec < 1_000_000_000:
            reason = 'invalid_stamp'
        elif sec == 0 and nanosec == 0:
            reason = 'unstamped'
        elif reference_ns is not None and future_tolerance and \
                stamp_ns - int(reference_ns) > int(future_tolerance * 1e9):
            reason = 'stamp_future'
        if reason:
            raise RejectedInput(reason, f'stamp {stamp_ns * 1e-9:.9f} s: {REASONS[reason]}')
    return np.maximum(np.array(row), 0.0), stamp_ns      # clip_noise


def verdict(names, values, tendon_names=TENDON_NAMES, negative_tolerance=NEGATIVE_TOLERANCE_N,
            **kwargs):
    """Return the reason ``check_tension_sample`` rejects a sample for, '' if accepted."""
    try:
        check_tension_sample(names, values, tendon_names, negative_tolerance, **kwargs)
    except RejectedInput as err:
        return err.reason
    return ''
