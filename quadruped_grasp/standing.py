"""The robot standing: every actuated joint for a hip height (the legs by the leg IK of
eq. 24-25, the arm at home, the jaw open) and the centre of mass that pose has.

Its own module, over both ``robot_model`` (the description, the arm's home) and
``leg_kinematics`` (which reads its geometry from ``robot_model``), so neither of those two
imports the other back.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from quadruped_grasp import names
from quadruped_grasp.leg_kinematics import default_leg_geometry, leg_joints_for_height
from quadruped_grasp.robot_model import ARM_HOME, GRIPPER_OPEN, NOMINAL_TORSO_HEIGHT, RobotModel


def standing_joint_positions(hip_height: float = NOMINAL_TORSO_HEIGHT) -> dict[str, float]:
    """All actuated joints for the robot standing at ``hip_height`` with the arm at home: each
    foot straight below its hip (the leg IK of eq. 24-25, ``leg_kinematics``)."""
    geom = default_leg_geometry()
    pose = {}
    for leg in names.LEGS:
        haa, hfe, kfe = leg_joints_for_height(geom, leg, hip_height)
        pose[f"{leg}_haa"] = haa
        pose[f"{leg}_hfe"] = hfe
        pose[f"{leg}_kfe"] = kfe
    pose.update(ARM_HOME)
    pose[names.GRIPPER_JOINT] = GRIPPER_OPEN
    return pose


def standing_com_xy(robot: RobotModel | None = None) -> np.ndarray:
    """The whole robot's centre of mass (x, y) in base_link, standing with the arm at home: the
    point a statically stable gait keeps inside its support polygon (3.6 cm ahead of the base;
    the legs' and the arm's own motion move it by millimetres to a centimetre)."""
    robot = robot or RobotModel()
    q = robot.q_from_joints(standing_joint_positions())
    return np.array(pin.centerOfMass(robot.model, robot.model.createData(), q)[:2])
