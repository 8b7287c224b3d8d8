<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hexabio_kinematics</name>
  <version>0.1.0</version>
  <description>Kinematics and stiffness of the hexabio Gough-Stewart platform: pure Python cores (no rclpy) and rig description files.</description>
  <maintainer email="maintainers@users.noreply.hexabio.example">hexabio maintainers</maintainer>
  <!-- Apache-2.0, as the ROS 2 core: permissive, with a patent grant (see LICENSE) -->
  <license>Apache-2.0</license>

  <exec_depend>hexabio_core</exec_depend>
  <exec_depend>hexabio_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>

  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend version_gte="2.0">python3-pydantic</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- pip keys: rosdep/python.yaml, or tools/rosdep.yaml where rosdistro has none -->
  <exec_depend>python3-filterpy-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
