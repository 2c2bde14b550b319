"""
The shape node in-process: real rclpy, real topics, answers checked against the core.

Each test starts a ShapeNode and a probe node in their own context and namespace, talks to
the node only through topics and the parameter services, and compares what comes back with
a cold ``solve`` of the same input to 1e-9 m.
"""
import math

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from node_helpers import (assert_path, assert_tip, CONFIG, DOMAIN_ID, expected, Harness,
                          joint_state, qos, TOL_M, values)
import numpy as np
import pytest
import rclpy
import rclpy.node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from softarm_model.model import load_params
from softarm_model.model.directions import infer_directions
from softarm_model.ros import convert as ros_convert
from std_msgs.msg import Float64


@pytest.fixture
def harness(request):
    """Yield a Harness built from the test's ``overrides`` marker-free parameter."""
    made = []

    def make(**kwargs):
        made.append(Harness(**kwargs))
        return made[-1]

    yield make
    for h in made:
        h.close()


TENSIONS = [(0.0, 0.0), (2.73, 0.0), (6.69, 0.0), (8.0, 2.0), (0.5, 4.0), (10.9, 0.3)]


def test_joint_state_gives_the_core_shape_and_tip_with_echoed_stamps(harness):
    h = harness()
    params = h.params()
    base = h.now_ns()
    for i, tensions in enumerate(TENSIONS):
        names = ('tendon_1', 'tendon_2') if i % 2 else ('tendon_2', 'tendon_1')
        efforts = tensions if i % 2 else tensions[::-1]      # order in the message is free
        stamp = base + i * 1_000_000
        tip, shape = h.solve_one(efforts, stamp, names)
        want = expected(params, tensions)
        assert ros_convert.stamp_to_ns(tip.header.stamp) == stamp
        assert ros_convert.stamp_to_ns(shape.header.stamp) == stamp
        assert_tip(tip, want)
        assert_path(shape, want)
    # The warm-started node answers equal cold solves: check the margin is real.
    assert h.tips and len(h.tips) == len(h.shapes) == len(TENSIONS)


def test_markers_show_backbone_and_tendons_at_plus_minus_rc(harness):
    h = harness(overrides={'markers.max_rate': 0.0, 'path_points': 9})
    params = h.params()
    stamp = h.now_ns()
    h.solve_one((6.0, 1.0), stamp)
    h.spin_until(lambda: h.markers)
    markers = h.markers[-1].markers
    want = expected(params, (6.0, 1.0))
    x, y, phi = ros_convert.curve_points(want, 9)
    assert [(m.ns, m.id) for m in markers] == [('backbone', 0), ('tendons', 1), ('tendons', 2)]
    for marker, sign in zip(markers, (0.0, 1.0, -1.0)):
        assert marker.header.frame_id == 'softarm_base'
        assert ros_convert.stamp_to_ns(marker.header.stamp) == stamp
        assert marker.type == marker.LINE_STRIP and marker.pose.orientation.w == 1.0
        got = np.array([(p.x, p.y) for p in marker.points])
        off = sign * params.tendon_offset
        np.testing.assert_allclose(got[:, 0], x - off * np.sin(phi), atol=TOL_M)
        np.testing.assert_allclose(got[:, 1], y + off * np.cos(phi), atol=TOL_M)
    # tendon_1 sits on the +y side at the base
    assert markers[1].points[0].y == pytest.approx(params.tendon_offset)


def test_path_points_resamples_the_curve(harness):
    h = harness(overrides={'path_points': 5, 'frame_id': 'arm'})
    tip, shape = h.solve_one((4.0, 0.0))
    want = expected(h.params(), (4.0, 0.0))
    assert_path(shape, want, points=5, frame='arm')
    assert_tip(tip, want, frame='arm')


def test_float64_topics_give_the_same_answer(harness):
    h = harness(overrides={'tendon_topics': ['tension_1', 'tension_2']})
    params = h.params()
    for t1, t2 in [(5.0, 1.0), (2.0, 3.5)]:
        before = len(h.tips)
        h.send(Float64(data=t2), 1)
        h.send(Float64(data=t1), 0)
        want = expected(params, (t1, t2))

        def answered():
            return any(abs(m.pose.position.y - want.tip[1]) < TOL_M for m in h.tips[before:])
        h.spin_until(answered)
        tip = [m for m in h.tips[before:] if abs(m.pose.position.y - want.tip[1]) < TOL_M][-1]
        assert_tip(tip, want)
        h.wait_answer(ros_convert.stamp_to_ns(tip.header.stamp))
        shape = next(s for s in h.shapes if s.header.stamp == tip.header.stamp)
        assert_path(shape, want)
        assert abs(ros_convert.stamp_to_ns(tip.header.stamp) - h.now_ns()) < 5e9
    h.send(Float64(data=-1.0), 0)
    h.send(Float64(data=math.nan), 1)
    diag = h.wait_diagnostics(lambda d: values(d['input'])['rejected'] == '2')
    assert values(diag['input'])['rejected negative'] == '1'
    assert values(diag['input'])['rejected non_finite'] == '1'
    assert diag['input'].level == DiagnosticStatus.WARN


