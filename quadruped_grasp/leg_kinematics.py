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

    @classmethod
    def from_robot_model(cls, robot: RobotModel) -> LegGeometry:
        model = robot.model
        lateral, lower, upper = {}, {}, {}
        l1 = l2 = None
        for leg in names.LEGS:
            hfe = model.getJointId(f"{leg}_hfe")
            kfe = model.getJointId(f"{leg}_kfe")
            lateral[leg] = float(model.jointPlacements[hfe].translation[1])
            l1 = float(np.linalg.norm(model.jointPlacements[kfe].translation))
            foot = model.frames[robot.frame_id(f"{leg}_foot")]
            l2 = float(np.linalg.norm(foot.placement.translation))
        lim = robot.limits(names.LEG_JOINTS)
        for j, lo, hi in zip(lim.names, lim.lower, lim.upper, strict=True):
            lower[j], upper[j] = float(lo), float(hi)
        return cls(l1, l2, foot_radius(), lateral, lower, upper)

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
    f_x = foot_x
    d = math.hypot(f_x, f_z)
    if f_z >= 0.0 or d >= geom.l1 + geom.l2 or d <= abs(geom.l1 - geom.l2) + 1e-6:
        raise LegIKError(
            f"hip height {hip_height:.3f} m is outside leg {leg}'s reach "
            f"(foot {d:.3f} m from the hip, legs {geom.l1 + geom.l2:.3f} m)"
        )
    kfe = math.pi - math.acos((geom.l1**2 + geom.l2**2 - d * d) / (2.0 * geom.l1 * geom.l2))
    hfe = math.atan2(-f_x, -f_z) + math.acos((geom.l1**2 + d * d - geom.l2**2) / (2 * geom.l1 * d))
    for joint, value in ((f"{leg}_hfe", hfe), (f"{leg}_kfe", kfe), (f"{leg}_haa", haa)):
        if not geom.lower[joint] - 1e-9 <= value <= geom.upper[joint] + 1e-9:
            raise LegIKError(
                f"hip height {hip_height:.3f} m needs {joint} = {value:.3f} rad, outside "
                f"[{geom.lower[joint]:.2f}, {geom.upper[joint]:.2f}]"
            )
    return haa, hfe, kfe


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
        haa = float(joint_positions.get(f"{leg}_haa", 0.0))
        hfe = float(joint_positions[f"{leg}_hfe"])
        kfe = float(joint_positions[f"{leg}_kfe"])
        out[f"{leg}_haa"], out[f"{leg}_hfe"], out[f"{leg}_kfe"] = leg_joints_for_height(
            geom, leg, hip_height, geom.foot_x(hfe, kfe), haa
        )
    return out


def current_hip_height(geom: LegGeometry, joint_positions: Mapping[str, float]) -> float:
    """Mean hip height over the four legs from their joint angles (feet on flat ground)."""
    heights = [
        hip_height_from_joints(
            geom,
            leg,
            float(joint_positions.get(f"{leg}_haa", 0.0)),
            float(joint_positions[f"{leg}_hfe"]),
            float(joint_positions[f"{leg}_kfe"]),
        )
        for leg in names.LEGS
    ]
    return float(np.mean(heights))
