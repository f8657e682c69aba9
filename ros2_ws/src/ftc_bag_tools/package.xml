<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ftc_bag_tools</name>
  <version>0.1.0</version>
  <description>Reading, analysing and replaying rosbag2 MCAP recordings of the FARA-AT2 FTC graph: bag to run record, metrics and comparison tables, paper-style figures, a replay node (the ros2 bag play equivalent) and ftc_bag_recover.</description>
  <maintainer email="eng@example.com">FTC maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ftc_interfaces</exec_depend>
  <exec_depend>ftc_core</exec_depend>
  <exec_depend>ftc_ros_common</exec_depend>
  <exec_depend>ftc_bag</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
