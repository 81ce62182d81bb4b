"""Where an image's ``frame_id`` is on the robot: the frame the kinematics computes
(``RobotModel``: the MJCF's bodies and sites) that it hangs from, and the URDF's fixed joints
from there down to it (``UrdfTree``: the frames only the URDF has, like the optical frames).

gdc places each image by its header's frame_id this way, so the sim's frames and a real D435's
(``camera_color_optical_frame``, or any optical frame the robot description gives the camera)
work alike. A frame_id is refused with the reason (``UnknownFrame``), never guessed: one the
URDF does not have, one that is not an optical frame (REP-103's ``_optical`` in its name: an
image read in a body frame would put the grasp a quarter turn off), or one whose way up to the
kinematics' frames crosses a moving joint.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pinocchio as pin

from quadruped_grasp.robot_model import RobotModel, robot_urdf_path
from quadruped_grasp.urdf_tree import FIXED, UrdfTree

OPTICAL_TOKEN = "optical"  # REP-103: a camera's optical frame has "_optical" in its name


class UnknownFrame(ValueError):
    """An image frame_id that cannot be placed on the robot (the message says why)."""


@dataclass(frozen=True)
class FrameMount:
    """``frame``'s place on the robot: ``parent`` (a frame of the kinematics) and the fixed
    transform below it."""

    frame: str
    parent: str
    parent_T_frame: pin.SE3


def is_optical(frame_id: str) -> bool:
    """REP-103's naming: ``camera_color_optical_frame``, ``head_optical`` are optical frames."""
    return OPTICAL_TOKEN in frame_id.split("_")


class ImageFrames:
    """Resolves image frame_ids against one URDF and the frames the kinematics knows."""

    def __init__(self, tree: UrdfTree, known: Callable[[str], bool]):
        self.tree = tree
        self._known = known
        self._mounts: dict[str, FrameMount] = {}  # the URDF's frames only: a bounded cache

    @classmethod
    def for_robot(cls, robot: RobotModel, urdf_path: str | Path | None = None) -> ImageFrames:
        """The shipped URDF (exported from the MJCF the robot model reads) by default."""
        return cls(UrdfTree.from_file(urdf_path or robot_urdf_path()), robot.has_frame)

    def mount(self, frame_id: str) -> FrameMount:
        """Where ``frame_id`` is; raises UnknownFrame with the reason."""
        cached = self._mounts.get(frame_id)
        if cached is not None:
            return cached
        shown = frame_id if len(frame_id) <= 64 else f"{frame_id[:64]}... ({len(frame_id)} chars)"
        if not is_optical(frame_id):
            raise UnknownFrame(
                f"frame_id {shown!r} is not an optical frame (REP-103: '_{OPTICAL_TOKEN}' in "
                "the name; the images need +Z forward, +X right, +Y down)"
            )
        if frame_id not in self.tree.by_child:
            raise UnknownFrame(f"frame_id {shown!r} is not a frame of the robot description")
        parent_T_frame, link = pin.SE3.Identity(), frame_id
        while not self._known(link):
            joint = self.tree.by_child.get(link)
            if joint is None or joint.kind != FIXED:
                raise UnknownFrame(
                    f"frame_id {shown!r} hangs below {link}, which the robot's kinematics "
                    "does not compute"
                )
            parent_T_frame = joint.origin * parent_T_frame
            link = joint.parent
        mount = FrameMount(frame_id, link, parent_T_frame)
        self._mounts[frame_id] = mount
        return mount
