cmake_minimum_required(VERSION 3.16)
project(wncs_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

# Keep in step with msg/ and srv/: the Rust crate is generated from the same files (build.rs).
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Measurement.msg"
  "msg/Command.msg"
  "msg/StateEstimate.msg"
  "msg/FaultEstimate.msg"
  "msg/FaultAlarm.msg"
  "msg/FaultInjection.msg"
  "msg/SlotTick.msg"
  "msg/SlotAck.msg"
  "msg/RunMembers.msg"
  "srv/ListFaults.srv"
  "srv/SetFault.srv"
  "srv/ClearFault.srv"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
