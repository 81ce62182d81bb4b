cmake_minimum_required(VERSION 3.10)

project(control_msgs)

find_package(action_msgs REQUIRED)
find_package(ament_cmake REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

# quadruped_grasp: the subset of upstream's lists that its controllers serve (the actions
# FollowJointTrajectory and GripperCommand, the JointTrajectoryControllerState topic) and the
# messages these use; every file is upstream's, unchanged. See ../README.md.
set(msg_files
  msg/GripperCommand.msg
  msg/JointComponentTolerance.msg
  msg/JointTolerance.msg
  msg/JointTrajectoryControllerState.msg
)

set(action_files
  action/FollowJointTrajectory.action
  action/GripperCommand.action
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${action_files}
  ${msg_files}
  DEPENDENCIES
    action_msgs
    builtin_interfaces
    geometry_msgs
    sensor_msgs
    std_msgs
    trajectory_msgs
)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
