cmake_minimum_required(VERSION 3.8)
project(terrain_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)

# Every interface file of the package (new files are picked up on the next build);
# rosidl installs them into share/terrain_msgs/{msg,srv,action}, where rosbag2
# reads the .msg text from.
file(GLOB _interface_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "msg/*.msg" "srv/*.srv" "action/*.action")
list(SORT _interface_files)
if(NOT _interface_files)
  message(FATAL_ERROR "terrain_msgs: no .msg/.srv/.action files found")
endif()

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_interface_files}
  DEPENDENCIES builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
