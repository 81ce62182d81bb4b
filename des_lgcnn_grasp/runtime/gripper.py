"""The gripper the grasps are for: the label generator sizes rectangles with it, the GDC turns a
grasp's width into metres and its jaw into pixels with it."""

from __future__ import annotations

from dataclasses import dataclass

from quadruped_grasp.names import GRIPPER_MAX_OPENING_M


@dataclass(frozen=True)
class GripperSpec:
    """The SDU-150 arm's two-finger gripper (models/robot/sdu150_arm.xml): 300 mm stroke,
    finger pads 70 mm across the closing direction."""

    max_opening_m: float = GRIPPER_MAX_OPENING_M
    jaw_size_m: float = 0.07
    clearance_m: float = 0.01
    min_width_m: float = 0.005
