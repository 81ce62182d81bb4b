"""The frames robot_state_publisher puts on tf (quadruped_grasp.urdf_tree), checked without ROS:
against MuJoCo's bodies and sites of the simulated robot, and on small URDFs whose transforms
are known."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from test_kinematics_fk import mujoco_pose, random_configuration, robot_bodies, set_mujoco

from quadruped_grasp import names
from quadruped_grasp.frames import (
    BODY_R_OPTICAL,
    WRIST_CAMERA_R_CAMERA_LINK,
    WRIST_CAMERA_T_OPTICAL,
)
from quadruped_grasp.leg_kinematics import rotation_rpy
from quadruped_grasp.robot_model import ARM_HOME, robot_urdf_path, world_mjcf_path
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.urdf_tree import Transform, UrdfTree, lookup, origin_rotation


@pytest.fixture(scope="module")
def tree() -> UrdfTree:
    return UrdfTree.from_file(robot_urdf_path())


def test_the_robot_tree_has_its_fixed_frames_static_and_every_joint_moving(tree):
    assert tree.root == names.BASE_FRAME
    static = {t.child for t in tree.static_transforms()}
    camera = {names.WRIST_CAMERA_FRAME, names.CAMERA_FRAME}
    camera |= {names.CAMERA_OPTICAL_FRAME, names.DEPTH_OPTICAL_FRAME}
    assert static == {names.EE_FRAME, names.ARM_BASE_FRAME, *camera, *names.FOOT_FRAMES}
    moving = {j.name for j in tree.moving}
    assert moving == {*names.ALL_JOINTS, "gripper_mimic_joint"}
    by_child = {t.child: t for t in tree.static_transforms()}
    # realsense-ros's tree below the MuJoCo camera, its rotations exact (quarter turns)
    link = by_child[names.CAMERA_FRAME]
    assert link.parent == names.WRIST_CAMERA_FRAME
    np.testing.assert_array_equal(link.pose.rotation, WRIST_CAMERA_R_CAMERA_LINK)
    for optical in (names.CAMERA_OPTICAL_FRAME, names.DEPTH_OPTICAL_FRAME):
        assert by_child[optical].parent == names.CAMERA_FRAME
        np.testing.assert_array_equal(by_child[optical].pose.rotation, BODY_R_OPTICAL)
        assert not by_child[optical].pose.translation.any()


def test_tf_from_base_link_matches_the_simulated_robot_within_a_micrometre(tree):
    """The chain of tf transforms from base_link (static and moving) to ee_link, the camera
    frames, the feet and every body equals MuJoCo's pose relative to base_link, with the joint
    states' joints only (the mimic finger through gripper_joint)."""
    model = mujoco.MjModel.from_xml_path(str(world_mjcf_path()))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(32)
    frames = [("site", names.EE_FRAME), ("site", names.WRIST_CAMERA_FRAME)]
    frames += [("site", foot) for foot in names.FOOT_FRAMES]
    frames += [("body", b) for b in robot_bodies(model) if b != names.BASE_FRAME]
    configurations = [random_configuration(rng, model) for _ in range(6)]
    standing = {**standing_joint_positions(), **ARM_HOME}
    configurations.append((standing, np.array([0.3, -0.2, 0.62]), np.array([0, 0, 0.2, 0.98])))
    for joints, base_position, base_xyzw in configurations:
        set_mujoco(model, data, joints, base_position, base_xyzw / np.linalg.norm(base_xyzw))
        base = mujoco_pose(model, data, "body", names.BASE_FRAME)
        edges = {t.child: t for t in tree.static_transforms() + tree.moving_transforms(joints)}
        for kind, name in frames:
            expected = base.actInv(mujoco_pose(model, data, kind, name))
            got = lookup(edges, names.BASE_FRAME, name)
            assert np.abs(got.translation - expected.translation).max() < 1e-6, name
            assert np.abs(got.rotation - expected.rotation).max() < 1e-6, name
        camera = base.actInv(mujoco_pose(model, data, "site", names.WRIST_CAMERA_FRAME))
        for frame in (names.CAMERA_OPTICAL_FRAME, names.DEPTH_OPTICAL_FRAME):
            optical = lookup(edges, names.BASE_FRAME, frame)
            assert optical.isApprox(camera * WRIST_CAMERA_T_OPTICAL, 1e-6)
        assert tree.pose(names.EE_FRAME, joints).isApprox(
            lookup(edges, names.BASE_FRAME, names.EE_FRAME), 1e-12
        )


