"""
Issue 9: SIGTERM or SIGINT to a busy ``shape_node`` exits 0 without a traceback.

The signal shuts rclpy's context down while a callback may be publishing; before the fix
that could print "publisher's context is invalid" with a traceback. Each run floods the
node with JointState inputs (every output subscribed, markers at every output) and
signals it mid-flood, several times.
"""
import signal
import subprocess
import time

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from node_helpers import CONFIG, DOMAIN_ID, joint_state, qos, ros_env, unique_namespace
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from softarm_model.ros.locate import find_executable
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

EXE = find_executable('shape_node')
SIGNALS = (signal.SIGTERM, signal.SIGTERM, signal.SIGINT, signal.SIGTERM)


def _run_and_signal(node, executor, sig, flood_s):
    prefix = unique_namespace()
    tips = []
    outputs = {'tip_pose': PoseStamped, 'shape': Path, 'shape_markers': MarkerArray,
               'tip_jacobian': Float64MultiArray}
    subs = [node.create_subscription(kind, f'{prefix}/{topic}',
                                     tips.append if topic == 'tip_pose' else (lambda m: None),
                                     qos(False, 10)) for topic, kind in outputs.items()]
    pub = node.create_publisher(JointState, f'{prefix}/tendon_tensions', qos(False, 10))
    cmd = [EXE, '--ros-args', '--params-file', CONFIG,
           '-p', 'markers.max_rate:=0.0', '-p', 'diagnostics_period:=0.05']
    cmd += [a for topic in outputs for a in ('-r', f'{topic}:={prefix}/{topic}')]
    cmd += ['-r', f'tendon_tensions:={prefix}/tendon_tensions']
    proc = subprocess.Popen(cmd, env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    sent = 0

    def flood():
        nonlocal sent
        for _ in range(20):
            sent += 1
            pub.publish(joint_state((1.0 + (sent % 50) * 0.1, 0.5), stamp + sent * 1000))
        executor.spin_once(timeout_sec=0.0)

    try:
        stamp = node.get_clock().now().nanoseconds
        deadline = time.monotonic() + 120.0
        while not tips:                                  # started and answering
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, 'the node never answered'
            flood()
            executor.spin_once(timeout_sec=0.01)
        end = time.monotonic() + flood_s
        while time.monotonic() < end:                    # busy: inputs faster than answers
            flood()
        answered = len(tips)
        proc.send_signal(sig)
        end = time.monotonic() + 20.0
        while proc.poll() is None and time.monotonic() < end:
            flood()                                      # and still flooding meanwhile
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        for sub in subs:
            node.destroy_subscription(sub)
        node.destroy_publisher(pub)
    return proc.returncode, out, err, answered


def test_signals_to_a_busy_node_exit_0_without_traceback():
    assert EXE, 'shape_node is installed'
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    node = Node('signal_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        for k, sig in enumerate(SIGNALS):
            code, out, err, answered = _run_and_signal(node, executor, sig, 0.3 + 0.2 * k)
            assert answered > 0
            assert code == 0, (sig, err)
            for text in (out, err):
                assert 'Traceback' not in text, (sig, text)
                assert 'context is invalid' not in text, (sig, text)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
