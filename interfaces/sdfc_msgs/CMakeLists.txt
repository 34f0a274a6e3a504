# For a colcon workspace of a full ROS 2 install. The project's own set-up does not use this file:
# tools/build_interfaces.py generates and compiles the package from its .msg files with the
# rosidl generator wheels.
cmake_minimum_required(VERSION 3.8)
project(sdfc_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/DriverState.msg"
  "msg/Dynamics.msg"
  "msg/GroundTruth.msg"
  "msg/PlanAck.msg"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
