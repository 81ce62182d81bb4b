"""jtp_planner package."""
