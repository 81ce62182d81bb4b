"""Arm kinematics: closed forms (eq. 19-21 + camera offset) against pinocchio, IK (eq. 13-14)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jtp_planner.kinematics import ArmKinematics, GraspPose, IKStatus
from quadruped_grasp import names


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics()


def random_thetas(kin: ArmKinematics, n: int, seed: int = 0) -> np.ndarray:
    g = kin.geometry
    return np.random.default_rng(seed).uniform(g.lower, g.upper, size=(n, 5))


def test_geometry_read_from_the_description(kin):
    g = kin.geometry
    assert (g.d1, g.a2, g.a3, g.d5) == pytest.approx((0.25, 0.55, 0.50, 0.30))
    assert g.camera_offset == pytest.approx([0.0, 0.0, 0.15])
    toe_in = np.deg2rad(35.0)  # camera -Z = ee +X turned 35 deg towards the tool axis
    assert g.camera_view_dir == pytest.approx([np.cos(toe_in), 0.0, -np.sin(toe_in)], abs=1e-5)


def test_eq19_21_tool_point_against_pinocchio(kin):
    g = kin.geometry
    for theta in random_thetas(kin, 50):
        t1, t2, t3, t4 = theta[:4]
        # Eq. 19-21 written out as in the paper (tool-axis point).
        reach = g.a2 * math.cos(t2) + g.a3 * math.cos(t2 + t3) + g.d5 * math.cos(t2 + t3 + t4)
        x = math.cos(t1) * reach
        y = math.sin(t1) * reach
        z = g.a2 * math.sin(t2) + g.d1 + g.a3 * math.sin(t2 + t3) + g.d5 * math.sin(t2 + t3 + t4)
        ee = kin.frame_pose(theta, names.EE_FRAME)
        assert ee.translation == pytest.approx([x, y, z], abs=1e-12)
        assert kin.tool_point(theta) == pytest.approx([x, y, z], abs=1e-12)
        assert kin.tool_rotation(theta) == pytest.approx(ee.rotation, abs=1e-12)


def test_camera_position_is_eq19_21_plus_offset_against_pinocchio(kin):
    thetas = random_thetas(kin, 50, seed=1)
    cams = kin.camera_position(thetas)  # vectorised
    for theta, cam in zip(thetas, cams, strict=True):
        ref = kin.frame_pose(theta, names.WRIST_CAMERA_FRAME)
        assert cam == pytest.approx(ref.translation, abs=1e-12)
        offset = kin.tool_rotation(theta) @ np.array([0.0, 0.0, 0.15])
        assert cam - kin.tool_point(theta) == pytest.approx(offset, abs=1e-12)
        assert kin.view_axis(theta) == pytest.approx(-ref.rotation[:, 2], abs=1e-12)


def test_jacobian_matches_finite_differences(kin):
    eps = 1e-6
    for theta in random_thetas(kin, 5, seed=2):
        jac = kin.frame_jacobian(theta)
        num = np.column_stack(
            [
                (kin.tool_point(theta + eps * e) - kin.tool_point(theta - eps * e)) / (2 * eps)
                for e in np.eye(5)
            ]
        )
        assert jac[:3] == pytest.approx(num, abs=1e-6)


def test_ik_round_trip_on_random_reachable_targets(kin):
    rng = np.random.default_rng(3)
    for theta in random_thetas(kin, 300, seed=3):
        grasp = GraspPose.from_position_rotation(kin.tool_point(theta), kin.tool_rotation(theta))
        seed = np.clip(theta + rng.normal(0, 0.3, 5), kin.geometry.lower, kin.geometry.upper)
        res = kin.solve_ik(grasp, seed=seed)
        assert res.ok, res.reason
        assert kin.within_limits(res.theta)
        pos_err, ori_err = kin.pose_error(res.theta, grasp)
        assert pos_err < 1e-9 and ori_err < 1e-6
        fk = kin.frame_pose(res.theta)  # FK(IK(p)) by pinocchio
        assert fk.translation == pytest.approx(grasp.position, abs=1e-9)


def test_top_down_grasp_uses_eq13_yaw(kin):
    grasp = GraspPose.top_down(0.7, -0.25, -0.35, roll=0.4)
    res = kin.solve_ik(grasp)
    assert res.ok and res.method == "analytic"
    assert res.theta[0] == pytest.approx(math.atan2(-0.25, 0.7))
    approach = kin.tool_rotation(res.theta)[:, 0]
    assert approach == pytest.approx([0.0, 0.0, -1.0], abs=1e-12)  # top down
    # the toed-in camera looks 35 deg off the (vertical) approach axis
    assert math.degrees(math.acos(-kin.view_axis(res.theta)[2])) == pytest.approx(35.0, abs=1e-3)


def test_vertical_grasp_with_any_yaw_moves_the_difference_into_the_roll(kin):
    a = GraspPose(0.6, 0.2, -0.3, roll=0.3, yaw=1.0, pitch=-math.pi / 2)
    res = kin.solve_ik(a)
    assert res.ok
    assert kin.tool_rotation(res.theta) == pytest.approx(a.rotation(), abs=1e-9)


def test_dls_round_trip_from_nearby_seeds(kin):
    rng = np.random.default_rng(4)
    ok = 0
    thetas = random_thetas(kin, 40, seed=4)
    for theta in thetas:
        grasp = GraspPose.from_position_rotation(kin.tool_point(theta), kin.tool_rotation(theta))
        res = kin.solve_ik_dls(grasp, seed=theta + rng.normal(0, 0.1, 5))
        if res.ok:
            ok += 1
            assert np.linalg.norm(kin.tool_point(res.theta) - grasp.position) < 1e-4
    assert ok >= 36  # DLS is the fallback: local, but reliable near the answer


@pytest.mark.parametrize(
    ("grasp", "status"),
    [
        (GraspPose.top_down(2.5, 0.0, -0.3), IKStatus.OUT_OF_REACH),
        (GraspPose(float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0), IKStatus.NON_FINITE),
        (GraspPose(0.1, 0.0, 0.25, 0.0, 0.0, 0.0), IKStatus.JOINT_LIMITS),  # elbow folds > 2.7
        (GraspPose(0.8, 0.1, -0.3, 0.0, 0.5, -0.3), IKStatus.ORIENTATION_UNREACHABLE),
    ],
)
def test_unreachable_grasps_give_a_reason(kin, grasp, status):
    res = kin.solve_ik(grasp)
    assert res.status is status
    assert not res.ok and res.reason


def test_grasp_pose_rejects_bad_orientations():
    with pytest.raises(ValueError):
        GraspPose.from_position_quaternion([0.5, 0, 0], [0, 0, 0, 0])
    with pytest.raises(ValueError):
        GraspPose.from_position_quaternion([0.5, 0, 0], [0, float("inf"), 0, 1])
    with pytest.raises(ValueError):
        GraspPose.from_position_rotation([0.5, 0, 0], np.diag([1.0, 1.0, -1.0]))
    g = GraspPose.from_position_quaternion([0.5, 0.1, 0.0], [0.0, 0.0, 0.0, 2.0])  # normalised
    assert g.rotation() == pytest.approx(np.eye(3), abs=1e-12)
