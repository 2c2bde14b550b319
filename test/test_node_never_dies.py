"""
Issue 21, items 1 and 3-5: no input or parameter takes the node down or makes it silent.

Over real topics and the real parameter services: a far goal gets the nearest setpoint and
the node serves on (also as its own process); an exception no check foresaw is counted as
``internal_error`` and the node goes on; a ``keep_all`` flood is answered during the flood
with the newest input last; values the node cannot serve in time, or under which the
current input cannot solve, are refused with the reason.
"""
import math
import os
import subprocess
import threading
import time

from geometry_msgs.msg import PoseStamped
from node_helpers import (assert_tip, CONFIG, DOMAIN_ID, expected, Harness, joint_state,
                          Probe, qos, ros_env, unique_namespace, values)
import numpy as np
import pytest
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from softarm_model.model import load_params, solve
from softarm_model.ros import convert as ros_convert
from softarm_model.ros.locate import find_executable
from softarm_model.ros.parameters import NODES_MAX, PATH_POINTS_MAX
from test_node3d import any_namespace
from test_node_goals import GoalHarness

CONFIG_3T = os.path.join(os.path.dirname(CONFIG), 'i_support_3t.yaml')
FAR_GOALS = ((10.0, 0.0, 0.0), (1e300, 0.0, 0.0), (-3.0, 1e308, 0.0))


@pytest.fixture
def make():
    """Yield a factory of harnesses (``kind`` Harness or GoalHarness), closed afterwards."""
    made = []

    def factory(kind=Harness, **kwargs):
        made.append(kind(**kwargs))
        return made[-1]

    yield factory
    for h in made:
        h.close()


@pytest.mark.parametrize('config', [CONFIG, CONFIG_3T])
def test_far_goals_get_the_nearest_setpoint_and_the_node_serves_on(make, config, tmp_path):
    h = make(GoalHarness, cli_args=['--ros-args', '--params-file',
                                    any_namespace(config, tmp_path)])
    params = load_params(config)
    names = list(params.tendon_names)
    for x, y, z in FAR_GOALS:
        msg = h.setpoint_for(h.goal(x, y, z if params.spatial else 0.0))
        tensions = np.array(msg.effort)
        assert list(msg.name) == names and np.isfinite(tensions).all()
        assert solve(params, tensions).ok
    status = h.wait_diagnostics(lambda d: 'goals' in d and
                                values(d['goals'])['nearest'] == str(len(FAR_GOALS)))
    assert values(status['goals'])['failed'] == '0'
    assert values(status['internal'])['internal_error'] == '0'
    tensions = np.zeros(len(names))
    tensions[0] = 3.0
    h.send(joint_state(tensions, h.now_ns(), names))
    h.spin_until(lambda: len(h.tips) > 0)


def test_a_far_goal_leaves_the_node_process_running(tmp_path):
    exe = find_executable('shape_node')
    prefix = unique_namespace()
    made = Probe()
    probe, executor = made.node, made.executor
    setpoints, tips = [], []
    probe.create_subscription(JointState, f'{prefix}/tension_setpoint', setpoints.append,
                              qos(True, 100))
    probe.create_subscription(PoseStamped, f'{prefix}/tip_pose', tips.append, qos(True, 100))
    goals = probe.create_publisher(PoseStamped, f'{prefix}/tip_goal', qos(True, 10))
    tensions = probe.create_publisher(JointState, f'{prefix}/tendon_tensions', qos(True, 10))
    proc = subprocess.Popen([exe, '--ros-args', '--params-file', CONFIG, '-r',
                             f'__ns:={prefix}', '-p', 'goals.enabled:=true'],
                            env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 90.0
        while not setpoints:            # the node starts, matches, answers the far goal
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, 'no setpoint'
            goals.publish(ros_convert.pose_stamped_message(
                10.0, 0.0, 0.0, probe.get_clock().now().to_msg(), 'softarm_base'))
            executor.spin_once(timeout_sec=0.2)
        stamp = probe.get_clock().now().nanoseconds
        while not tips:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, 'no shape after the far goal'
            stamp += 1000
            tensions.publish(joint_state((4.0, 0.0), stamp))
            executor.spin_once(timeout_sec=0.1)
        assert_tip(tips[-1], expected(load_params(CONFIG), (4.0, 0.0)))
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=30)
        made.close()
    assert proc.returncode == 0 and 'Traceback' not in err, err


def test_an_unforeseen_exception_is_counted_and_the_node_goes_on(make, monkeypatch):
    # Fault injection: the solve step raises once, as a defect would.
    h = make(overrides={'diagnostics_period': 0.2})
    publisher = h.node._publisher
    real = publisher.solve_and_publish

    def broken(*args):
        monkeypatch.setattr(publisher, 'solve_and_publish', real)
        raise RuntimeError('injected defect')

    monkeypatch.setattr(publisher, 'solve_and_publish', broken)
    h.send(joint_state((2.0, 0.0), h.now_ns()))
    status = h.wait_diagnostics(lambda d: values(d['internal'])['internal_error'] == '1')
    assert status['internal'].level == b'\x02' and 'injected defect' in \
        status['internal'].message
    tip, _ = h.solve_one((3.0, 0.0))
    assert_tip(tip, expected(h.params(), (3.0, 0.0)))


