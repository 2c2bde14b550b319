"""
The node's diagnostics: the solver, input, model, qos and internal statuses of a period.

Plain Python (no ROS): each builder returns a ``Status`` (level, section, message, values)
and ``ShapeNode`` turns it into a ``diagnostic_msgs/DiagnosticStatus`` named
``<node>: <section>``. Levels are DiagnosticStatus's: OK 0, WARN 1, ERROR 2.
"""
from collections import namedtuple
import math
import time

import numpy as np
from softarm_model.model import Status as SolveStatus

OK, WARN, ERROR = 0, 1, 2
Status = namedtuple('Status', 'level section message values')


class Window:
    """Count, mean and max of a duration over one diagnostics period."""

    def __init__(self):
        """Start empty."""
        self.reset()

    def reset(self):
        """Forget the period."""
        self.count, self.total, self.max, self.last = 0, 0.0, 0.0, math.nan

    def add(self, value):
        """Add one duration [s]."""
        self.count += 1
        self.total += value
        self.max = max(self.max, value)
        self.last = value

    def mean(self):
        """Return the mean duration (NaN if none)."""
        return self.total / self.count if self.count else math.nan


def fmt(value):
    """Return a diagnostics value as text (floats to 6 significant digits)."""
    if isinstance(value, float):
        return f'{value:.6g}'
    if hasattr(value, 'tolist'):
        value = value.tolist()
    return str(value)


