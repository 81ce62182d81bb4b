"""When GDC stops detecting: the tool within d_min (+ margin) of the last grasp (paper sec. 3.3,
steps 13-19), measured as jtp measures it (``quadruped_grasp.approach``: one definition).

The distance is from the tool point (``ee_link``, FK of the frame's joints) to the last grasp
point gdc published, moved into the present arm base by the torso's motion since that frame
(the planted feet then and now: a squat lowers the arm base, and the point with it). Below
``stop_distance`` detection stops; it resumes only beyond ``resume_distance`` (after a retreat),
so a tool hovering at the threshold does not toggle detection every frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from quadruped_grasp import names
from quadruped_grasp.approach import approach_distance, point_now
from quadruped_grasp.leg_kinematics import default_leg_geometry, feet_in_base
from quadruped_grasp.robot_model import RobotModel


@dataclass(frozen=True)
class GateChange:
    stopped: bool  # True: detection stopped; False: detecting again
    distance: float  # m, tool point to the last grasp point when it changed


class DetectionGate:
    """Hysteresis on the tool-to-grasp distance (``approach_distance``), the tool from FK of the
    measured joints."""

    def __init__(self, robot: RobotModel, stop_distance: float, resume_distance: float):
        if not 0.0 <= stop_distance <= resume_distance:
            raise ValueError(
                f"need 0 <= stop distance ({stop_distance}) <= resume distance ({resume_distance})"
            )
        self.robot = robot
        self.legs = default_leg_geometry()
        self._base_T_arm = robot.relative_pose(
            robot.q_from_joints({}), names.BASE_FRAME, names.ARM_BASE_FRAME
        )
        self.stop_distance = float(stop_distance)
        self.resume_distance = float(resume_distance)
        self.stopped = False

    def reset(self) -> None:
        self.stopped = False

    def feet(self, joints: Mapping[str, float]) -> dict[str, np.ndarray] | None:
        """The feet in base_link for these joints (None without every leg joint)."""
        try:
            return feet_in_base(self.legs, joints)
        except KeyError:
            return None

    def distance(
        self,
        joints: Mapping[str, float],
        point: np.ndarray,
        feet_then: Mapping[str, np.ndarray] | None = None,
    ) -> float:
        """Tool point to ``point`` (measured when the feet were ``feet_then``), now."""
        return approach_distance(
            self.tool_point(joints),
            point_now(point, feet_then, self.feet(joints), self._base_T_arm),
        )

    def tool_point(self, joints: Mapping[str, float]) -> np.ndarray:
        """The tool point (ee_link) in arm_base_link for these joints."""
        q = self.robot.q_from_joints(joints)
        return np.asarray(
            self.robot.relative_pose(q, names.ARM_BASE_FRAME, names.EE_FRAME).translation
        )

    def update(
        self,
        joints: Mapping[str, float] | None,
        last_grasp_point: np.ndarray | None,
        feet_then: Mapping[str, np.ndarray] | None = None,
    ) -> tuple[bool, GateChange | None]:
        """(skip this frame, the change when the state toggled). Nothing to compare with (no
        grasp yet, no joint state): detect, state unchanged. ``feet_then``: the feet when the
        grasp point was measured."""
        if last_grasp_point is None or joints is None:
            return False, None
        distance = self.distance(joints, last_grasp_point, feet_then)
        change = None
        if not self.stopped and distance < self.stop_distance:
            self.stopped = True
            change = GateChange(True, distance)
        elif self.stopped and distance > self.resume_distance:
            self.stopped = False
            change = GateChange(False, distance)
        return self.stopped, change
