"""
Issue 24: the node's parameters over the real services, as ``ros2 param`` uses them.

``get_parameters`` over every listed name answers for each (no unset parameter empties
the reply); a dump in ``ros2 param dump``'s layout loads into a fresh ``shape_node``
process, which then gives the same outputs; a request (``ros2 param load`` of a file) is
applied whole or not at all, and an unknown name is named.
"""
import subprocess
import time

from geometry_msgs.msg import PoseStamped
from node_helpers import Harness, joint_state, Probe, qos, ROOT, ros_env
import numpy as np
import pytest
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.parameter import Parameter, parameter_value_to_python
from sensor_msgs.msg import JointState
from softarm_model.ros.locate import find_executable
from test_node3d import any_namespace
import yaml

PLANAR = f'{ROOT}/config/softarm.yaml'
THREE = f'{ROOT}/config/i_support_3t.yaml'


@pytest.fixture
def make():
    """Yield a Harness factory; close every harness made."""
    made = []

    def factory(**kwargs):
        made.append(Harness(**kwargs))
        return made[-1]

    yield factory
    for h in made:
        h.close()


def _call(h, kind, suffix, request):
    client = h.probe.create_client(kind, f'{h.node.get_fully_qualified_name()}/{suffix}')
    h.spin_until(client.service_is_ready)
    future = client.call_async(request)
    h.spin_until(future.done)
    return future.result()


def _dump(h):
    """Return the node's parameters as ``ros2 param dump`` lays them out (nested)."""
    names = list(_call(h, ListParameters, 'list_parameters',
                       ListParameters.Request()).result.names)
    got = _call(h, GetParameters, 'get_parameters', GetParameters.Request(names=names))
    assert len(got.values) == len(names), 'every listed parameter answers'
    tree = {}
    for name, value in zip(names, got.values):
        *groups, leaf = name.split('.')
        node = tree
        for group in groups:
            node = node.setdefault(group, {})
        node[leaf] = parameter_value_to_python(value)
    return {h.node.get_fully_qualified_name(): {'ros__parameters': tree}}


def _tip_of(namespace, tensions, names, proc):
    """Return the tip (x, y, z) the node in ``namespace`` answers ``tensions`` with."""
    probe = Probe(namespace)
    node, executor = probe.node, probe.executor
    tips = []
    node.create_subscription(PoseStamped, 'tip_pose', tips.append, qos(True, 100))
    pub = node.create_publisher(JointState, 'tendon_tensions', qos(True, 10))
    try:
        deadline = time.monotonic() + 90.0
        stamp = node.get_clock().now().nanoseconds
        while not tips:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, 'no answer from the reloaded node'
            stamp += 1000
            pub.publish(joint_state(tensions, stamp, names))
            executor.spin_once(timeout_sec=0.1)
        p = tips[-1].pose.position
        return np.array([p.x, p.y, p.z])
    finally:
        probe.close()


@pytest.mark.parametrize('config', [PLANAR, THREE])
def test_a_dump_loads_into_a_fresh_node_that_gives_the_same_outputs(make, config, tmp_path):
    h = make(cli_args=['--ros-args', '--params-file', any_namespace(config, tmp_path)],
             overrides={'mu': 0.07, 'path_points': 33})
    names = list(h.node._settings.tendon_names)
    tensions = np.linspace(3.0, 0.5, len(names))
    tip, _ = h.solve_one(tensions, names=names)
    before = np.array([tip.pose.position.x, tip.pose.position.y, tip.pose.position.z])
    dump = tmp_path / 'dump.yaml'
    dump.write_text(yaml.safe_dump(_dump(h)), encoding='utf-8')
    namespace = h.namespace
    h.close()
    proc = subprocess.Popen([find_executable('shape_node'), '--ros-args', '-r',
                             f'__ns:={namespace}', '--params-file', str(dump)],
                            env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        after = _tip_of(namespace, tensions, names, proc)
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
    assert 'Traceback' not in err and 'ERROR' not in err, err
    np.testing.assert_allclose(after, before, rtol=0, atol=1e-12)


def test_a_file_that_is_wrong_in_part_is_not_applied_at_all(make, tmp_path):
    # config/i_support_3t.yaml into a planar node: its 3-D keys cannot apply, so nothing does.
    h = make()
    before = {p.name: p.value for p in h.node.get_parameters(['mass', 'length', 'mu'])}
    results = h.params_client.load_parameter_file(any_namespace(THREE, tmp_path))
    h.spin_until(results.done)
    verdicts = results.result().results
    assert verdicts and not any(r.successful for r in verdicts)
    assert all('startup only' in r.reason and 'nothing applied' in r.reason for r in verdicts)
    after = {p.name: p.value for p in h.node.get_parameters(['mass', 'length', 'mu'])}
    assert after == before


def test_an_unknown_name_is_named_and_nothing_applies(make):
    h = make()
    results = h.call_set_parameters([Parameter('mu', value=0.2),
                                     Parameter('no_such_knob', value=1.0)])
    assert [r.successful for r in results] == [False, False]
    assert all('no_such_knob' in r.reason for r in results)
    assert h.node.get_parameter('mu').value != 0.2


def test_a_valid_file_applies_whole(make, tmp_path):
    h = make()
    path = tmp_path / 'live.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'mu': 0.05, 'ei_scale': 0.8, 'path_points': 12}}}), encoding='utf-8')
    results = h.params_client.load_parameter_file(str(path), use_wildcard=True)
    h.spin_until(results.done)
    assert all(r.successful for r in results.result().results)
    values = [p.value for p in h.node.get_parameters(['mu', 'ei_scale', 'path_points'])]
    assert values == [0.05, 0.8, 12]