class Diagnostics:
    """Build the statuses of one period from the gate and the publisher, then start anew."""

    def __init__(self, gate, publisher, guard=None):
        """``gate``: the InputGate; ``publisher``: the ShapePublisher; ``guard``: CallbackGuard."""
        self.gate = gate
        self.publisher = publisher
        self.guard = guard
        self._internal_seen = 0
        self._start = time.monotonic()
        self._at_start = self._totals()

    def _totals(self):
        return {'accepted': self.gate.counts['accepted'],
                'rejected': sum(self.gate.rejected.values())}

    def statuses(self, now_ns, settings, params, qos_problems=()):
        """Return [solver, input, model, qos, internal] of the period; start a new period."""
        elapsed = max(time.monotonic() - self._start, 1e-9)
        statuses = [self.solver(settings), self.inputs(now_ns, elapsed, settings),
                    self.model(settings, params), qos(qos_problems), self.internal()]
        self._start = time.monotonic()
        self._at_start = self._totals()
        self.gate.new_period()
        self.publisher.new_period()
        return statuses

    def internal(self):
        """Return the internal status: exceptions the callback guard caught (ERROR if new)."""
        guard = self.guard
        count = 0 if guard is None else guard.count
        new, self._internal_seen = count - self._internal_seen, count
        values = {'internal_error': count}
        if not count:
            return Status(OK, 'internal', 'no internal errors', values)
        values['last internal error'] = guard.last
        if new:
            return Status(ERROR, 'internal', f'{new} internal errors in the last period '
                                             f'(last: {guard.last}); the node goes on', values)
        return Status(WARN, 'internal', f'{count} internal errors since start, none in the '
                                        f'last period', values)

    def solver(self, settings):
        """Return the solver status: solve and output times, totals, the last solve."""
        pub = self.publisher
        solve_w, output_w = pub.window['solve'], pub.window['output']
        counts = pub.counts
        values = {'solves in period': solve_w.count,
                  'solve time last [ms]': solve_w.last * 1e3,
                  'solve time mean [ms]': solve_w.mean() * 1e3,
                  'solve time max [ms]': solve_w.max * 1e3,
                  'output time mean [ms]': output_w.mean() * 1e3,
                  'output time max [ms]': output_w.max * 1e3,
                  'solved': counts['solved'], 'failed': counts['failed'],
                  'published': counts['published'],
                  'superseded (newer input waiting)': counts['superseded'],
                  'not answered (lifecycle inactive)': counts['inactive']}
        if pub.last_result is None:
            return Status(OK, 'solver', 'no input yet', values)
        status, iterations, residual, tensions, directions = pub.last_result
        values.update({'status': SolveStatus(status).name.lower(), 'iterations': iterations,
                       'tip residual [N m]': residual,
                       'tensions [N]': np.asarray(tensions).tolist(),
                       'directions': np.asarray(directions).astype(int).tolist()})
        names = settings.tendon_names
        for name, tension, direction in zip(names, tensions, directions):
            values[f'{name} tension [N]'] = float(tension)
            values[f'{name} direction'] = 'pulling' if direction > 0 else 'releasing'
        if self.gate.tension_range is not None:
            for name, low, high in zip(names, *self.gate.tension_range):
                values[f'{name} tension range in period [N]'] = [float(low), float(high)]
        if pub.window_failures:
            failures = ', '.join(f'{k}: {n}' for k, n in sorted(pub.window_failures.items()))
            return Status(ERROR, 'solver', f'solve failed in the last period ({failures}); '
                                           f'nothing published for those inputs', values)
        if status != SolveStatus.OK:
            return Status(ERROR, 'solver',
                          f'last solve failed: {SolveStatus(status).name.lower()}', values)
        return Status(OK, 'solver', 'converged', values)

    def inputs(self, now_ns, elapsed, settings):
        """Return the input status: rate, counts per reason, input age, timeout."""
        counts, last = self.gate.counts, self._at_start
        rejected_total = sum(self.gate.rejected.values())
        values = {'rate [Hz]': (counts['accepted'] - last['accepted']) / elapsed,
                  'received': counts['received'], 'accepted': counts['accepted'],
                  'rejected': rejected_total, 'time resets': counts['time_resets']}
        values.update({f'rejected {reason}': n for reason, n in self.gate.rejected.items()})
        new_rejected = rejected_total - last['rejected']
        if self.gate.last_input is None:
            values['rejected in period'] = new_rejected
            return Status(WARN if rejected_total else OK, 'input', 'no valid input yet',
                          values)
        received_at, stamp_ns = self.gate.last_input
        since = time.monotonic() - received_at
        values['input age [s]'] = (now_ns - stamp_ns) * 1e-9
        values['since last input [s]'] = since
        values['rejected in period'] = new_rejected
        timeout = settings.input_timeout
        if timeout and since > timeout:
            return Status(WARN, 'input', f'no valid input for {since:.1f} s', values)
        if new_rejected:
            return Status(WARN, 'input', f'rejected {new_rejected} inputs in the last period',
                          values)
        return Status(OK, 'input', f'receiving at {values["rate [Hz]"]:.1f} Hz', values)

    def model(self, settings, params):
        """Return the model status: calibrated ranges and solves outside them."""
        pub = self.publisher
        values = {'model': 'spatial' if params.spatial else 'planar',
                  'tendons': list(settings.tendon_names)}
        if params.body is None:
            values.update({'ei calibrated range [N]': list(params.ei.calibrated_range),
                           'ae calibrated range [N]': list(params.ae.calibrated_range)})
        else:
            values['body'] = f'{params.body.kind} at stations {list(params.body.stations)} m'
        values.update({'outside calibrated range (solves)': pub.counts['out_of_range'],
                       'outside calibrated range in period': pub.window_out_of_range,
                       'mu': params.mu,
                       'direction_threshold [N]': params.direction_threshold})
        if pub.window_out_of_range:
            return Status(WARN, 'model', 'stiffness law evaluated outside its calibrated '
                                         'tension range', values)
        return Status(OK, 'model', 'within calibrated range', values)


def qos(problems):
    """Return the qos status of (topic, peer, reason) endpoints that cannot talk to ours."""
    values = {f'{topic} <-> {peer}': reason for topic, peer, reason in problems}
    if not problems:
        return Status(OK, 'qos', 'all matched endpoints compatible', values)
    return Status(WARN, 'qos', f'{len(problems)} endpoint(s) with incompatible QoS or type: '
                               f'no data flows to or from them', values)


def incompatibility(pub, sub):
    """
    Return why publisher QoS ``pub`` cannot serve subscription QoS ``sub`` ('' if it can).

    Each is (reliability, durability) as short names ('best_effort', 'transient_local', ...).
    Only these two are compared: the node never sets deadlines or liveliness, and
    graph-discovered profiles spell "unset" differently from local ones.
    """
    reasons = []
    if pub[0] == 'best_effort' and sub[0] == 'reliable':
        reasons.append('best-effort publisher, reliable subscription')
    if pub[1] == 'volatile' and sub[1] == 'transient_local':
        reasons.append('volatile publisher, transient-local subscription')
    return '; '.join(reasons)
