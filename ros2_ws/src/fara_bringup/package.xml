<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fara_bringup</name>
  <version>0.1.0</version>
  <description>Plain-Python bring-up of the FARA-AT2 FTC graph (the ROS launch equivalent): starts the nodes as processes on a private domain, waits until the loop is closed, prefixes their logs, and stops them all.</description>
  <maintainer email="eng@example.com">FTC maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ftc_interfaces</exec_depend>
  <exec_depend>ftc_ros_common</exec_depend>
  <exec_depend>fara_sim_driver</exec_depend>
  <exec_depend>ftc_observer</exec_depend>
  <exec_depend>ftc_controller</exec_depend>
  <exec_depend>ftc_fault_injector</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ftc_core</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>ftc_recorder</exec_depend>
  <exec_depend>ftc_foxglove_bridge</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
