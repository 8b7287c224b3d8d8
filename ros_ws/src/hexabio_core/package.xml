<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hexabio_core</name>
  <version>0.1.0</version>
  <description>The contracts every hexabio package shares: the hardware interface, the stream table, the config schema base, array types; node plumbing (QoS, wire codec, faults) in nodes/.</description>
  <maintainer email="maintainers@users.noreply.hexabio.example">hexabio maintainers</maintainer>
  <!-- Apache-2.0, as the ROS 2 core: permissive, with a patent grant (see LICENSE) -->
  <license>Apache-2.0</license>

  <exec_depend>hexabio_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend version_gte="2.0">python3-pydantic</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
