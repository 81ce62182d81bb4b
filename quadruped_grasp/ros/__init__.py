"""The ROS side of the contract: what every node shares that needs rclpy."""
