"""What jtp shows in RViz, in ``base_link`` (the frame sim/markers uses; no tf on the PyPI graph):
the planned end-effector path of the newest arm trajectory (nav_msgs/Path ``jtp/planned_path``)
and, as a MarkerArray on ``jtp/markers``, the grasp target G_r, the d_min sphere around it
(section 3.3.2: inside it the camera cannot see the target and jtp follows its last plan) and
the wrist camera's view frustum (eq. 16's cone, drawn as the image's pyramid).
Plain geometry here; jtp_node only converts to messages.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from jtp_planner.kinematics import ArmKinematics
from quadruped_grasp import names
from quadruped_grasp.camera import focal_length_px
from quadruped_grasp.frames import WRIST_CAMERA_R_OPTICAL

FRUSTUM_DEPTH_M = 0.6  # how far the drawn pyramid reaches


class PlanVisuals:
    def __init__(self, kinematics: ArmKinematics, fovy_deg: float, aspect: float):
        self.kin = kinematics
        robot = kinematics.robot
        self.base_T_arm: pin.SE3 = robot.relative_pose(
            robot.q_from_joints({}), names.BASE_FRAME, names.ARM_BASE_FRAME
        )
        # the image's half extents at unit depth, from the one camera model (eq. 11)
        self.tan_y = 0.5 / focal_length_px(fovy_deg, 1.0)
        self.tan_x = self.tan_y * aspect

    def to_base(self, p_arm) -> np.ndarray:
        return self.base_T_arm.act(np.asarray(p_arm, dtype=float))

    def ee_path(self, positions: np.ndarray) -> np.ndarray:
        """(K, 3) EE positions in base_link of the waypoints ``positions`` (K, 5)."""
        return np.array([self.to_base(self.kin.frame_pose(q).translation) for q in positions])

    def frustum_segments(self, theta: np.ndarray) -> np.ndarray:
        """(16, 3) end points of the 8 line segments of the camera's view pyramid in base_link:
        apex to the 4 far corners, and the far rectangle."""
        cam = self.kin.frame_pose(theta, names.WRIST_CAMERA_FRAME)
        optical = cam.rotation @ WRIST_CAMERA_R_OPTICAL  # +Z forward, +X right, +Y down
        d = FRUSTUM_DEPTH_M
        corners = [
            cam.translation + optical @ np.array([sx * self.tan_x * d, sy * self.tan_y * d, d])
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
        ]
        apex = cam.translation
        seg = []
        for k, c in enumerate(corners):
            seg += [apex, c, c, corners[(k + 1) % 4]]
        return np.array([self.to_base(p) for p in seg])
