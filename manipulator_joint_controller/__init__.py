"""manipulator_joint_controller package."""
