"""
The node's pure pieces without a ROS graph: message <-> array conversion, CDR twins, ranges.

``ros_convert`` is shared with the bag tools, so its message builders and their serialized
twins must agree exactly; the parameter table the node declares must agree with ArmParams.
"""
import math
import os

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from node_helpers import CONFIG, ROOT
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
from softarm_model.model import (ArmParams, from_ros_parameters, load_params,
                                 MODEL_PARAMETER_NAMES, read_ros_parameters, solve)
from softarm_model.ros import convert as ros_convert
from softarm_model.ros.node import MODEL_PARAMETERS, NODE_PARAMETERS, qos_profile, Settings
from visualization_msgs.msg import MarkerArray


@pytest.fixture(scope='module')
def result():
    """Return one solved shape."""
    return solve(ArmParams(), [6.0, 1.5])


def test_quaternion_is_a_rotation_about_z():
    for phi in (-2.5, -0.3, 0.0, 0.7, 3.1):
        q = ros_convert.quaternion_about_z(phi)
        assert (q.x, q.y) == (0.0, 0.0)
        assert math.isclose(q.z ** 2 + q.w ** 2, 1.0)
        assert math.isclose(ros_convert.yaw_from_quaternion(q), phi, abs_tol=1e-15)


def test_stamps_round_trip():
    for ns in (0, 1, 999_999_999, 1_797_157_000_123_456_789):
        t = ros_convert.stamp_from_ns(ns)
        assert ros_convert.stamp_to_ns(t) == ns and 0 <= t.nanosec < 1_000_000_000


@pytest.mark.parametrize('frame', ['', 'b', 'ab', 'abc', 'softarm_base', 'wörld'])
@pytest.mark.parametrize('points', [0, 2, 7])
def test_cdr_twins_deserialize_to_the_same_messages(result, frame, points):
    stamp = 1_797_157_000_123_456_789
    store = get_typestore(Stores.ROS2_JAZZY)
    cases = [(ros_convert.path_from_result, (result, stamp, frame, points), Path,
              'nav_msgs/msg/Path'),
             (ros_convert.tip_pose_from_result, (result, stamp, frame), PoseStamped,
              'geometry_msgs/msg/PoseStamped'),
             (ros_convert.markers_from_result, (result, 0.03, stamp, frame, points, 0.002),
              MarkerArray, 'visualization_msgs/msg/MarkerArray')]
    for build, args, kind, name in cases:
        data = build(*args, serialized=True)
        assert isinstance(data, bytes)
        assert deserialize_message(data, kind) == build(*args)
        store.deserialize_cdr(data, name)          # strict: exact length, alignment


@pytest.fixture(scope='module')
def result3d():
    """Return one 3-D shape: the tentacle (taper, tendons anchored short of the tip)."""
    params = load_params(os.path.join(ROOT, 'config', 'soromox.yaml'))
    return params, solve(params, [1.2, 0.4])


@pytest.mark.parametrize('frame', ['', 'abc', 'softarm_base'])
@pytest.mark.parametrize('points', [0, 2, 7, 41])
def test_3d_cdr_twins_deserialize_to_the_same_messages(result3d, frame, points):
    """The CDR twins are exact for 3-D results too (z, full quaternions, N tendon paths)."""
    params, result = result3d
    stamp = 1_797_157_000_123_456_789
    store = get_typestore(Stores.ROS2_JAZZY)
    cases = [(ros_convert.path_from_result, (result, stamp, frame, points), Path,
              'nav_msgs/msg/Path'),
             (ros_convert.tip_pose_from_result, (result, stamp, frame), PoseStamped,
              'geometry_msgs/msg/PoseStamped'),
             (lambda *a, **k: ros_convert.markers_from_result(*a, **k,
                                                              tendons=params.arm_tendons),
              (result, 0.03, stamp, frame, points, 0.002), MarkerArray,
              'visualization_msgs/msg/MarkerArray')]
    for build, args, kind, name in cases:
        data = build(*args, serialized=True)
        assert deserialize_message(data, kind) == build(*args)
        store.deserialize_cdr(data, name)


