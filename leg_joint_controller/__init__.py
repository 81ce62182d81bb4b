"""leg_joint_controller package."""
