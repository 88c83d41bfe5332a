cmake_minimum_required(VERSION 3.16)
# tf2_msgs/msg/TFMessage, for a ROS prefix without tf2_msgs (scripts/setup.sh, step tf2_msgs). Same
# package name, message name and definition as ROS 2 Jazzy's, so bags and tools (Foxglove, RViz,
# rosbags) read /tf as the standard type.
project(tf2_msgs NONE)
enable_language(C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

include(${CMAKE_CURRENT_LIST_DIR}/../cmake/wheel_include_dirs.cmake)
prune_missing_include_dirs(builtin_interfaces std_msgs geometry_msgs service_msgs)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
