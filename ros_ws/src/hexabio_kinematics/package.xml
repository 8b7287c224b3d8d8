<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hexabio_kinematics</name>
  <version>0.1.0</version>
  <description>Kinematics and stiffness of the hexabio Gough-Stewart platform: pure Python cores (no rclpy) and rig description files.</description>
  <maintainer email="maintainers@users.noreply.hexabio.example">hexabio maintainers</maintainer>
  <license>TODO: License declaration</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
