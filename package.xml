<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>softarm_model</name>
  <version>0.1.0</version>
  <description>Large-strain continuum model of a tendon-driven soft arm: shape from tendon tensions, a ROS 2 node, and bag replay, calibration and effect discovery tools.</description>
  <!-- Contact placeholder (reserved .invalid domain, RFC 2606): see README "Metadata". -->
  <maintainer email="maintainers@softarm-model.invalid">softarm_model project</maintainer>
  <license>Apache-2.0</license>
  <url type="website">https://softarm-model.invalid/</url>
  <url type="repository">https://softarm-model.invalid/softarm_model.git</url>
  <url type="bugtracker">https://softarm-model.invalid/softarm_model/issues</url>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- the lifecycle node (shape_node with its lifecycle flag): rclpy.lifecycle's messages -->
  <exec_depend>lifecycle_msgs</exec_depend>
  <!-- /tf (optional at run time; not on PyPI: scripts/make_tf2_msgs.py builds it) -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- launch/shape.launch.{xml,py}: ros2 launch and the static transform publisher -->
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <!-- mcap, zstandard and lz4 (bag I/O) have no rosdep keys: pip install them (README). -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
