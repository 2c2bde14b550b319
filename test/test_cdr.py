"""
The one CDR codec (``bag.cdr``): the bytes of every message we write equal rclpy's.

rclpy's ``serialize_message`` (rmw_fastrtps) leaves its alignment padding uninitialised
(the values change from run to run) and may add a few bytes after the last field. So the
comparison is: same length up to those trailing bytes, every field byte equal, and our
padding zero.
"""
import os

from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import Path
from node_helpers import ROOT
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
from softarm_model.analysis.simulate import hold_profile, simulate
from softarm_model.bag import cdr, prediction_topics, recording_topics
from softarm_model.model import ArmParams, load_params, solve
from softarm_model.ros import convert as ros_convert
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray

CLASSES = {'sensor_msgs/msg/JointState': JointState, 'nav_msgs/msg/Path': Path,
           'geometry_msgs/msg/PoseStamped': PoseStamped, 'std_msgs/msg/Float64': Float64,
           'geometry_msgs/msg/PoseArray': PoseArray,
           'visualization_msgs/msg/MarkerArray': MarkerArray}
STAMP = 1_797_157_000_123_456_789
JAZZY = get_typestore(Stores.ROS2_JAZZY)


def assert_same_as_rclpy(msgtype, ours):
    """``ours`` decodes with rclpy, and rclpy's bytes of that message equal ours."""
    message = deserialize_message(ours, CLASSES[msgtype])
    theirs = serialize_message(message)
    assert 0 <= len(theirs) - len(ours) <= cdr.MAX_TRAILING
    pad = cdr.padding(msgtype, ours)
    mine = np.frombuffer(ours, dtype=np.uint8).copy()
    other = np.frombuffer(theirs[:len(ours)], dtype=np.uint8).copy()
    assert not mine[pad].any(), 'our padding is zero'
    assert pad.size < 8 * (1 + len(ours) // 12), 'padding only where alignment needs it'
    mine[pad] = other[pad] = 0
    assert mine.tobytes() == other.tobytes()
    JAZZY.deserialize_cdr(ours, msgtype)        # strict: exact length and alignment
    return message


@pytest.fixture(scope='module')
def recording():
    """Simulate a short SYNTHETIC recording with markers (what the bag writer stores)."""
    stamps, tensions = hold_profile([1.0, 6.0, 3.0], hold_s=0.2, ramp_s=0.1)
    return simulate(ArmParams(), stamps, tensions, seed=4, start_time=1767225600.0, markers=3)


def test_bag_writer_bytes_equal_rclpy(recording):
    """Every type the bag writer stores (JointState, PoseStamped, PoseArray, Path, Float64)."""
    result = solve(ArmParams(), np.maximum(recording.tensions[:recording.tracker_stamps.size],
                                           0.0))
    predictions = {'stamps': recording.tracker_stamps, 'x': result.x, 'y': result.y,
                   'phi': result.phi,
                   'tip_error': np.linspace(0.0, 1e-3, result.x.shape[0])}
    topics = recording_topics(recording) + prediction_topics(predictions)
    assert {t.msgtype for t in topics} == set(CLASSES) - {'visualization_msgs/msg/MarkerArray'}
    for topic in topics:
        for ours in topic.payloads[:4]:
            assert_same_as_rclpy(topic.msgtype, ours)


@pytest.mark.parametrize('names', [['tendon_1', 'tendon_2'], ['a', 'bb', 'tendon_3']])
def test_joint_state_bytes_equal_rclpy(names):
    """Encode JointState with 2 and 3 tendons, names of every length modulo 4."""
    effort = [1.5, -0.25, 3.0][:len(names)]
    ours = cdr.encode('sensor_msgs/msg/JointState', {
        'header': {'stamp': {'sec': 5, 'nanosec': 7}, 'frame_id': 'x'}, 'name': names,
        'effort': effort})
    message = assert_same_as_rclpy('sensor_msgs/msg/JointState', ours)
    assert list(message.name) == names and list(message.effort) == effort


@pytest.mark.parametrize('frame', ['', 'b', 'ab', 'abc', 'softarm_base'])
@pytest.mark.parametrize('points', [0, 2, 7])
def test_node_output_bytes_equal_rclpy(frame, points):
    """The node's serialized Path, tip PoseStamped and MarkerArray (planar)."""
    result = solve(ArmParams(), [6.0, 1.5])
    for build, args, msgtype in (
            (ros_convert.path_from_result, (result, STAMP, frame, points), 'nav_msgs/msg/Path'),
            (ros_convert.tip_pose_from_result, (result, STAMP, frame),
             'geometry_msgs/msg/PoseStamped'),
            (ros_convert.markers_from_result, (result, 0.03, STAMP, frame, points, 0.002),
             'visualization_msgs/msg/MarkerArray')):
        message = assert_same_as_rclpy(msgtype, build(*args, serialized=True))
        assert message == build(*args)


@pytest.mark.parametrize('points', [0, 7])
def test_node_output_bytes_equal_rclpy_3d(points):
    """3-D outputs: z, full quaternions and one tendon path per tendon (different lengths)."""
    params = load_params(os.path.join(ROOT, 'config', 'soromox.yaml'))
    result = solve(params, [1.2, 0.4])
    for build, args, msgtype in (
            (ros_convert.path_from_result, (result, STAMP, 'base', points),
             'nav_msgs/msg/Path'),
            (ros_convert.tip_pose_from_result, (result, STAMP, 'base'),
             'geometry_msgs/msg/PoseStamped')):
        assert assert_same_as_rclpy(msgtype, build(*args, serialized=True)) == build(*args)
    markers = ros_convert.markers_from_result(result, 0.0, STAMP, 'base', points, 0.002,
                                              serialized=True, tendons=params.arm_tendons)
    message = assert_same_as_rclpy('visualization_msgs/msg/MarkerArray', markers)
    assert message == ros_convert.markers_from_result(result, 0.0, STAMP, 'base', points,
                                                      0.002, tendons=params.arm_tendons)
    if not points:      # backbone at every node, tendons to their anchors
        assert len({len(m.points) for m in message.markers}) > 1


def test_plan_equals_encode():
    """A Plan writes numbers in place: the same bytes as encoding the whole dict."""
    template = {'header': {'frame_id': 'ab'}, 'poses': [{'header': {'frame_id': 'xyz'}}] * 3}
    plan = cdr.Plan('nav_msgs/msg/Path', template)
    rows = np.arange(21, dtype=float).reshape(3, 7) * 0.5
    keys = ('x', 'y', 'z')
    message = {'header': {'stamp': {'sec': -3, 'nanosec': 9}, 'frame_id': 'ab'},
               'poses': [{'header': {'stamp': {'sec': 4, 'nanosec': 2}, 'frame_id': 'xyz'},
                          'pose': {'position': dict(zip(keys, row[:3])),
                                   'orientation': dict(zip(keys + ('w',), row[3:]))}}
                         for row in rows]}
    data = plan.encode({'header.stamp.sec': -3, 'header.stamp.nanosec': 9,
                        'poses.header.stamp.sec': 4, 'poses.header.stamp.nanosec': [2, 2, 2],
                        'poses.pose': rows})
    assert data == cdr.encode('nav_msgs/msg/Path', message)
    assert cdr.decode('nav_msgs/msg/Path', data) == message
    many = plan.encode_rows({'poses.pose.position.y': rows[None, :, 1].repeat(2, axis=0)})
    assert many == cdr.encode_many('nav_msgs/msg/Path', template,
                                   {'poses.pose.position.y': rows[None, :, 1].repeat(2, 0)})
    assert [cdr.decode('nav_msgs/msg/Path', m)['poses'][2]['pose']['position']['y']
            for m in many] == [rows[2, 1]] * 2


def test_columns_round_trip_every_field():
    """decode_many then encode_many gives the bytes back, empty sequences included."""
    payloads = [cdr.encode('sensor_msgs/msg/JointState', {
        'header': {'stamp': {'sec': k, 'nanosec': 7 * k}}, 'name': ['a', 'b'],
        'effort': [0.5 * k, -k]}) for k in range(5)]
    (group,) = cdr.decode_many('sensor_msgs/msg/JointState', payloads)
    assert group.columns['position'].shape == (5, 0)
    assert cdr.encode_many('sensor_msgs/msg/JointState', group.template,
                           group.columns) == payloads
    plan = cdr.Plan('sensor_msgs/msg/JointState', group.template)
    assert plan.encode({'position': [], 'effort': [1.0, -1.0], 'header.stamp.sec': 4,
                        'header.stamp.nanosec': 28}) == payloads[4][:-16] + \
        np.array([1.0, -1.0]).tobytes()


def test_plan_refuses_what_the_template_does_not_hold():
    plan = cdr.Plan('sensor_msgs/msg/JointState', {'name': ['a', 'b'], 'effort': [0.0] * 2})
    with pytest.raises(ValueError, match="no numeric field 'position.x'"):
        plan.encode({'position.x': 1.0})
    with pytest.raises(ValueError, match=r'effort: expected shape \(2,\), got \(3,\)'):
        plan.encode({'effort': [1.0, 2.0, 3.0]})
    with pytest.raises(ValueError, match='differ in type'):
        plan.encode({'header.stamp': [1, 2]})
    with pytest.raises(ValueError, match=r'expected shape \(4, 2\)'):
        plan.encode_rows({'effort': np.zeros((4, 3))})


def test_header_stamps():
    """Stamps are read and replaced in place, little- or big-endian."""
    data = cdr.encode('geometry_msgs/msg/PoseStamped', {'header': {'frame_id': 'ab'}})
    moved = cdr.with_header_stamp(data, STAMP)
    assert cdr.header_stamp_ns(moved) == STAMP and len(moved) == len(data)
    assert cdr.decode('geometry_msgs/msg/PoseStamped', moved)['header']['stamp'] == {
        'sec': STAMP // 10 ** 9, 'nanosec': STAMP % 10 ** 9}
    big = b'\x00\x00\x00\x00' + (5).to_bytes(4, 'big') + (7).to_bytes(4, 'big')
    assert cdr.header_stamp_ns(big) == 5_000_000_007
    np.testing.assert_array_equal(cdr.header_stamps_ns([moved, big]), [STAMP, 5_000_000_007])
    for bad in (b'\x00\x01\x00\x00\x01', b'junkjunkjunkjunk'):
        with pytest.raises(ValueError, match='not a stamped CDR message'):
            cdr.header_stamp_ns(bad)
    with pytest.raises(ValueError, match='not a little-endian'):
        cdr.with_header_stamp(big, 0)
