<?xml version="1.0"?>
<!--
  shape_node with its params file, its topics under /softarm (as the shipped bags name them),
  and a static transform world -> softarm_base (the arm's +x, the hanging direction, points down).
    ros2 launch softarm_model shape.launch.xml [params_file:=FILE] [topic_prefix:=/softarm]
  The node keeps its name /softarm_shape (so the params file's `softarm_shape:` key applies and
  `ros2 param set /softarm_shape mu 0.1` works); its relative topics are remapped instead.
  Feed it with `softarm play bags/sweep_friction` or `ros2 bag play bags/sweep_friction`.
  Keep in step with shape.launch.py (test/test_launch.py checks they agree).
-->
<launch>
  <arg name="params_file" default="$(find-pkg-share softarm_model)/config/softarm.yaml"
       description="ROS 2 params file of the node (model and node parameters)"/>
  <arg name="topic_prefix" default="/softarm"
       description="the node's topics go under this prefix (bags: /softarm/tendon_tensions)"/>
  <arg name="parent_frame" default="world"
       description="frame the static transform places softarm_base in"/>
  <node pkg="softarm_model" exec="shape_node" name="softarm_shape" output="screen">
    <param from="$(var params_file)"/>
    <remap from="tendon_tensions" to="$(var topic_prefix)/tendon_tensions"/>
    <remap from="shape" to="$(var topic_prefix)/shape"/>
    <remap from="tip_pose" to="$(var topic_prefix)/tip_pose"/>
    <remap from="shape_markers" to="$(var topic_prefix)/shape_markers"/>
  </node>
  <node pkg="tf2_ros" exec="static_transform_publisher" name="softarm_base_tf"
        args="--frame-id $(var parent_frame) --child-frame-id softarm_base --pitch 1.5708"/>
</launch>