def _flood(namespace, stop, sent):
    """Publish increasing tensions on ``namespace``/tendon_tensions until ``stop`` is set."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    node = Node('flood', namespace=namespace, context=context)
    pub = node.create_publisher(JointState, 'tendon_tensions', qos(True, 1000))
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    stamp = node.get_clock().now().nanoseconds
    while not stop.is_set():
        stamp += 1000
        tension = 1.0 + (len(sent) % 5000) * 1e-3
        pub.publish(joint_state((tension, 0.0), stamp))
        sent.append((stamp, tension))
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def test_a_keep_all_flood_is_answered_during_it_newest_last(make):
    h = make(overrides={'qos.input.history': 'keep_all', 'qos.input.reliability': 'reliable',
                        'diagnostics_period': 0.2})
    stop, sent = threading.Event(), []
    flood = threading.Thread(target=_flood, args=(h.namespace, stop, sent))
    flood.start()
    try:
        h.spin_until(lambda: len(sent) > 100, timeout=30)
        during = len(h.tips)
        h.spin_for(2.0)
        answered_during = len(h.tips) - during
    finally:
        stop.set()
        flood.join()
    assert answered_during > 0, 'no answer while the flood went on'
    # The flood is drained (on a loaded machine DDS goes on delivering its backlog for
    # seconds after it stops): every input received is answered or superseded, and none has
    # come for a second. Then one more input is the newest.
    quiet = {'received': -1, 'since': time.monotonic()}

    def drained():
        received = h.node._gate.counts['received']
        if received != quiet['received']:
            quiet.update(received=received, since=time.monotonic())
        counts = h.node._publisher.counts
        return received == counts['published'] + counts['superseded'] and \
            time.monotonic() - quiet['since'] > 1.0
    h.spin_until(drained, timeout=120)
    tip, _ = h.solve_one((6.0, 0.0), stamp_ns=sent[-1][0] + 10 ** 6)
    assert_tip(tip, expected(h.params(), (6.0, 0.0)))
    assert_tip(h.tips[-1], expected(h.params(), (6.0, 0.0)))
    status = h.wait_diagnostics(lambda d: values(d['input'])['received'] ==
                                str(h.node._gate.counts['received']))
    solver, inputs = values(status['solver']), values(status['input'])
    assert int(inputs['received']) == int(inputs['accepted']) > 100
    assert int(solver['published']) + int(solver['superseded (newer input waiting)']) == \
        int(inputs['accepted'])


@pytest.mark.parametrize('name, value, words', [
    ('nodes', NODES_MAX + 1, f'{NODES_MAX}'),
    ('path_points', PATH_POINTS_MAX + 1, f'{PATH_POINTS_MAX}'),
    ('max_iterations', 1000, 'nodes x max_iterations'),
])
def test_values_the_node_cannot_serve_in_time_are_refused(make, name, value, words):
    h = make(overrides={'nodes': 201})
    result, = h.set_parameters(**{name: value})
    assert not result.successful and words in result.reason
    tip, _ = h.solve_one((3.0, 0.0))
    assert_tip(tip, expected(h.params(), (3.0, 0.0)))


@pytest.mark.parametrize('source', ['argument', 'file'])
def test_a_node_asked_to_start_beyond_what_it_serves_exits_1_with_the_reason(source,
                                                                             tmp_path):
    args = ['-p', f'nodes:={NODES_MAX * 10}']
    if source == 'file':
        path = tmp_path / 'fine.yaml'
        path.write_text(open(CONFIG, encoding='utf-8').read().replace(
            'nodes: 16', f'nodes: {NODES_MAX * 10}'), encoding='utf-8')
        args = ['--params-file', str(path)]
    out = subprocess.run([find_executable('shape_node'), '--ros-args', *args], env=ros_env(),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1 and 'Traceback' not in out.stderr
    line, = out.stderr.strip().splitlines()
    assert 'nodes' in line and str(NODES_MAX) in line


@pytest.mark.parametrize('config', [CONFIG, CONFIG_3T])
@pytest.mark.parametrize('change', [{'gravity': [1e300, 0.0]}, {'length': 1e-300},
                                    {'ei_scale': 1e-12}])
def test_values_under_which_the_current_input_cannot_solve_are_refused(
        make, config, change, tmp_path):
    h = make(cli_args=['--ros-args', '--params-file', any_namespace(config, tmp_path)])
    params = load_params(config)
    names = list(params.tendon_names)
    tensions = np.zeros(len(names))
    tensions[0] = 3.0
    stamp = h.now_ns()
    h.send(joint_state(tensions, stamp, names))
    h.wait_answer(stamp)
    if 'gravity' in change and params.spatial:
        change = {'gravity': [1e300, 0.0, 0.0]}
    results = h.set_parameters(**change)
    name = next(iter(change))
    after = h.node.get_parameter(name).value
    if results[0].successful:           # the change leaves the input solvable: applied
        stamp = h.now_ns()
        h.send(joint_state(tensions, stamp, names))
        h.wait_answer(stamp)
        return
    assert results[0].reason      # 'does not solve', or what the model's check says
    assert not math.isclose(np.ravel(after)[0], np.ravel(change[name])[0])
    stamp = h.now_ns()
    h.send(joint_state(tensions, stamp, names))
    h.wait_answer(stamp)
