"""Leg IK for a commanded hip height (paper eq. 24-25), per leg, from the shared description:
the one leg IK of the project (the squat, the standing pose, the controllers' stand).

Each leg is HAA (about +X), HFE (about +Y) and KFE (about -Y, so a positive knee angle bends
the knee forward), thigh l1 and shank l2 to the foot-sphere centre. In the leg's sagittal
plane, with the foot centre at (f_x, f_z) from the HFE axis (f_z < 0) and D^2 = f_x^2 + f_z^2:

    kfe = pi - arccos((l1^2 + l2^2 - D^2) / (2 l1 l2))                        (eq. 25)
    hfe = atan2(-f_x, -f_z) + arccos((l1^2 + D^2 - l2^2) / (2 l1 D))          (eq. 24)

Eq. 24-25 as printed mix X and Z (``l0 - X_ref`` should be the vertical ``Z_ref`` and the lone
``x`` is X_lt) and write the knee as arccos(...) - pi: that is the same knee angle with the
opposite sign convention (our KFE axis is -Y). l0, the hip-to-HFE vertical offset, is 0 here.
With the foot straight below (f_x = 0) and equal links this reduces to hfe = a, kfe = 2a with
cos a = h / (l1 + l2), which a test checks. The hip height is the base_link (HAA axis) height above the ground; the foot centre
is ``foot_radius`` above the ground.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from quadruped_grasp import names
from quadruped_grasp.robot_model import RobotModel, foot_radius


class LegIKError(ValueError):
    """The commanded hip height cannot be reached by this leg (reason in the message)."""


@dataclass(frozen=True)
class LegGeometry:
    l1: float
    l2: float
    foot_radius: float
    hfe_lateral: dict[str, float]  # y of the HFE axis from the HAA axis, per leg
    lower: dict[str, float]  # joint limits by joint name
    upper: dict[str, float]
    hip_position: dict[str, tuple[float, float, float]] = None  # HAA axis origin in base_link

    @classmethod
    def from_robot_model(cls, robot: RobotModel) -> LegGeometry:
        model = robot.model
        lateral, lower, upper, hips = {}, {}, {}, {}
        l1 = l2 = None
        for leg in names.LEGS:
            haa = model.getJointId(f"{leg}_haa")
            hips[leg] = tuple(float(v) for v in model.jointPlacements[haa].translation)
            hfe = model.getJointId(f"{leg}_hfe")
            kfe = model.getJointId(f"{leg}_kfe")
            lateral[leg] = float(model.jointPlacements[hfe].translation[1])
            l1 = float(np.linalg.norm(model.jointPlacements[kfe].translation))
            foot = model.frames[robot.frame_id(f"{leg}_foot")]
            l2 = float(np.linalg.norm(foot.placement.translation))
        lim = robot.limits(names.LEG_JOINTS)
        for j, lo, hi in zip(lim.names, lim.lower, lim.upper, strict=True):
            lower[j], upper[j] = float(lo), float(hi)
        return cls(l1, l2, foot_radius(), lateral, lower, upper, hips)

    def foot_x(self, hfe: float, kfe: float) -> float:
        """Sagittal foot offset from the HFE axis (forward positive) for the given angles."""
        return -self.l1 * math.sin(hfe) - self.l2 * math.sin(hfe - kfe)


@lru_cache(maxsize=1)
def default_leg_geometry() -> LegGeometry:
    """The legs of the shared robot description (loaded once)."""
    return LegGeometry.from_robot_model(RobotModel())


def leg_joints_for_height(
    geom: LegGeometry, leg: str, hip_height: float, foot_x: float = 0.0, haa: float = 0.0
) -> tuple[float, float, float]:
    """(haa, hfe, kfe) with the hips ``hip_height`` above the ground (eq. 24-25).

    ``foot_x`` keeps the foot where it is along the body (X_lt of eq. 24); ``haa`` is held.
    Raises LegIKError when the height is out of the leg's reach or its joint limits.
    """
    if leg not in geom.hfe_lateral:
        raise LegIKError(f"unknown leg '{leg}'")
    if not all(math.isfinite(v) for v in (hip_height, foot_x, haa)):
        raise LegIKError("hip height, foot offset and HAA must be finite")
    # Vertical: hip height = -(y_hfe sin(haa) + f_z cos(haa)) + foot radius.
    f_z = -(hip_height - geom.foot_radius + geom.hfe_lateral[leg] * math.sin(haa)) / math.cos(haa)
    what = f"hip height {hip_height:.3f} m"
    hfe, kfe = _sagittal_ik(geom, leg, foot_x, f_z, what)
    _check_limits(geom, leg, (haa, hfe, kfe), what)
    return haa, hfe, kfe


def _sagittal_ik(geom: LegGeometry, leg: str, f_x: float, f_z: float, what):
    """(hfe, kfe) putting the foot centre at (f_x, f_z) from the HFE axis in the leg's plane
    (eq. 24-25, knee forward): the one two-link solve of the project."""
    d = math.hypot(f_x, f_z)
    if f_z >= 0.0 or d >= geom.l1 + geom.l2 or d <= abs(geom.l1 - geom.l2) + 1e-6:
        raise LegIKError(
            f"{what} is outside leg {leg}'s reach "
            f"(foot {d:.3f} m from the hip, legs {geom.l1 + geom.l2:.3f} m)"
        )
    kfe = math.pi - math.acos((geom.l1**2 + geom.l2**2 - d * d) / (2.0 * geom.l1 * geom.l2))
    hfe = math.atan2(-f_x, -f_z) + math.acos((geom.l1**2 + d * d - geom.l2**2) / (2 * geom.l1 * d))
    return hfe, kfe


def _check_limits(geom: LegGeometry, leg: str, angles, what) -> None:
    for suffix, value in zip(names.LEG_JOINT_SUFFIXES, angles, strict=True):
        joint = f"{leg}_{suffix}"
        if not geom.lower[joint] - 1e-9 <= value <= geom.upper[joint] + 1e-9:
            raise LegIKError(
                f"{what} needs {joint} = {value:.3f} rad, outside "
                f"[{geom.lower[joint]:.2f}, {geom.upper[joint]:.2f}]"
            )


def foot_in_hip(geom: LegGeometry, leg: str, haa: float, hfe: float, kfe: float) -> np.ndarray:
    """Forward kinematics: the foot-sphere centre in the hip frame (HAA axis origin, base_link's
    axes): Rx(haa) [f_x, y_hfe, f_z]."""
    f_x = geom.foot_x(hfe, kfe)
    f_z = -geom.l1 * math.cos(hfe) - geom.l2 * math.cos(hfe - kfe)
    y = geom.hfe_lateral[leg]
    c, s_ = math.cos(haa), math.sin(haa)
    return np.array([f_x, y * c - f_z * s_, y * s_ + f_z * c])


def leg_joints_for_foot(
    geom: LegGeometry, leg: str, foot, check_limits: bool = True
) -> tuple[float, float, float]:
    """(haa, hfe, kfe) putting leg ``leg``'s foot-sphere centre at ``foot`` (hip frame): HAA
    turns the leg's plane through the foot (|(p_y, p_z)|^2 = y_hfe^2 + f_z^2), then the
    sagittal solve of eq. 24-25. Raises LegIKError out of reach or (``check_limits``) limits."""
    if leg not in geom.hfe_lateral:
        raise LegIKError(f"unknown leg '{leg}'")
    p = np.asarray(foot, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise LegIKError("the foot position must be 3 finite numbers")
    y = geom.hfe_lateral[leg]
    r2 = p[1] ** 2 + p[2] ** 2 - y * y
    what = _FootText(p)  # formatted only for an error (the solve runs thousands of times)
    if r2 <= 0.0:
        raise LegIKError(f"{what} is inside leg {leg}'s hip offset")
    f_z = -math.sqrt(r2)
    haa = math.atan2(p[2], p[1]) - math.atan2(f_z, y)
    haa = math.atan2(math.sin(haa), math.cos(haa))
    hfe, kfe = _sagittal_ik(geom, leg, float(p[0]), f_z, what)
    if check_limits:
        _check_limits(geom, leg, (haa, hfe, kfe), what)
    return haa, hfe, kfe


class _FootText:
    def __init__(self, foot: np.ndarray):
        self.foot = foot

    def __str__(self) -> str:
        return f"foot at {np.round(self.foot, 3).tolist()}"


def leg_angles(joint_positions: Mapping[str, float], leg: str) -> tuple[float, float, float]:
    """(haa, hfe, kfe) of ``leg`` from joint positions by name (a missing HAA: 0)."""
    return (
        float(joint_positions.get(f"{leg}_haa", 0.0)),
        float(joint_positions[f"{leg}_hfe"]),
        float(joint_positions[f"{leg}_kfe"]),
    )


def hip_height_from_joints(geom: LegGeometry, leg: str, haa: float, hfe: float, kfe: float):
    """Forward kinematics of eq. 24-25: the hip height above the ground for one leg."""
    f_z = -geom.l1 * math.cos(hfe) - geom.l2 * math.cos(hfe - kfe)
    return -(geom.hfe_lateral[leg] * math.sin(haa) + f_z * math.cos(haa)) + geom.foot_radius


def legs_for_hip_height(
    geom: LegGeometry, joint_positions: Mapping[str, float], hip_height: float
) -> dict[str, float]:
    """All 12 leg joints for ``hip_height``, each foot kept where it is (X_lt(t), HAA held)."""
    out = {}
    for leg in names.LEGS:
        haa, hfe, kfe = leg_angles(joint_positions, leg)
        out[f"{leg}_haa"], out[f"{leg}_hfe"], out[f"{leg}_kfe"] = leg_joints_for_height(
            geom, leg, hip_height, geom.foot_x(hfe, kfe), haa
        )
    return out


def current_hip_height(geom: LegGeometry, joint_positions: Mapping[str, float]) -> float:
    """Mean hip height over the four legs from their joint angles (feet on flat ground)."""
    heights = [
        hip_height_from_joints(geom, leg, *leg_angles(joint_positions, leg)) for leg in names.LEGS
    ]
    return float(np.mean(heights))


# --- the torso's pose with the feet planted (issue 18, item 1) --------------------------------


def rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll), REP-103's roll-pitch-yaw (pinocchio's)."""
    import pinocchio as pin

    return pin.rpy.rpyToMatrix(float(roll), float(pitch), float(yaw))


