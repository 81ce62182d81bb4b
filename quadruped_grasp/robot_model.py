"""The robot description (one MJCF) loaded into pinocchio, with name-based helpers.

MuJoCo simulates ``models/robot/sdu150_arm.xml``; every node computes the kinematics it needs
from the same file through this class, so geometry, limits and the camera pose have one source.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from quadruped_grasp import names

PACKAGE = "quadruped_grasp"
ROBOT_MJCF_NAME = "sdu150_arm.xml"
WORLD_MJCF_NAME = "world.xml"
ROBOT_URDF_NAME = "sdu150.urdf"  # sim_bridge.urdf_export writes it from the MJCF
GRIPPER_MIMIC_JOINT = "gripper_mimic_joint"


def models_dir() -> Path:
    """The ``models/`` folder: $QUADRUPED_GRASP_MODELS, the source tree, or the installed share."""
    env = os.environ.get("QUADRUPED_GRASP_MODELS")
    if env:
        return Path(env)
    source = Path(__file__).resolve().parents[1] / "models"
    if (source / "robot" / ROBOT_MJCF_NAME).is_file():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE)) / "models"
    except Exception as exc:  # PackageNotFoundError or ament_index missing
        raise FileNotFoundError(
            "cannot find models/: set QUADRUPED_GRASP_MODELS or install the package"
        ) from exc


def resolve_model_path(path: str | Path) -> Path:
    """Absolute paths as given; relative ones under models/ (source tree or installed share)."""
    p = Path(path)
    return p if p.is_absolute() else models_dir() / p


def robot_mjcf_path() -> Path:
    return models_dir() / "robot" / ROBOT_MJCF_NAME


def world_mjcf_path() -> Path:
    return models_dir() / "robot" / WORLD_MJCF_NAME


def robot_urdf_path() -> Path:
    """The URDF exported from the MJCF: what sim_bridge publishes as robot_description."""
    return models_dir() / "robot" / ROBOT_URDF_NAME


@dataclass(frozen=True)
class JointLimits:
    """Position and effort limits for a list of joints, in that order."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray
    velocity: np.ndarray

    def clamp_position(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.lower, self.upper)

    def clamp_effort(self, tau: np.ndarray) -> np.ndarray:
        return np.clip(tau, -self.effort, self.effort)


@lru_cache(maxsize=4)
def _load(path: str) -> pin.Model:
    return pin.buildModelFromMJCF(path)


class RobotModel:
    """Pinocchio model of the whole robot (floating base + 12 leg + 5 arm + gripper joints)."""

    def __init__(self, mjcf_path: str | Path | None = None):
        path = str(mjcf_path or robot_mjcf_path())
        self.model: pin.Model = _load(path)
        self.data: pin.Data = self.model.createData()
        self._idx_q = {}
        self._idx_v = {}
        for jid in range(1, self.model.njoints):
            jname = self.model.names[jid]
            self._idx_q[jname] = self.model.joints[jid].idx_q
            self._idx_v[jname] = self.model.joints[jid].idx_v
        self._frame_ids = {f.name: i for i, f in enumerate(self.model.frames)}
        self.velocity_limits = mjcf_velocity_limits(path)

    # --- configuration -------------------------------------------------------------------
    def neutral(self) -> np.ndarray:
        q = pin.neutral(self.model)
        return q

    def q_from_joints(
        self,
        joint_positions: Mapping[str, float],
        base_position: Sequence[float] = (0.0, 0.0, 0.0),
        base_quat_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    ) -> np.ndarray:
        """Pinocchio configuration from joint positions by name (missing joints: 0)."""
        q = self.neutral()
        q[0:3] = base_position
        q[3:7] = base_quat_xyzw
        for name, value in joint_positions.items():
            idx = self._idx_q.get(name)
            if idx is not None:
                q[idx] = value
        if names.GRIPPER_JOINT in joint_positions:
            q[self._idx_q[GRIPPER_MIMIC_JOINT]] = joint_positions[names.GRIPPER_JOINT]
        return q

    def joint_q_index(self, joint: str) -> int:
        return self._idx_q[joint]

    def joint_v_index(self, joint: str) -> int:
        return self._idx_v[joint]

    def has_frame(self, frame: str) -> bool:
        """Whether the description names ``frame`` (a body, joint or site of the MJCF)."""
        return frame in self._frame_ids

    def frame_id(self, frame: str) -> int:
        try:
            return self._frame_ids[frame]
        except KeyError:
            raise KeyError(f"frame '{frame}' is not in the robot description") from None

    # --- kinematics ----------------------------------------------------------------------
    def frame_pose(self, q: np.ndarray, frame: str) -> pin.SE3:
        """Pose of ``frame`` in the world for configuration ``q``."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame_id(frame)].copy()

    def relative_pose(self, q: np.ndarray, parent: str, child: str) -> pin.SE3:
        """Pose of ``child`` expressed in ``parent``."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame_id(parent)].actInv(self.data.oMf[self.frame_id(child)])

    def relative_poses(self, q: np.ndarray, parent: str, children: Sequence[str]) -> list[pin.SE3]:
        """Poses of several ``children`` in ``parent``, from one forward-kinematics pass."""
        pin.framesForwardKinematics(self.model, self.data, q)
        base = self.data.oMf[self.frame_id(parent)]
        return [base.actInv(self.data.oMf[self.frame_id(c)]) for c in children]

    def reach_bound(self, parent: str, child: str, past: float = 0.0) -> float:
        """An upper bound (m) on the distance from frame ``parent`` to frame ``child`` (plus
        ``past`` metres beyond it) in any configuration: the sum of the link offsets between
        them (the triangle inequality). ``child`` must be below ``parent`` in the tree."""
        m = self.model
        fp, fc = m.frames[self.frame_id(parent)], m.frames[self.frame_id(child)]
        total = float(np.linalg.norm(fc.placement.translation)) + abs(past)
        j = fc.parentJoint
        while m.parents[j] != fp.parentJoint:
            if j == 0:
                raise ValueError(f"frame '{child}' is not below frame '{parent}'")
            total += float(np.linalg.norm(m.jointPlacements[j].translation))
            j = m.parents[j]
        if j == fp.parentJoint:  # both on one body
            return float(np.linalg.norm(fc.placement.translation - fp.placement.translation))
        first = m.jointPlacements[j].translation - fp.placement.translation
        return total + float(np.linalg.norm(first))

    def gravity_torques(self, q: np.ndarray, joints: Sequence[str]) -> np.ndarray:
        """Generalised gravity torques g(q) for ``joints`` (fixed, level base assumed by q)."""
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        return np.array([g[self._idx_v[j]] for j in joints])

    def limits(self, joints: Sequence[str]) -> JointLimits:
        lower, upper, effort, velocity = [], [], [], []
        for j in joints:
            iq, iv = self._idx_q[j], self._idx_v[j]
            lower.append(self.model.lowerPositionLimit[iq])
            upper.append(self.model.upperPositionLimit[iq])
            effort.append(self.model.effortLimit[iv])
            velocity.append(self.velocity_limits.get(j, self.model.velocityLimit[iv]))
        return JointLimits(
            tuple(joints), np.array(lower), np.array(upper), np.array(effort), np.array(velocity)
        )


