"""The URDF (models/robot/sdu150.urdf) is the MJCF's: a fresh export equals the shipped file,
and its forward kinematics match MuJoCo's for every link, site and random joint position."""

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
)
from quadruped_grasp.robot_model import robot_mjcf_path
from sim_bridge.urdf_export import DEFAULT_URDF, MIMIC, mjcf_to_urdf


def test_the_shipped_urdf_is_a_fresh_export():
    assert DEFAULT_URDF.read_text() == mjcf_to_urdf(), (
        "regenerate: python -m sim_bridge.urdf_export -o models/robot/sdu150.urdf"
    )


@pytest.fixture(scope="module")
def both():
    mj = mujoco.MjModel.from_xml_path(str(robot_mjcf_path()))
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF))
    return mj, model


def _mj_pose(m, d, obj, name):
    if obj == "body":
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        return pin.SE3(d.xmat[i].reshape(3, 3).copy(), d.xpos[i].copy())
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
    return pin.SE3(d.site_xmat[i].reshape(3, 3).copy(), d.site_xpos[i].copy())


def test_forward_kinematics_match_mujoco(both):
    mj, model = both
    data, d = model.createData(), mujoco.MjData(mj)
    rng = np.random.default_rng(7)
    bodies = [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(2, mj.nbody)]
    sites = [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_SITE, s) for s in range(mj.nsite)]
    assert {names.EE_FRAME, names.WRIST_CAMERA_FRAME, *names.FOOT_FRAMES} <= set(sites)
    for _ in range(20):
        mujoco.mj_resetData(mj, d)
        d.qpos[:3] = rng.uniform(-1, 1, 3)  # a free base anywhere, any orientation
        quat = rng.normal(size=4)
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        q = pin.neutral(model)
        for jid in range(1, model.njoints):
            iq = model.idx_qs[jid]
            q[iq] = rng.uniform(model.lowerPositionLimit[iq], model.upperPositionLimit[iq])
        for jid in range(1, model.njoints):  # the mimic finger follows gripper_joint
            if model.names[jid] in MIMIC:
                q[model.idx_qs[jid]] = q[model.idx_qs[model.getJointId(MIMIC[model.names[jid]])]]
        for jid in range(1, model.njoints):
            j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, model.names[jid])
            d.qpos[mj.jnt_qposadr[j]] = q[model.idx_qs[jid]]
        mujoco.mj_kinematics(mj, d)
        pin.framesForwardKinematics(model, data, q)
        base = _mj_pose(mj, d, "body", names.BASE_FRAME)
        for obj, frames in (("body", bodies), ("site", sites)):
            for name in frames:
                expected = base.actInv(_mj_pose(mj, d, obj, name))
                got = data.oMf[model.getFrameId(name)]
                assert np.allclose(got.translation, expected.translation, atol=1e-6), name
                assert np.allclose(got.rotation, expected.rotation, atol=1e-6), name
        # realsense-ros's frames below the MuJoCo camera: camera_link looks along its +X, the
        # optical frames along their +Z, both where MuJoCo's camera looks (its -Z)
        wrist = data.oMf[model.getFrameId(names.WRIST_CAMERA_FRAME)]
        link = data.oMf[model.getFrameId(names.CAMERA_FRAME)]
        assert np.allclose(wrist.rotation.T @ link.rotation, WRIST_CAMERA_R_CAMERA_LINK)
        assert np.allclose(link.rotation[:, 0], -wrist.rotation[:, 2])
        for name in (names.CAMERA_OPTICAL_FRAME, names.DEPTH_OPTICAL_FRAME):
            optical = data.oMf[model.getFrameId(name)]
            assert np.allclose(link.rotation.T @ optical.rotation, BODY_R_OPTICAL)
            assert np.allclose(wrist.rotation.T @ optical.rotation, WRIST_CAMERA_R_OPTICAL)
            assert np.allclose(optical.translation, wrist.translation)


def test_joint_limits_and_mimic_are_exported():
    text = DEFAULT_URDF.read_text()
    assert '<mimic joint="gripper_joint"' in text
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF))
    j = model.getJointId("arm_joint_2")
    assert model.lowerPositionLimit[model.idx_qs[j]] == pytest.approx(-0.6)
    assert model.velocityLimit[model.idx_vs[j]] == pytest.approx(1.5)
    assert model.effortLimit[model.idx_vs[j]] == pytest.approx(900)
