<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hexabio_control</name>
  <version>0.1.0</version>
  <description>Leg servo and joint load controllers of the hexabio rig: pure cores and thin ROS 2 nodes.</description>
  <maintainer email="maintainers@users.noreply.hexabio.example">hexabio maintainers</maintainer>
  <!-- Apache-2.0, as the ROS 2 core: permissive, with a patent grant (see LICENSE) -->
  <license>Apache-2.0</license>

  <exec_depend>hexabio_biomech</exec_depend>
  <exec_depend>hexabio_core</exec_depend>
  <exec_depend>hexabio_kinematics</exec_depend>
  <exec_depend>hexabio_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>

  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend version_gte="2.0">python3-pydantic</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