# --- the description's geometry (XML), for what pinocchio's model does not keep ---------------


@lru_cache(maxsize=16)
def mjcf_geom(path: str, geom_name: str) -> dict[str, str]:
    """The attributes of geom ``geom_name`` in an MJCF file, with its ``<default class>``
    attributes filled in (the class's geom defaults, then the geom's own)."""
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    defaults = {}
    for d in root.iter("default"):
        geom = d.find("geom")
        if d.get("class") and geom is not None:
            defaults[d.get("class")] = dict(geom.attrib)
    for g in root.iter("geom"):
        if g.get("name") == geom_name:
            return {**defaults.get(g.get("class", ""), {}), **g.attrib}
    raise KeyError(f"geom '{geom_name}' is not in {path}")


@lru_cache(maxsize=4)
def mjcf_velocity_limits(path: str) -> dict[str, float]:
    """The drives' velocity limits by joint, from the description's ``<custom><numeric
    name="velocity_limit/JOINT" data="..."/>`` (MJCF joints have no velocity limit attribute)."""
    import xml.etree.ElementTree as ET

    prefix = "velocity_limit/"
    limits = {}
    for n in ET.parse(path).getroot().iter("numeric"):
        name = n.get("name", "")
        if name.startswith(prefix):
            value = float(n.get("data", "nan"))
            if not value > 0.0:
                raise ValueError(f"{path}: {name} must be a positive number, got {n.get('data')}")
            limits[name[len(prefix) :]] = value
    return limits


def mjcf_vector(attrs: Mapping[str, str], key: str) -> tuple[float, ...]:
    """A numeric attribute of :func:`mjcf_geom` as floats (rounded to the nm the XML holds)."""
    return tuple(round(float(v), 9) for v in attrs[key].split())


def foot_radius() -> float:
    """Radius of the foot spheres (the legs stand on their lowest point)."""
    return mjcf_vector(mjcf_geom(str(robot_mjcf_path()), f"{names.LEGS[0]}_foot"), "size")[0]


# --- nominal poses ---------------------------------------------------------------------------
NOMINAL_TORSO_HEIGHT = 0.62  # base_link (= hip joint) height above the ground when standing
# The robot has fallen: the torso below FALL_HEIGHT_M (nominal 0.62 m) or tilted beyond
# FALL_TILT_RAD in roll or pitch. One definition: the episode's verdict, the bridge's ERROR.
FALL_HEIGHT_M = 0.35
FALL_TILT_RAD = math.radians(30.0)


def has_fallen(height: float, roll: float, pitch: float) -> bool:
    return height < FALL_HEIGHT_M or abs(roll) > FALL_TILT_RAD or abs(pitch) > FALL_TILT_RAD


# Arm home: camera looks forward and down over the workspace in front of the robot.
ARM_HOME = {
    "arm_joint_1": 0.0,
    "arm_joint_2": 1.9,
    "arm_joint_3": -2.35,
    "arm_joint_4": -0.19,  # -0.8 + the camera's 35 deg toe-in: the view stays where it was
    "arm_joint_5": 0.0,
}


def gripper_travel_for_opening(opening: float) -> float:
    """gripper_joint reference (one finger's travel) for a jaw opening in metres, clamped to
    [0, GRIPPER_MAX_OPENING_M]: two symmetric fingers, the opening is twice the travel."""
    return float(np.clip(opening, 0.0, names.GRIPPER_MAX_OPENING_M)) / 2.0


GRIPPER_OPEN = 0.15  # gripper_joint travel when fully open (opening 0.30 m)