def test_live_retune_through_the_parameter_services(harness, tmp_path):
    h = harness(overrides={'diagnostics_period': 0.2})
    params = h.params()
    tensions = (6.0, 1.0)
    tip, shape = h.solve_one(tensions)
    assert_tip(tip, expected(params, tensions))

    results = h.set_parameters(ei_scale=2.0, payload_mass=0.02)
    assert all(r.successful for r in results), results
    stiffer = params.replace(ei_scale=2.0, payload_mass=0.02)
    tip, shape = h.solve_one(tensions)
    assert_tip(tip, expected(stiffer, tensions))
    assert_path(shape, expected(stiffer, tensions))

    # Invalid values: rejected with a reason, the model keeps running unchanged.
    bad = [{'ei_scale': -1.0},                                # outside the descriptor range
           {'ei__calibrated_range': [5.0, 1.0]},              # ArmParams rejects it
           {'gravity': [9.81]},
           {'ae__coefficients': [1.0, math.nan]},
           {'tendon_names': ['tendon_1', 'tendon_1']},
           {'path_points': 1},
           {'qos__input__depth': 5}]                          # startup only
    for change in bad:
        (result,) = h.set_parameters(**change)
        assert not result.successful and result.reason, change
    (result,) = h.set_parameters(ei__calibrated_range=[5.0, 1.0])
    assert 'calibrated_range' in result.reason
    (result,) = h.call_set_parameters([Parameter('max_iterations', value=7.0)])
    assert not result.successful                              # a double for an int
    (result,) = h.call_set_parameters([Parameter('mu', Parameter.Type.NOT_SET)])
    assert not result.successful                              # cannot be deleted
    tip, shape = h.solve_one(tensions)
    assert_tip(tip, expected(stiffer, tensions))

    # Lossless spellings are accepted: an int for a double, a float rclpy made a string.
    results = h.call_set_parameters([Parameter('ei_scale', value=2),
                                     Parameter('tension_bias', value='1e-12'),
                                     Parameter('gravity', value=[9, 0])])
    assert all(r.successful for r in results), results
    stiffer = stiffer.replace(gravity=(9.0, 0.0), tension_bias=1e-12)
    tip, shape = h.solve_one(tensions)
    assert_tip(tip, expected(stiffer, tensions))
    results = h.call_set_parameters([Parameter('gravity', value=[9.81, 0.0]),
                                     Parameter('tension_bias', value=0.0)])
    assert all(r.successful for r in results), results

    # Re-tune from the whole params file, as `ros2 param load` does (rclpy's loader turns
    # 1.0e-10 into the string '1e-10'; the node reads it back as the float it was).
    # Startup-only entries must keep the values the node started with (here: 0.2 s).
    text = open(CONFIG, encoding='utf-8').read().replace('mu: 0.0', 'mu: 0.2')
    text = text.replace('diagnostics_period: 1.0', 'diagnostics_period: 0.2')
    assert 'mu: 0.2' in text and 'diagnostics_period: 0.2' in text
    (tmp_path / 'p.yaml').write_text(text, encoding='utf-8')
    future = h.params_client.load_parameter_file(str(tmp_path / 'p.yaml'))
    h.spin_until(future.done)
    assert all(r.successful for r in future.result().results), \
        [r.reason for r in future.result().results if not r.successful]
    from_file = load_params(str(tmp_path / 'p.yaml'))
    assert from_file.mu == 0.2
    tip, shape = h.solve_one(tensions)
    assert_tip(tip, expected(from_file, tensions, directions=(1.0, 1.0)))
    h.wait_diagnostics(lambda d: values(d['model'])['mu'] == '0.2')


def test_friction_direction_follows_the_tension_history(harness):
    threshold = 0.3
    h = harness(overrides={'mu': 0.15, 'direction_threshold': threshold})
    params = h.params()
    rng = np.random.default_rng(3)
    ramp = np.concatenate([np.linspace(1.0, 8.0, 8), np.linspace(8.0, 2.0, 7),
                           np.linspace(2.0, 6.0, 5)])
    noise = rng.uniform(-0.1, 0.1, ramp.size)            # below the threshold
    series = np.column_stack([ramp + noise, np.full(ramp.size, 0.5) + noise[::-1]])
    directions = infer_directions(series, threshold)
    assert (directions[:, 0] == -1).any() and (directions[:, 0] == 1).any()
    assert (directions[:, 1] == 1).all()                 # noise alone never flips tendon 2
    base = h.now_ns()
    for i, (tensions, dirs) in enumerate(zip(series, directions)):
        tip, shape = h.solve_one(tensions, base + i * 1000)
        assert_tip(tip, expected(params, tensions, dirs))
        assert_path(shape, expected(params, tensions, dirs))