def rpy_from_rotation(rotation) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a rotation matrix: ``rotation_rpy`` inverted (pinocchio's)."""
    import pinocchio as pin

    return tuple(float(v) for v in pin.rpy.matrixToRpy(np.asarray(rotation, dtype=float)))


@dataclass(frozen=True)
class TorsoPose:
    """A torso pose relative to the present one, feet planted: a shift (m, in the present
    base_link) and roll, pitch, yaw (rad) about the present base_link's origin."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    def transform(self) -> tuple[np.ndarray, np.ndarray]:
        """(R, t): the new base_link in the present one."""
        return rotation_rpy(self.roll, self.pitch, self.yaw), np.array([self.x, self.y, self.z])


def feet_in_base(geom: LegGeometry, joint_positions: Mapping[str, float]) -> dict[str, np.ndarray]:
    """Each foot-sphere centre in base_link, from the leg joints."""
    return {
        leg: np.asarray(geom.hip_position[leg])
        + foot_in_hip(geom, leg, *leg_angles(joint_positions, leg))
        for leg in names.LEGS
    }


def legs_for_torso_pose(
    geom: LegGeometry, joint_positions: Mapping[str, float], pose: TorsoPose
) -> dict[str, float]:
    """All 12 leg joints that move the torso by ``pose`` with every foot where it is: each foot,
    fixed in the world, expressed in the new base_link, then the leg IK. Raises LegIKError
    (naming the leg) when a foot leaves its leg's reach or limits."""
    rotation, shift = pose.transform()
    feet = feet_in_base(geom, joint_positions)
    return legs_for_feet(geom, {leg: rotation.T @ (foot - shift) for leg, foot in feet.items()})


def base_motion_from_feet(feet_then: Mapping[str, np.ndarray], feet_now: Mapping[str, np.ndarray]):
    """(R, t): the present base_link in an earlier one, from the feet (planted, so fixed in the
    world) seen in both: ``feet_then[leg] = R feet_now[leg] + t`` in the least-squares sense
    (Kabsch over the feet). A squat by h gives R = I, t = (0, 0, -h)."""
    legs = sorted(feet_then)
    a = np.array([np.asarray(feet_now[leg], dtype=float) for leg in legs])
    b = np.array([np.asarray(feet_then[leg], dtype=float) for leg in legs])
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rotation, cb - rotation @ ca


def support_polygon(feet_xy: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """The convex support polygon of the feet (N, 2) as its edges: (a corner, the edge's
    inward unit normal) each, counter-clockwise (for ``polygon_margin``)."""
    pts = np.asarray(feet_xy, dtype=float)
    c = pts.mean(axis=0)
    order = np.argsort(np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]))
    hull = pts[order]  # four feet round the body: convex, counter-clockwise
    edges = []
    for a, b in zip(hull, np.roll(hull, -1, axis=0), strict=True):
        edge = b - a
        edges.append((a, np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)))  # inward: CCW
    return tuple(edges)


