"""Ground-truth grasp of the target bag, for evaluation and for tests that stand in for GDC.

The true top-down grasp of the bag: the tool centre point ``grasp_depth`` below the bag's top
face centre, the jaws closing across the bag's short side (its local Y axis), yaw from eq. 13,
in ``arm_base_link``. Only evaluation code and tests use this; no control node may.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from quadruped_grasp import names
from quadruped_grasp.frames import matrix_from_quaternion_xyzw
from quadruped_grasp.grasp_pose import GraspPose, approach_yaw, heading, wrap_jaw_angle
from quadruped_grasp.robot_model import RobotModel
from quadruped_grasp.world_model import target_half_height

BAG_HALF_HEIGHT = target_half_height()


def pose_se3(position, quat_xyzw) -> pin.SE3:
    return pin.SE3(matrix_from_quaternion_xyzw(quat_xyzw), np.asarray(position, dtype=float))


class GroundTruthGrasp:
    """Converts the simulator's world poses into the bag's true G_r in arm_base_link."""

    def __init__(self, robot: RobotModel | None = None, grasp_depth: float = 0.03):
        robot = robot or RobotModel()
        q = robot.q_from_joints({})
        self.base_T_arm = robot.relative_pose(q, names.BASE_FRAME, names.ARM_BASE_FRAME)
        self.grasp_depth = grasp_depth

    def arm_T_target(self, base_pose: pin.SE3, target_pose: pin.SE3) -> pin.SE3:
        return (base_pose * self.base_T_arm).actInv(target_pose)

    def grasp(self, base_pose: pin.SE3, target_pose: pin.SE3) -> GraspPose:
        """G_r of a top-down grasp across the bag's short side."""
        t = self.arm_T_target(base_pose, target_pose)
        p = t.translation + t.rotation @ np.array([0.0, 0.0, BAG_HALF_HEIGHT - self.grasp_depth])
        yaw = float(approach_yaw(p[0], p[1]))  # eq. 13
        bag_yaw = heading(t.rotation)
        # top-down: the jaw axis (ee +Y) points at yaw + pi/2 - roll; it must be the bag's Y
        roll = float(wrap_jaw_angle(yaw - bag_yaw))
        return GraspPose(float(p[0]), float(p[1]), float(p[2]), roll, yaw, -math.pi / 2)
