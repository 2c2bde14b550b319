"""The ROS 2 shell: the node, message conversion and the rclpy harness (imports rclpy)."""
