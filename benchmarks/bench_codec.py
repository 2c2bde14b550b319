#!/usr/bin/env python3
"""
CDR codec speed: our codec (``bag.cdr``) beside rosbags and rclpy, in one run.

Per message (JointState with 2 and 3 tendons, PoseStamped, PoseArray of 3 poses, Path of 50
poses, a MarkerArray of 3 line strips of 50 points), messages per second for:

- ours, one by one: ``cdr.encode`` (a dict) + ``cdr.decode``;
- ours, columns: ``encode_many`` + ``decode_many`` over 2,000 messages (the bag path);
- rosbags: ``serialize_cdr`` + ``deserialize_cdr`` (message objects built beforehand);
- rclpy: ``serialize_message`` + ``deserialize_message`` (the baseline any node has).

Then the node's outputs per input (Path of 16, 41 and 50 poses, tip PoseStamped, MarkerArray,
from a solved shape): our ``Plan`` path (``ros_convert.*_from_result(serialized=True)``),
rclpy message objects (alone and with ``serialize_message``), and for the Path and tip
rosbags objects plus ``serialize_cdr``. Run:

    .venv/bin/python benchmarks/bench_codec.py
"""
import time

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_typestore, Stores
from softarm_model.bag import cdr
from softarm_model.model import ArmParams, solve
from softarm_model.ros import convert as ros_convert

JAZZY = get_typestore(Stores.ROS2_JAZZY)
MANY = 2000
FRAME = 'softarm_base'
STAMP = 1_767_225_600_123_456_789


def _rate(fn, budget=0.3):
    """Return calls per second of ``fn`` (best of 3 runs of about ``budget`` s each)."""
    fn()
    loops, elapsed = 1, 0.0
    while elapsed < budget / 10:
        loops *= 2
        start = time.perf_counter()
        for _ in range(loops):
            fn()
        elapsed = time.perf_counter() - start
    loops = max(1, int(loops * budget / 10 / elapsed) * 10)
    best = float('inf')
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(loops):
            fn()
        best = min(best, time.perf_counter() - start)
    return loops / best


def _head(sec=5, nanosec=7):
    return {'stamp': {'sec': sec, 'nanosec': nanosec}, 'frame_id': FRAME}


