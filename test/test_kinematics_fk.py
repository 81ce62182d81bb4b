"""Pinocchio FK agrees with MuJoCo, and the camera frames mean what the docs say.

Both read models/robot/sdu150_arm.xml; MuJoCo loads it through world.xml. Any disagreement
(a parser difference, a frame that means something else) would put grasps in the wrong place,
so the comparison runs over random configurations within the joint limits and random
floating-base poses. The last test projects a point with the optical-frame pinhole model and
checks that MuJoCo renders it on that pixel.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from quadruped_grasp import names
from quadruped_grasp.frames import (
    BODY_R_OPTICAL,
    WRIST_CAMERA_R_CAMERA_LINK,
    WRIST_CAMERA_R_OPTICAL,
    WRIST_CAMERA_T_OPTICAL,
    optical_from_wrist_camera,
)
from quadruped_grasp.leg_kinematics import rotation_rpy
from quadruped_grasp.robot_model import ARM_HOME, GRIPPER_MIMIC_JOINT, RobotModel, world_mjcf_path
from quadruped_grasp.standing import standing_joint_positions

N_CONFIGURATIONS = 60
POSITION_TOL_M = 1e-3
ROTATION_TOL_RAD = 1e-3
CAMERA = names.WRIST_CAMERA_FRAME  # the MJCF camera and its site share the name


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel()


@pytest.fixture(scope="module")
def mj() -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_path(str(world_mjcf_path()))
    return model, mujoco.MjData(model)


def random_quaternion_xyzw(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def random_configuration(rng, model: mujoco.MjModel):
    """Joint positions within MuJoCo's limits (by name) and a random floating-base pose."""
    joints = {}
    for name in names.ALL_JOINTS:
        lo, hi = model.joint(name).range
        assert hi > lo, f"{name} has no range in the MJCF"
        joints[name] = float(rng.uniform(lo, hi))
    base_position = rng.uniform([-3.0, -3.0, 0.2], [3.0, 3.0, 1.5])
    return joints, base_position, random_quaternion_xyzw(rng)


def set_mujoco(model, data, joints, base_position, base_xyzw) -> None:
    data.qpos[:] = model.qpos0
    root = model.joint("root").qposadr[0]
    data.qpos[root : root + 3] = base_position
    x, y, z, w = base_xyzw
    data.qpos[root + 3 : root + 7] = (w, x, y, z)  # MuJoCo stores quaternions w first
    for name, value in joints.items():
        data.qpos[model.joint(name).qposadr[0]] = value
    data.qpos[model.joint(GRIPPER_MIMIC_JOINT).qposadr[0]] = joints[names.GRIPPER_JOINT]
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)


def rotation_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(pin.log3(a.T @ b)))


def mujoco_pose(model, data, kind: str, name: str) -> pin.SE3:
    if kind == "site":
        return pin.SE3(data.site(name).xmat.reshape(3, 3).copy(), data.site(name).xpos.copy())
    if kind == "body":
        return pin.SE3(data.body(name).xmat.reshape(3, 3).copy(), data.body(name).xpos.copy())
    if kind == "camera":
        return pin.SE3(data.cam(name).xmat.reshape(3, 3).copy(), data.cam(name).xpos.copy())
    raise AssertionError(kind)


def robot_bodies(model: mujoco.MjModel) -> list[str]:
    """MuJoCo bodies below base_link (the robot; not the target or the props)."""
    base = model.body("base_link").id
    bodies = []
    for i in range(model.nbody):
        j = i
        while j not in (0, base):
            j = model.body_parentid[j]
        if j == base:
            bodies.append(model.body(i).name)
    return bodies


def test_fk_of_ee_camera_feet_and_every_body_matches_mujoco(robot, mj):
    model, data = mj
    rng = np.random.default_rng(2024)
    frames = [("site", names.EE_FRAME), ("site", names.WRIST_CAMERA_FRAME)]
    frames += [("site", foot) for foot in names.FOOT_FRAMES]
    frames += [("body", body) for body in robot_bodies(model)]
    assert ("body", names.ARM_BASE_FRAME) in frames and len(frames) > 20
    worst_position, worst_rotation = 0.0, 0.0
    for _ in range(N_CONFIGURATIONS):
        joints, base_position, base_xyzw = random_configuration(rng, model)
        set_mujoco(model, data, joints, base_position, base_xyzw)
        q = robot.q_from_joints(joints, base_position, base_xyzw)
        for kind, name in frames:
            expected = mujoco_pose(model, data, kind, name)
            actual = robot.frame_pose(q, name)
            position_error = float(np.linalg.norm(actual.translation - expected.translation))
            angle_error = rotation_error(actual.rotation, expected.rotation)
            assert position_error < POSITION_TOL_M, (name, joints, position_error)
            assert angle_error < ROTATION_TOL_RAD, (name, joints, angle_error)
            worst_position = max(worst_position, position_error)
            worst_rotation = max(worst_rotation, angle_error)
    # Same file, same maths: the agreement is numerical, far inside the tolerance.
    assert worst_position < 1e-6 and worst_rotation < 1e-6


