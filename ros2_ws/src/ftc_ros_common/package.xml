<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ftc_ros_common</name>
  <version>0.1.0</version>
  <description>What the FARA-AT2 FTC nodes share on the ROS side: QoS profiles, stamp and step conversion, fault message conversion, diagnostics, node start-up and shutdown.</description>
  <maintainer email="eng@example.com">FTC maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ftc_interfaces</exec_depend>
  <exec_depend>ftc_core</exec_depend>
  <exec_depend>ftc_bag</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosidl_parser</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
