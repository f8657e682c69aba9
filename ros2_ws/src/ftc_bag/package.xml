<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ftc_bag</name>
  <version>0.1.0</version>
  <description>rosbag2 bags in MCAP storage without rclpy: the layout, metadata.yaml and the run metadata, message definitions and type hashes, reading (raw, bulk CDR decoding, summaries), writing as ros2 bag record -s mcap writes, recovery of a damaged or unfinished bag, and the replay plan.</description>
  <maintainer email="eng@example.com">FTC maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- message definitions of the project's types: the installed .msg files -->
  <exec_depend>ftc_interfaces</exec_depend>
  <!-- MCAP records, rosbags' typestore and reader (PyPI: mcap, rosbags; rosdep: python3-*) -->
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
