"""The gripper seen by the arm controller: opening in metres <-> gripper_joint, grip force.

Two symmetric fingers: gripper_joint is one finger's travel, the opening is twice that
(models/robot/sdu150_arm.xml; the mimic finger follows through an equality constraint).
"""

from __future__ import annotations

import dataclasses

from quadruped_grasp import names
from quadruped_grasp.robot_model import (  # noqa: F401 (re-exported: the gripper's API)
    JointLimits,
    gripper_travel_for_opening,
)

DEFAULT_GRIPPER_MAX_EFFORT = 200.0  # N per finger


def with_gripper_effort(limits: JointLimits, max_effort: float) -> JointLimits:
    """``limits`` with the gripper's effort limit lowered to the grip force ``max_effort``."""
    i = limits.names.index(names.GRIPPER_JOINT)
    effort = limits.effort.copy()
    if not 0.0 < max_effort <= effort[i]:
        raise ValueError(f"gripper_max_effort must be in (0, {effort[i]}] N, got {max_effort}")
    effort[i] = max_effort
    return dataclasses.replace(limits, effort=effort)