def test_solver_failure_reports_error_and_publishes_nothing(harness):
    # AE = 10 N makes lambda^2 = 1 + 2 N / AE negative once T1 + T2 > 5 N.
    h = harness(overrides={'ae.coefficients': [10.0], 'diagnostics_period': 0.2})
    params = h.params()
    tip, _ = h.solve_one((1.0, 0.0))
    assert_tip(tip, expected(params, (1.0, 0.0)))
    count = len(h.tips)
    h.send(joint_state((3.0, 3.0), h.now_ns()))
    diag = h.wait_diagnostics(lambda d: values(d['solver'])['failed'] == '1')
    assert diag['solver'].level == DiagnosticStatus.ERROR
    assert 'nonphysical' in diag['solver'].message
    assert values(diag['solver'])['failed'] == '1'
    assert len(h.tips) == count and len(h.shapes) == count
    tip, _ = h.solve_one((1.5, 0.0))                      # and it carries on
    assert_tip(tip, expected(params, (1.5, 0.0)))


def test_out_of_range_stiffness_law_is_a_diagnostics_warning(harness):
    h = harness(overrides={'diagnostics_period': 0.2})
    h.solve_one((14.0, 0.0))
    diag = h.wait_diagnostics(lambda d: d['model'].level != DiagnosticStatus.OK)
    assert diag['model'].level == DiagnosticStatus.WARN
    assert 'calibrated' in diag['model'].message
    assert values(diag['model'])['outside calibrated range (solves)'] == '1'


