"""Latency baseline: an rclpy node that answers each JointState with a PoseStamped, no work."""
from geometry_msgs.msg import PoseStamped
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState


def main():
    """Echo tendon_tensions stamps on tip_pose with shape_node's default QoS, until SIGINT."""
    rclpy.init()
    node = rclpy.create_node('softarm_shape')
    answer = PoseStamped()
    publisher = node.create_publisher(PoseStamped, 'tip_pose',
                                      QoSProfile(depth=1,
                                                 reliability=ReliabilityPolicy.RELIABLE))

    def echo(msg):
        answer.header = msg.header
        publisher.publish(answer)

    node.create_subscription(JointState, 'tendon_tensions', echo,
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
