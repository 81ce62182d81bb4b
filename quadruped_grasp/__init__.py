"""quadruped_grasp: the shared contract (names, frames, robot description); ROS-free outside ros/."""
