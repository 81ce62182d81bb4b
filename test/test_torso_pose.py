"""The torso's pose with the feet planted (issue 18, item 1): one leg IK for any foot position,
round trips, and the feet stay put in the world when the torso shifts, tilts and turns."""

from __future__ import annotations

import numpy as np
import pytest

from quadruped_grasp import names
from quadruped_grasp.leg_kinematics import (
    LegIKError,
    TorsoPose,
    default_leg_geometry,
    feet_in_base,
    foot_in_hip,
    leg_joints_for_foot,
    leg_joints_for_height,
    legs_for_torso_pose,
    rotation_rpy,
    static_margin,
    support_margin,
)
from quadruped_grasp.robot_model import RobotModel
from quadruped_grasp.standing import standing_joint_positions


@pytest.fixture(scope="module")
def geom():
    return default_leg_geometry()


def test_foot_ik_round_trips_random_reachable_angles(geom):
    rng = np.random.default_rng(3)
    for _ in range(300):
        leg = names.LEGS[rng.integers(4)]
        haa = rng.uniform(-0.4, 0.4)
        kfe = rng.uniform(0.3, 2.4)  # knee bent forward, away from straight
        hfe = rng.uniform(-0.3, 1.3)
        try:
            got = leg_joints_for_foot(geom, leg, foot_in_hip(geom, leg, haa, hfe, kfe))
        except LegIKError:
            continue  # outside the joint limits
        assert np.allclose(got, (haa, hfe, kfe), atol=1e-9)


def test_foot_ik_agrees_with_the_squat_ik(geom):
    """The hip-height IK of eq. 24-25 is the foot IK with the foot below the hip."""
    for leg in names.LEGS:
        haa, hfe, kfe = leg_joints_for_height(geom, leg, 0.55, foot_x=0.02)
        foot = foot_in_hip(geom, leg, haa, hfe, kfe)
        assert np.allclose(leg_joints_for_foot(geom, leg, foot), (haa, hfe, kfe), atol=1e-9)
        assert foot[2] == pytest.approx(-(0.55 - geom.foot_radius))


def test_the_feet_stay_planted_for_random_torso_poses(geom):
    robot = RobotModel()
    stand = standing_joint_positions()
    feet0 = feet_in_base(geom, stand)
    rng = np.random.default_rng(5)
    done = 0
    for _ in range(200):
        pose = TorsoPose(*rng.uniform(-0.06, 0.06, 3), *rng.uniform(-0.15, 0.15, 3))
        try:
            joints = legs_for_torso_pose(geom, stand, pose)
        except LegIKError:
            continue
        done += 1
        rotation, shift = pose.transform()
        q = robot.q_from_joints({**stand, **joints})
        for leg in names.LEGS:  # pinocchio's FK, independent of the leg IK
            foot = robot.relative_pose(q, names.BASE_FRAME, f"{leg}_foot").translation
            world = rotation @ foot + shift  # back in the old base_link
            assert np.allclose(world, feet0[leg], atol=1e-9), leg
    assert done > 150


def test_a_pose_beyond_reach_names_the_leg(geom):
    with pytest.raises(LegIKError, match="leg"):
        legs_for_torso_pose(geom, standing_joint_positions(), TorsoPose(z=0.5))


def test_support_margin_is_signed_distance_to_the_polygon():
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    assert support_margin(square, [0.0, 0.0]) == pytest.approx(1.0)
    assert support_margin(square, [0.7, 0.0]) == pytest.approx(0.3)
    assert support_margin(square, [1.5, 0.0]) == pytest.approx(-0.5)


def test_rotation_rpy_is_rep103():
    r = rotation_rpy(0.1, -0.2, 0.3)
    rx = np.array([[1, 0, 0], [0, np.cos(0.1), -np.sin(0.1)], [0, np.sin(0.1), np.cos(0.1)]])
    ry = np.array([[np.cos(-0.2), 0, np.sin(-0.2)], [0, 1, 0], [-np.sin(-0.2), 0, np.cos(-0.2)]])
    rz = np.array([[np.cos(0.3), -np.sin(0.3), 0], [np.sin(0.3), np.cos(0.3), 0], [0, 0, 1]])
    assert np.allclose(r, rz @ ry @ rx)  # fixed X, then Y, then Z


def test_static_margin_shrinks_as_the_torso_leans_out(geom):
    robot = RobotModel()
    stand = standing_joint_positions()
    level = static_margin(robot, geom, stand)
    # standing: the centre of mass on the midline, the feet 0.3 m to each side (the lateral
    # edges bind; the front and rear ones are ~0.5 m away)
    assert level == pytest.approx(0.30, abs=0.01)
    sideways = static_margin(robot, geom, stand, TorsoPose(y=0.08))
    # the legs move less than the torso: an 8 cm shift moves the COM by 6-8 cm
    assert 0.06 < level - sideways < 0.08
    assert static_margin(robot, geom, stand, TorsoPose(x=0.08)) <= level + 1e-9


def test_leg_odometry_recovers_a_torso_shift_from_the_legs_and_the_imu(geom):
    """The torso moves over planted feet (legs_for_torso_pose); the odometry, from the joints
    and the IMU orientation only, recovers the motion."""
    from quadruped_grasp.frames import quaternion_xyzw_from_matrix
    from quadruped_grasp.leg_odometry import LegOdometry

    stand = standing_joint_positions()
    odom = LegOdometry(geom)
    odom.update(0.0, stand, [0.0, 0.0, 0.0, 1.0])
    target = TorsoPose(x=0.05, y=-0.03, z=-0.02, yaw=0.1)
    for k in range(1, 11):  # ten steps to it
        f = k / 10
        pose = TorsoPose(target.x * f, target.y * f, target.z * f, yaw=target.yaw * f)
        joints = {**stand, **legs_for_torso_pose(geom, stand, pose)}
        rotation, _ = pose.transform()
        s = odom.update(0.01 * k, joints, quaternion_xyzw_from_matrix(rotation))
    assert np.allclose(s.position, [0.05, -0.03, -0.02], atol=1e-9)
    assert s.yaw == pytest.approx(0.1)
    assert s.path_length == pytest.approx(np.hypot(0.05, 0.03), rel=1e-6)
