"""
Shared pieces of the node tests: an isolated ROS domain, a harness, expected answers.

Every harness gets its own rclpy context, its own namespace and the domain id of this
test process (40-79), with discovery kept on localhost, so tests never hear each other
or another engineer's run.
"""
import itertools
import os
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from softarm_model.model import ArmParams, from_ros_parameters, solve
from softarm_model.ros import convert as ros_convert
from softarm_model.ros.node import ShapeNode
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray

DOMAIN_ID = 40 + os.getpid() % 40
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, 'config', 'softarm.yaml')
TOL_M = 1e-9
_COUNTER = itertools.count()


def unique_namespace():
    """Return a namespace no other harness of this or another run uses."""
    return f'/t{os.getpid()}_{next(_COUNTER)}'


def stop_process(proc, timeout=30):
    """SIGINT a node process (killed if it hangs); return its stdout and stderr."""
    proc.send_signal(signal.SIGINT)
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()


def ros_env():
    """Return the environment for a subprocess node in this test's domain."""
    return dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID),
                ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')


def qos(reliable=False, depth=1):
    """Return a keep-last QoS profile."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT)


def joint_state(efforts, stamp_ns, names=('tendon_1', 'tendon_2')):
    """Return a JointState with ``names`` and ``efforts`` stamped ``stamp_ns``."""
    msg = JointState(name=list(names), effort=[float(e) for e in efforts])
    msg.header.stamp = ros_convert.stamp_from_ns(stamp_ns)
    return msg


def expected(params, tensions, directions=None):
    """Return the cold core solve the node must reproduce."""
    result = solve(params, tensions, directions=directions)
    assert result.ok, result.message
    return result


def assert_tip(msg, result, frame='softarm_base'):
    """Check a PoseStamped against a SolveResult's tip to TOL_M."""
    assert msg.header.frame_id == frame
    x, y, phi = result.tip
    p = msg.pose.position
    assert abs(p.x - x) < TOL_M and abs(p.y - y) < TOL_M and p.z == 0.0, (p, result.tip)
    assert abs(ros_convert.yaw_from_quaternion(msg.pose.orientation) - phi) < TOL_M
    assert msg.pose.orientation.x == 0.0 and msg.pose.orientation.y == 0.0


def assert_path(msg, result, points=0, frame='softarm_base'):
    """Check a Path against a SolveResult's curve (resampled to ``points``) to TOL_M."""
    assert msg.header.frame_id == frame
    want = ros_convert.curve_points(result, points)
    got = ros_convert.path_to_arrays(msg)
    assert got[0].size == (points or result.X.size)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=0, atol=TOL_M)
    assert all(p.header.stamp == msg.header.stamp and p.header.frame_id == frame
               for p in msg.poses)
    assert msg.poses[0].pose.position.x == 0.0 and msg.poses[0].pose.position.y == 0.0


