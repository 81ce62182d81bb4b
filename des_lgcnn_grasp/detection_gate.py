"""When GDC stops detecting: the EE within d_min of the last grasp (paper sec. 3.3, steps 13-19).

The JTP follows its last plan blind once the tool is within its d_min of the target; GDC stops
publishing poses a little earlier, at ``d_min + d_min_margin``, because its poses degrade in the
last centimetres (the bag fills the image: ``gdc_eval --approach``). It resumes only once the EE
is ``resume_hysteresis`` farther out again (after a retreat), so a tool hovering at the
threshold does not toggle detection every frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from quadruped_grasp import names
from quadruped_grasp.robot_model import RobotModel


@dataclass(frozen=True)
class GateChange:
    stopped: bool  # True: detection stopped; False: detecting again
    distance: float  # m, EE to the last grasp point when it changed


class DetectionGate:
    """Hysteresis on the EE-to-grasp distance, the EE from FK of the measured joints."""

    def __init__(self, robot: RobotModel, stop_distance: float, resume_distance: float):
        if not 0.0 <= stop_distance <= resume_distance:
            raise ValueError(
                f"need 0 <= stop distance ({stop_distance}) <= resume distance ({resume_distance})"
            )
        self.robot = robot
        self.stop_distance = float(stop_distance)
        self.resume_distance = float(resume_distance)
        self.stopped = False

    def reset(self) -> None:
        self.stopped = False

    def ee_distance(self, joints: Mapping[str, float], point: np.ndarray) -> float:
        q = self.robot.q_from_joints(joints)
        ee = self.robot.relative_pose(q, names.ARM_BASE_FRAME, names.EE_FRAME).translation
        return float(np.linalg.norm(ee - point))

    def update(
        self, joints: Mapping[str, float] | None, last_grasp_point: np.ndarray | None
    ) -> tuple[bool, GateChange | None]:
        """(skip this frame, the change when the state toggled). Nothing to compare with (no
        grasp yet, no joint state): detect, state unchanged."""
        if last_grasp_point is None or joints is None:
            return False, None
        distance = self.ee_distance(joints, last_grasp_point)
        change = None
        if not self.stopped and distance < self.stop_distance:
            self.stopped = True
            change = GateChange(True, distance)
        elif self.stopped and distance > self.resume_distance:
            self.stopped = False
            change = GateChange(False, distance)
        return self.stopped, change
