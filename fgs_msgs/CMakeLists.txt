cmake_minimum_required(VERSION 3.8)
project(fgs_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Attitude.msg"
  "msg/Centroid.msg"
  "msg/Estimate.msg"
  "msg/FsmCommand.msg"
  "msg/FsmState.msg"
  "msg/PlantTruth.msg"
  "msg/RollCommand.msg"
  "msg/RollState.msg"
  "msg/StepAck.msg"
  "msg/StepBlock.msg"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
