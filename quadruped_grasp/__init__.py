"""quadruped_grasp: shared contract (names, frames, image conversion, robot description)."""
