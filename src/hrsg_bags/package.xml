<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hrsg_bags</name>
  <version>0.1.0</version>
  <description>rosbag2 (MCAP) bags: crash-safe chunked writer, streaming and whole-bag readers, recovery, info (pure I/O, no rclpy; the recorder node is hrsg_recorder).</description>
  <maintainer email="maintainers@hrsg-ftc.dev">hrsg-ftc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hrsg_core</exec_depend>
  <exec_depend>hrsg_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
