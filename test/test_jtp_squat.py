"""Leg IK (eq. 24-25), the dexterous workspace and the squat planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jtp_planner.kinematics import ArmKinematics
from jtp_planner.squat import (
    DexterousWorkspace,
    SquatConfig,
    check_workspace,
    plan_squat,
    required_drop,
)
from quadruped_grasp import names
from quadruped_grasp.leg_kinematics import (
    LegGeometry,
    LegIKError,
    current_hip_height,
    hip_height_from_joints,
    leg_joints_for_height,
    legs_for_hip_height,
)
from quadruped_grasp.robot_model import NOMINAL_TORSO_HEIGHT, RobotModel
from quadruped_grasp.standing import standing_joint_positions


def leg_joints_for_hip_height(height: float, legs: LegGeometry):
    """The closed form for the foot straight below and equal links: the knee bends by 2a where
    cos a = h / (l1 + l2)."""
    assert legs.l1 == pytest.approx(legs.l2)
    a = math.acos((height - legs.foot_radius) / (legs.l1 + legs.l2))
    return a, 2.0 * a


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel()


@pytest.fixture(scope="module")
def legs(robot) -> LegGeometry:
    return LegGeometry.from_robot_model(robot)


def standing_legs(height=NOMINAL_TORSO_HEIGHT):
    return {j: v for j, v in standing_joint_positions(height).items() if j in names.LEG_JOINTS}


@pytest.mark.parametrize("height", [0.40, 0.50, 0.62])
def test_leg_ik_agrees_with_the_robot_model(legs, height):
    haa, hfe, kfe = leg_joints_for_height(legs, "lf", height)
    assert haa == 0.0
    assert (hfe, kfe) == pytest.approx(leg_joints_for_hip_height(height, legs), abs=1e-12)


@pytest.mark.parametrize(
    ("height", "foot_x", "haa"), [(0.45, 0.0, 0.0), (0.55, 0.08, 0.0), (0.5, -0.05, 0.15)]
)
def test_leg_ik_reaches_the_commanded_hip_height_in_pinocchio(robot, legs, height, foot_x, haa):
    joints = {}
    for leg in names.LEGS:
        j = leg_joints_for_height(legs, leg, height, foot_x, haa)
        joints.update(dict(zip((f"{leg}_haa", f"{leg}_hfe", f"{leg}_kfe"), j, strict=True)))
        assert hip_height_from_joints(legs, leg, *j) == pytest.approx(height, abs=1e-12)
    q = robot.q_from_joints(joints)
    for leg in names.LEGS:
        foot = robot.relative_pose(q, names.BASE_FRAME, f"{leg}_foot").translation
        hip = robot.relative_pose(q, names.BASE_FRAME, f"{leg}_hip").translation
        assert -foot[2] + legs.foot_radius == pytest.approx(height, abs=1e-9)  # ground contact
        if haa == 0.0:
            assert foot[0] - hip[0] == pytest.approx(foot_x, abs=1e-9)


def test_leg_ik_refuses_out_of_range_heights(legs):
    with pytest.raises(LegIKError, match="reach"):
        leg_joints_for_height(legs, "lf", 0.9)
    with pytest.raises(LegIKError):
        leg_joints_for_height(legs, "lf", 0.1)  # the knee would pass its 2.6 rad limit
    with pytest.raises(LegIKError):
        leg_joints_for_height(legs, "lf", float("nan"))


def test_dexterous_workspace_is_consistent_with_its_definition():
    kin = ArmKinematics()
    ws = DexterousWorkspace()
    assert len(check_workspace(kin, ws, step=0.02)) == 0
    # and it is not trivially so: just outside the far edge the definition fails
    wider = DexterousWorkspace(r_max=1.05, z_min=-0.7)
    assert len(check_workspace(kin, wider, step=0.04)) > 0


def test_ground_target_needs_a_squat_and_a_box_target_does_not():
    cfg = SquatConfig()
    ground_bag = 0.06 - (NOMINAL_TORSO_HEIGHT + 0.1)  # bag centre on the ground, in {O_0}
    box_bag = 0.372 - (NOMINAL_TORSO_HEIGHT + 0.1)
    assert required_drop(box_bag, cfg) == 0.0
    assert required_drop(ground_bag, cfg) == pytest.approx(
        cfg.workspace.z_min + cfg.margin - ground_bag
    )


def test_squat_plan_reaches_z_ref_with_v_h_equal_h_over_t(legs):
    cfg = SquatConfig()
    target_z = -0.66
    plan = plan_squat(target_z, standing_legs(), legs, cfg, duration=4.0)
    drop = cfg.workspace.z_min + cfg.margin - target_z
    assert plan.delta_z == pytest.approx(drop)
    assert plan.hip_height_now == pytest.approx(NOMINAL_TORSO_HEIGHT, abs=1e-9)
    assert plan.hip_height_ref == pytest.approx(NOMINAL_TORSO_HEIGHT - drop)  # Z_ref
    assert current_hip_height(legs, plan.leg_goal) == pytest.approx(plan.hip_height_ref)
    assert plan.hip_speed == pytest.approx(drop / 4.0)  # v_h = h / t
    assert target_z + plan.delta_z >= cfg.workspace.z_min  # now inside the workspace


def test_squat_refuses_below_the_lowest_hip_height(legs):
    with pytest.raises(LegIKError, match="lowest"):
        plan_squat(-1.2, standing_legs(), legs, SquatConfig())


def test_squat_keeps_the_feet_in_place(legs):
    start = standing_legs()
    goal = legs_for_hip_height(legs, start, 0.5)
    for leg in names.LEGS:
        before = legs.foot_x(start[f"{leg}_hfe"], start[f"{leg}_kfe"])
        after = legs.foot_x(goal[f"{leg}_hfe"], goal[f"{leg}_kfe"])
        assert after == pytest.approx(before, abs=1e-12)
    assert math.isclose(current_hip_height(legs, goal), 0.5)
    assert np.isfinite(list(goal.values())).all()
