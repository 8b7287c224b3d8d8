<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hexabio_bringup</name>
  <version>0.1.0</version>
  <description>Command line, graph launcher and trial tools of the hexabio rig.</description>
  <maintainer email="maintainers@users.noreply.hexabio.example">hexabio maintainers</maintainer>
  <!-- Apache-2.0, as the ROS 2 core: permissive, with a patent grant (see LICENSE) -->
  <license>Apache-2.0</license>

  <exec_depend>hexabio_core</exec_depend>
  <exec_depend>hexabio_control</exec_depend>
  <exec_depend>hexabio_kinematics</exec_depend>
  <exec_depend>hexabio_msgs</exec_depend>
  <exec_depend>hexabio_preload</exec_depend>
  <exec_depend>hexabio_sim</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>

  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip keys: rosdep/python.yaml, or tools/rosdep.yaml where rosdistro has none -->
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-lz4-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-plotly-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-zstandard-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