TOY = """<robot name="toy">
  <link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="e"/>
  <joint name="fixed_b" type="fixed"><parent link="a"/><child link="b"/>
    <origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/></joint>
  <joint name="turn" type="revolute"><parent link="b"/><child link="c"/>
    <origin xyz="0 2 0"/><axis xyz="0 0 2"/></joint>
  <joint name="slide" type="prismatic"><parent link="a"/><child link="d"/>
    <axis xyz="0 1 0"/></joint>
  <joint name="follow" type="prismatic"><parent link="d"/><child link="e"/>
    <axis xyz="1 0 0"/><mimic joint="slide" multiplier="-2" offset="0.5"/></joint>
</robot>"""


def test_origin_axis_prismatic_and_mimic_give_the_transforms_urdf_defines():
    tree = UrdfTree.from_urdf(TOY)
    assert tree.root == "a" and set(tree.links) == set("abcde")
    (fixed,) = tree.static_transforms()
    # rpy (0, 0, pi/2): x of b along y of a
    np.testing.assert_allclose(fixed.pose.rotation @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    q = {"turn": math.pi / 2, "slide": 0.25}
    by_child = {t.child: t for t in tree.moving_transforms(q)}
    assert set(by_child) == {"c", "d", "e"}
    # c: 2 m along b's y (a's -x), turned a further quarter about z (the axis normalised)
    c = tree.pose("c", q)
    np.testing.assert_allclose(c.translation, [1 - 2, 0, 0], atol=1e-12)
    np.testing.assert_allclose(c.rotation @ [1, 0, 0], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(by_child["d"].pose.translation, [0, 0.25, 0])
    np.testing.assert_allclose(by_child["e"].pose.translation, [-2 * 0.25 + 0.5, 0, 0])
    # between branches: e seen from c = c^-1 e
    np.testing.assert_allclose(
        tree.pose("e", q, base="c").homogeneous,
        (tree.pose("c", q).inverse() * tree.pose("e", q)).homogeneous,
        atol=1e-12,
    )
    assert {t.child for t in tree.moving_transforms({"turn": 0.0})} == {"c"}  # slide unknown
    with pytest.raises(KeyError, match="no position for joint slide"):
        tree.pose("e", {"turn": 0.0})
    with pytest.raises(KeyError, match="'z' is not in"):
        tree.chain("z")


@pytest.mark.parametrize(
    "change, message",
    [
        (('child link="c"', 'child link="b"'), "link b has two parents"),
        (('<parent link="a"/><child link="d"/>', '<parent link="x"/><child link="d"/>'),
         "one root"),
        (('type="prismatic"><parent link="a"', 'type="floating"><parent link="a"'),
         "not supported"),
        (('mimic joint="slide"', 'mimic joint="fixed_b"'), "not a moving joint"),
        (('mimic joint="slide"', 'mimic joint="nothing"'), "not a moving joint"),
        (('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'), "a zero axis"),
        (('xyz="1 0 0" rpy', 'xyz="1 0" rpy'), "3 finite numbers"),
    ],
)  # fmt: skip
def test_a_urdf_that_is_not_a_tree_of_supported_joints_is_refused(change, message):
    with pytest.raises(ValueError, match=message):
        UrdfTree.from_urdf(TOY.replace(*change))


def test_quarter_turns_as_a_urdf_writes_them_are_exact_and_other_angles_are_rpy():
    quarter = float(f"{math.pi / 2:.9g}")  # 1.57079633: 3.2e-9 off pi/2
    exact = origin_rotation(-quarter, 0.0, -quarter)
    np.testing.assert_array_equal(exact, BODY_R_OPTICAL)
    np.testing.assert_array_equal(
        origin_rotation(float(f"{math.pi:.9g}"), 0, 0), np.diag([1, -1, -1])
    )
    np.testing.assert_array_equal(origin_rotation(0.0, 0.0, -2 * quarter), np.diag([-1, -1, 1]))
    rng = np.random.default_rng(4)
    for rpy in rng.uniform(-3, 3, size=(20, 3)):
        np.testing.assert_allclose(origin_rotation(*rpy), rotation_rpy(*rpy), atol=1e-15)
    # 1e-6 rad off a quarter turn is an angle, not a quarter turn
    cos = origin_rotation(quarter + 1e-6, 0, 0)[1, 1]
    assert cos == pytest.approx(math.cos(quarter + 1e-6), rel=1e-9) and cos < -1e-6


def test_lookup_refuses_frames_that_are_not_connected():
    edges = {
        "b": Transform("a", "b", pin.SE3.Identity()),
        "y": Transform("x", "y", pin.SE3.Identity()),
    }
    assert lookup(edges, "b", "b").isIdentity()
    with pytest.raises(KeyError, match="not connected"):
        lookup(edges, "a", "y")
