"""
Node fuzz: 10,000 random mixed messages over real topics; the node stays up and answers.

Good, noisy, malformed, non-finite, solver-breaking, future-stamped and reordered inputs are
mixed at random. Every rejection is counted under the reason the one input contract gives,
every output answers a good input with ``solve()``'s shape (1e-9 m), and the node still
answers at the end.
"""
import math

from node_helpers import assert_path, assert_tip, expected, Harness, joint_state, qos, values
import numpy as np
from softarm_model.model.inputs import check_tension_sample, verdict
from softarm_model.ros import convert as ros_convert
from softarm_model.ros.node import REJECT_REASONS

TENDONS = ('tendon_1', 'tendon_2')
NAMES = TENDONS + ('elbow', '')


def _random_message(rng, stamp, last_accepted, now):
    """Return (names, efforts, stamp ns, kind) of one random input."""
    kind = rng.choice(['sample', 'fail', 'future', 'backwards'], p=[0.8, 0.05, 0.05, 0.1])
    if kind == 'fail':
        return TENDONS, [1e300, 0.0], stamp, kind
    if kind == 'future':
        return TENDONS, [1.0, 1.0], now + 10 ** 15, kind
    if kind == 'backwards':
        return TENDONS, [1.0, 1.0], last_accepted - int(rng.integers(1, 10 ** 6)), kind
    n = int(rng.integers(0, 4))
    names = [NAMES[int(i)] for i in rng.integers(0, len(NAMES), n)] if rng.random() < 0.3 \
        else list(TENDONS[::int(rng.choice([1, -1]))])
    k = len(names) if rng.random() < 0.8 else int(rng.integers(0, 4))
    efforts = [float(v) for v in rng.uniform(-0.3, 9.0, k)]
    for i in range(k):
        if rng.random() < 0.05:
            efforts[i] = [math.nan, math.inf, -math.inf][int(rng.integers(3))]
    if rng.random() < 0.02:
        stamp = 0
    return names, efforts, stamp, 'sample'


def test_ten_thousand_random_inputs_never_kill_the_node(request):
    h = Harness(overrides={'qos.input.reliability': 'reliable', 'qos.input.depth': 100000,
                           'qos.output.depth': 100000, 'diagnostics_period': 0.25,
                           'markers.enabled': False, 'path_points': 5},
                input_qos=qos(reliable=True, depth=100000))
    request.addfinalizer(h.close)
    params = h.params()
    rng = np.random.default_rng(2026)
    good_pairs = [tuple(float(v) for v in rng.uniform(0.0, 9.0, 2)) for _ in range(12)]
    answers = {pair: expected(params, pair) for pair in good_pairs}
    now = h.now_ns()
    stamp = last_accepted = now - 5 * 10 ** 9
    reasons = dict.fromkeys(REJECT_REASONS, 0)
    good_by_stamp, sent, total, accepted = {}, {}, 0, 0
    while total < 10000:
        for _ in range(int(rng.integers(1, 300))):
            stamp += 1000
            names, efforts, at, kind = _random_message(rng, stamp, last_accepted, now)
            reason = verdict(names, efforts, TENDONS, 0.15, stamp=divmod(at, 10 ** 9),
                             reference_ns=now, future_tolerance=1.0)
            if not reason and at < last_accepted:
                reason = 'stamp_backwards'
            h.send(joint_state(efforts, at, names))
            total += 1
            if reason:
                reasons[reason] += 1
            else:
                accepted += 1
                last_accepted = at
                sent[at] = tuple(check_tension_sample(names, efforts, TENDONS, 0.15)[0])
        if rng.random() < 0.2:          # a solver failure solved: logged as an error
            stamp += 1000
            failed = h.node._counts['failed']
            h.send(joint_state((1e300, 0.0), stamp))
            total += 1
            accepted += 1
            last_accepted = stamp
            h.spin_until(lambda: h.node._counts['failed'] > failed)
        stamp += 1000                   # each batch ends on a good input, then waits for it
        pair = good_pairs[int(rng.integers(len(good_pairs)))]
        h.send(joint_state(pair[::-1], stamp, TENDONS[::-1]))
        good_by_stamp[stamp] = pair
        last_accepted = stamp
        total += 1
        accepted += 1
        h.wait_answer(stamp, timeout=30.0)

    diag = h.wait_diagnostics(lambda d: values(d['input'])['received'] == str(total))
    got = values(diag['input'])
    assert int(got['accepted']) == accepted
    for reason, count in reasons.items():
        assert int(got[f'rejected {reason}']) == count, reason
    assert got['time resets'] == '0'
    assert sum(reasons.values()) > 3000 and reasons['stamp_future'] > 100
    assert int(values(diag['solver'])['failed']) >= 5
    assert len(h.tips) == len(h.shapes) >= len(good_by_stamp)
    for tip, shape in zip(h.tips, h.shapes):
        s = ros_convert.stamp_to_ns(tip.header.stamp)
        assert shape.header.stamp == tip.header.stamp
        if s in good_by_stamp:                           # the batch ends: known answers
            want = answers[good_by_stamp[s]]
            assert_tip(tip, want)
            assert_path(shape, want, points=5)
        else:                                            # a random valid sample: its solve
            want = expected(params, sent[s])
            assert_tip(tip, want)
            assert_path(shape, want, points=5)
