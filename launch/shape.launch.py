"""
shape_node, its params file, one namespace for every interface and a static transform.

ros2 launch softarm_model shape.launch.py [namespace:=/softarm] [params_file:=FILE]
    [use_sim_time:=false] [parent_frame:=world]     (as shape.launch.xml)
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    """Return the node in its namespace, with its params file, and the static transform."""
    namespace = LaunchConfiguration('namespace')
    params_file = LaunchConfiguration('params_file')
    sim_time = LaunchConfiguration('use_sim_time')
    parent = LaunchConfiguration('parent_frame')
    return LaunchDescription([
        DeclareLaunchArgument(
            'namespace', default_value='/softarm',
            description='namespace of every topic, parameter and service of the node'),
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution(
                [FindPackageShare('softarm_model'), 'config', 'softarm.yaml']),
            description='ROS 2 params file of the node (model and node parameters)'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false',
            description='run the node on /clock (softarm play --clock, ros2 bag play --clock)'),
        DeclareLaunchArgument(
            'parent_frame', default_value='world',
            description='frame the static transform places softarm_base in'),
        Node(package='softarm_model', executable='shape_node', name='softarm_shape',
             namespace=namespace, output='screen',
             parameters=[params_file, {'use_sim_time': sim_time}]),
        Node(package='tf2_ros', executable='static_transform_publisher',
             name='softarm_base_tf', parameters=[{'use_sim_time': sim_time}],
             arguments=['--frame-id', parent, '--child-frame-id', 'softarm_base',
                        '--pitch', '1.5708']),
    ])
