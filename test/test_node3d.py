"""
The shape node on 3-D params files (issue 11): N tensions in, 3-D shape and tip out.

Real rclpy over real topics (node_helpers.Harness) with config/i_support_3t.yaml (three
tendons 120 deg apart) and config/soromox.yaml (tapered, two tendons, passive tip): the
node's tip_pose and shape equal a cold ``solve`` to 1e-9 m, positions and quaternions.
"""
import math
import os
import re

from node_helpers import DOMAIN_ID, expected, Harness, joint_state, ROOT, TOL_M, values
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from softarm_model.model import load_params
from softarm_model.model.directions import infer_directions
from softarm_model.ros import convert as ros_convert
from softarm_model.ros.node import ShapeNode
from std_msgs.msg import Float64

THREE = os.path.join(ROOT, 'config', 'i_support_3t.yaml')
SOROMOX = os.path.join(ROOT, 'config', 'soromox.yaml')
NAMES = ('tendon_1', 'tendon_2', 'tendon_3')


def any_namespace(path, tmp_path):
    """Return a copy of a params file keyed ``/**/softarm_shape`` (the harness namespaces)."""
    text, count = re.subn(r'(?m)^(/\*\*/)?softarm_shape:', '/**/softarm_shape:',
                          open(path, encoding='utf-8').read())
    assert count == 1
    out = tmp_path / os.path.basename(path)
    out.write_text(text, encoding='utf-8')
    return str(out)


@pytest.fixture
def harness(tmp_path):
    """Yield a maker of Harnesses started from a params file (closed afterwards)."""
    made = []

    def make(path=THREE, **overrides):
        made.append(Harness(overrides=overrides, cli_args=[
            '--ros-args', '--params-file', any_namespace(path, tmp_path)]))
        return made[-1]

    yield make
    for h in made:
        h.close()


def assert_tip3(msg, result):
    """Check a PoseStamped against a 3-D result's tip: position and quaternion to TOL_M."""
    assert msg.header.frame_id == 'softarm_base'
    position, quaternion = ros_convert.pose_to_arrays(msg.pose)
    np.testing.assert_allclose(position, result.tip[:3], rtol=0, atol=TOL_M)
    np.testing.assert_allclose(quaternion, result.tip[3:], rtol=0, atol=TOL_M)


def assert_path3(msg, result):
    """Check a Path against a 3-D result's nodes: positions and quaternions to TOL_M."""
    positions, quaternions = ros_convert.path_to_poses(msg)
    want = np.stack([result.x, result.y, result.z], axis=-1)
    np.testing.assert_allclose(positions, want, rtol=0, atol=TOL_M)
    np.testing.assert_allclose(quaternions, result.quaternion, rtol=0, atol=TOL_M)


def test_three_tendons_give_the_core_shape_and_tip(harness):
    h = harness()
    params = load_params(THREE)
    base = h.now_ns()
    samples = [(0.0, 0.0, 0.0), (5.0, 0.0, 0.0), (5.0, 2.0, 0.0), (1.0, 6.0, 3.0),
               (8.0, 8.5, 2.5), (0.2, 0.1, 9.0)]
    for i, tensions in enumerate(samples):
        order = (2, 0, 1) if i % 2 else (0, 1, 2)           # order in the message is free
        names = [NAMES[k] for k in order]
        efforts = [tensions[k] for k in order]
        stamp = base + i * 1_000_000
        tip, shape = h.solve_one(efforts, stamp, names)
        want = expected(params, tensions)                   # cold; the node warm-starts
        assert ros_convert.stamp_to_ns(tip.header.stamp) == stamp
        assert_tip3(tip, want)
        assert_path3(shape, want)
    assert len(h.tips) == len(h.shapes) == len(samples)


