"""
The installed ``shape_node`` entry point as its own process, as a user starts it.

It reads config/softarm.yaml, answers JointState tensions from this process with the
core's shape (to 1e-9 m, stamps echoed), publishes diagnostics, exits 0 on SIGINT without
a traceback, and exits 1 with a one-line reason on a bad configuration.
"""
import os
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from node_helpers import (assert_path, assert_tip, CONFIG, expected, joint_state, Probe, qos,
                          ros_env, stop_process, unique_namespace)
import pytest
from sensor_msgs.msg import JointState
from softarm_model.model import load_params
from softarm_model.ros import convert as ros_convert
from softarm_model.ros.locate import find_executable

EXE = find_executable('shape_node')

# Start and first answer: a fresh install (the colcon job) compiles the solver's kernels
# first, 40-110 s on 2 cores; the 3-D kernel is a second compile.
STARTUP_S = 180.0


def _command(prefix, *extra, config=CONFIG):
    cmd = [EXE, '--ros-args', '--params-file', config]
    for topic in ('tendon_tensions', 'tip_pose', 'shape', 'shape_markers', '/diagnostics'):
        cmd += ['-r', f'{topic}:={prefix}/{topic.lstrip("/")}']
    return cmd + list(extra)


@pytest.fixture
def probe():
    """Yield (node, executor) in this test's domain."""
    made = Probe()
    yield made.node, made.executor
    made.close()


