<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ftc_foxglove_bridge</name>
  <version>0.1.0</version>
  <description>Foxglove bridge node: every topic of the FARA-AT2 FTC graph live in Foxglove over the Foxglove WebSocket protocol (ros2msg schemas, raw CDR), and the injector's and the controller's services as Foxglove services.</description>
  <maintainer email="eng@example.com">FTC maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ftc_interfaces</exec_depend>
  <exec_depend>ftc_ros_common</exec_depend>
  <exec_depend>ftc_bag</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-websockets</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
