"""An image's frame_id placed on the robot (quadruped_grasp.camera_frames): realsense-ros's
optical frames through the URDF below the MJCF's camera, bit for bit the pose gdc used before
it read the frame_id; any other frame_id refused with its reason."""

from __future__ import annotations

import numpy as np
import pytest

from quadruped_grasp import names
from quadruped_grasp.camera_frames import ImageFrames, UnknownFrame, is_optical
from quadruped_grasp.frames import WRIST_CAMERA_T_OPTICAL
from quadruped_grasp.robot_model import RobotModel
from quadruped_grasp.urdf_tree import UrdfTree


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel()


@pytest.fixture(scope="module")
def frames(robot) -> ImageFrames:
    return ImageFrames.for_robot(robot)


@pytest.mark.parametrize("frame", [names.CAMERA_OPTICAL_FRAME, names.DEPTH_OPTICAL_FRAME])
def test_realsense_optical_frames_are_the_mujoco_camera_turned_exactly(robot, frames, frame):
    mount = frames.mount(frame)
    assert mount.frame == frame and mount.parent == names.WRIST_CAMERA_FRAME
    np.testing.assert_array_equal(
        mount.parent_T_frame.homogeneous, WRIST_CAMERA_T_OPTICAL.homogeneous
    )
    rng = np.random.default_rng(32)
    for _ in range(50):
        q = robot.q_from_joints({j: rng.uniform(-2.5, 2.5) for j in names.ALL_JOINTS})
        expected = robot.relative_pose(q, names.ARM_BASE_FRAME, names.WRIST_CAMERA_FRAME)
        expected = expected * WRIST_CAMERA_T_OPTICAL
        got = robot.relative_pose(q, names.ARM_BASE_FRAME, mount.parent) * mount.parent_T_frame
        # equal, not close: the lockstep episodes' grasp poses do not move by a bit
        np.testing.assert_array_equal(got.homogeneous, expected.homogeneous)


@pytest.mark.parametrize(
    "frame_id, reason",
    [
        ("", "not an optical frame"),
        ("map", "not an optical frame"),
        (names.CAMERA_FRAME, "not an optical frame"),  # REP-103 body frame: +X forward
        (names.WRIST_CAMERA_FRAME, "not an optical frame"),
        ("/camera_color_optical_frame", "not a frame of the robot description"),
        ("robot1/camera_color_optical_frame", "not a frame of the robot description"),
        ("camera_infra1_optical_frame", "not a frame of the robot description"),
        ("x" * 5000 + "_optical", "not a frame of the robot description"),
    ],
)
def test_a_frame_id_that_is_not_an_optical_frame_of_the_robot_is_refused(frames, frame_id, reason):
    with pytest.raises(UnknownFrame, match=reason) as err:
        frames.mount(frame_id)
    assert len(str(err.value)) < 300  # a hostile frame_id does not flood the log
    assert frame_id not in frames._mounts  # only the URDF's frames are kept


TOY = """<robot name="toy">
  <link name="base"/><link name="arm"/><link name="head"/><link name="head_optical"/>
  <link name="hand_optical_frame"/>
  <joint name="pan" type="revolute"><parent link="base"/><child link="head"/>
    <axis xyz="0 0 1"/></joint>
  <joint name="head_optical_fixed" type="fixed"><parent link="head"/><child link="head_optical"/>
    <origin xyz="0.1 0 0" rpy="-1.57079633 0 -1.57079633"/></joint>
  <joint name="reach" type="prismatic"><parent link="base"/><child link="arm"/>
    <axis xyz="1 0 0"/></joint>
  <joint name="hand_fixed" type="fixed"><parent link="arm"/><child link="hand_optical_frame"/>
    <origin xyz="0 0.2 0"/></joint>
</robot>"""


def test_the_fixed_joints_up_to_a_frame_the_kinematics_knows_and_no_moving_one():
    known = {"base", "head"}
    frames = ImageFrames(UrdfTree.from_urdf(TOY), known.__contains__)
    mount = frames.mount("head_optical")
    assert mount.parent == "head"
    np.testing.assert_array_equal(mount.parent_T_frame.translation, [0.1, 0, 0])
    np.testing.assert_array_equal(mount.parent_T_frame.rotation @ [0, 0, 1], [1, 0, 0])
    # "arm" is not known to the kinematics: the prismatic joint above it cannot be crossed
    with pytest.raises(UnknownFrame, match="hangs below arm"):
        frames.mount("hand_optical_frame")
    known.add("hand_optical_frame")  # a frame the kinematics computes itself: no URDF step
    assert frames.mount("hand_optical_frame").parent_T_frame.isIdentity()


def test_optical_names_follow_rep103():
    assert is_optical("camera_color_optical_frame") and is_optical("head_optical")
    assert not is_optical("camera_link") and not is_optical("opticalframe")
