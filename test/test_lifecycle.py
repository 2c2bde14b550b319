"""
``shape_node --lifecycle``: the managed node's transitions over its real services.

A ``shape_node --lifecycle`` process starts unconfigured; this process drives it through
configure, activate, deactivate, cleanup, configure again and shutdown with
``lifecycle_msgs/srv/ChangeState``, and checks what it answers in each state: tensions are
answered (as the core solves them) only while active; cleanup undeclares the parameters and
a new configure reads them again; a configuration the node cannot serve fails configure.
"""
import subprocess
import time

from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from node_helpers import (assert_tip, CONFIG, expected, joint_state, Probe, qos, ros_env,
                          unique_namespace)
import pytest
from rcl_interfaces.srv import ListParameters
from sensor_msgs.msg import JointState
from softarm_model.model import load_params
from softarm_model.ros.locate import find_executable


class Managed:
    """A shape_node --lifecycle process and the probe that drives and hears it."""

    def __init__(self, *ros_args):
        """Start the process in a fresh namespace; create the probe's endpoints."""
        self.namespace = unique_namespace()
        self._probe = Probe(self.namespace)
        self.probe, self.executor = self._probe.node, self._probe.executor
        self.tips = []
        self.probe.create_subscription(PoseStamped, 'tip_pose', self.tips.append,
                                       qos(True, 100))
        self.tensions = self.probe.create_publisher(JointState, 'tendon_tensions',
                                                    qos(True, 10))
        node = f'{self.namespace}/softarm_shape'
        self.change = self.probe.create_client(ChangeState, f'{node}/change_state')
        self.get = self.probe.create_client(GetState, f'{node}/get_state')
        self.list = self.probe.create_client(ListParameters, f'{node}/list_parameters')
        self.proc = subprocess.Popen(
            [find_executable('shape_node'), '--lifecycle', '--ros-args', '-r',
             f'__ns:={self.namespace}', '--params-file', CONFIG, *ros_args],
            env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.spin_until(lambda: self.change.service_is_ready() and self.get.service_is_ready())
        # A ready service may not yet have matched its response to us: one answered
        # (idempotent) round trip first, so that the transitions are never resent.
        self.call(self.get, GetState.Request(), idempotent=True)

    def spin_until(self, predicate, timeout=90.0):
        """Spin until ``predicate()``; fail if the process died or after ``timeout`` s."""
        self._probe.spin_until(predicate, self.proc, timeout)

    def call(self, client, request, idempotent=False):
        """Call a service and return its response; ``idempotent``: resend every 5 s."""
        if not idempotent:
            future = client.call_async(request)
            self.spin_until(future.done)
            return future.result()
        deadline = time.monotonic() + 90.0
        while True:
            resend = time.monotonic() + 5.0
            future = client.call_async(request)
            self._probe.spin_until(lambda: future.done() or time.monotonic() > resend,
                                   self.proc, 10.0)
            if future.done():
                return future.result()
            client.remove_pending_request(future)
            assert time.monotonic() < deadline, 'no answer from the service'

    def transition(self, transition_id):
        """Ask for a transition; return whether it succeeded."""
        request = ChangeState.Request()
        request.transition.id = transition_id
        return self.call(self.change, request).success

    def state(self):
        """Return the node's lifecycle state id."""
        return self.call(self.get, GetState.Request(), idempotent=True).current_state.id

    def answers(self, tensions, wait=2.0):
        """Send tensions; return the tip answering them, or None if none came in ``wait`` s."""
        stamp = self.probe.get_clock().now().nanoseconds
        self.spin_until(lambda: self.tensions.get_subscription_count() > 0)
        self.tensions.publish(joint_state(tensions, stamp))
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            for tip in self.tips:
                if tip.header.stamp.sec * 10 ** 9 + tip.header.stamp.nanosec == stamp:
                    return tip
        return None

    def parameters(self):
        """Return the names the node lists now."""
        self.spin_until(self.list.service_is_ready)
        return set(self.call(self.list, ListParameters.Request(), idempotent=True)
                   .result.names)

    def close(self):
        """Stop the process (SIGTERM); return its stderr."""
        self.proc.terminate()
        _, err = self.proc.communicate(timeout=30)
        self._probe.close()
        return err


@pytest.fixture
def managed():
    """Yield a factory of Managed processes, each stopped (exit 0, no traceback) after."""
    made = []

    def make(*ros_args):
        made.append(Managed(*ros_args))
        return made[-1]

    yield make
    for m in made:
        err = m.close()
        assert m.proc.returncode == 0 and 'Traceback' not in err, err


def test_transitions_and_what_each_state_answers(managed):
    m = managed()
    params = load_params(CONFIG)
    assert m.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert m.transition(Transition.TRANSITION_CONFIGURE)
    assert m.state() == State.PRIMARY_STATE_INACTIVE and 'mu' in m.parameters()
    assert m.answers((3.0, 0.0), wait=1.0) is None          # inactive: not answered
    assert m.transition(Transition.TRANSITION_ACTIVATE)
    assert_tip(m.answers((3.0, 0.0), wait=30.0), expected(params, (3.0, 0.0)))
    assert m.transition(Transition.TRANSITION_DEACTIVATE)
    assert m.answers((4.0, 0.0), wait=1.0) is None
    assert m.transition(Transition.TRANSITION_CLEANUP)
    assert m.state() == State.PRIMARY_STATE_UNCONFIGURED and 'mu' not in m.parameters()
    assert m.transition(Transition.TRANSITION_CONFIGURE)    # reads the parameters afresh
    assert m.transition(Transition.TRANSITION_ACTIVATE)
    assert_tip(m.answers((5.0, 1.0), wait=30.0), expected(params, (5.0, 1.0)))
    assert m.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert m.state() == State.PRIMARY_STATE_FINALIZED


def test_a_configuration_the_node_cannot_serve_fails_configure(managed):
    m = managed('-p', 'path_points:=100000')
    assert not m.transition(Transition.TRANSITION_CONFIGURE)
    assert m.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert 'mu' not in m.parameters()
