"""
The tip (and named marker points) on ``/tf``, from the same solve as ``tip_pose``.

``softarm_base`` -> ``softarm_tip``, and for a 3-D file with ``marker_points`` one frame per
point, ``softarm_<name>`` (its position and its cross-section's orientation). tf2_msgs is
not on PyPI: where it is missing, the node says so once and publishes everything else.
"""
from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from softarm_model.names import TIP_FRAME
from softarm_model.ros import convert as ros_convert

TF_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)     # as tf2_ros's broadcaster


def transform(row, head, child):
    """Return the TransformStamped of a pose row (x, y, z, qx, qy, qz, qw)."""
    x, y, z, qx, qy, qz, qw = (float(v) for v in row)
    return TransformStamped(header=head, child_frame_id=child, transform=Transform(
        translation=Vector3(x=x, y=y, z=z), rotation=Quaternion(x=qx, y=qy, z=qz, w=qw)))


class TipFrames:
    """Publish the tip frame (and the marker points' frames) of each solved shape."""

    def __init__(self, node, markers=()):
        """Create the /tf publisher, or log once that tf2_msgs is missing (then no /tf)."""
        self.publisher = None
        self.markers = tuple(markers)
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            node.get_logger().warning(
                'tf2_msgs is not installed: no /tf (the tip is on tip_pose); install '
                'ros-jazzy-tf2-msgs (a ROS workspace has it) for the softarm_tip frame')
            return
        self._message = TFMessage
        self.publisher = node.create_publisher(TFMessage, '/tf', TF_QOS)

    def publish(self, result, stamp, frame_id):
        """Publish softarm_tip (and softarm_<marker>) of ``result`` stamped ``stamp``."""
        if self.publisher is None:
            return
        head = ros_convert.header(stamp, frame_id)
        transforms = [transform(ros_convert.tip_row(result), head, TIP_FRAME)]
        if self.markers and result.markers is not None:
            rows = ros_convert.marker_rows(result, self.markers)
            transforms += [transform(row, head, f'softarm_{m.name}')
                           for m, row in zip(self.markers, rows)]
        self.publisher.publish(self._message(transforms=transforms))