def test_3d_frames_resample_on_the_curve_with_unit_quaternions(result3d):
    params, result = result3d
    grid = np.linspace(0.0, params.length, 13)
    positions, quaternions = ros_convert.frames_at(result, grid)
    np.testing.assert_allclose(positions, result.points_at(grid), atol=0)
    np.testing.assert_allclose(np.linalg.norm(quaternions, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(positions[-1], result.tip[:3], atol=1e-15)
    np.testing.assert_allclose(quaternions[-1], result.tip[3:], atol=1e-15)
    # at the nodes the interpolated frames are the solver's
    rotation = ros_convert.rotation_from_quaternion(result.quaternion)
    np.testing.assert_allclose(rotation, result.rotation, atol=1e-12)


def test_planar_file_through_the_3d_path_gives_the_planar_messages():
    """softarm.yaml solved by the 3-D rod: the same poses as the planar builders (1e-9 m)."""
    params = ArmParams()
    planar, spatial = solve(params, [6.0, 1.5]), solve(params, [6.0, 1.5], model='spatial')
    a = ros_convert.path_to_poses(ros_convert.path_from_result(planar, 1, 'f'))
    b = ros_convert.path_to_poses(ros_convert.path_from_result(spatial, 1, 'f'))
    for got, want in zip(b, a):
        np.testing.assert_allclose(got, want, atol=1e-9)
    tendons = ros_convert.markers_from_result(spatial, 0.03, 1, 'f', tendons=params.arm_tendons)
    reference = ros_convert.markers_from_result(planar, 0.03, 1, 'f')
    for got, want in zip(tendons.markers, reference.markers):
        np.testing.assert_allclose([(p.x, p.y, p.z) for p in got.points],
                                   [(p.x, p.y, p.z) for p in want.points], atol=1e-9)


def test_path_starts_at_the_base_and_ends_at_the_tip(result):
    path = ros_convert.path_from_result(result, 5, 'softarm_base')
    x, y, phi = ros_convert.path_to_arrays(path)
    assert x.size == result.X.size and (x[0], y[0], phi[0]) == (0.0, 0.0, 0.0)
    np.testing.assert_allclose((x[-1], y[-1], phi[-1]), result.tip, atol=1e-15)
    assert all(p.header == path.header for p in path.poses)


def test_resample_keeps_the_ends_and_interpolates(result):
    x, y, phi = ros_convert.resample(result.X, result.x, result.y, result.phi, 5)
    assert x.size == 5
    np.testing.assert_allclose((x[-1], y[-1], phi[-1]), result.tip, atol=1e-15)
    assert ros_convert.resample(result.X, result.x, result.y, result.phi, 0)[0] is not None
    with pytest.raises(ValueError):
        ros_convert.resample(result.X, result.x, result.y, result.phi, 1)


def test_curve_points_resample_as_accurately_as_the_solver():
    params = ArmParams()
    coarse = solve(params, [8.0, 1.0])
    fine = solve(params.replace(nodes=1601), [8.0, 1.0])
    x, y, phi = ros_convert.curve_points(coarse, 7)
    grid = np.linspace(0.0, params.length, 7)
    want = fine.points_at(grid)
    assert np.abs(x - want[:, 0]).max() < 1e-6 and np.abs(y - want[:, 1]).max() < 1e-6
    np.testing.assert_allclose(phi, np.interp(grid, fine.X, fine.phi), atol=2e-3)
    assert ros_convert.curve_points(coarse, 0)[0] is coarse.x
    with pytest.raises(ValueError):
        ros_convert.curve_points(coarse, 1)


def test_tendon_paths_sit_at_plus_minus_rc_along_the_normal(result):
    (x1, y1), (x2, y2) = ros_convert.tendon_paths(result.x, result.y, result.phi, 0.03)
    assert y1[0] == pytest.approx(0.03) and y2[0] == pytest.approx(-0.03)
    np.testing.assert_allclose(np.hypot(x1 - result.x, y1 - result.y), 0.03)
    tangent = np.stack([np.cos(result.phi), np.sin(result.phi)])
    np.testing.assert_allclose(np.einsum('ij,ij->j', tangent,
                                         np.stack([x1 - result.x, y1 - result.y])), 0,
                               atol=1e-15)


def _js(names, efforts):
    msg = JointState(name=list(names), effort=list(efforts))
    msg.header.stamp.sec = 1
    return msg


@pytest.mark.parametrize('names, efforts, reason', [
    (['tendon_1', 'tendon_2'], [1.0], 'length_mismatch'),
    (['tendon_1'], [1.0, 2.0], 'length_mismatch'),
    (['tendon_1', 'tendon_1'], [1.0, 2.0], 'duplicate_name'),
    (['tendon_1', 'tendon_2', 'x'], [1.0, 2.0, 3.0], 'unknown_name'),
    (['tendon_2'], [1.0], 'missing_name'),
    ([], [], 'missing_name'),
    (['tendon_1', 'tendon_2'], [math.nan, 1.0], 'non_finite'),
    (['tendon_1', 'tendon_2'], [1.0, math.inf], 'non_finite'),
    (['tendon_1', 'tendon_2'], [1.0, -0.2], 'negative'),
])
def test_bad_joint_states_are_rejected_with_their_reason(names, efforts, reason):
    with pytest.raises(ros_convert.RejectedInput) as err:
        ros_convert.tensions_from_joint_state(_js(names, efforts), ('tendon_1', 'tendon_2'))
    assert err.value.reason == reason and reason in ros_convert.REJECT_REASONS


def test_joint_state_is_matched_by_name():
    got = ros_convert.tensions_from_joint_state(_js(['b', 'a'], [2.0, 1.0]), ('a', 'b'))
    assert got.tolist() == [1.0, 2.0]
    got = ros_convert.tensions_from_joint_state(_js(['a', 'b'], [-0.01, 1.0]), ('a', 'b'),
                                                negative_tolerance=0.02)
    assert got.tolist() == [0.0, 1.0]


def test_declared_ranges_match_what_armparams_accepts():
    assert set(MODEL_PARAMETERS) == set(MODEL_PARAMETER_NAMES)
    for name, (description, value_range) in MODEL_PARAMETERS.items():
        assert description
        if value_range is None:
            continue
        low, high = value_range
        step = 1 if isinstance(low, int) else max(1e-6, 1e-6 * abs(high))
        from_ros_parameters({name: high})                    # the ends are valid ...
        if name not in ('length', 'tendon_offset', 'tolerance', 'ei_scale'):
            from_ros_parameters({name: low})                 # ... bar the open ones
        for bad in (low - step, high + step):                # and beyond them is not
            with pytest.raises(ValueError, match=name):
                from_ros_parameters({name: bad})


def test_node_settings_and_qos_validation():
    assert Settings.from_values({k: v[0] for k, v in NODE_PARAMETERS.items()
                                 if k in ('frame_id', 'tendon_names', 'path_points')})
    for bad in ({'frame_id': ''}, {'tendon_names': ['a']}, {'tendon_names': ['a', 'a']},
                {'tendon_names': ['a', '']}, {'path_points': 1}):
        with pytest.raises(ValueError):
            Settings.from_values(bad)
    assert qos_profile('best_effort', 'keep_last', 1).depth == 1
    with pytest.raises(ValueError, match='reliability'):
        qos_profile('sometimes', 'keep_last', 1)


def test_shipped_params_file_lists_every_node_parameter_at_its_default():
    shipped = read_ros_parameters(CONFIG)
    for name, (default, *_) in NODE_PARAMETERS.items():
        if name in ('tendon_topics', 'online.parameters'):
            assert name not in shipped                     # unset: JointState input, off
        else:
            assert shipped[name] == default, name


def test_params_file_schema_knows_every_node_parameter():
    """The CLI's params schema (model.NODE_KEYS) and the node's declarations name the same keys."""
    from softarm_model.model.params import NODE_KEYS
    assert set(NODE_KEYS) - {'use_sim_time', 'start_type_description_service'} == \
        set(NODE_PARAMETERS)