class Harness:
    """A ShapeNode and a probe node in one context, spun from the test thread."""

    def __init__(self, overrides=None, cli_args=None, namespace=None, input_qos=None,
                 output_qos=None):
        """Start the node with parameter ``overrides`` and the probe's endpoints."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.namespace = namespace or unique_namespace()
        self.overrides = dict(overrides or {})
        self.node = ShapeNode(
            namespace=self.namespace, context=self.context, cli_args=cli_args,
            parameter_overrides=[Parameter(k, value=v) for k, v in self.overrides.items()])
        self.probe = Node('probe', namespace=self.namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.tips, self.shapes, self.markers, self.diagnostics = [], [], [], []
        out = output_qos or qos(reliable=True, depth=100000)
        self.probe.create_subscription(PoseStamped, 'tip_pose', self.tips.append, out)
        self.probe.create_subscription(Path, 'shape', self.shapes.append, out)
        self.probe.create_subscription(MarkerArray, 'shape_markers', self.markers.append, out)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 100)
        in_qos = input_qos or qos(reliable=True, depth=10)
        topics = self.overrides.get('tendon_topics')
        if topics:
            self.inputs = [self.probe.create_publisher(Float64, t, in_qos) for t in topics]
        else:
            self.inputs = [self.probe.create_publisher(JointState, 'tendon_tensions', in_qos)]
        self.params_client = AsyncParameterClient(self.probe,
                                                  self.node.get_fully_qualified_name())
        self.wait_matched()

    def _on_diag(self, msg):
        mine = self.node.get_fully_qualified_name() + ': '
        statuses = {s.name[len(mine):]: s for s in msg.status if s.name.startswith(mine)}
        if statuses:
            self.diagnostics.append(statuses)

    def spin_until(self, predicate, timeout=10.0):
        """Spin until ``predicate()`` is true; fail after ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < deadline, 'timed out waiting'
            self.executor.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds):
        """Spin for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def wait_matched(self):
        """Wait until inputs and outputs are matched both ways."""
        outputs = [p for p in self.node.publishers
                   if p.topic_name.rsplit('/', 1)[-1] in ('tip_pose', 'shape',
                                                          'shape_markers')]
        self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in self.inputs)
                        and all(p.get_subscription_count() > 0 for p in outputs)
                        and self.params_client.services_are_ready())

    def now_ns(self):
        """Return the node clock now [ns]."""
        return self.node.get_clock().now().nanoseconds

    def send(self, msg, index=0):
        """Publish one input message."""
        self.inputs[index].publish(msg)

    def solve_one(self, efforts, stamp_ns=None, names=('tendon_1', 'tendon_2')):
        """Publish one JointState and return (tip, shape) answering it."""
        stamp_ns = self.now_ns() if stamp_ns is None else stamp_ns
        stamp = ros_convert.stamp_from_ns(stamp_ns)
        self.send(joint_state(efforts, stamp_ns, names))
        self.wait_answer(stamp_ns)
        tip = next(m for m in self.tips if m.header.stamp == stamp)
        shape = next(m for m in self.shapes if m.header.stamp == stamp)
        return tip, shape

    def params(self):
        """Return the ArmParams the overrides (and the defaults) describe."""
        return from_ros_parameters(self.overrides, base=ArmParams())

    def set_parameters(self, **values):
        """Set parameters through the real service; return the per-parameter results."""
        future = self.params_client.set_parameters(
            [Parameter(k.replace('__', '.'), value=v) for k, v in values.items()])
        self.spin_until(future.done)
        return future.result().results

    def call_set_parameters(self, parameters):
        """Call the node's set_parameters service directly with Parameter messages."""
        client = self.probe.create_client(
            SetParameters, f'{self.node.get_fully_qualified_name()}/set_parameters')
        self.spin_until(client.service_is_ready)
        future = client.call_async(SetParameters.Request(
            parameters=[p.to_parameter_msg() for p in parameters]))
        self.spin_until(future.done)
        return future.result().results

    def wait_answer(self, stamp_ns, timeout=10.0):
        """Spin until the tip_pose and shape answering ``stamp_ns`` have arrived."""
        stamp = ros_convert.stamp_from_ns(stamp_ns)
        self.spin_until(lambda: any(m.header.stamp == stamp for m in reversed(self.shapes)) and
                        any(m.header.stamp == stamp for m in reversed(self.tips)), timeout)

    def wait_diagnostics(self, predicate, timeout=10.0):
        """Spin until a new diagnostics message satisfies ``predicate``; return it."""
        start = len(self.diagnostics)
        self.spin_until(lambda: any(predicate(d) for d in self.diagnostics[start:]), timeout)
        return next(d for d in self.diagnostics[start:] if predicate(d))

    def close(self):
        """Destroy everything and shut the context down."""
        self.executor.shutdown()
        self.probe.destroy_node()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def values(status):
    """Return a DiagnosticStatus's key/values as a dict of str."""
    return {kv.key: kv.value for kv in status.values}


class Probe:
    """A plain node and its executor in this test's domain, in a context of their own."""

    def __init__(self, namespace=None):
        """Start the context, the node ``probe`` (in ``namespace``) and its executor."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        kwargs = {} if namespace is None else {'namespace': namespace}
        self.node = Node('probe', context=self.context, **kwargs)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, proc=None, timeout=90.0):
        """Spin until ``predicate()``; fail if ``proc`` died or after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not predicate():
            assert proc is None or proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, 'timed out waiting'
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
