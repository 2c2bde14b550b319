"""
Issue 24: the ROS user's route, over real processes and topics.

One namespace for every interface: the launch files, the example controller, the RViz and
Foxglove files, the shipped bags and `softarm play` name the same topics. On sim time the
node keeps its diagnostics alive and says that no /clock came; `softarm play --clock`
drives it. `softarm play` into a topic nobody hears names the one a node listens on.
"""
import ast
import glob
import json
import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ElementTree

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from node_helpers import joint_state, Probe, qos, ROOT, ros_env, unique_namespace
import pytest
from sensor_msgs.msg import JointState
from softarm_model.bag import cdr, read_bag
from softarm_model.names import NAMESPACE, NODE_SHAPE, NODE_TENSIONS, NODE_TIP_POSE
from softarm_model.ros.locate import find_executable
import yaml

BAG = os.path.join(ROOT, 'bags', 'sweep_friction')
CONTROLLER_TOPICS = ('tendon_tensions', 'tip_goal', 'tension_setpoint', 'tip_jacobian')


@pytest.fixture
def probe():
    """Yield (node, executor) in this test's domain."""
    made = Probe()
    yield made.node, made.executor
    made.close()


def _spin_until(executor, predicate, proc=None, timeout=90.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert proc is None or proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline, 'timed out waiting'
        executor.spin_once(timeout_sec=0.05)


def _play(*args, timeout=120):
    return subprocess.run([sys.executable, '-m', 'softarm_model.cli', 'play', BAG, *args],
                          env=ros_env(), capture_output=True, text=True, timeout=timeout)


def _stop(proc):
    proc.terminate()
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and 'Traceback' not in err, err


def test_every_file_names_the_topics_under_one_namespace():
    xml = ElementTree.parse(os.path.join(ROOT, 'launch', 'shape.launch.xml')).getroot()
    args = {a.get('name'): a.get('default') for a in xml.findall('arg')}
    shape = next(n for n in xml.findall('node') if n.get('exec') == 'shape_node')
    assert args['namespace'] == NAMESPACE and shape.get('namespace') == '$(var namespace)'
    assert shape.findall('remap') == []         # relative names resolve in the namespace
    assert {'params_file', 'use_sim_time'} <= set(args)
    source = open(os.path.join(ROOT, 'examples', 'tip_controller.py'), encoding='utf-8').read()
    assert f'__ns:={NAMESPACE}' in source
    used = {node.args[1].value for node in ast.walk(ast.parse(source))
            if isinstance(node, ast.Call) and getattr(node.func, 'attr', '') in
            ('create_publisher', 'create_subscription') and isinstance(node.args[1],
                                                                       ast.Constant)}
    assert set(CONTROLLER_TOPICS) <= used and not any(t.startswith('/') for t in used)
    rviz = yaml.safe_load(open(os.path.join(ROOT, 'rviz', 'softarm.rviz'), encoding='utf-8'))
    shown = {d['Topic']['Value'] for d in rviz['Visualization Manager']['Displays']
             if 'Topic' in d}
    assert shown == {f'{NAMESPACE}/{t}' for t in (NODE_SHAPE, NODE_TIP_POSE, 'shape_markers')}
    layout = open(os.path.join(ROOT, 'foxglove', 'softarm_layout.json'), encoding='utf-8')
    topics = {t.split('.')[0] for t in json.dumps(json.load(layout)).split('"')
              if t.startswith('/softarm')}
    assert topics <= {f'{NAMESPACE}/{t}' for t in
                      (NODE_SHAPE, NODE_TIP_POSE, 'shape_markers', NODE_TENSIONS)}
    for path in glob.glob(os.path.join(ROOT, 'bags', '*')):
        if os.path.isdir(path):
            names = set(read_bag(path).topics)
            assert f'{NAMESPACE}/{NODE_TENSIONS}' in names, path


def test_on_sim_time_the_node_says_no_clock_then_runs_on_played_time(probe):
    node, executor = probe
    namespace = unique_namespace()
    diagnostics, tips = [], []
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
    node.create_subscription(PoseStamped, f'{namespace}/tip_pose', tips.append,
                             qos(True, 1000))
    proc = subprocess.Popen([find_executable('shape_node'), '--ros-args', '-r',
                             f'__ns:={namespace}', '-p', 'use_sim_time:=true', '-p',
                             'qos.input.reliability:=reliable', '-p', 'qos.input.depth:=100'],
                            env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        mine = f'{namespace}/softarm_shape: input'

        def waiting():
            return any(s.name == mine and 'no /clock' in s.message and s.level == b'\x01'
                       for d in diagnostics for s in d.status)

        _spin_until(executor, waiting, proc)
        played = _play('--clock', '--max-messages', '40', '--topic',
                       f'{namespace}/{NODE_TENSIONS}')
        assert played.returncode == 0, played.stderr
        _spin_until(executor, lambda: len(tips) >= 30, proc, timeout=60)
        topic = read_bag(BAG).topics[f'{NAMESPACE}/{NODE_TENSIONS}']
        stamps = set(cdr.header_stamps_ns(topic.payloads[:40]).tolist())
        assert {t.header.stamp.sec * 10 ** 9 + t.header.stamp.nanosec for t in tips} <= stamps
    finally:
        _stop(proc)
    assert proc.returncode == 0


def test_play_where_nobody_listens_names_the_topic_a_node_listens_on(probe):
    node, executor = probe
    namespace = unique_namespace()
    node.create_subscription(JointState, f'{namespace}/elsewhere/tendon_tensions',
                             lambda msg: None, qos(True, 10))
    executor.spin_once(timeout_sec=0.1)
    played = _play('--max-messages', '3', '--wait', '8', '--topic',
                   f'{namespace}/nobody_here')
    assert played.returncode == 0 and 'Traceback' not in played.stderr
    assert f'--topic {namespace}/elsewhere/tendon_tensions' in played.stderr


def test_a_first_start_says_it_is_warming_up_and_answers_what_came_meanwhile(probe, tmp_path):
    # An empty numba cache: the node compiles its kernels, as on a fresh install.
    node, executor = probe
    namespace = unique_namespace()
    diagnostics, tips = [], []
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
    node.create_subscription(PoseStamped, f'{namespace}/tip_pose', tips.append,
                             qos(True, 100))
    pub = node.create_publisher(JointState, f'{namespace}/tendon_tensions', qos(True, 10))
    env = dict(ros_env(), NUMBA_CACHE_DIR=str(tmp_path / 'numba'))
    proc = subprocess.Popen([find_executable('shape_node'), '--ros-args', '-r',
                             f'__ns:={namespace}', '-p', 'diagnostics_period:=0.2'],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        solver = f'{namespace}/softarm_shape: solver'
        _spin_until(executor, lambda: any(s.name == solver for d in diagnostics
                                          for s in d.status), proc)
        first = next(s for d in diagnostics for s in d.status if s.name == solver)
        assert first.level == b'\x01' and first.message.startswith('warming up')
        _spin_until(executor, lambda: pub.get_subscription_count() > 0, proc)
        stamp = node.get_clock().now().nanoseconds
        pub.publish(joint_state((4.0, 0.0), stamp))      # during the warm-up: held
        _spin_until(executor, lambda: tips, proc, timeout=300)
        assert tips[0].header.stamp.sec * 10 ** 9 + tips[0].header.stamp.nanosec == stamp
    finally:
        _stop(proc)