def _pose(k):
    return {'position': {'x': 0.1 * k, 'y': 0.2, 'z': 0.0},
            'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.3, 'w': 0.95}}


def _strip(marker_id, n):
    return {'header': _head(), 'ns': 'tendons', 'id': marker_id, 'type': 4,
            'pose': {'orientation': {'w': 1.0}}, 'scale': {'x': 0.004},
            'color': {'r': 0.2, 'g': 0.8, 'b': 0.3, 'a': 1.0},
            'points': [{'x': 0.01 * k, 'y': 0.001 * k, 'z': 0.0} for k in range(n)]}


MESSAGES = [
    ('JointState N=2', 'sensor_msgs/msg/JointState',
     {'header': _head(), 'name': ['tendon_1', 'tendon_2'], 'effort': [1.5, 2.5]}),
    ('JointState N=3', 'sensor_msgs/msg/JointState',
     {'header': _head(), 'name': ['tendon_1', 'tendon_2', 'tendon_3'],
      'effort': [1.5, 2.5, 0.5]}),
    ('PoseStamped', 'geometry_msgs/msg/PoseStamped', {'header': _head(), 'pose': _pose(1)}),
    ('PoseArray 3', 'geometry_msgs/msg/PoseArray',
     {'header': _head(), 'poses': [_pose(k) for k in range(3)]}),
    ('Path 50', 'nav_msgs/msg/Path',
     {'header': _head(), 'poses': [{'header': _head(), 'pose': _pose(k)} for k in range(50)]}),
    ('MarkerArray 3x50', 'visualization_msgs/msg/MarkerArray',
     {'markers': [_strip(k, 50) for k in range(3)]}),
]


def _rclpy_class(msgtype):
    package, _, name = msgtype.split('/')
    module = __import__(f'{package}.msg', fromlist=[name])
    return getattr(module, name)


def _columns_rate(msgtype, data):
    """Messages per second through decode_many + encode_many (MANY of them)."""
    payloads = [data] * MANY

    def round_trip():
        (group,) = cdr.decode_many(msgtype, payloads)
        cdr.encode_many(msgtype, group.template, group.columns)
    return MANY * _rate(round_trip, budget=1.0)


def codec_table():
    """Print encode + decode rates per message type and implementation."""
    print(f'{"message":18} {"bytes":>6} {"ours 1by1":>11} {"ours cols":>11} '
          f'{"rosbags":>11} {"rclpy":>11}   (encode+decode, messages/s)')
    for label, msgtype, message in MESSAGES:
        data = cdr.encode(msgtype, message)
        ours = _rate(lambda: cdr.decode(msgtype, cdr.encode(msgtype, message)))
        columns = _columns_rate(msgtype, data)
        obj = JAZZY.deserialize_cdr(data, msgtype)
        assert JAZZY.serialize_cdr(obj, msgtype) == data
        rosbags = _rate(lambda: JAZZY.deserialize_cdr(JAZZY.serialize_cdr(obj, msgtype),
                                                      msgtype))
        kind = _rclpy_class(msgtype)
        msg = deserialize_message(data, kind)
        rclpy = _rate(lambda: deserialize_message(serialize_message(msg), kind))
        print(f'{label:18} {len(data):6d} {ours:11,.0f} {columns:11,.0f} {rosbags:11,.0f} '
              f'{rclpy:11,.0f}')


def _rosbags_outputs(result, points):
    """Build the Path and tip PoseStamped as rosbags objects and serialize them."""
    types = JAZZY.types
    time_cls, header_cls = types['builtin_interfaces/msg/Time'], types['std_msgs/msg/Header']
    point, quat = types['geometry_msgs/msg/Point'], types['geometry_msgs/msg/Quaternion']
    pose_cls, stamped = types['geometry_msgs/msg/Pose'], types['geometry_msgs/msg/PoseStamped']
    sec, nanosec = divmod(STAMP, 1_000_000_000)
    head = header_cls(stamp=time_cls(sec=sec, nanosec=nanosec), frame_id=FRAME)
    x, y, phi = ros_convert.curve_points(result, points)
    half = 0.5 * phi
    poses = [stamped(header=head, pose=pose_cls(position=point(x=px, y=py, z=0.0),
                                                orientation=quat(x=0.0, y=0.0, z=qz, w=qw)))
             for px, py, qz, qw in zip(x.tolist(), y.tolist(), np.sin(half).tolist(),
                                       np.cos(half).tolist())]
    path = types['nav_msgs/msg/Path'](header=head, poses=poses)
    return (JAZZY.serialize_cdr(path, 'nav_msgs/msg/Path'),
            JAZZY.serialize_cdr(poses[-1], 'geometry_msgs/msg/PoseStamped'))


def node_table(points_list=(16, 41, 50)):
    """Print the cost of the node's output payloads per input, as bytes and as objects."""
    result = solve(ArmParams(), [6.0, 1.5])
    print('\nnode output per input [us]: ours = ros_convert.*_from_result(serialized=True) '
          '(cdr.Plan);\nobjects = rclpy messages built (+ serialize_message: what '
          'publish(msg) adds); rosbags = its objects + serialize_cdr')
    print(f'{"poses":>5} {"Path ours":>10} {"objects":>9} {"+serial.":>9} {"rosbags":>9} '
          f'{"tip ours":>9} {"Markers ours":>13} {"objects":>9} {"+serial.":>9}')
    for points in points_list:
        def path(serialized=False):
            return ros_convert.path_from_result(result, STAMP, FRAME, points, serialized)

        def markers(serialized=False):
            return ros_convert.markers_from_result(result, 0.03, STAMP, FRAME, points,
                                                   serialized=serialized)
        assert path(True) == _rosbags_outputs(result, points)[0]
        costs = [1e6 / _rate(fn) for fn in (
            lambda: path(True), path, lambda: serialize_message(path()),
            lambda: _rosbags_outputs(result, points),
            lambda: ros_convert.tip_pose_from_result(result, STAMP, FRAME, serialized=True),
            lambda: markers(True), markers, lambda: serialize_message(markers()))]
        print(f'{points:5d} ' + ' '.join(f'{c:{w}.1f}' for c, w in
                                         zip(costs, (10, 9, 9, 9, 9, 13, 9, 9))))


def main():
    """Run both tables."""
    codec_table()
    node_table()


if __name__ == '__main__':
    main()
