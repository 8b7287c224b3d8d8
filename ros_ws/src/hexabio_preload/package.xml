<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hexabio_preload</name>
  <version>0.1.0</version>
  <description>Preload optimiser and inverse dynamics for the hexabio redundant leg: pure cores and thin ROS 2 nodes.</description>
  <maintainer email="maintainers@users.noreply.hexabio.example">hexabio maintainers</maintainer>
  <!-- Apache-2.0, as the ROS 2 core: permissive, with a patent grant (see LICENSE) -->
  <license>Apache-2.0</license>

  <exec_depend>hexabio_core</exec_depend>
  <exec_depend>hexabio_kinematics</exec_depend>
  <exec_depend>hexabio_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>

  <exec_depend>pinocchio</exec_depend>
  <exec_depend>proxsuite</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- pip keys: rosdep/python.yaml, or tools/rosdep.yaml where rosdistro has none -->
  <exec_depend>python3-osqp-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