def test_equal_tensions_hang_straight_and_one_tendon_bends_toward_its_azimuth(harness):
    h = harness()
    params = load_params(THREE)
    tip, shape = h.solve_one((4.0, 4.0, 4.0), names=NAMES)
    position, quaternion = ros_convert.pose_to_arrays(tip.pose)
    assert abs(position[1]) < 1e-12 and abs(position[2]) < 1e-12
    assert 0.1 < position[0] < params.length                # compressed, along +x
    np.testing.assert_allclose(quaternion, [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    positions, _ = ros_convert.path_to_poses(shape)
    assert np.abs(positions[:, 1:]).max() < 1e-12
    for k, tendon in enumerate(params.tendons):
        tensions = [0.0, 0.0, 0.0]
        tensions[k] = 6.0
        tip, _ = h.solve_one(tensions, names=NAMES)
        position, _ = ros_convert.pose_to_arrays(tip.pose)
        assert math.hypot(position[1], position[2]) > 0.02          # a real bend
        azimuth = math.atan2(position[2], position[1])
        assert abs(math.remainder(azimuth - tendon.angle, 2 * math.pi)) < 1e-9
        assert_tip3(tip, expected(params, tensions))


def test_friction_follows_each_tendons_direction_of_motion(harness):
    """Pull tendon_2 up and release it while the others sit still (mu > 0, eq. 1)."""
    h = harness(mu=0.2)
    params = load_params(THREE).replace(mu=0.2)
    ramp = np.concatenate([np.linspace(1.0, 7.0, 6), np.linspace(7.0, 2.0, 6)])
    series = np.column_stack([np.full(ramp.size, 0.5), ramp, np.full(ramp.size, 1.5)])
    directions = infer_directions(series, params.direction_threshold)
    assert (directions[:, 1] == -1).any() and (directions[:, [0, 2]] == 1).all()
    base = h.now_ns()
    released = None
    for i, (tensions, dirs) in enumerate(zip(series, directions)):
        tip, shape = h.solve_one(tensions, base + i * 1000, NAMES)
        want = expected(params, tensions, dirs)
        assert_tip3(tip, want)
        assert_path3(shape, want)
        if dirs[1] < 0:
            released = (tip, expected(params, tensions))
    # the release branch differs from the pulling one by more than the tolerance
    position, _ = ros_convert.pose_to_arrays(released[0].pose)
    assert np.abs(position - released[1].tip[:3]).max() > 1e-6


def test_wrong_missing_and_extra_names_are_rejected_and_counted(harness):
    h = harness(**{'qos.input.depth': 100, 'qos.input.reliability': 'reliable'})
    params = load_params(THREE)
    stamp = h.now_ns()
    bad = [(('tendon_1', 'tendon_2'), (1.0, 2.0), 'missing_name'),
           (NAMES + ('tendon_4',), (1.0, 2.0, 3.0, 4.0), 'unknown_name'),
           (('a', 'b', 'c'), (1.0, 2.0, 3.0), 'unknown_name'),
           (('tendon_1', 'tendon_1', 'tendon_3'), (1.0, 2.0, 3.0), 'duplicate_name'),
           (NAMES, (1.0, 2.0), 'length_mismatch')]
    for i, (names, efforts, _) in enumerate(bad):
        h.send(joint_state(efforts, stamp + i, names))
    tip, shape = h.solve_one((3.0, 1.0, 0.0), stamp + 100, NAMES)
    assert len(h.tips) == 1                                 # nothing answered the bad ones
    assert_tip3(tip, expected(params, (3.0, 1.0, 0.0)))
    ranged = 'tendon_1 tension range in period [N]'
    diag = h.wait_diagnostics(lambda d: values(d['input'])['rejected'] == str(len(bad)) and
                              ranged in values(d['solver']))
    got = values(diag['input'])
    for reason in ('missing_name', 'unknown_name', 'duplicate_name', 'length_mismatch'):
        assert got[f'rejected {reason}'] == str(sum(r == reason for *_, r in bad)), reason
    solver = values(diag['solver'])
    assert solver['tendon_3 tension [N]'] == '0'
    assert solver['tendon_1 direction'] == 'pulling'
    assert solver[ranged] == '[3.0, 3.0]'
    model = values(diag['model'])
    assert model['model'] == 'spatial' and model['tendons'] == str(list(NAMES))


def test_markers_draw_each_tendon_at_its_angle_and_offset(harness):
    h = harness(**{'markers.max_rate': 0.0})
    params = load_params(THREE)
    tensions = (6.0, 1.0, 2.0)
    h.solve_one(tensions, names=NAMES)
    h.spin_until(lambda: h.markers)
    markers = h.markers[-1].markers
    assert [(m.ns, m.id) for m in markers] == [('backbone', 0), ('tendons', 1),
                                               ('tendons', 2), ('tendons', 3)]
    want = expected(params, tensions)
    centre = np.stack([want.x, want.y, want.z], axis=-1)
    got = np.array([(p.x, p.y, p.z) for p in markers[0].points])
    np.testing.assert_allclose(got, centre, atol=TOL_M)
    for marker, tendon in zip(markers[1:], params.tendons):
        got = np.array([(p.x, p.y, p.z) for p in marker.points])
        c, s = tendon.direction
        path = centre + tendon.offset * (c * want.rotation[:, :, 1] + s * want.rotation[:, :, 2])
        np.testing.assert_allclose(got, path, atol=TOL_M)
        # at the base the tendon sits at its angle in the y-z plane, offset 0.03 m
        np.testing.assert_allclose(got[0], [0.0, 0.03 * c, 0.03 * s], atol=1e-15)


def test_soromox_tentacle_runs_with_tendons_ending_at_their_anchor(harness):
    h = harness(SOROMOX, **{'markers.max_rate': 0.0, 'path_points': 25})
    params = load_params(SOROMOX)
    for tensions in [(0.0, 0.0), (1.5, 0.0), (0.4, 1.2)]:
        tip, shape = h.solve_one(tensions, names=('tendon_1', 'tendon_2'))
        want = expected(params, tensions)
        assert_tip3(tip, want)
        grid = np.linspace(0.0, params.length, 25)
        positions, quaternions = ros_convert.path_to_poses(shape)
        np.testing.assert_allclose(positions, want.points_at(grid), atol=TOL_M)
        np.testing.assert_allclose(np.linalg.norm(quaternions, axis=1), 1.0, atol=1e-12)
    h.spin_until(lambda: len(h.markers) >= 3)
    markers = h.markers[-1].markers
    assert len(markers) == 3
    for marker, tendon in zip(markers[1:], params.tendons):
        k = int(np.flatnonzero(np.isclose(want.X, tendon.anchor))[0])
        c, s = tendon.direction
        end = np.array([want.x[k], want.y[k], want.z[k]]) + tendon.offset_at(tendon.anchor) * (
            c * want.rotation[k, :, 1] + s * want.rotation[k, :, 2])
        last = marker.points[-1]
        np.testing.assert_allclose([last.x, last.y, last.z], end, atol=TOL_M)
        assert len(marker.points) == 1 + sum(grid < tendon.anchor)


def test_float64_topics_carry_three_tendons(harness):
    h = harness(tendon_topics=['t1', 't2', 't3'])
    params = load_params(THREE)
    for i, value in enumerate((2.0, 0.5, 4.0)):
        h.send(Float64(data=value), i)
    h.spin_until(lambda: h.tips)
    assert_tip3(h.tips[-1], expected(params, (2.0, 0.5, 4.0)))


def test_3d_keys_are_read_at_startup_and_tendon_names_must_repeat_the_list(harness):
    h = harness(**{'goals.enabled': True})
    params = load_params(THREE)
    # The controller side serves the 3-D file too (test_node_goals checks its answers).
    topics = {name for name, _ in h.node.get_topic_names_and_types()}
    assert all(any(t.endswith(end) for t in topics)
               for end in ('/tip_jacobian', '/tip_goal', '/tension_setpoint')), topics
    tip, _ = h.solve_one((1.0, 0.0, 2.0), names=NAMES)
    assert_tip3(tip, expected(params, (1.0, 0.0, 2.0)))
    (result,) = h.set_parameters(**{'tendons__tendon_1__angle': 0.5})
    assert not result.successful and 'startup' in result.reason
    (result,) = h.set_parameters(**{'tendons__tendon_1__angle': 0.0})      # same value: ok
    assert result.successful, result.reason
    (result,) = h.set_parameters(**{'tendons__tendon_1__offset_slope': 0.01})   # unset
    assert not result.successful and 'startup' in result.reason
    (result,) = h.call_set_parameters([Parameter('body.radius', Parameter.Type.NOT_SET)])
    assert result.successful, result.reason                 # unset stays unset
    (result,) = h.set_parameters(tendon_names=['tendon_1', 'tendon_2'])
    assert not result.successful and 'tendon_names' in result.reason
    (result,) = h.set_parameters(mu=0.1)                    # model values stay live
    assert result.successful, result.reason
    tip, _ = h.solve_one((1.0, 0.0, 2.0), names=NAMES)
    assert_tip3(tip, expected(params.replace(mu=0.1), (1.0, 0.0, 2.0)))


def test_contradicting_tendon_names_refuse_to_start():
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    try:
        for names in (['tendon_1', 'tendon_2'], ['tendon_3', 'tendon_2', 'tendon_1']):
            with pytest.raises(ValueError, match='tendon_names .* contradicts tendons.names'):
                ShapeNode(context=context, cli_args=['--ros-args', '--params-file', THREE],
                          parameter_overrides=[Parameter('tendon_names', value=names)])
        node = ShapeNode(context=context, cli_args=['--ros-args', '--params-file', THREE],
                         parameter_overrides=[Parameter('tendon_names', value=list(NAMES))])
        assert node.get_parameter('tendon_names').value == list(NAMES)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
