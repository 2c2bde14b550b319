<?xml version="1.0"?>
<!--
  shape_node with its params file, every interface under one namespace (default /softarm,
  as the shipped bags, the RViz and Foxglove files and examples/tip_controller.py name them),
  and a static transform world -> softarm_base (the arm's +x, the hanging direction, points down).
    ros2 launch softarm_model shape.launch.xml [namespace:=/softarm] [params_file:=FILE]
        [use_sim_time:=false] [parent_frame:=world]
  The node is /softarm/softarm_shape: topics (tendon_tensions, shape, tip_pose, shape_markers,
  tip_jacobian, tip_goal, tension_setpoint), parameters (`ros2 param set
  /softarm/softarm_shape mu 0.1`) and services alike. Params files are keyed
  `/**/softarm_shape:` so that they apply under any namespace.
  Feed it with `softarm play bags/sweep_friction` (add `clock:=true` there and
  `use_sim_time:=true` here to run on the bag's time).
  Keep in step with shape.launch.py (test/test_launch.py checks they agree).
-->
<launch>
  <arg name="namespace" default="/softarm"
       description="namespace of every topic, parameter and service of the node"/>
  <arg name="params_file" default="$(find-pkg-share softarm_model)/config/softarm.yaml"
       description="ROS 2 params file of the node (model and node parameters)"/>
  <arg name="use_sim_time" default="false"
       description="run the node on /clock (softarm play --clock, ros2 bag play --clock)"/>
  <arg name="parent_frame" default="world"
       description="frame the static transform places softarm_base in"/>
  <node pkg="softarm_model" exec="shape_node" name="softarm_shape" namespace="$(var namespace)"
        output="screen">
    <param from="$(var params_file)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
  <node pkg="tf2_ros" exec="static_transform_publisher" name="softarm_base_tf"
        args="--frame-id $(var parent_frame) --child-frame-id softarm_base --pitch 1.5708">
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
</launch>
