cmake_minimum_required(VERSION 3.5)
project(vision_msgs)

if(NOT WIN32)
  if(NOT CMAKE_CXX_STANDARD)
    set(CMAKE_CXX_STANDARD 14)
  endif()
  if(CMAKE_COMPILER_IS_GNUCXX OR CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    add_compile_options(-Wall -Wextra -Wpedantic)
  endif()
endif()

find_package(ament_cmake REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)

# quadruped_grasp: the subset of upstream's list that gdc publishes (Detection3DArray) and the
# messages it uses; every file is upstream's, unchanged. Upstream's C++ header
# (include/vision_msgs/create_aabb.hpp) and its gtest are left out. See ../README.md.
set(msg_files
  msg/BoundingBox3D.msg
  msg/Detection3DArray.msg
  msg/Detection3D.msg
  msg/ObjectHypothesis.msg
  msg/ObjectHypothesisWithPose.msg
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES std_msgs geometry_msgs
  ADD_LINTER_TESTS)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
