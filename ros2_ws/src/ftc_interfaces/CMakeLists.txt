cmake_minimum_required(VERSION 3.8)
project(ftc_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/FaultSpec.msg"
  "msg/ActiveFaults.msg"
  "msg/FaultEstimate.msg"
  "msg/ControllerState.msg"
  "msg/DriverStatus.msg"
  "srv/InjectFault.srv"
  "srv/ClearFaults.srv"
  "srv/ListFaults.srv"
  "srv/SetController.srv"
  "srv/FlushRecording.srv"
  "srv/StartRun.srv"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