def test_entry_point_answers_across_processes_and_stops_cleanly(probe):
    assert EXE and os.path.exists(EXE), 'shape_node is installed (ament index, venv or PATH)'
    node, executor = probe
    prefix = unique_namespace()
    tips, shapes, diags = [], [], []
    node.create_subscription(PoseStamped, f'{prefix}/tip_pose', tips.append, qos(True, 100))
    node.create_subscription(Path, f'{prefix}/shape', shapes.append, qos(True, 100))
    node.create_subscription(DiagnosticArray, f'{prefix}/diagnostics', diags.append, 10)
    pub = node.create_publisher(JointState, f'{prefix}/tendon_tensions', qos(True, 10))
    proc = subprocess.Popen(_command(prefix), env=ros_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        params = load_params(CONFIG)
        deadline = time.monotonic() + STARTUP_S
        stamp = node.get_clock().now().nanoseconds
        while not tips:                 # the node starts, matches, answers
            assert proc.poll() is None and time.monotonic() < deadline
            stamp += 1000
            pub.publish(joint_state((0.0, 5.0), stamp, ('tendon_2', 'tendon_1')))
            executor.spin_once(timeout_sec=0.05)
        for tensions in [(5.0, 0.0), (7.43, 0.0), (8.0, 2.0), (1.0, 3.0)]:
            stamp += 1_000_000
            pub.publish(joint_state(tensions, stamp))
            want = ros_convert.stamp_from_ns(stamp)
            while not (any(m.header.stamp == want for m in tips) and
                       any(m.header.stamp == want for m in shapes)):
                assert time.monotonic() < deadline, 'no answer'
                executor.spin_once(timeout_sec=0.05)
            result = expected(params, tensions)
            assert_tip(next(m for m in tips if m.header.stamp == want), result)
            assert_path(next(m for m in shapes if m.header.stamp == want), result)
        while not diags:
            assert time.monotonic() < deadline, 'no diagnostics'
            executor.spin_once(timeout_sec=0.05)
        names = {s.name for s in diags[-1].status}
        assert names == {'/softarm_shape: solver', '/softarm_shape: input',
                         '/softarm_shape: model', '/softarm_shape: qos',
                         '/softarm_shape: internal', '/softarm_shape: model health',
                         '/softarm_shape: online', '/softarm_shape: tracker'}
    finally:
        out, err = stop_process(proc, timeout=20)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err and 'Traceback' not in out, err


def test_three_tendon_file_starts_and_answers_in_3d(probe):
    """shape_node --ros-args --params-file config/i_support_3t.yaml: 3-D tip and shape."""
    node, executor = probe
    prefix = unique_namespace()
    config = os.path.join(os.path.dirname(CONFIG), 'i_support_3t.yaml')
    tips, shapes = [], []
    node.create_subscription(PoseStamped, f'{prefix}/tip_pose', tips.append, qos(True, 100))
    node.create_subscription(Path, f'{prefix}/shape', shapes.append, qos(True, 100))
    pub = node.create_publisher(JointState, f'{prefix}/tendon_tensions', qos(True, 10))
    names = ('tendon_3', 'tendon_1', 'tendon_2')
    proc = subprocess.Popen(_command(prefix, config=config), env=ros_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        params = load_params(config)
        deadline = time.monotonic() + STARTUP_S
        stamp = node.get_clock().now().nanoseconds
        want = ros_convert.stamp_from_ns(stamp)
        while not (any(m.header.stamp == want for m in tips) and
                   any(m.header.stamp == want for m in shapes)):
            assert proc.poll() is None and time.monotonic() < deadline, 'no answer'
            pub.publish(joint_state((1.0, 6.0, 2.0), stamp, names))
            executor.spin_once(timeout_sec=0.05)
        result = expected(params, (6.0, 2.0, 1.0))
        tip = next(m for m in tips if m.header.stamp == want)
        position, quaternion = ros_convert.pose_to_arrays(tip.pose)
        assert abs(position - result.tip[:3]).max() < 1e-9 and abs(position[2]) > 1e-3
        assert abs(quaternion - result.tip[3:]).max() < 1e-9
        positions, _ = ros_convert.path_to_poses(next(m for m in shapes
                                                      if m.header.stamp == want))
        assert abs(positions[:, 2] - result.z).max() < 1e-9
    finally:
        out, err = stop_process(proc, timeout=20)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err and 'Traceback' not in out, err


def test_tendon_names_contradicting_the_tendon_list_exit_1_naming_the_field(tmp_path):
    config = os.path.join(os.path.dirname(CONFIG), 'i_support_3t.yaml')
    text = open(config, encoding='utf-8').read().replace(
        '    frame_id: softarm_base', '    frame_id: softarm_base\n'
        '    tendon_names: [tendon_1, tendon_2]')
    (tmp_path / 'bad.yaml').write_text(text, encoding='utf-8')
    for cmd in (_command(unique_namespace(), config=str(tmp_path / 'bad.yaml')),
                _command(unique_namespace(), '-p', 'tendon_names:=[a, b, c]', config=config)):
        proc = subprocess.run(cmd, env=ros_env(), capture_output=True, text=True, timeout=60)
        assert proc.returncode == 1, proc.stderr
        lines = [line for line in proc.stderr.splitlines() if 'invalid configuration' in line]
        assert len(lines) == 1 and 'tendon_names' in lines[0] and 'tendons.names' in lines[0]
        assert 'Traceback' not in proc.stderr


@pytest.mark.parametrize('extra, reason', [
    (['-p', 'mu:=5.0'], 'mu'),                                   # outside its range
    (['-p', 'nodes:=7.0'], 'nodes'),                             # a double for an int
    (['-p', 'ei.calibrated_range:=[3.0, 1.0]'], 'calibrated_range'),
    (['-p', 'qos.input.reliability:=sometimes'], 'reliability'),
])
def test_bad_configuration_exits_1_with_a_reason_and_no_traceback(extra, reason):
    proc = subprocess.run(_command(unique_namespace(), *extra), env=ros_env(),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert 'invalid configuration' in proc.stderr and reason in proc.stderr, proc.stderr
    assert 'Traceback' not in proc.stderr


def test_help_prints_usage_and_exits_without_starting_ros():
    """--help: topics, params file and parameters on stdout, exit 0, rclpy never initialised."""
    env = dict(ros_env(), ROS_DOMAIN_ID='1000')     # rclpy.init would fail: no such domain
    for flag in ('--help', '-h'):
        proc = subprocess.run([EXE, flag], env=env, capture_output=True, text=True,
                              timeout=60)
        assert proc.returncode == 0 and not proc.stderr, proc.stderr
        out = proc.stdout
        assert out.startswith('usage: shape_node')
        for word in ('--params-file', 'softarm.yaml', 'tendon_tensions', 'shape', 'tip_pose',
                     'shape_markers', '/diagnostics', 'tendon_names', 'frame_id', 'mu',
                     'direction_threshold', 'qos.input.reliability'):
            assert word in out, word
        assert max(len(line) for line in out.splitlines()          # but the file's path
                   if not line.startswith('    /')) <= 100
    # After --ros-args, -h is a ROS argument, not ours: the node starts (and fails here).
    proc = subprocess.run([EXE, '--ros-args', '-h'], env=env, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode != 0 and not proc.stdout.startswith('usage: shape_node')