def polygon_margin(polygon, point_xy) -> float:
    """Signed distance (m) from ``point_xy`` to the edges of a ``support_polygon``."""
    p = np.asarray(point_xy, dtype=float)
    return min(float(normal @ (p - a)) for a, normal in polygon)


def support_margin(feet_xy: np.ndarray, point_xy) -> float:
    """Signed distance (m) from ``point_xy`` to the edges of the convex support polygon of the
    feet (N, 2): positive inside, negative outside. Static stability asks the centre of mass's
    ground projection to be inside with a margin."""
    return polygon_margin(support_polygon(feet_xy), point_xy)


def static_margin(
    robot: RobotModel,
    geom: LegGeometry,
    joint_positions: Mapping[str, float],
    pose: TorsoPose = TorsoPose(),
    arm_positions: Mapping[str, float] | None = None,
) -> float:
    """Static stability of a torso pose, feet planted and the present base_link level: the
    signed distance (m) of the whole robot's centre of mass, projected along gravity, to the
    edges of the feet's support polygon (positive inside). ``arm_positions``: the arm's joints
    in that pose (default: as in ``joint_positions``)."""
    import pinocchio as pin

    legs = legs_for_torso_pose(geom, joint_positions, pose)
    q = robot.q_from_joints({**joint_positions, **(arm_positions or {}), **legs})
    com = pin.centerOfMass(robot.model, robot.model.createData(), q)  # in the new base_link
    rotation, shift = pose.transform()
    com_now = rotation @ com + shift
    feet = feet_in_base(geom, joint_positions)
    return support_margin(np.array([f[:2] for f in feet.values()]), com_now[:2])


def legs_for_feet(
    geom: LegGeometry, feet: Mapping[str, np.ndarray], check_limits: bool = True
) -> dict[str, float]:
    """The 12 leg joints putting each foot at ``feet[leg]`` (base_link): the one leg IK."""
    out = {}
    for leg, foot in feet.items():
        hip = np.asarray(foot, dtype=float) - np.asarray(geom.hip_position[leg])
        out[f"{leg}_haa"], out[f"{leg}_hfe"], out[f"{leg}_kfe"] = leg_joints_for_foot(
            geom, leg, hip, check_limits
        )
    return out
