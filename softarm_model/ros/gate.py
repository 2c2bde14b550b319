"""
The node's input gate: which tension inputs reach the solver, counted per reason.

Plain Python (no ROS). A JointState's names, efforts and stamp (or one Float64 per
tendon) go through the one input contract (``model.inputs.check_tension_sample``), then
through the stream's stamp checks: a stamp before the last accepted one is
``stamp_backwards``, unless it starts a new time line (a jump back of more than
``stamp_jump`` s, or ``stamp_reset_count`` such inputs in a row), which is re-anchored
and counted as a time reset. A stamp beyond ``stamp_future_tolerance`` is rejected and
not adopted, so later good inputs are not rejected.
"""
import math
import time

import numpy as np
from softarm_model.model.inputs import check_tension_sample, clip_noise, REASONS, \
    RejectedInput, SAMPLE_REASONS, value_reasons

REJECT_REASONS = SAMPLE_REASONS + ('stamp_backwards',)
NEWEST_WAIT_S = 0.02        # a flood defers an answer at most this long: >= 50 answers/s


def _quiet(level, key, text):
    """Drop a log line (a gate without a logger)."""


class InputGate:
    """Check each input; count received, accepted, rejected per reason and time resets."""

    def __init__(self, settings, log=_quiet):
        """Start counting; ``log(level, key, text)`` is the throttled log."""
        self.settings = settings
        self._log = log
        self.counts = dict.fromkeys(('received', 'accepted', 'time_resets'), 0)
        self.rejected = dict.fromkeys(REJECT_REASONS, 0)
        self.last_stamp_ns = None
        self.last_input = None          # (monotonic receipt time, stamp ns)
        self.tension_range = None       # per-tendon (min, max) of accepted tensions, in period
        self._backwards_run = 0
        self._floats = None             # Float64 inputs: the latest value per tendon

    def joint_state(self, names, efforts, stamp, now_ns=None, other_lengths=()):
        """
        Judge one JointState; return (tensions [N], stamp ns) or None if rejected.

        ``stamp``: (sec, nanosec); ``now_ns``: the node clock (None or 0: sim time not
        started, no future check); ``other_lengths``: len(position), len(velocity).
        """
        self.counts['received'] += 1
        settings = self.settings
        try:
            tensions, stamp_ns = check_tension_sample(
                names, efforts, settings.tendon_names, settings.negative_tolerance,
                stamp=stamp, other_lengths=other_lengths, reference_ns=now_ns or None,
                future_tolerance=settings.stamp_future_tolerance)
            self._check_stamp(stamp_ns)
        except RejectedInput as err:
            self.reject(err)
            return None
        self._accept(tensions, stamp_ns)
        return tensions, stamp_ns

    def tension(self, index, value, now_ns):
        """
        Judge one tendon's Float64 value; return (tensions, ``now_ns``) or None.

        None also while another tendon has no value yet (this input is still accepted).
        The node clock stamps the answer.
        """
        self.counts['received'] += 1
        row = np.array([[float(value)]])
        reason = value_reasons(row, self.settings.negative_tolerance)[0]
        if reason:
            self.reject(RejectedInput(reason, f'tensions {row[0].tolist()} N: '
                                              f'{REASONS[reason]}'))
            return None
        if self._floats is None:
            self._floats = [None] * self.settings.tendon_count
        self._floats[index] = float(clip_noise(row[0])[0])
        if any(v is None for v in self._floats):
            self.counts['accepted'] += 1    # valid, but another tendon is not known yet
            return None
        tensions = np.array(self._floats)
        self._accept(tensions, now_ns)
        return tensions, now_ns

    def reject(self, err):
        """Count a RejectedInput and log it (throttled per reason)."""
        self.rejected[err.reason] += 1
        self._log('warning', err.reason,
                  f'rejected input ({err.reason}): {err.detail} '
                  f'[{self.rejected[err.reason]} so far; the last good estimate stays]')

    def new_period(self):
        """Start a diagnostics period (the tension range)."""
        self.tension_range = None

    def _check_stamp(self, stamp_ns):
        last = self.last_stamp_ns
        if last is None or stamp_ns >= last:
            self._backwards_run = 0
            return
        self._backwards_run += 1
        reset, jump = self.settings.stamp_reset_count, self.settings.stamp_jump
        if jump and last - stamp_ns > jump * 1e9:
            self._log('warning', 'time_jump',
                      f'input stamped {(last - stamp_ns) * 1e-9:.3f} s before the last one: '
                      f'taking the new time line (controller restart or bag loop?)')
        elif reset and self._backwards_run >= reset:
            self._log('warning', None,      # once per stamp_reset_count inputs: unthrottled
                      f'{reset} consecutive inputs stamped before the last one: taking the '
                      f'new time line (controller restart or bag loop?)')
        else:
            raise RejectedInput('stamp_backwards', f'stamp {stamp_ns * 1e-9:.9f} s is before '
                                                   f'the last input {last * 1e-9:.9f} s')
        self.counts['time_resets'] += 1
        self._backwards_run = 0

    def _accept(self, tensions, stamp_ns):
        self.counts['accepted'] += 1
        self.last_stamp_ns = stamp_ns
        self.last_input = (time.monotonic(), stamp_ns)
        window = self.tension_range
        if window is None:
            self.tension_range = (tensions.copy(), tensions.copy())
        else:
            np.minimum(window[0], tensions, out=window[0])
            np.maximum(window[1], tensions, out=window[1])


