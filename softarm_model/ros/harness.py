"""A shape_node subprocess in its own ROS domain, and our end of its topics (rclpy)."""
import os
import signal
import subprocess
import time

from softarm_model.bag import cdr
from softarm_model.errors import CommandError
from softarm_model.names import NODE_SHAPE, NODE_TENSIONS, NODE_TIP_POSE
from softarm_model.ros.locate import find_executable

START_S = 60.0          # the node warms its solver up before it subscribes
PROBES = 100            # stamps a probe may use, each 1 ns after the last
PROBE_WAIT_S = 0.2      # wait this long for a probe's answers before resending it
ANSWER_S = 5.0          # wait at most this long for the node's answer to one input


class NodeRun:
    """A shape_node subprocess in an isolated ROS domain, and our end of its topics."""

    def __init__(self, params_file, domain_id, log_path, label='--through-node'):
        """Start the node with ``params_file``; create our publisher and subscriptions."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        self.rclpy = rclpy
        self.label = label
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        executable = find_executable('shape_node')
        if executable is None:
            raise CommandError(f'{label}: the shape_node executable is not installed')
        # Topics private to this run: another run in the same domain cannot cross-talk.
        self.topics = {name: f'/softarm_run_{os.getpid()}/{name}'
                       for name in (NODE_TENSIONS, NODE_TIP_POSE, NODE_SHAPE)}
        remaps = [arg for name, topic in self.topics.items() for arg in ('-r', f'{name}:={topic}')]
        self.log = open(log_path, 'w', encoding='utf-8')
        self.process = subprocess.Popen(
            [executable, '--ros-args', '--params-file', params_file, *remaps], env=env,
            stdout=self.log, stderr=subprocess.STDOUT)
        saved = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        try:
            self.context = rclpy.context.Context()
            rclpy.init(context=self.context, domain_id=domain_id,
                       signal_handler_options=SignalHandlerOptions.NO)
        finally:
            if saved is None:
                del os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']
            else:
                os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Path
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.node = rclpy.create_node('softarm_replay', context=self.context)
        self.publisher = self.node.create_publisher(JointState, self.topics[NODE_TENSIONS],
                                                    qos)
        self.answers = {NODE_TIP_POSE: {}, NODE_SHAPE: {}}
        self.subscriptions = [
            self.node.create_subscription(kind, self.topics[topic], self._store(topic), qos,
                                          raw=True)
            for kind, topic in ((PoseStamped, NODE_TIP_POSE), (Path, NODE_SHAPE))]
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _store(self, topic):
        def store(raw):
            self.answers[topic][cdr.header_stamp_ns(raw)] = bytes(raw)
        return store

    def spin_until(self, done, timeout):
        """Spin until ``done()``; False after ``timeout`` s; CommandError if the node exits."""
        deadline = time.monotonic() + timeout
        while not done():
            if self.process.poll() is not None:
                raise CommandError(f'{self.label}: shape_node exited with code '
                                   f'{self.process.returncode} (log: {self.log.name})')
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def connect(self):
        """Wait until the node's topics are matched both ways."""
        if not self.spin_until(lambda: self.publisher.get_subscription_count() > 0 and
                               all(s.get_publisher_count() > 0 for s in self.subscriptions),
                               START_S):
            raise CommandError(f'{self.label}: shape_node did not connect within '
                               f'{START_S:g} s (log: {self.log.name})')

    def probe(self, payload, before_ns, timeout=START_S):
        """
        Send ``payload`` stamped just before ``before_ns`` until every output answers it.

        The node builds an output only while it sees a subscriber, and it may match ours a
        little after we matched it; a probe answered on every topic shows that it has. The
        probe's answers are dropped. Return False if none came within ``timeout`` s.
        """
        deadline = time.monotonic() + timeout
        for k in range(PROBES):
            stamp = before_ns - PROBES + k
            self.publisher.publish(cdr.with_header_stamp(payload, stamp))
            answered = self.spin_until(lambda: all(stamp in a for a in self.answers.values()),
                                       PROBE_WAIT_S)
            for answers in self.answers.values():
                answers.pop(stamp, None)
            if answered:
                return True
            if time.monotonic() > deadline:
                break
        return False

    def ask(self, payload, stamp, timeout=None):
        """Publish one tension message; wait (default ANSWER_S) for its tip and shape."""
        self.publisher.publish(payload)
        return self.spin_until(lambda: all(stamp in a for a in self.answers.values()),
                               ANSWER_S if timeout is None else timeout)

    def close(self):
        """Stop our end, then the node we started (SIGINT, then kill if it hangs)."""
        try:
            self.executor.shutdown()
            self.node.destroy_node()
            self.rclpy.try_shutdown(context=self.context)
        finally:
            if self.process.poll() is None:
                self.process.send_signal(signal.SIGINT)
                try:
                    self.process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait()
            self.log.close()
