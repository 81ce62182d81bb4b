"""The standing pose: the legs' IK of eq. 24-25 checked against the robot description's own
forward kinematics (pinocchio), the arm at home, the jaw open."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from quadruped_grasp import names
from quadruped_grasp.robot_model import (
    ARM_HOME,
    GRIPPER_OPEN,
    NOMINAL_TORSO_HEIGHT,
    RobotModel,
    foot_radius,
)
from quadruped_grasp.standing import standing_com_xy, standing_joint_positions


@pytest.mark.parametrize("hip_height", [NOMINAL_TORSO_HEIGHT, 0.45])
def test_each_foot_stands_on_the_ground_straight_below_its_hip(hip_height):
    robot = RobotModel()
    pose = standing_joint_positions(hip_height)
    assert set(pose) == {*names.LEG_JOINTS, *ARM_HOME, names.GRIPPER_JOINT}
    q = robot.q_from_joints(pose, base_position=(0.0, 0.0, hip_height))
    for leg in names.LEGS:
        foot_in_world = robot.frame_pose(q, f"{leg}_foot").translation
        foot_in_base = robot.relative_pose(q, names.BASE_FRAME, f"{leg}_foot").translation
        hip_in_base = robot.model.jointPlacements[robot.model.getJointId(f"{leg}_haa")].translation
        assert foot_in_world[2] == pytest.approx(foot_radius(), abs=1e-6)
        assert foot_in_base[0] == pytest.approx(hip_in_base[0], abs=1e-6)
    assert {j: pose[j] for j in ARM_HOME} == ARM_HOME
    assert pose[names.GRIPPER_JOINT] == GRIPPER_OPEN


def test_the_standing_centre_of_mass_is_that_of_the_standing_pose():
    robot = RobotModel()
    q = robot.q_from_joints(standing_joint_positions())
    com = pin.centerOfMass(robot.model, robot.model.createData(), q)
    xy = standing_com_xy(robot)
    np.testing.assert_allclose(xy, com[:2])
    assert 0.0 < xy[0] < 0.1 and abs(xy[1]) < 0.02  # ahead of the base, on its midline