def test_incompatible_viewers_show_in_diagnostics(harness):
    h = harness(overrides={'diagnostics_period': 0.2})
    diag = h.wait_diagnostics(lambda d: 'qos' in d)
    assert diag['qos'].level == DiagnosticStatus.OK          # the probe's endpoints match
    other = rclpy.Context()                                   # another participant
    rclpy.init(context=other, domain_id=DOMAIN_ID)
    try:
        viewer = rclpy.node.Node('viewer', namespace=h.namespace, context=other)
        viewer.create_subscription(
            Path, 'shape', lambda m: None,
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        viewer.create_publisher(PoseStamped, 'tendon_tensions', 1)
        diag = h.wait_diagnostics(lambda d: len(d['qos'].values) == 2)
        assert diag['qos'].level == DiagnosticStatus.WARN
        reasons = values(diag['qos'])
        assert 'transient-local' in reasons[f'{h.namespace}/shape <-> {h.namespace}/viewer']
        assert 'PoseStamped' in reasons[f'{h.namespace}/tendon_tensions <-> '
                                        f'{h.namespace}/viewer']
        viewer.destroy_node()
    finally:
        rclpy.try_shutdown(context=other)


def test_negative_tolerance_clips_noise_around_zero(harness):
    h = harness(overrides={'negative_tolerance': 0.05})
    tip, _ = h.solve_one((-0.02, 3.0))
    assert_tip(tip, expected(h.params(), (0.0, 3.0)))


def test_stamp_reset_after_consecutive_backwards_inputs(harness):
    h = harness(overrides={'stamp_reset_count': 5, 'diagnostics_period': 0.2,
                           'qos.input.reliability': 'reliable', 'qos.input.depth': 100})
    base = h.now_ns()
    h.solve_one((2.0, 0.0), base)
    for k in range(4):                                   # rejected: before the last input
        h.send(joint_state((3.0, 0.0), base - 10_000_000 + k))
    tip, _ = h.solve_one((3.0, 0.0), base - 10_000_000 + 4)   # the fifth: new time line
    diag = h.wait_diagnostics(lambda d: values(d['input'])['received'] == '6')
    assert values(diag['input'])['rejected stamp_backwards'] == '4'
    assert values(diag['input'])['time resets'] == '1'


def test_params_file_under_a_namespace_with_wildcard_key(harness, tmp_path):
    path = tmp_path / 'ns.yaml'
    path.write_text('/**/softarm_shape:\n  ros__parameters:\n    payload_mass: 0.03\n'
                    '    path_points: 7\n', encoding='utf-8')
    h = harness(cli_args=['--ros-args', '--params-file', str(path)])
    tip, shape = h.solve_one((8.0, 0.0))
    want = expected(h.params().replace(payload_mass=0.03), (8.0, 0.0))
    assert_tip(tip, want)
    assert_path(shape, want, points=7)


BAD_KINDS = ('length_mismatch', 'duplicate_name', 'unknown_name', 'missing_name',
             'non_finite', 'negative', 'stamp_backwards')


def _bad_message(kind, rng, stamp, last_good):
    t = [float(v) for v in rng.uniform(0.0, 9.0, 2)]
    if kind == 'length_mismatch':
        return joint_state(t[:1], stamp) if rng.random() < 0.5 else \
            joint_state(t + [1.0], stamp)
    if kind == 'duplicate_name':
        return joint_state(t, stamp, ('tendon_1', 'tendon_1'))
    if kind == 'unknown_name':
        return joint_state(t + [1.0], stamp, ('tendon_1', 'tendon_2', 'elbow'))
    if kind == 'missing_name':
        return joint_state(t[:1], stamp, ('tendon_2',))
    if kind == 'non_finite':
        t[int(rng.integers(2))] = [math.nan, math.inf, -math.inf][int(rng.integers(3))]
        return joint_state(t, stamp)
    if kind == 'negative':
        t[int(rng.integers(2))] = -float(rng.uniform(1e-6, 5.0))
        return joint_state(t, stamp)
    return joint_state(t, last_good - 500_000)            # stamps going backwards


def test_abuse_never_kills_the_node_nor_yields_a_wrong_shape(harness):
    h = harness(overrides={'qos.input.reliability': 'reliable', 'qos.input.depth': 100000,
                           'qos.output.depth': 100000, 'diagnostics_period': 0.25,
                           'markers.enabled': False, 'path_points': 6,
                           'negative_tolerance': 0.0,
                           'stamp_future_tolerance': 0.0},     # stamps run ahead of the clock
                input_qos=qos(reliable=True, depth=100000))
    params = h.params()
    rng = np.random.default_rng(12345)
    good_pairs = [tuple(float(v) for v in rng.uniform(0.0, 9.0, 2)) for _ in range(16)]
    answers = {pair: expected(params, pair) for pair in good_pairs}
    sent_bad = dict.fromkeys(BAD_KINDS, 0)
    good_by_stamp = {}
    stamp = last_good = h.now_ns()          # a first good input: "backwards" needs a past
    good_by_stamp[stamp] = good_pairs[0]
    h.send(joint_state(good_pairs[0], stamp))
    total = 1
    while sum(sent_bad.values()) < 10500:
        newest_good = None
        for _ in range(int(rng.integers(1, 400))):
            stamp += 1_000_000
            if rng.random() < 0.15:
                pair = good_pairs[int(rng.integers(len(good_pairs)))]
                h.send(joint_state(pair[::-1], stamp, ('tendon_2', 'tendon_1')))
                good_by_stamp[stamp] = newest_good = pair
                last_good = stamp
            else:
                kind = BAD_KINDS[int(rng.integers(len(BAD_KINDS)))]
                h.send(_bad_message(kind, rng, stamp, last_good))
                sent_bad[kind] += 1
            total += 1
        if newest_good is not None:       # pace: the batch's newest good input is answered
            h.wait_answer(last_good, timeout=30.0)
    stamp += 1_000_000                    # a last good one, after everything else
    h.send(joint_state(good_pairs[0], stamp))
    good_by_stamp[stamp] = good_pairs[0]
    total += 1
    h.wait_answer(stamp, timeout=30.0)

    diag = h.wait_diagnostics(lambda d: values(d['input'])['received'] == str(total))
    got = values(diag['input'])
    assert int(got['received']) == total
    assert int(got['accepted']) == len(good_by_stamp)
    for kind in BAD_KINDS:
        assert int(got[f'rejected {kind}']) == sent_bad[kind], kind
    assert int(got['rejected']) == sum(sent_bad.values()) >= 10000
    assert got['time resets'] == '0'

    # Every output answers a good input, with that input's shape.
    assert len(h.tips) == len(h.shapes) >= 20
    seen = set()
    for tip, shape in zip(h.tips, h.shapes):
        s = ros_convert.stamp_to_ns(tip.header.stamp)
        assert shape.header.stamp == tip.header.stamp
        assert s in good_by_stamp and s not in seen
        seen.add(s)
        want = answers[good_by_stamp[s]]
        assert_tip(tip, want)
        assert_path(shape, want, points=6)
    solver = values(diag['solver'])
    assert int(solver['published']) == len(h.tips)
    assert int(solver['published']) + int(solver['superseded (newer input waiting)']) == \
        len(good_by_stamp)
