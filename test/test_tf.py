"""
The tip frame on /tf: ``softarm_base`` -> ``softarm_tip`` from the same solve as tip_pose.

With tf2_msgs (a ROS workspace, or built by scripts/make_tf2_msgs.py), a probe in this
process hears the node's process on /tf and each transform equals the tip_pose it came
with; without it, the node says so once and serves everything else.
"""
import importlib.util
import subprocess
import time

from geometry_msgs.msg import PoseStamped
from node_helpers import (CONFIG, expected, joint_state, Probe, qos, ROOT, ros_env,
                          unique_namespace)
import numpy as np
from sensor_msgs.msg import JointState
from softarm_model.model import load_params, solve
from softarm_model.names import BASE_FRAME, TIP_FRAME
from softarm_model.ros import convert as ros_convert
from softarm_model.ros.locate import find_executable
from softarm_model.ros.tf import transform

HAVE_TF2_MSGS = importlib.util.find_spec('tf2_msgs') is not None
THREE = f'{ROOT}/config/i_support_3t.yaml'


def test_a_transform_carries_the_tip_pose_row():
    for config, tensions in ((CONFIG, (5.0, 1.0)), (THREE, (1.0, 0.0, 2.0))):
        result = solve(load_params(config), tensions)
        row = ros_convert.tip_row(result)
        pose = ros_convert.tip_pose_from_result(result, 7, BASE_FRAME)
        t = transform(row, pose.header, TIP_FRAME)
        got = (t.transform.translation.x, t.transform.translation.y,
               t.transform.translation.z, t.transform.rotation.x, t.transform.rotation.y,
               t.transform.rotation.z, t.transform.rotation.w)
        p, q = pose.pose.position, pose.pose.orientation
        assert got == (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
        assert (t.header.frame_id, t.child_frame_id) == (BASE_FRAME, TIP_FRAME)
        np.testing.assert_allclose(got[:3], result.tip[:3] if result.spatial else
                                   (*result.tip[:2], 0.0), atol=1e-12)


def test_the_node_process_publishes_the_tip_frame_or_says_once_why_not():
    namespace = unique_namespace()
    made = Probe()
    probe, executor = made.node, made.executor
    tips, frames = [], []
    probe.create_subscription(PoseStamped, f'{namespace}/tip_pose', tips.append,
                              qos(True, 100))
    if HAVE_TF2_MSGS:
        from tf2_msgs.msg import TFMessage
        probe.create_subscription(TFMessage, '/tf', frames.append, qos(True, 100))
    pub = probe.create_publisher(JointState, f'{namespace}/tendon_tensions', qos(True, 10))
    proc = subprocess.Popen([find_executable('shape_node'), '--ros-args', '-r',
                             f'__ns:={namespace}', '--params-file', CONFIG], env=ros_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 90
        stamp = probe.get_clock().now().nanoseconds
        while len(tips) < 3 or (HAVE_TF2_MSGS and len(frames) < 3):
            assert proc.poll() is None and time.monotonic() < deadline
            stamp += 10 ** 6
            pub.publish(joint_state((4.0, 0.5), stamp))
            executor.spin_once(timeout_sec=0.05)
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
        made.close()
    assert proc.returncode == 0 and 'Traceback' not in err, err
    want = expected(load_params(CONFIG), (4.0, 0.5))
    if not HAVE_TF2_MSGS:
        assert err.count('tf2_msgs is not installed') == 1
        return
    by_stamp = {ros_convert.stamp_to_ns(t.header.stamp): t for t in tips}
    for message in frames:
        tf, = message.transforms
        assert (tf.header.frame_id, tf.child_frame_id) == (BASE_FRAME, TIP_FRAME)
        pose = by_stamp[ros_convert.stamp_to_ns(tf.header.stamp)].pose
        assert (tf.transform.translation.x, tf.transform.translation.y) == \
            (pose.position.x, pose.position.y)
        assert tf.transform.rotation.z == pose.orientation.z
        assert abs(tf.transform.translation.x - want.tip[0]) < 1e-9
