# jtp_node (Joint Trajectory Planner, docs/jtp.md). Every parameter and its default is declared
# from the node's config dataclass (jtp_planner.planner_config.JtpNodeConfig; docs/parameters.md
# lists them); this file holds only what differs from those defaults. Keys are flat (d_min, not
# plan.d_min).
/**/jtp:
  ros__parameters: {}  # nothing differs from the defaults
