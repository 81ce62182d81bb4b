"""Gravity feed-forward for the arm: tau = g(q) for the five arm joints.

g(q) comes from pinocchio on the shared robot description (RobotModel.gravity_torques) with the
torso level, because the controllers do not measure the base orientation (no IMU topic); a
pitched torso (the squat keeps it level) leaves a small error for the PID's integral. Only the
arm and gripper joint positions matter: the arm's gravity torques do not depend on the legs.
The gripper gets no feed-forward: a finger weighs 0.3 kg against a grip force of hundreds of N.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from quadruped_grasp import names
from quadruped_grasp.robot_model import RobotModel


class ArmGravityFeedForward:
    """g(q) for ``joints`` (default names.ARM_CONTROLLER_JOINTS; the gripper's entry is 0)."""

    def __init__(
        self, robot: RobotModel | None = None, joints: Sequence[str] = names.ARM_CONTROLLER_JOINTS
    ):
        self.robot = robot or RobotModel()
        self.joints = tuple(joints)
        self._arm = [j for j in self.joints if j in names.ARM_JOINTS]
        self._arm_idx = np.array([self.joints.index(j) for j in self._arm])

    def __call__(self, positions: Mapping[str, float]) -> np.ndarray:
        q = self.robot.q_from_joints(positions)
        tau = np.zeros(len(self.joints))
        tau[self._arm_idx] = self.robot.gravity_torques(q, self._arm)
        return tau
