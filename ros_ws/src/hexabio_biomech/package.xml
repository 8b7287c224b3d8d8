<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hexabio_biomech</name>
  <version>0.1.0</version>
  <description>The human-motion library of hexabio: ISB anatomical frames, motion capture files, Grood and Suntay joint coordinates, the in-vivo pipeline (no rclpy).</description>
  <maintainer email="maintainers@users.noreply.hexabio.example">hexabio maintainers</maintainer>
  <!-- Apache-2.0, as the ROS 2 core: permissive, with a patent grant (see LICENSE) -->
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-ezc3d-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
