"""
shape_node, its params file, /softarm topics and a static transform (as shape.launch.xml).

ros2 launch softarm_model shape.launch.py [params_file:=FILE] [topic_prefix:=/softarm]
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

TOPICS = ('tendon_tensions', 'shape', 'tip_pose', 'shape_markers')


def generate_launch_description():
    """Return the node, its remaps under topic_prefix and the static transform."""
    params_file = LaunchConfiguration('params_file')
    prefix = LaunchConfiguration('topic_prefix')
    parent = LaunchConfiguration('parent_frame')
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution(
                [FindPackageShare('softarm_model'), 'config', 'softarm.yaml']),
            description='ROS 2 params file of the node (model and node parameters)'),
        DeclareLaunchArgument(
            'topic_prefix', default_value='/softarm',
            description="the node's topics go under this prefix "
                        '(bags: /softarm/tendon_tensions)'),
        DeclareLaunchArgument(
            'parent_frame', default_value='world',
            description='frame the static transform places softarm_base in'),
        Node(package='softarm_model', executable='shape_node', name='softarm_shape',
             output='screen', parameters=[params_file],
             remappings=[(topic, [prefix, '/', topic]) for topic in TOPICS]),
        Node(package='tf2_ros', executable='static_transform_publisher',
             name='softarm_base_tf',
             arguments=['--frame-id', parent, '--child-frame-id', 'softarm_base',
                        '--pitch', '1.5708']),
    ])
