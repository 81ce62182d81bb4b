"""The robot's frames as robot_state_publisher computes them, without ROS: a URDF's joints as a
tree of links, and each joint's transform (parent link -> child link) at a joint position.

A fixed joint's transform never changes (``static_transforms``: what goes on /tf_static once); a
revolute, continuous or prismatic one moves with its joint (``moving_transforms``: /tf, per joint
state), a mimic joint with the joint it follows (``multiplier * q + offset``). A joint the state
does not name is left out, as robot_state_publisher leaves it out. The URDF joint's transform is
its ``<origin>`` (xyz, then roll-pitch-yaw about the fixed X, Y, Z axes) followed by the motion:
a rotation by q about ``<axis>`` or a translation by q along it. An ``<origin>`` angle within
``QUARTER_TURN_TOLERANCE`` of a quarter turn (1.57079633, as a URDF writes pi/2) is that quarter
turn exactly: the camera's frames, which differ by signed permutations, then compose bit for bit
(gdc places an image by its frame_id through them: ``quadruped_grasp.camera_frames``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

FIXED = "fixed"
MOVING_KINDS = ("revolute", "continuous", "prismatic")
# 9 significant digits (how the export writes an angle) leave pi/2 within 5e-9 rad
QUARTER_TURN_TOLERANCE = 1e-8
_QUARTER_TURN_COS_SIN = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))


def _cos_sin(angle: float) -> tuple[float, float]:
    turns = round(angle / (math.pi / 2))
    if abs(angle - turns * math.pi / 2) <= QUARTER_TURN_TOLERANCE:
        return _QUARTER_TURN_COS_SIN[turns % 4]
    return math.cos(angle), math.sin(angle)


def origin_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll) of a URDF ``<origin rpy>``, quarter turns exact."""
    (cr, sr), (cp, sp), (cy, sy) = _cos_sin(roll), _cos_sin(pitch), _cos_sin(yaw)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


@dataclass(frozen=True)
class Mimic:
    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Transform:
    """One edge of the frame tree: ``child``'s pose in ``parent``."""

    parent: str
    child: str
    pose: pin.SE3


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str  # fixed, revolute, continuous, prismatic
    parent: str
    child: str
    origin: pin.SE3  # the child frame at q = 0 in the parent link
    axis: np.ndarray  # unit vector in the child frame
    mimic: Mimic | None = None

    def transform(self, position: float = 0.0) -> Transform:
        if self.kind == FIXED:
            return Transform(self.parent, self.child, self.origin)
        if self.kind == "prismatic":
            motion = pin.SE3(np.eye(3), self.axis * position)
        else:
            motion = pin.SE3(pin.exp3(self.axis * position), np.zeros(3))
        return Transform(self.parent, self.child, self.origin * motion)


def _floats(text: str | None, default: Sequence[float]) -> np.ndarray:
    values = np.array([float(v) for v in text.split()]) if text else np.array(default, float)
    if values.shape != (len(default),) or not np.all(np.isfinite(values)):
        raise ValueError(f"expected {len(default)} finite numbers, got {text!r}")
    return values


def _joint(element: ET.Element) -> UrdfJoint:
    name, kind = element.get("name"), element.get("type")
    if kind != FIXED and kind not in MOVING_KINDS:
        raise ValueError(f"joint {name}: type {kind!r} is not supported ({FIXED}, {MOVING_KINDS})")
    parent, child = element.find("parent"), element.find("child")
    if not name or parent is None or child is None:
        raise ValueError(f"joint {name!r} needs a name, a parent and a child")
    origin = element.find("origin")
    xyz = _floats(origin.get("xyz") if origin is not None else None, (0.0, 0.0, 0.0))
    rpy = _floats(origin.get("rpy") if origin is not None else None, (0.0, 0.0, 0.0))
    axis_element = element.find("axis")
    axis = _floats(axis_element.get("xyz") if axis_element is not None else None, (1.0, 0, 0))
    if kind != FIXED and not np.linalg.norm(axis) > 0.0:
        raise ValueError(f"joint {name}: a zero axis")
    mimic_element = element.find("mimic")
    mimic = None
    if mimic_element is not None:
        mimic = Mimic(
            mimic_element.get("joint", ""),
            float(mimic_element.get("multiplier", 1.0)),
            float(mimic_element.get("offset", 0.0)),
        )
    origin_pose = pin.SE3(origin_rotation(*rpy), xyz)
    links = parent.get("link", ""), child.get("link", "")
    return UrdfJoint(name, kind, *links, origin_pose, axis / np.linalg.norm(axis), mimic)


