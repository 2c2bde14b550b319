"""
The live loop of the node in one process (issue 23).

Live checks of online.parameters, a tracker with the wrong marker count, a tracker that
stops, and nothing done for the estimator while nothing is on the tracker topics.
"""
import os
import re

from geometry_msgs.msg import PoseArray, PoseStamped
from node_helpers import Harness, qos, ROOT, unique_namespace, values
import numpy as np
import pytest
from softarm_model.analysis.online import observe
from softarm_model.model import load_params
from softarm_model.ros import convert as ros_convert

WAIT_S = 60.0


@pytest.fixture
def harness():
    """Yield a factory of harnesses whose tracker topics are in their own namespace."""
    made = []

    def make(params_file=None, **overrides):
        ns = unique_namespace()
        files = [] if params_file is None else ['--params-file', params_file]
        h = Harness(overrides, namespace=ns,
                    cli_args=['--ros-args', *files,
                              '-r', f'/tracker/tip_pose:={ns}/tracker/tip_pose',
                              '-r', f'/tracker/markers:={ns}/tracker/markers'])
        h.tracker = h.probe.create_publisher(PoseStamped, 'tracker/tip_pose', qos(True, 10))
        h.markers_pub = h.probe.create_publisher(PoseArray, 'tracker/markers', qos(True, 10))
        h.spin_until(lambda: h.tracker.get_subscription_count() > 0 and
                     h.markers_pub.get_subscription_count() > 0, WAIT_S)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()


def _pose(stamp_ns, xyz):
    msg = PoseStamped()
    msg.header = ros_convert.header(ros_convert.stamp_from_ns(stamp_ns), 'softarm_base')
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in xyz)
    msg.pose.orientation.w = 1.0
    return msg


def _tip_of(h, stamp_ns):
    want = ros_convert.stamp_from_ns(stamp_ns)
    msg = next(m for m in h.tips if m.header.stamp == want)
    return msg.pose.position.x, msg.pose.position.y, msg.pose.position.z


def test_online_parameters_are_checked_live_and_refused_whole(harness):
    """An unknown name is refused with the valid ones listed, and the rest is not applied."""
    h = harness()
    results = h.set_parameters(online__parameters=['nonsense'], mu=0.1)
    assert not any(r.successful for r in results)
    reason = results[0].reason
    assert 'nonsense' in reason and 'ei_scale' in reason and len(reason.splitlines()) == 1
    assert h.node.get_parameter('mu').value == 0.0
    assert h.node.get_parameter('online.parameters').value == []
    assert all(r.successful for r in h.set_parameters(online__parameters=['ei_scale']))
    status = h.wait_diagnostics(lambda d: values(d['online']).get('parameters') ==
                                "['ei_scale']", WAIT_S)
    assert values(status['online'])['ei_scale'] == '1'


def test_marker_count_and_tracker_stop_are_said(harness):
    """Two markers for a planar arm: one line naming both counts; a stopped tracker: WARN."""
    h = harness()
    status = h.wait_diagnostics(lambda d: 'model health' in d, WAIT_S)
    assert status['model health'].message == 'no tracker'
    stamp = h.now_ns()
    for k in range(10):
        stamp += int(10e6)
        h.solve_one((4.0, 1.0), stamp)
        tip = _tip_of(h, stamp)
        markers = PoseArray()
        markers.header = ros_convert.header(ros_convert.stamp_from_ns(stamp), 'softarm_base')
        markers.poses = [_pose(stamp, tip).pose, _pose(stamp, tip).pose]
        h.markers_pub.publish(markers)
        h.spin_for(0.05)
        h.tracker.publish(_pose(stamp, tip))
        h.spin_for(0.05)
    status = h.wait_diagnostics(lambda d: int(values(d['tracker'])['rejected marker_count']) >= 1,
                                WAIT_S)
    message = status['tracker'].message
    assert '2 markers' in message and 'have 0' in message and len(message.splitlines()) == 1
    assert status['tracker'].level == b'\x01'
    assert int(values(status['tracker'])['aligned']) >= 1     # the tips are used alone
    status = h.wait_diagnostics(lambda d: d['model health'].message.startswith(
        'tracker stopped'), WAIT_S)
    assert status['model health'].message == 'tracker stopped: open loop with the last estimates'
    assert values(status['model health'])['tracker stopped (count)'] == '1'
    h.solve_one((5.0, 1.0))                 # still serving, open loop


