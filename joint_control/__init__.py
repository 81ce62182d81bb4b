"""joint_control: the PID joint controller core and its rclpy node, shared by the leg and arm controllers."""
