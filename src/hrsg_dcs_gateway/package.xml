<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hrsg_dcs_gateway</name>
  <version>0.1.0</version>
  <description>OPC UA gateway to a DCS: tag map, quality/staleness, handover state machine, asyncua client bridge, gateway node.</description>
  <maintainer email="maintainers@hrsg-ftc.dev">hrsg-ftc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hrsg_core</exec_depend>
  <exec_depend>hrsg_ros</exec_depend>
  <exec_depend>hrsg_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- asyncua, cryptography: pip (requirements.in) -->
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