def test_pose_relative_to_the_arm_base_does_not_depend_on_the_base_pose(robot, mj):
    model, data = mj
    rng = np.random.default_rng(5)
    joints, _, _ = random_configuration(rng, model)
    poses = []
    for _ in range(3):
        _, base_position, base_xyzw = random_configuration(rng, model)
        q = robot.q_from_joints(joints, base_position, base_xyzw)
        poses.append(robot.relative_pose(q, names.ARM_BASE_FRAME, names.WRIST_CAMERA_FRAME))
        set_mujoco(model, data, joints, base_position, base_xyzw)
        arm_base = mujoco_pose(model, data, "body", names.ARM_BASE_FRAME)
        camera = mujoco_pose(model, data, "site", names.WRIST_CAMERA_FRAME)
        assert poses[-1].isApprox(arm_base.actInv(camera), 1e-9)
    assert poses[0].isApprox(poses[1], 1e-9) and poses[0].isApprox(poses[2], 1e-9)


def test_mujoco_wrist_camera_is_pinocchio_wrist_camera_site(robot, mj):
    model, data = mj
    rng = np.random.default_rng(11)
    for _ in range(20):
        joints, base_position, base_xyzw = random_configuration(rng, model)
        set_mujoco(model, data, joints, base_position, base_xyzw)
        camera = mujoco_pose(model, data, "camera", CAMERA)
        link = robot.frame_pose(
            robot.q_from_joints(joints, base_position, base_xyzw), names.WRIST_CAMERA_FRAME
        )
        assert np.linalg.norm(camera.translation - link.translation) < POSITION_TOL_M
        assert rotation_error(camera.rotation, link.rotation) < ROTATION_TOL_RAD


def test_camera_looks_along_ee_x_toed_in_from_15_cm_off_the_axis(robot):
    """The mounting the docs describe: offset 0.15 m along ee +Z; the axis (wrist_camera -Z) is
    ee +X turned 35 deg towards the tool axis, which it crosses 0.15 / tan 35 = 0.21 m ahead."""
    q = robot.q_from_joints(standing_joint_positions())
    ee_t_camera = robot.relative_pose(q, names.EE_FRAME, names.WRIST_CAMERA_FRAME)
    np.testing.assert_allclose(ee_t_camera.translation, [0.0, 0.0, 0.15], atol=1e-9)
    a = np.deg2rad(35.0)
    axis = [np.cos(a), 0.0, -np.sin(a)]
    np.testing.assert_allclose(ee_t_camera.rotation @ [0, 0, -1], axis, atol=1e-5)
    np.testing.assert_allclose(ee_t_camera.rotation @ [1, 0, 0], [0, -1, 0], atol=1e-9)
    ee_t_optical = ee_t_camera * WRIST_CAMERA_T_OPTICAL
    np.testing.assert_allclose(ee_t_optical.rotation @ [0, 0, 1], axis, atol=1e-5)
    crossing = 0.15 / np.tan(a)  # where the line of sight meets the tool axis
    np.testing.assert_allclose(
        ee_t_camera.translation + crossing / np.cos(a) * np.asarray(axis),
        [crossing, 0, 0],
        atol=1e-4,
    )


def test_optical_frame_rotation_conventions():
    r = WRIST_CAMERA_R_OPTICAL
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    # Points given in wrist_camera, read in the optical frame (p_optical = R^T p_wrist_camera).
    ahead, right, up = np.array([0, 0, -2.0]), np.array([0.5, 0, 0]), np.array([0, 0.3, 0])
    np.testing.assert_allclose(r.T @ ahead, [0, 0, 2.0])  # straight ahead: optical +Z
    np.testing.assert_allclose(r.T @ right, [0.5, 0, 0])  # right is +X in both
    np.testing.assert_allclose(r.T @ up, [0, -0.3, 0])  # up in wrist_camera: optical -Y
    # optical_from_wrist_camera composes on the right (a child frame of wrist_camera).
    rng = np.random.default_rng(3)
    pose = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
    optical = optical_from_wrist_camera(pose)
    np.testing.assert_allclose(optical.translation, pose.translation)
    np.testing.assert_allclose(optical.rotation, pose.rotation @ r)
    point_optical = np.array([0.1, -0.2, 1.5])
    np.testing.assert_allclose(optical.act(point_optical), pose.act(r @ point_optical))


