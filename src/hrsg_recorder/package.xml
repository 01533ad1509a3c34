<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hrsg_recorder</name>
  <version>0.1.0</version>
  <description>The ROS side of hrsg_bags: the recorder node (a managed lifecycle node writing rosbag2 MCAP) and bags written from rclpy messages without a graph.</description>
  <maintainer email="maintainers@hrsg-ftc.dev">hrsg-ftc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hrsg_core</exec_depend>
  <exec_depend>hrsg_ros</exec_depend>
  <exec_depend>hrsg_bags</exec_depend>
  <exec_depend>hrsg_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