class UrdfTree:
    """The links of a URDF as a tree (one root, one parent per link) and its joints' transforms."""

    def __init__(self, joints: Sequence[UrdfJoint]):
        self.joints = tuple(joints)
        self.by_child: dict[str, UrdfJoint] = {}
        for j in self.joints:
            if j.child in self.by_child:
                raise ValueError(f"link {j.child} has two parents")
            self.by_child[j.child] = j
        roots = {j.parent for j in self.joints} - set(self.by_child)
        if len(roots) != 1:
            raise ValueError(f"the URDF's links need one root, found {sorted(roots)}")
        self.root = roots.pop()
        for link in self.by_child:
            self.chain(link)  # a loop never reaches the root: refused here
        by_name = {j.name: j for j in self.joints}
        for j in (j for j in self.joints if j.mimic is not None):
            followed = by_name.get(j.mimic.joint)
            if followed is None or followed.kind == FIXED:
                raise ValueError(f"joint {j.name} mimics {j.mimic.joint}: not a moving joint")
        self.fixed = tuple(j for j in self.joints if j.kind == FIXED)
        self.moving = tuple(j for j in self.joints if j.kind != FIXED)

    @classmethod
    def from_urdf(cls, text: str) -> UrdfTree:
        root = ET.fromstring(text)
        if root.tag != "robot":
            raise ValueError(f"not a URDF: the root element is <{root.tag}>")
        return cls([_joint(e) for e in root.findall("joint")])

    @classmethod
    def from_file(cls, path: str | Path) -> UrdfTree:
        return cls.from_urdf(Path(path).read_text())

    @property
    def links(self) -> tuple[str, ...]:
        return (self.root, *self.by_child)

    def chain(self, link: str) -> list[UrdfJoint]:
        """The joints from the root down to ``link``, root first."""
        out = []
        while link != self.root:
            joint = self.by_child.get(link)
            if joint is None:
                raise KeyError(f"link '{link}' is not in the robot description")
            out.append(joint)
            link = joint.parent
            if len(out) > len(self.joints):
                raise ValueError(f"the links above {out[0].child} form a loop")
        return out[::-1]

    def joint_position(self, joint: UrdfJoint, positions: Mapping[str, float]) -> float | None:
        """The joint's position in ``positions`` (a mimic's from its joint's); None if absent."""
        if joint.mimic is None:
            return positions.get(joint.name)
        q = positions.get(joint.mimic.joint)
        return None if q is None else joint.mimic.multiplier * q + joint.mimic.offset

    def static_transforms(self) -> list[Transform]:
        """Every fixed joint's transform (/tf_static)."""
        return [j.transform() for j in self.fixed]

    def moving_transforms(self, positions: Mapping[str, float]) -> list[Transform]:
        """The transform of every moving joint ``positions`` gives (a mimic's through its joint)."""
        out = []
        for j in self.moving:
            q = self.joint_position(j, positions)
            if q is not None:
                out.append(j.transform(q))
        return out

    def pose(self, link: str, positions: Mapping[str, float], base: str | None = None) -> pin.SE3:
        """``link``'s pose in ``base`` (default: the root) at ``positions``; a moving
        joint on the way that ``positions`` does not give raises KeyError."""
        edges = {j.child: j for j in self.chain(link)}
        if base is not None:
            edges.update({j.child: j for j in self.chain(base)})
        transforms = {}
        for child, j in edges.items():
            q = 0.0 if j.kind == FIXED else self.joint_position(j, positions)
            if q is None:
                raise KeyError(f"no position for joint {j.name} (between {j.parent} and {child})")
            transforms[child] = j.transform(q)
        return lookup(transforms, base or self.root, link)


def lookup(edges: Mapping[str, Transform], target: str, source: str) -> pin.SE3:
    """``source``'s pose in ``target`` from a tree's edges by child frame: each frame's
    path up to the root, then target^-1 * source over the part below their common ancestor.
    KeyError when the two frames are not connected."""

    def up(frame: str) -> list[str]:
        path = [frame]
        while path[-1] in edges:
            path.append(edges[path[-1]].parent)
            if len(path) > len(edges) + 1:
                raise ValueError(f"the frames above {frame} form a loop")
        return path

    source_path, target_path = up(source), up(target)
    common = next((f for f in source_path if f in set(target_path)), None)
    if common is None:
        raise KeyError(f"frames '{target}' and '{source}' are not connected")

    def pose_in_common(path: list[str]) -> pin.SE3:
        pose = pin.SE3.Identity()
        for frame in path[: path.index(common)]:
            pose = edges[frame].pose * pose
        return pose

    return pose_in_common(target_path).actInv(pose_in_common(source_path))