def test_camera_link_is_rep103_and_composes_exactly_to_the_optical_frame():
    """realsense-ros's frames: camera_link looks along +X (wrist_camera's -Z), left = +Y, up =
    +Z; camera_link -> optical is REP-103's (+Z = forward, +X = -Y, +Y = -Z); the two compose
    to wrist_camera -> optical bit for bit (signed permutations)."""
    link = WRIST_CAMERA_R_CAMERA_LINK
    np.testing.assert_array_equal(link[:, 0], [0, 0, -1])  # forward: the line of sight
    np.testing.assert_array_equal(link[:, 2], [0, 1, 0])  # up: wrist_camera's up
    assert np.linalg.det(link) == pytest.approx(1.0)
    body = BODY_R_OPTICAL
    np.testing.assert_array_equal(body[:, 2], [1, 0, 0])  # optical forward = body forward
    np.testing.assert_array_equal(body[:, 0], [0, -1, 0])  # right = -left
    np.testing.assert_array_equal(body[:, 1], [0, 0, -1])  # down = -up
    np.testing.assert_allclose(body, rotation_rpy(-np.pi / 2, 0.0, -np.pi / 2), atol=1e-15)
    np.testing.assert_array_equal(link @ body, WRIST_CAMERA_R_OPTICAL)


@pytest.fixture(scope="module")
def marker_world():
    """The world with a small red mocap sphere to render and find in the image."""
    spec = mujoco.MjSpec.from_file(str(world_mjcf_path()))
    body = spec.worldbody.add_body(name="fk_marker", mocap=True, pos=[0.0, 0.0, -5.0])
    body.add_geom(
        name="fk_marker",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[0.025, 0.0, 0.0],
        rgba=[1.0, 0.0, 0.0, 1.0],
        contype=0,
        conaffinity=0,
    )
    model = spec.compile()
    return model, mujoco.MjData(model)


def test_pinhole_projection_in_the_optical_frame_lands_where_mujoco_renders(robot, marker_world):
    """u = fx X/Z + cx, v = fy Y/Z + cy with fy = (H/2)/tan(fovy/2), pixel centres at integers."""
    model, data = marker_world
    height, width = 240, 320
    joints = standing_joint_positions()
    base_position, base_xyzw = np.array([0.3, -0.2, 2.0]), np.array([0.0, 0.0, 0.2, 0.98])
    base_xyzw = base_xyzw / np.linalg.norm(base_xyzw)  # lifted and turned: ground stays far
    set_mujoco(model, data, joints, base_position, base_xyzw)
    q = robot.q_from_joints(joints, base_position, base_xyzw)
    world_t_optical = optical_from_wrist_camera(robot.frame_pose(q, names.WRIST_CAMERA_FRAME))
    fovy = np.deg2rad(model.cam_fovy[model.camera(CAMERA).id])
    f = (height / 2.0) / np.tan(fovy / 2.0)
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    marker_geom = model.geom("fk_marker").id
    mocap = model.body("fk_marker").mocapid[0]
    renderer = mujoco.Renderer(model, height, width)
    renderer.enable_segmentation_rendering()
    try:
        for point in ([0.0, 0.0, 1.0], [0.25, 0.12, 1.0], [-0.3, -0.15, 1.3], [0.1, 0.3, 0.9]):
            x, y, z = point
            data.mocap_pos[mocap] = world_t_optical.act(np.array(point))
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            renderer.update_scene(data, camera=CAMERA)
            segmentation = renderer.render()
            mask = (segmentation[..., 0] == marker_geom) & (
                segmentation[..., 1] == mujoco.mjtObj.mjOBJ_GEOM
            )
            assert mask.sum() > 30, f"marker at optical {point} not visible ({mask.sum()} px)"
            rows, cols = np.nonzero(mask)
            u, v = cols.mean(), rows.mean()
            assert u == pytest.approx(f * x / z + cx, abs=0.5), point
            assert v == pytest.approx(f * y / z + cy, abs=0.5), point
            # Image +v (down) is optical +Y; image +u (right) is optical +X.
            assert np.sign(v - cy) == np.sign(y) or y == 0
            assert np.sign(u - cx) == np.sign(x) or x == 0
    finally:
        renderer.close()


def test_home_arm_pose_keeps_the_camera_looking_down_at_the_workspace(robot):
    """ARM_HOME is the pose the docs call 'camera looks forward and down'."""
    q = robot.q_from_joints({**standing_joint_positions(), **ARM_HOME})
    camera = robot.relative_pose(q, names.BASE_FRAME, names.WRIST_CAMERA_FRAME)
    axis = camera.rotation @ np.array([0.0, 0.0, -1.0])
    assert axis[0] > 0.2 and axis[2] < -0.2, axis