class Throttle:
    """At most one log line per (severity, key) per ``period`` seconds."""

    def __init__(self, logger, period):
        """``logger``: has error, warning and info methods (an rclpy logger)."""
        self._logger = logger
        self._period = period
        self._last = {}

    def __call__(self, level, key, text):
        """Log ``text`` unless (level, key) logged within the period (key None: always)."""
        now = time.monotonic()
        if key is not None and now - self._last.get((level, key), -math.inf) < self._period:
            return
        self._last[(level, key)] = now
        # One logging call site per severity: rclpy raises ValueError if one call site
        # logs at two severities.
        if level == 'error':
            self._logger.error(text)
        elif level == 'warning':
            self._logger.warning(text)
        else:
            self._logger.info(text)


class Newest:
    """
    Answer only the newest of the inputs that wait together, through the executor.

    ``take()`` counts each input the executor hands over, ``offer(item)`` keeps a valid
    one (True if it superseded an unanswered one). The first offer triggers a guard
    condition (``trigger``, set by the node) whose callback is ``on_guard``. The executor
    runs it in its next pass, after that pass's subscription callbacks: if those took
    more inputs, more may be waiting, so it looks again a pass later; once a pass brings
    none, or the first of them has waited ``max_wait`` s (a flood that never pauses),
    ``answer(item)`` gets the newest. A burst is counted input by input and never queues
    answers.
    """

    def __init__(self, answer, max_wait=NEWEST_WAIT_S):
        """Keep ``answer(item)``; set ``trigger`` before the first offer."""
        self.answer = answer
        self.trigger = None
        self.max_wait = max_wait
        self._item = None
        self._taken = 0
        self._armed_at = None
        self._since = 0.0

    def take(self):
        """Count one input taken from the executor (valid or not)."""
        self._taken += 1

    def offer(self, item):
        """Keep ``item`` as the newest; return True if it superseded an unanswered one."""
        superseded = self._item is not None
        self._item = item
        if self._armed_at is None:
            self._armed_at = self._taken
            self._since = time.monotonic()
            self.trigger()
        return superseded

    def on_guard(self):
        """Answer the newest item once no further input came in the last executor pass."""
        if self._armed_at is None:          # not scheduled (a stray wake-up)
            return
        if self._taken > self._armed_at and time.monotonic() - self._since < self.max_wait:
            self._armed_at = self._taken
            self.trigger()
            return
        self._armed_at = None
        item, self._item = self._item, None
        if item is not None:
            self.answer(item)
