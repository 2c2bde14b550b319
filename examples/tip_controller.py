#!/usr/bin/env python3
"""
A minimal tip controller beside ``shape_node``: feedforward from the inverse, feedback on tip_pose.

1. It sends the goal on ``tip_goal`` and starts from the ``tension_setpoint`` the node answers
   (the model's inverse statics).
2. It then closes the loop on the measured tip (``measured_tip``, remap it to the tracker or
   to a plant): each answer to its last command gives the error e = goal - tip, and the
   tensions move by dT = gain * J^+ e with J the model's latest ``tip_jacobian``.
3. It stops when |e| stays below ``--tolerance`` and prints one JSON line.

Commands go out on ``tendon_tensions`` (sensor_msgs/JointState), stamped with the node
clock; the answer to a command carries its stamp, so each step uses a fresh measurement.

    python3 examples/tip_controller.py --x 0.13 --y 0.055 --ros-args -r __ns:=/softarm
"""
import argparse
import json
import sys

from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


RESEND_NS = 500_000_000     # a command unanswered this long [ns] is sent again


class TipController(Node):
    """Feedforward from tension_setpoint, then resolved-rate feedback with tip_jacobian."""

    def __init__(self, goal, gain, tolerance, bounds, frame='softarm_base'):
        """Create the endpoints and send the goal once the model listens."""
        super().__init__('tip_controller')
        self.goal = np.asarray(goal, dtype=float)
        self.gain, self.tolerance, self.bounds = gain, tolerance, bounds
        self.frame = frame
        qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.command_pub = self.create_publisher(JointState, 'tendon_tensions', qos)
        self.goal_pub = self.create_publisher(PoseStamped, 'tip_goal', qos)
        self.create_subscription(JointState, 'tension_setpoint', self.on_setpoint, qos)
        self.create_subscription(Float64MultiArray, 'tip_jacobian', self.on_jacobian, qos)
        self.create_subscription(PoseStamped, 'measured_tip', self.on_tip, qos)
        self.names, self.tensions, self.jacobian = None, None, None
        self.last_command = None
        self.steps, self.settled, self.result = 0, 0, None
        self.timer = self.create_timer(0.1, self.send_goal)

    def send_goal(self):
        """Send the goal (again) until the first setpoint; resend an unanswered command."""
        if self.result is not None:
            self.timer.cancel()
            return
        if self.tensions is not None:
            # A command sent before the plant's subscription matched is lost: send it again.
            age = self.get_clock().now() - Time.from_msg(self.last_command)
            if age.nanoseconds > RESEND_NS:
                self.command()
            return
        msg = PoseStamped()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.frame
        msg.pose.position.x, msg.pose.position.y = (float(v) for v in self.goal)
        msg.pose.orientation.w = 1.0
        self.goal_pub.publish(msg)

    def on_setpoint(self, msg):
        """Start from the model's feedforward setpoint."""
        if self.tensions is None:
            self.names, self.tensions = list(msg.name), np.array(msg.effort, dtype=float)
            self.command()

    def on_jacobian(self, msg):
        """Keep the latest d(x, y)/dT rows of the model."""
        rows, cols = msg.layout.dim[0], msg.layout.dim[1]
        matrix = np.asarray(msg.data).reshape(rows.size, cols.size)
        names = rows.label.split(',')
        self.jacobian = matrix[[names.index('x'), names.index('y')]]

    def on_tip(self, msg):
        """Step the tensions from a measurement that answers the last command."""
        if self.last_command is None or msg.header.stamp != self.last_command or \
                self.result is not None:
            return
        tip = np.array([msg.pose.position.x, msg.pose.position.y])
        error = self.goal - tip
        self.settled = self.settled + 1 if np.hypot(*error) <= self.tolerance else 0
        if self.settled >= 3:
            self.result = {'converged': True, 'tip': tip.tolist(),
                           'error_m': float(np.hypot(*error)), 'steps': self.steps,
                           'tensions': dict(zip(self.names, self.tensions.tolist()))}
            return
        if self.jacobian is not None:
            step = np.linalg.lstsq(self.jacobian, error, rcond=None)[0]
            self.tensions = np.clip(self.tensions + self.gain * step, *self.bounds)
        self.command()

    def command(self):
        """Publish the current tensions, stamped now."""
        msg = JointState(name=self.names, effort=self.tensions.tolist())
        msg.header.stamp = self.get_clock().now().to_msg()
        self.last_command = msg.header.stamp
        self.steps += 1
        self.command_pub.publish(msg)


def main(argv=None):
    """Run until converged or ``--timeout``; print the outcome as JSON; exit 0 if converged."""
    argv = sys.argv if argv is None else argv
    rclpy.init(args=argv)
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--x', type=float, required=True, help='goal tip x [m]')
    parser.add_argument('--y', type=float, required=True, help='goal tip y [m]')
    parser.add_argument('--gain', type=float, default=0.8, help='feedback gain (0, 1]')
    parser.add_argument('--tolerance', type=float, default=1e-7, help='tip error to stop [m]')
    parser.add_argument('--max-tension', type=float, default=11.0, help='per tendon [N]')
    parser.add_argument('--timeout', type=float, default=30.0, help='give up after [s]')
    args = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    node = None
    try:
        node = TipController((args.x, args.y), args.gain, args.tolerance,
                             (0.0, args.max_tension))
        deadline = node.get_clock().now().nanoseconds + int(args.timeout * 1e9)
        while node.result is None and node.get_clock().now().nanoseconds < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        result = node.result or {'converged': False, 'steps': node.steps}
        print(json.dumps(result), flush=True)
        return 0 if result['converged'] else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
