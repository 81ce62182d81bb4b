"""grasp_launch: start the graph's nodes as supervised child processes (the pip-only ros2 launch)."""
