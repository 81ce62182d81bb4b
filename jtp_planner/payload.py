"""The bag in the jaw as a load (issue 33, "Place and carry"): its mass from the arm's effort
after the lift, and the whole robot's centre of mass with it, for the gait's static stability.

**Mass.** Standing still, each arm joint's actuator holds the gravity torque of the links beyond
it plus the payload's: tau = g(q) + J_p(q)^T f, with g(q) the description's generalised gravity
(pinocchio, a level base: ``RobotModel.gravity_torques``), J_p the tool point's translational
Jacobian in the base frame and f = (0, 0, -m g) the payload's weight at the tool point. The
excess torque of the pitch joints (theta_2..theta_4; the yaw and the roll carry no gravity
torque with the tool pointing down) is linear in m (tau = g(q) - J_p^T f at rest):

    a = J_p^T (0, 0, g),    m = a . (tau - g(q)) / (a . a)   (least squares)

The efforts are averaged over the states of the last ``window`` s in which the arm stood still
(the joint damping is then idle, and the torques are the static ones).

**Centre of mass.** The bag as a point mass at the tool point, added to the robot's
(``pin.centerOfMass`` over the description, the arm and legs at the given joints).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin

from quadruped_grasp import names
from quadruped_grasp.robot_model import RobotModel

GRAVITY = 9.81  # m/s^2, the description's (pinocchio's default model gravity)
PITCH_JOINTS = names.ARM_JOINTS[1:4]  # theta_2..theta_4: the joints that carry the weight


def payload_torque_direction(robot: RobotModel, q: np.ndarray, frame: str) -> np.ndarray:
    """a: the pitch joints' torques per kg at ``frame``'s origin (the tool point), N m / kg."""
    model, data = robot.model, robot.data
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    jac = pin.getFrameJacobian(model, data, robot.frame_id(frame), pin.LOCAL_WORLD_ALIGNED)
    cols = [robot.joint_v_index(j) for j in PITCH_JOINTS]
    return jac[2, cols] * GRAVITY  # J_p^T (0, 0, g): the z row of the linear part


def estimate_payload_mass(
    robot: RobotModel,
    joints: Mapping[str, float],
    efforts: Mapping[str, float],
    frame: str = names.EE_FRAME,
) -> float:
    """m (kg) from the measured efforts at the joint positions ``joints`` (least squares over
    the pitch joints; negative readings, efforts below the model's, give a negative m)."""
    q = robot.q_from_joints(dict(joints))
    excess = np.array([efforts[j] for j in PITCH_JOINTS]) - robot.gravity_torques(q, PITCH_JOINTS)
    a = payload_torque_direction(robot, q, frame)
    return float(a @ excess / (a @ a))


def com_with_payload(
    robot: RobotModel, joints: Mapping[str, float], mass: float, frame: str = names.EE_FRAME
) -> np.ndarray:
    """The robot's centre of mass (base_link, x y z) with ``mass`` kg at ``frame``'s origin."""
    q = robot.q_from_joints(dict(joints))
    data = robot.model.createData()
    com = pin.centerOfMass(robot.model, data, q)
    total = float(data.mass[0])
    point = robot.frame_pose(q, frame).translation
    return (total * np.asarray(com) + mass * np.asarray(point)) / (total + mass)


class EffortWindow:
    """The arm's recent efforts while it stood still: a mean over the last ``window`` s of
    states whose arm joints moved less than ``still_tolerance`` rad from the window's first."""

    def __init__(self, window: float = 0.3, still_tolerance: float = 0.003):
        self.window, self.still_tolerance = window, still_tolerance
        self._log: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self.has_efforts = False  # a state with the arm's efforts came

    def add(
        self,
        stamp: float,
        joint_names: Sequence[str],
        positions: Sequence[float],
        efforts: Sequence[float],
    ) -> None:
        """One joint state (its efforts ignored when they do not name every arm joint)."""
        if len(efforts) != len(joint_names) or not math.isfinite(stamp):
            return
        index = {n: i for i, n in enumerate(joint_names)}
        if not all(j in index for j in names.ARM_JOINTS):
            return
        q = np.array([positions[index[j]] for j in names.ARM_JOINTS], dtype=float)
        tau = np.array([efforts[index[j]] for j in names.ARM_JOINTS], dtype=float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(tau))):
            return
        self.has_efforts = True
        self._log.append((float(stamp), q, tau))
        while self._log and self._log[0][0] < stamp - self.window:
            self._log.popleft()

    def still_mean(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(mean arm joints, mean arm efforts) when the arm stood still over a whole window."""
        log = self._log
        if len(log) < 2 or log[-1][0] - log[0][0] < 0.8 * self.window:
            return None
        q = np.array([e[1] for e in log])
        if float(np.abs(q - q[0]).max()) > self.still_tolerance:
            return None
        return q.mean(axis=0), np.array([e[2] for e in log]).mean(axis=0)
