# robot_state_publisher_node (state_publisher/): the URDF's frames on tf and tf_static, like ROS's
# robot_state_publisher. Every parameter and its default is declared from
# state_publisher.params.StatePublisherConfig (docs/parameters.md lists them); this file holds
# only what differs from those defaults.
/**/robot_state_publisher:
  ros__parameters: {}  # nothing differs from the defaults
