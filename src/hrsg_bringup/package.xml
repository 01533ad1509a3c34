<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hrsg_bringup</name>
  <version>0.1.0</version>
  <description>Ties hrsg-ftc together: the hrsg command line and its commands, the run orchestrator, report and plots; developer tools.</description>
  <maintainer email="maintainers@hrsg-ftc.dev">hrsg-ftc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>hrsg_msgs</exec_depend>
  <exec_depend>hrsg_core</exec_depend>
  <exec_depend>hrsg_ros</exec_depend>
  <exec_depend>hrsg_plant_sim</exec_depend>
  <exec_depend>hrsg_observer</exec_depend>
  <exec_depend>hrsg_pinn</exec_depend>
  <exec_depend>hrsg_controller</exec_depend>
  <exec_depend>hrsg_bags</exec_depend>
  <exec_depend>hrsg_recorder</exec_depend>
  <exec_depend>hrsg_harness</exec_depend>
  <exec_depend>hrsg_replay</exec_depend>
  <exec_depend>hrsg_historian</exec_depend>
  <exec_depend>hrsg_sweep</exec_depend>
  <exec_depend>hrsg_identify</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-torch</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
