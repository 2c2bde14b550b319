"""tip_jacobian, tip_goal and tension_setpoint of the shape node, over real topics."""
import math

from geometry_msgs.msg import PoseStamped
from node_helpers import Harness, qos, values
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from softarm_model.model import solve
from softarm_model.model.jacobian import jacobian
from softarm_model.ros import convert as ros_convert
from softarm_model.ros.goals import jacobian_from_message
from std_msgs.msg import Float64MultiArray


class GoalHarness(Harness):
    """A Harness that also talks to tip_goal, tension_setpoint and tip_jacobian."""

    def __init__(self, overrides=None, cli_args=None):
        """Start the node with goals enabled and the probe's extra endpoints."""
        super().__init__(overrides={'goals.enabled': True, **(overrides or {})},
                         cli_args=cli_args)
        self.setpoints, self.jacobians = [], []
        out = qos(reliable=True, depth=100000)
        self.probe.create_subscription(JointState, 'tension_setpoint', self.setpoints.append,
                                       out)
        self.probe.create_subscription(Float64MultiArray, 'tip_jacobian',
                                       self.jacobians.append, out)
        self.goals = self.probe.create_publisher(PoseStamped, 'tip_goal',
                                                 qos(reliable=True, depth=100))
        pubs = [p for p in self.node.publishers
                if p.topic_name.rsplit('/', 1)[-1] in ('tension_setpoint', 'tip_jacobian')]
        self.spin_until(lambda: self.goals.get_subscription_count() > 0 and
                        all(p.get_subscription_count() > 0 for p in pubs))

    def goal(self, x, y, z=0.0, phi=0.0, frame='softarm_base', stamp_ns=None):
        """Publish one goal; return its stamp [ns]."""
        stamp_ns = self.now_ns() if stamp_ns is None else stamp_ns
        msg = ros_convert.pose_stamped_message(x, y, phi, ros_convert.stamp_from_ns(stamp_ns),
                                               frame)
        msg.pose.position.z = float(z)
        self.goals.publish(msg)
        return stamp_ns

    def setpoint_for(self, stamp_ns, timeout=10.0):
        """Spin until the setpoint echoing ``stamp_ns`` arrives; return it."""
        stamp = ros_convert.stamp_from_ns(stamp_ns)
        self.spin_until(lambda: any(m.header.stamp == stamp for m in self.setpoints), timeout)
        return next(m for m in self.setpoints if m.header.stamp == stamp)


@pytest.fixture
def goal_harness():
    """Yield a factory of GoalHarness, closed afterwards."""
    made = []

    def make(**kwargs):
        made.append(GoalHarness(**kwargs))
        return made[-1]

    yield make
    for h in made:
        h.close()


def test_tip_jacobian_comes_with_each_shape(goal_harness):
    h = goal_harness()
    for tensions in ((5.0, 1.0), (2.0, 6.0)):
        h.solve_one(tensions)
        count = len(h.tips)
        h.spin_until(lambda: len(h.jacobians) >= count)
        matrix, rows, tendons = jacobian_from_message(h.jacobians[-1])
        assert rows == ('x', 'y', 'phi') and tendons == ('tendon_1', 'tendon_2')
        np.testing.assert_allclose(matrix, jacobian(h.params(), tensions).matrix, rtol=1e-9,
                                   atol=1e-12)


def test_goals_give_setpoints_that_reach_them(goal_harness):
    h = goal_harness(overrides={'goals.min_tension': 0.2})
    params = h.params()
    for tensions in ((4.0, 0.2), (4.3, 0.2), (6.0, 1.5), (0.2, 8.0), (3.0, 3.5)):
        x, y = solve(params, tensions).tip[:2]
        msg = h.setpoint_for(h.goal(x, y))
        assert list(msg.name) == ['tendon_1', 'tendon_2']
        assert min(msg.effort) >= 0.2 - 1e-12
        tip = solve(params, np.array(msg.effort)).tip[:2]
        assert math.hypot(tip[0] - x, tip[1] - y) <= 1e-6
    status = h.wait_diagnostics(lambda d: 'goals' in d and d['goals'].message ==
                                'goals reached')['goals']
    assert values(status)['reached'] == '5' and values(status)['nearest'] == '0'


