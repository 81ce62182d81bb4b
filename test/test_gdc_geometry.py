"""GDC camera geometry: eq. 11 back-projection, eq. 12 FK transform, eq. 13 roll/yaw, in MuJoCo."""

from __future__ import annotations

import math

import numpy as np
import pytest

from des_lgcnn_grasp.runtime.wrist_roll import roll_for_jaw, roll_from_image_angle
from grasp_eval.ground_truth import GroundTruthGrasp, pose_se3
from quadruped_grasp import names
from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.frames import WRIST_CAMERA_R_OPTICAL, WRIST_CAMERA_T_OPTICAL
from quadruped_grasp.grasp_pose import GraspPose
from quadruped_grasp.robot_model import RobotModel
from sim_bridge.scenarios import make_scenario
from sim_bridge.simulation import SimConfig, Simulation


def test_backprojection_inverts_the_pinhole_projection():
    k = PinholeIntrinsics(500.0, 510.0, 319.5, 239.5, 640, 480)
    p = np.array([[0.1, -0.05, 0.8], [-0.3, 0.2, 1.5]])
    u = k.fx * p[:, 0] / p[:, 2] + k.cx
    v = k.fy * p[:, 1] / p[:, 2] + k.cy
    np.testing.assert_allclose(k.backproject(u, v, p[:, 2]), p, atol=1e-12)


@pytest.mark.parametrize("k", [[0.0] * 9, [500, 0, 320, 0, float("nan"), 240, 0, 0, 1], [1.0] * 8])
def test_bad_intrinsics_are_rejected(k):
    with pytest.raises(ValueError):
        PinholeIntrinsics.from_k(k, 640, 480)


def test_roll_for_jaw_matches_the_grasp_pose_convention():
    rng = np.random.default_rng(0)
    for _ in range(50):
        yaw, roll = rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi / 2, math.pi / 2)
        pose = GraspPose(0.7, 0.0, -0.3, roll, yaw, -math.pi / 2)
        jaw = pose.rotation()[:, 1]  # ee +Y: the closing direction
        assert roll_for_jaw(jaw, yaw, -math.pi / 2) == pytest.approx(roll, abs=1e-9)
        # the opposite jaw direction is the same grasp
        assert roll_for_jaw(-jaw, yaw, -math.pi / 2) == pytest.approx(roll, abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_pixel_and_depth_map_to_the_true_point_in_arm_base_link(seed):
    """Eq. 11 + eq. 12 on a rendered frame: the bag's top face lands where the sim has it."""
    sim = Simulation(SimConfig(camera_width=320, camera_height=240))
    sim.reset(make_scenario("static", seed).layout)
    frame = sim.render_camera()
    cam_pos, cam_rot = sim.camera_pose()
    target, quat = sim.target_pose()
    bag_rot = sim.data.xmat[sim.model.body("target_bag").id].reshape(3, 3)
    world_point = target + bag_rot @ np.array([0.03, 0.04, 0.06])  # on the top face
    p_opt_true = (cam_rot @ WRIST_CAMERA_R_OPTICAL).T @ (world_point - cam_pos)
    u = frame.fx * p_opt_true[0] / p_opt_true[2] + frame.cx
    v = frame.fy * p_opt_true[1] / p_opt_true[2] + frame.cy
    z = float(frame.depth_m[int(round(v)), int(round(u))])
    k = PinholeIntrinsics(frame.fx, frame.fy, frame.cx, frame.cy, 320, 240)
    p_opt = k.backproject(u, v, z)  # eq. 11

    robot = RobotModel()
    js = sim.joint_state()
    q = robot.q_from_joints(dict(zip(js.names, js.position, strict=True)))
    arm_T_opt = robot.relative_pose(q, names.ARM_BASE_FRAME, names.WRIST_CAMERA_FRAME) * (
        WRIST_CAMERA_T_OPTICAL
    )
    p_arm = arm_T_opt.act(p_opt)  # eq. 12
    gt = GroundTruthGrasp(robot)
    base = pose_se3(*sim.base_pose())
    truth = gt.arm_T_target(base, pose_se3(target, quat)).act(np.array([0.03, 0.04, 0.06]))
    assert np.linalg.norm(p_arm - truth) < 0.01
    sim.close()


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
def test_the_image_angle_of_the_bags_short_side_gives_the_true_wrist_roll(seed):
    """theta_g -> theta_gr through perspective: project the bag's short axis, convert back."""
    sim = Simulation(SimConfig(camera_width=320, camera_height=240))
    sim.reset(make_scenario("static" if seed % 2 else "dbs", seed).layout)
    frame = sim.render_camera()
    cam_pos, cam_rot = sim.camera_pose()
    target, quat = sim.target_pose()
    bag_rot = sim.data.xmat[sim.model.body("target_bag").id].reshape(3, 3)
    centre = target + bag_rot @ np.array([0.0, 0.03, 0.06])
    across = centre + bag_rot @ np.array([0.0, 0.05, 0.0])  # along the short side (jaw axis)
    w_R_opt = cam_rot @ WRIST_CAMERA_R_OPTICAL

    def pixel(p):
        q = w_R_opt.T @ (p - cam_pos)
        return frame.fx * q[0] / q[2] + frame.cx, frame.fy * q[1] / q[2] + frame.cy, q[2]

    (u, v, z), (u2, v2, _) = pixel(centre), pixel(across)
    theta = math.atan2(v2 - v, u2 - u)
    k = PinholeIntrinsics(frame.fx, frame.fy, frame.cx, frame.cy, 320, 240)
    robot = RobotModel()
    js = sim.joint_state()
    q = robot.q_from_joints(dict(zip(js.names, js.position, strict=True)))
    arm_T_opt = robot.relative_pose(q, names.ARM_BASE_FRAME, names.WRIST_CAMERA_FRAME) * (
        WRIST_CAMERA_T_OPTICAL
    )
    p_arm = arm_T_opt.act(k.backproject(u, v, z))
    yaw = math.atan2(p_arm[1], p_arm[0])
    roll = roll_from_image_angle(u, v, theta, z, k, arm_T_opt, yaw, -math.pi / 2)
    arm_T_bag = GroundTruthGrasp(robot).arm_T_target(
        pose_se3(*sim.base_pose()), pose_se3(target, quat)
    )
    jaw = GraspPose(*p_arm, roll, yaw, -math.pi / 2).rotation()[:, 1]
    bag_y = arm_T_bag.rotation[:, 1]
    err = math.acos(min(1.0, abs(float(jaw @ bag_y))))  # jaw axis vs the short side, mod pi
    assert abs(math.degrees(err)) < 1.0
    sim.close()
