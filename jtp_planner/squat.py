"""The arm's dexterous workspace and the squat that brings a low target into it (Sec. 3.3).

Dexterous workspace D (in {O_0}): the cylindrical sector

    r_min <= hypot(X, Y) <= r_max,  |atan2(Y, X)| <= azimuth_max,  z_min <= Z <= z_max

chosen so that every point of it admits a grasp from above for every approach pitch in
[-90 deg, -60 deg] with all joints at least 0.05 rad inside their limits (``check_workspace``
and a test verify this on a 2 cm grid). Its lower edge z_min is the paper's Z_max ("the edge
of the dexterous workspace in the vertical direction").

Squat: when Z_r < z_min the body lowers by Delta Z = Z_max - Z_r (+ a small margin) so that
the target enters D: Z_ref = Z_lt(t) - Delta Z is the new hip height, each leg's joints come
from eq. 24-25 (quadruped_grasp.leg_kinematics), and the hips move at v_h = h / t, t being the arm trajectory's
duration, so base and arm arrive together. The legs follow eq. 15 on the same time stamps.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from jtp_planner.kinematics import ArmKinematics
from quadruped_grasp import names
from quadruped_grasp.grasp_pose import approach_yaw
from quadruped_grasp.leg_kinematics import (
    LegGeometry,
    LegIKError,
    current_hip_height,
    legs_for_hip_height,
)


@dataclass(frozen=True)
class DexterousWorkspace:
    r_min: float = 0.45
    r_max: float = 0.90
    azimuth_max: float = math.radians(60.0)
    z_min: float = -0.55  # the paper's Z_max: lower edge in the vertical direction
    z_max: float = 0.05
    pitch_range: tuple[float, float] = (-math.pi / 2, -math.pi / 3)  # approach pitches covered
    joint_margin: float = 0.05

    def contains(self, p) -> np.ndarray | bool:
        p = np.asarray(p, dtype=float)
        r = np.hypot(p[..., 0], p[..., 1])
        a = np.abs(np.arctan2(p[..., 1], p[..., 0]))
        ok = (
            (r >= self.r_min - 1e-9)
            & (r <= self.r_max + 1e-9)
            & (a <= self.azimuth_max + 1e-9)
            & (p[..., 2] >= self.z_min - 1e-9)
            & (p[..., 2] <= self.z_max + 1e-9)
        )
        return bool(ok) if ok.ndim == 0 else ok

    def horizontal_grid(self, step: float) -> np.ndarray:
        """(N, 2) X, Y points of a ``step`` grid inside the sector (Fig. 9's x-y plane)."""
        xs = np.arange(-self.r_max, self.r_max + 1e-9, step)
        gx, gy = np.meshgrid(xs, xs, indexing="ij")
        p = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, self.z_min)], axis=1)
        return p[self.contains(p)][:, :2]

    def grid(self, step: float) -> np.ndarray:
        """(N, 3) points of a ``step`` grid inside D."""
        xy = self.horizontal_grid(step)
        zs = np.arange(self.z_min, self.z_max + 1e-9, step)
        return np.concatenate([np.column_stack([xy, np.full(len(xy), z)]) for z in zs])


def check_workspace(kin: ArmKinematics, ws: DexterousWorkspace, step: float = 0.02) -> np.ndarray:
    """Grid points of D that violate its definition (empty when D is consistent)."""
    p = ws.grid(step)
    ok = np.ones(len(p), dtype=bool)
    for pitch in np.linspace(ws.pitch_range[0], ws.pitch_range[1], 4):
        thetas, reach = kin.ik_candidates(p, pitch, 0.0, approach_yaw(p[:, 0], p[:, 1]))
        ok &= (reach & kin.within_limits(thetas, ws.joint_margin)).any(axis=1)
    return p[~ok]


@dataclass(frozen=True)
class SquatConfig:
    workspace: DexterousWorkspace = DexterousWorkspace()
    margin: float = 0.03  # m: the target ends this far above the lower edge, inside D
    min_hip_height: float = 0.35  # m: lowest hip height allowed (torso clearance)
    max_hip_height: float = 0.66


@dataclass(frozen=True)
class SquatPlan:
    delta_z: float  # Delta Z = Z_max - Z_r (+ margin), metres the hips go down
    hip_height_now: float  # Z_lt(t)
    hip_height_ref: float  # Z_ref = Z_lt(t) - Delta Z
    leg_goal: dict[str, float]  # the 12 leg joints at Z_ref (eq. 24-25)
    duration: float  # t: the arm trajectory's duration
    hip_speed: float  # v_h = h / t
    fractions: np.ndarray | None = None  # progress of the legs at each arm waypoint (0..1]

    def leg_waypoints(self, leg_now: Mapping[str, float]) -> np.ndarray:
        """Eq. 15 for the legs: one 12-joint vector (names.LEG_JOINTS order) per arm waypoint.

        The legs interpolate in joint space from ``leg_now`` to ``leg_goal`` at the arm
        waypoints' time fractions, so base and arm arrive together.
        """
        if self.fractions is None:
            raise ValueError("squat plan has no time fractions yet (plan the arm first)")
        start = np.array([leg_now[j] for j in names.LEG_JOINTS])
        goal = np.array([self.leg_goal[j] for j in names.LEG_JOINTS])
        f = np.clip(np.asarray(self.fractions, dtype=float), 0.0, 1.0)[:, None]
        return start + (goal - start) * f


def required_drop(target_z: float, config: SquatConfig) -> float:
    """Delta Z (>= 0) that brings a target at ``target_z`` to the workspace's lower edge."""
    edge = config.workspace.z_min + config.margin
    return max(0.0, edge - target_z)


def plan_squat(
    target_z: float,
    leg_joints: Mapping[str, float],
    geom: LegGeometry,
    config: SquatConfig,
    duration: float = 1.0,
) -> SquatPlan:
    """Squat for a target at ``target_z`` in {O_0}; raises LegIKError when it cannot."""
    if not math.isfinite(target_z):
        raise LegIKError("target height is not finite")
    now = current_hip_height(geom, leg_joints)
    drop = required_drop(target_z, config)
    ref = now - drop
    if ref < config.min_hip_height - 1e-9:
        raise LegIKError(
            f"target {target_z:.3f} m needs the hips at {ref:.3f} m, below the lowest allowed "
            f"{config.min_hip_height:.2f} m"
        )
    ref = min(ref, config.max_hip_height)
    goal = legs_for_hip_height(geom, leg_joints, ref)
    duration = max(float(duration), 1e-3)
    return SquatPlan(drop, now, ref, goal, duration, (now - ref) / duration)
