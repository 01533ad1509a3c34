<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hrsg_virtual_dcs</name>
  <version>0.1.0</version>
  <description>Virtual DCS (synthetic): asyncua OPC UA server backed by the plant simulator and the plant PID, RCas/ROut valve block with shed, operator script, PKI.</description>
  <maintainer email="maintainers@hrsg-ftc.dev">hrsg-ftc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hrsg_core</exec_depend>
  <exec_depend>hrsg_plant_sim</exec_depend>
  <exec_depend>hrsg_controller</exec_depend>
  <exec_depend>hrsg_dcs_gateway</exec_depend>
  <!-- asyncua, cryptography: pip (requirements.in) -->
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
