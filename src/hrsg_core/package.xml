<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hrsg_core</name>
  <version>0.1.0</version>
  <description>Layer 1, no ROS: signal dataclasses, graph names, configuration errors/YAML/schema, input validation, health, trace and metrics.</description>
  <maintainer email="maintainers@hrsg-ftc.dev">hrsg-ftc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