def test_unreachable_goal_gets_the_nearest_setpoint_and_is_counted(goal_harness):
    h = goal_harness(overrides={'goals.max_tension': 6.0})
    params = h.params()
    x, y = solve(params, [9.0, 0.0]).tip[:2]      # needs more than 6 N
    msg = h.setpoint_for(h.goal(x, y))
    np.testing.assert_allclose(msg.effort, [6.0, 0.0], atol=1e-9)
    reach = solve(params, [6.0, 0.0]).tip[:2]
    status = h.wait_diagnostics(lambda d: 'goals' in d and
                                values(d['goals'])['nearest'] == '1')['goals']
    assert status.level == status.WARN
    distance = float(values(status)['last distance [m]'])
    assert distance == pytest.approx(math.hypot(*(reach - (x, y))), rel=1e-5)


def test_bad_goals_are_rejected_per_reason(goal_harness):
    h = goal_harness(overrides={'goals.max_age': 0.2})
    x, y = solve(h.params(), [5.0, 0.0]).tip[:2]
    h.goal(math.nan, y)
    h.goal(x, y, frame='world')
    h.goal(x, y, stamp_ns=h.now_ns() - 1_000_000_000)
    good = h.goal(x, y)
    h.setpoint_for(good)
    status = h.wait_diagnostics(lambda d: 'goals' in d and
                                values(d['goals'])['rejected'] == '3')['goals']
    got = values(status)
    assert (got['rejected nan'], got['rejected wrong_frame'], got['rejected stale']) == \
        ('1', '1', '1')
    assert len(h.setpoints) == 1


def test_three_tendon_node_serves_the_jacobian_and_3d_goals(goal_harness, tmp_path):
    """config/i_support_3t.yaml: 6 x 3 tip_jacobian; 3-D goals give setpoints reaching them."""
    from softarm_model.model import load_params
    from test_node3d import any_namespace, THREE
    h = goal_harness(cli_args=['--ros-args', '--params-file', any_namespace(THREE, tmp_path)],
                     overrides={'goals.min_tension': 0.1})
    params = load_params(THREE)
    names = tuple(t.name for t in params.arm_tendons)
    h.solve_one((4.0, 1.0, 0.5), names=names)
    h.spin_until(lambda: len(h.jacobians) >= 1)
    matrix, rows, tendons = jacobian_from_message(h.jacobians[-1])
    assert rows == ('x', 'y', 'z', 'rx', 'ry', 'rz') and tendons == names
    np.testing.assert_allclose(matrix, jacobian(params, (4.0, 1.0, 0.5)).matrix, rtol=1e-9,
                               atol=1e-12)
    for tensions in ((3.0, 0.1, 0.1), (0.1, 5.0, 2.0)):
        target = solve(params, tensions).tip[:3]
        msg = h.setpoint_for(h.goal(*target))
        assert tuple(msg.name) == names and min(msg.effort) >= 0.1 - 1e-12
        reached = solve(params, np.array(msg.effort)).tip[:3]
        assert np.linalg.norm(reached - target) <= 1e-6


def test_a_burst_of_goals_is_counted_and_only_the_newest_answered(goal_harness):
    """Goals waiting together go through the executor; the newest valid one is answered."""
    h = goal_harness()
    params = h.params()
    tips = [solve(params, (1.0 + 0.2 * k, 0.5)).tip[:2] for k in range(25)]
    stamps = [h.goal(x, y, stamp_ns=h.now_ns() + k) for k, (x, y) in enumerate(tips)]
    h.goal(0.1, 0.0, frame='world')                     # one bad goal among them, last
    msg = h.setpoint_for(stamps[-1])
    tip = solve(params, np.array(msg.effort)).tip[:2]
    assert math.hypot(tip[0] - tips[-1][0], tip[1] - tips[-1][1]) <= 1e-6
    status = h.wait_diagnostics(lambda d: 'goals' in d and
                                values(d['goals'])['goals'] == '26')['goals']
    got = values(status)
    answered = int(got['reached']) + int(got['nearest'])
    assert got['rejected wrong_frame'] == '1' and got['failed'] == '0'
    assert answered + int(got['superseded']) == 25 and len(h.setpoints) == answered
    assert answered < 25                                # a burst does not queue answers
