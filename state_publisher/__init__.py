"""The robot's frames on tf (robot_state_publisher's role): the URDF's joints from the joint states."""