def test_no_tracker_no_estimator_work(harness):
    """Nothing on the tracker topics: tensions answered, nothing aligned, no residual."""
    h = harness(**{'online.parameters': ['ei_scale']})
    stamp = h.now_ns()
    for k in range(5):
        stamp += int(10e6)
        h.solve_one((3.0 + k, 0.5), stamp)
    status = h.wait_diagnostics(lambda d: 'tracker' in d, WAIT_S)
    counts = values(status['tracker'])
    assert counts['received'] == '0' and counts['aligned'] == '0'
    assert int(counts['tensions']) >= 5
    assert h.node._online.feed.estimator.counts['updated'] == 0
    assert h.node._publisher.params is h.node._params


def test_unexplained_residual_freezes_and_the_node_keeps_serving(harness):
    """A 3 mm offset ei_scale cannot explain: health ERROR, frozen and said; still serving."""
    h = harness(**{'online.parameters': ['ei_scale'], 'online.freeze_after_s': 0.3})
    stamp = h.now_ns()
    for k in range(60):
        stamp += int(20e6)
        h.solve_one((4.0 + 0.02 * k, 1.0), stamp)
        x, y, z = _tip_of(h, stamp)
        h.tracker.publish(_pose(stamp, (x + 0.003, y, z)))
        h.spin_for(0.01)
    status = h.wait_diagnostics(lambda d: values(d['online']).get('frozen') == 'True', WAIT_S)
    online = status['online']
    assert online.level == b'\x01' and online.message.startswith('frozen: health ERROR')
    assert status['model health'].level >= b'\x01'     # ERROR, or WARN once the poses stop
    estimate = values(online)['ei_scale']
    tip, _ = h.solve_one((5.0, 1.0))            # the node serves on, with the frozen estimate
    assert values(h.wait_diagnostics(lambda d: True, WAIT_S)['online'])['ei_scale'] == estimate


def test_markers_of_a_3d_file_are_used_and_their_residuals_published(harness, tmp_path):
    """config/soromox.yaml's marker points (the last is the tip): one residual pose each."""
    text = open(os.path.join(ROOT, 'config', 'soromox.yaml'), encoding='utf-8').read()
    path = tmp_path / 'soromox.yaml'
    path.write_text(re.sub(r'(?m)^(/\*\*/)?softarm_shape:', '/**/softarm_shape:', text))
    params = load_params(str(path))
    h = harness(str(path))
    residuals = []
    h.probe.create_subscription(PoseArray, 'softarm_shape/residual', residuals.append,
                                qos(True, 100))
    stamp = h.now_ns()
    for k in range(5):
        stamp += int(20e6)
        tensions = (0.5 + 0.2 * k, 0.3)
        h.solve_one(tensions, stamp)
        tip, points, _ = observe(params, tensions, np.ones(2), True)
        markers = PoseArray()
        markers.header = ros_convert.header(ros_convert.stamp_from_ns(stamp), 'softarm_base')
        markers.poses = [_pose(stamp, p).pose for p in points]
        h.markers_pub.publish(markers)
        h.spin_for(0.05)
        h.tracker.publish(_pose(stamp, tip))
    h.spin_until(lambda: len(residuals) >= 3, WAIT_S)
    for msg in residuals:
        assert len(msg.poses) == len(params.markers)        # the tip, then M1 ... M3
        offsets = [(p.position.x, p.position.y, p.position.z) for p in msg.poses]
        np.testing.assert_allclose(offsets, 0.0, atol=1e-6)
    assert h.node._online.feed.rejected['marker_count'] == 0
    stamp += int(20e6)
    h.solve_one(tensions, stamp)
    markers.header = ros_convert.header(ros_convert.stamp_from_ns(stamp), 'softarm_base')
    markers.poses = markers.poses + markers.poses[:1]      # one too many
    h.markers_pub.publish(markers)
    h.spin_for(0.05)
    h.tracker.publish(_pose(stamp, tip))
    status = h.wait_diagnostics(lambda d: int(values(d['tracker'])['rejected marker_count']) >= 1,
                                WAIT_S)
    assert status['tracker'].message.startswith(
        'the tracker sends 5 markers (the tip + 4 on /tracker/markers), the params define 4 '
        '(M1, M2, M3, M4)')
