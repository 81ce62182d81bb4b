"""Whole-body reach with the feet planted (issue 18, item 1): the squat generalised.

The paper moves the body only up and down (eq. 24-25, ``squat``). Here the torso's whole pose
over planted feet -- a shift x, y, the hip height z, roll, pitch, yaw -- is chosen together with
the arm's IK when a grasp is out of the arm's reach even with the squat:

    min  sum_i (P_i / s_i)^2                         (the smallest lean, s: WholeBodyConfig)
    s.t. the wrist within a2 + a3 - reach_slack of the shoulder   (eq. 14 has a solution),
             at the grasp and lift_height above it (the lift after the grasp)
         r_min <= hypot(X', Y'),  |atan2(Y', X')| <= azimuth_max,  Z' <= z_max   (D, squat.py)
         the approach within max_approach_error of the requested one (a 5-DoF arm reaches
             only approaches in the vertical plane through the target, eq. 13)
         every leg joint 0.05 rad inside its limits, every foot inside its leg's reach
         the whole robot's centre of mass over the support polygon by stability_margin
         P within its bounds (the hip height within the squat's)

with G' = (X', Y', Z') the grasp seen from the arm base at pose P, solved with SLSQP. P is the
base_link pose in the *stance frame* N: the frame the robot stands in (level, at the nominal hip
height, over the feet's standing places), found from the feet (``base_motion_from_feet``), so
that a plan made after part of the lean (a replan) aims at the same goal. Each torso pose gets
its own per-leg IK (``quadruped_grasp.leg_kinematics.legs_for_feet``, the one leg IK); static
stability is the same support-polygon margin the crawl keeps (``support_polygon``, made once
per stance).

Along a plan the torso moves from its present pose to the goal on the arm's time stamps (eq. 15
in pose coordinates). Waypoints that lose the target get eq. 22 with two torso variables more
(the yaw and pitch about the base, ``VisibilityOptimizer.process_with_torso``), each waypoint's
lean checked for stability (``Leaning.at``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from jtp_planner.kinematics import ArmKinematics, IKResult
from jtp_planner.squat import SquatConfig
from jtp_planner.visibility import TorsoFreedom
from quadruped_grasp import names
from quadruped_grasp.grasp_pose import GraspPose, approach_yaw, rot_y, rot_z
from quadruped_grasp.leg_kinematics import (
    LegGeometry,
    LegIKError,
    base_motion_from_feet,
    feet_in_base,
    legs_for_feet,
    polygon_margin,
    rotation_rpy,
    rpy_from_rotation,
    support_polygon,
)
from quadruped_grasp.params import param
from quadruped_grasp.robot_model import NOMINAL_TORSO_HEIGHT
from quadruped_grasp.standing import standing_joint_positions

LEG_JOINT_MARGIN = 0.05  # rad: every leg joint this far inside its limits at a planned pose
FEASIBLE_TOL = 1e-4  # a lean's constraints may end this far below 0 (SLSQP's own tolerance)
MARGIN_TOL = 1e-3  # m a planned pose's stability margin may fall short of stability_margin
REACH_RELIEF = 0.01  # m of reach_slack a replan's earlier goal may use before it is re-solved


@dataclass(frozen=True)
class WholeBodyConfig:
    whole_body: bool = field(
        default=True,
        metadata=param(
            "lean the torso (shift, height, roll, pitch, yaw over planted feet) when the arm "
            "with the squat cannot reach a grasp (false: the paper's squat only)"
        ),
    )
    torso_shift_x: float = field(
        default=0.15, metadata=param("m: the torso's shift forward/back in the stance", min=0.0)
    )
    torso_shift_y: float = field(
        default=0.08, metadata=param("m: the torso's shift sideways in the stance", min=0.0)
    )
    torso_roll: float = field(default=0.12, metadata=param("rad: the torso's roll", min=0.0))
    torso_pitch: float = field(default=0.25, metadata=param("rad: the torso's pitch", min=0.0))
    torso_yaw: float = field(default=0.35, metadata=param("rad: the torso's yaw", min=0.0))
    stability_margin: float = field(
        default=0.05,
        metadata=param(
            "m: the centre of mass stays this far inside the feet's support polygon", min=0.0
        ),
    )
    reach_slack: float = field(
        default=0.03,
        metadata=param("m: the wrist stays this far inside the arm's stretched reach", min=0.0),
    )
    max_approach_error: float = field(
        default=0.09,
        metadata=param(
            "rad: the leaned arm may approach this far off the requested approach", min=0.0
        ),
    )
    gaze_torso_yaw: float = field(
        default=0.15,
        metadata=param("rad: eq. 22's torso yaw variable at a waypoint, either way", min=0.0),
    )
    gaze_torso_pitch: float = field(
        default=0.10,
        metadata=param("rad: eq. 22's torso pitch variable at a waypoint, either way", min=0.0),
    )
    gaze_torso_weight: float = field(
        default=0.02,
        metadata=param("eq. 22's proximity weight on the torso variables (per rad^2)", min=0.0),
    )
    # the objective's scale of each pose coordinate: a lean of one scale costs 1
    scales: tuple[float, ...] = (0.10, 0.10, 0.15, 0.10, 0.15, 0.30)


class WholeBodyError(ValueError):
    """No torso pose brings the grasp into reach (the reason in the message)."""


class _Unstable(Exception):
    def __init__(self, pose: np.ndarray, theta: np.ndarray):
        super().__init__("unstable with the arm at its goal")
        self.pose, self.theta = pose, theta


@dataclass(frozen=True)
class Stance:
    """The present base_link in the stance frame N, and the planted feet in N."""

    rotation: np.ndarray  # R_NB
    translation: np.ndarray  # t_NB
    feet: dict[str, np.ndarray]  # foot centres in N
    support: tuple = ()  # their support polygon (leg_kinematics.support_polygon), made once

    @property
    def pose(self) -> np.ndarray:
        """The present torso pose P (x, y, z, roll, pitch, yaw) in N."""
        return np.array([*self.translation, *rpy_from_rotation(self.rotation)])


@dataclass(frozen=True)
class TorsoGoal:
    """A whole-body goal: the torso pose, the grasp as the leaned arm sees it, its IK."""

    pose: np.ndarray  # (6,) P in N
    grasp: GraspPose  # in the arm base frame at ``pose`` (an approach the arm can take)
    ik: IKResult
    margin: float  # m: static stability margin at the goal, the arm at ``ik.theta``
    approach_error: float  # rad


def pose_transform(pose) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of base_link in N for a pose vector (x, y, z, roll, pitch, yaw)."""
    p = np.asarray(pose, dtype=float)
    return rotation_rpy(p[3], p[4], p[5]), p[:3].copy()


def feasible_grasp(position, rotation) -> tuple[GraspPose, float]:
    """The grasp a 5-DoF arm can take nearest to (position, rotation) in {O_0}: the yaw from
    eq. 13 (the approach in the vertical plane through the target), the approach projected into
    that plane, the jaw turned as near as it can; and the angle (rad) between the approach
    taken and the one asked."""
    p = np.asarray(position, dtype=float)
    r = np.asarray(rotation, dtype=float)
    a = r[:, 0]
    psi = float(approach_yaw(p[0], p[1]))
    along = a[0] * math.cos(psi) + a[1] * math.sin(psi)
    yaw = psi if along >= 0.0 else psi + math.pi
    pitch = math.atan2(a[2], abs(along))
    frame = rot_z(yaw) @ rot_y(-pitch)
    local = frame.T @ r
    roll = math.atan2(local[2, 1], local[1, 1])
    error = math.acos(max(-1.0, min(1.0, float(frame[:, 0] @ a))))
    return GraspPose(float(p[0]), float(p[1]), float(p[2]), roll, yaw, pitch), error


def with_gaze(pose, delta) -> np.ndarray:
    """``pose`` turned by eq. 22's torso variables ``delta`` = (yaw, pitch)."""
    p = np.array(pose, dtype=float)
    p[5] += float(delta[0])
    p[4] += float(delta[1])
    return p


def level_approach(rotation, pitch: float) -> np.ndarray:
    """The grasp orientation ``rotation`` (stance frame) with its approach's elevation set to
    ``pitch`` and its heading and jaw kept: gdc's grasp pitch ("from above") is measured from
    the arm base, which a pitched torso tilts; the grasp it means is the world's."""
    g = GraspPose.from_position_rotation(np.zeros(3), rotation)
    return GraspPose(0.0, 0.0, 0.0, g.roll, g.yaw, float(pitch)).rotation()


class WholeBody:
    """The torso's pose over planted feet: the frames, the legs, stability, the goal solve."""

    def __init__(
        self,
        kin: ArmKinematics,
        legs: LegGeometry,
        config: WholeBodyConfig | None = None,
        squat: SquatConfig | None = None,
        lift_height: float = 0.0,
    ):
        """``lift_height``: the planner's lift after the grasp (m), which the lean must leave
        within reach too."""
        self.kin = kin
        self.lift_height = float(lift_height)
        self.legs = legs
        self.config = config or WholeBodyConfig()
        squat = squat or SquatConfig()
        robot = kin.robot
        standing = standing_joint_positions()
        base_T_arm = robot.relative_pose(
            robot.q_from_joints(standing), names.BASE_FRAME, names.ARM_BASE_FRAME
        )
        self._r_ba, self._p_ba = base_T_arm.rotation.copy(), base_T_arm.translation.copy()
        self._stand_feet = feet_in_base(legs, standing)
        self._data = robot.model.createData()
        c = self.config
        low_z = squat.min_hip_height - NOMINAL_TORSO_HEIGHT
        high_z = squat.max_hip_height - NOMINAL_TORSO_HEIGHT
        span = (c.torso_shift_x, c.torso_shift_y, None, c.torso_roll, c.torso_pitch, c.torso_yaw)
        self.lower = np.array([-v if v is not None else low_z for v in span])
        self.upper = np.array([v if v is not None else high_z for v in span])
        self.workspace = squat.workspace
        self._reach = kin.geometry.a2 + kin.geometry.a3
        self._leg_reach = legs.l1 + legs.l2

    # --- frames -------------------------------------------------------------------------------
    def stance(self, leg_joints) -> Stance:
        """Where the present base stands in N, from the leg joints (feet planted)."""
        feet = feet_in_base(self.legs, leg_joints)
        rotation, translation = base_motion_from_feet(self._stand_feet, feet)
        planted = {k: rotation @ f + translation for k, f in feet.items()}
        polygon = support_polygon(np.array([f[:2] for f in planted.values()]))
        return Stance(rotation, translation, planted, polygon)

    def arm_frame(self, pose) -> tuple[np.ndarray, np.ndarray]:
        """(R_NA, t_NA): the arm base frame {O_0} in N at torso pose ``pose``."""
        rotation, shift = pose_transform(pose)
        return rotation @ self._r_ba, rotation @ self._p_ba + shift

    def to_stance(self, stance: Stance, point_arm) -> np.ndarray:
        """A point in the present {O_0} expressed in N."""
        return stance.rotation @ (self._r_ba @ np.asarray(point_arm, float) + self._p_ba) + (
            stance.translation
        )

    def point_in_arm(self, pose, point_n) -> np.ndarray:
        """A point of N seen from {O_0} at torso pose ``pose``."""
        rotation, origin = self.arm_frame(pose)
        return rotation.T @ (np.asarray(point_n, dtype=float) - origin)

    def grasp_at(self, stance: Stance, pose, grasp: GraspPose) -> tuple[GraspPose, float]:
        """``grasp`` (present {O_0}) as the arm at torso pose ``pose`` can take it, and the
        approach error (``feasible_grasp``)."""
        rotation, origin = self.arm_frame(pose)
        position_n = self.to_stance(stance, grasp.position)
        rotation_n = level_approach(stance.rotation @ self._r_ba @ grasp.rotation(), grasp.pitch)
        return feasible_grasp(rotation.T @ (position_n - origin), rotation.T @ rotation_n)

    # --- legs, stability ------------------------------------------------------------------------
    def feet_at(self, stance: Stance, pose) -> dict[str, np.ndarray]:
        """The planted feet in base_link at torso pose ``pose``."""
        rotation, shift = pose_transform(pose)
        return {leg: rotation.T @ (f - shift) for leg, f in stance.feet.items()}

    def legs_at(self, stance: Stance, pose, check_limits: bool = True) -> dict[str, float]:
        """The 12 leg joints at torso pose ``pose`` (per-leg IK); LegIKError when impossible."""
        return legs_for_feet(self.legs, self.feet_at(stance, pose), check_limits)

    def margin(self, stance: Stance, pose, theta, legs: dict[str, float] | None = None) -> float:
        """Static stability at ``pose`` with the arm at ``theta``: the centre of mass's
        distance inside the support polygon (m, N is level)."""
        legs = self.legs_at(stance, pose) if legs is None else legs
        arm = dict(zip(names.ARM_JOINTS, np.asarray(theta, dtype=float), strict=True))
        robot = self.kin.robot
        com = pin.centerOfMass(robot.model, self._data, robot.q_from_joints({**legs, **arm}))
        rotation, shift = pose_transform(pose)
        com_n = rotation @ com + shift
        return polygon_margin(stance.support, com_n[:2])  # the polygon of this stance's feet

    def check_leg_limits(self, legs: dict[str, float]) -> float:
        """The smallest distance (rad) of a leg joint inside its limits (negative: outside)."""
        g = self.legs
        return min(min(v - g.lower[j], g.upper[j] - v) for j, v in legs.items())

    # --- the goal ----------------------------------------------------------------------------------
    def _constraints(
        self, stance: Stance, grasp: GraspPose, pose, arm, relief: float = 0.0
    ) -> np.ndarray:
        """The goal's inequality constraints at ``pose`` (all >= 0 when feasible); the centre of
        mass with the arm at ``arm`` (fixed during a solve: the IK inside the loop cost 5x)."""
        cfg, ws, g = self.config, self.workspace, self.kin.geometry
        leaned, error = self.grasp_at(stance, pose, grasp)
        p = leaned.position
        approach = leaned.rotation()[:, 0]
        wrist = p - g.d5 * approach
        reach = math.hypot(math.hypot(wrist[0], wrist[1]), wrist[2] - g.d1)
        # the lift after the grasp (the tool up lift_height in {O_0}, the same orientation)
        lifted = math.hypot(math.hypot(wrist[0], wrist[1]), wrist[2] + self.lift_height - g.d1)
        az = math.atan2(p[1], p[0])
        values = [
            self._reach - cfg.reach_slack + relief - reach,
            self._reach - cfg.reach_slack + relief - lifted,
            math.hypot(p[0], p[1]) - ws.r_min,
            ws.azimuth_max - az,
            ws.azimuth_max + az,
            ws.z_max - p[2],
            cfg.max_approach_error - error,
        ]
        try:
            legs = self.legs_at(stance, pose, check_limits=False)
        except LegIKError:
            return np.array([*values, -1.0, -1.0])
        return np.array(
            [
                *values,
                self.check_leg_limits(legs) - LEG_JOINT_MARGIN,
                self.margin(stance, pose, arm, legs) - cfg.stability_margin,
            ]
        )

    def solve(
        self, stance: Stance, grasp: GraspPose, seed, warm=None, max_iter: int = 40
    ) -> TorsoGoal:
        """The smallest lean that brings ``grasp`` (present {O_0}) into the arm's reach with the
        feet planted and the robot statically stable; WholeBodyError when none does. ``seed``:
        the arm's joints now (the IK's branch choice); ``warm``: a previous goal's pose."""
        if not self.may_reach(grasp):
            raise WholeBodyError(
                f"grasp {np.linalg.norm(grasp.position):.2f} m from the arm base: no lean reaches"
            )
        arm = np.asarray(seed, dtype=float)
        try:
            return self._solve(stance, grasp, seed, warm, max_iter, arm, retry=True)
        except _Unstable as exc:  # the arm at its goal moved the centre of mass: once more
            return self._solve(stance, grasp, seed, exc.pose, max_iter, exc.theta, retry=False)

    def _solve(self, stance, grasp, seed, warm, max_iter, arm, retry: bool) -> TorsoGoal:
        cfg = self.config
        scales = np.asarray(cfg.scales, dtype=float)
        now = stance.pose
        if warm is not None:  # a replan: the goal chosen before stays while it still works
            # (hysteresis: its reach may use REACH_RELIEF of the slack, so a target that moves
            # by millimetres does not move the torso's goal)
            warm = np.clip(np.asarray(warm, dtype=float), self.lower, self.upper)
            if self._constraints(stance, grasp, warm, arm, REACH_RELIEF).min() >= -FEASIBLE_TOL:
                return self.goal(stance, grasp, warm, seed, raise_unstable=retry)
        starts = [np.clip(now if warm is None else warm, self.lower, self.upper)]
        # a second start leaning towards the target: SLSQP from the stand can stall at its
        # (infeasible) minimum-norm point when the reach constraint is far from active
        toward = self.to_stance(stance, grasp.position)[:2]
        lean = np.zeros(6)
        lean[0:2] = (
            0.5 * np.clip(toward / max(np.linalg.norm(toward), 1e-9), -1, 1) * (self.upper[0:2])
        )
        lean[2] = 0.5 * self.lower[2]
        lean[5] = np.clip(math.atan2(toward[1], toward[0]), self.lower[5], self.upper[5])
        starts.append(np.clip(lean, self.lower, self.upper))
        bounds = list(zip(self.lower.tolist(), self.upper.tolist(), strict=True))
        cache: dict[bytes, np.ndarray] = {}

        def cons(x):
            key = np.asarray(x, dtype=float).tobytes()
            if key not in cache:
                cache[key] = self._constraints(stance, grasp, x, arm)
            return cache[key]

        for x0 in starts:  # the first start that succeeds (the warm one, when given)
            res = minimize(
                lambda x: float(np.sum((x / scales) ** 2)),
                x0,
                jac=lambda x: 2.0 * x / scales**2,
                method="SLSQP",
                bounds=bounds,
                constraints=({"type": "ineq", "fun": cons},),
                options={"maxiter": max_iter, "ftol": 1e-6},
            )
            x = np.clip(np.asarray(res.x, dtype=float), self.lower, self.upper)
            if np.all(np.isfinite(x)) and cons(x).min() >= -FEASIBLE_TOL:
                return self.goal(stance, grasp, x, seed, raise_unstable=retry)
        raise WholeBodyError(
            "no torso pose within the bounds brings the grasp into the arm's reach with the "
            f"robot stable (grasp at {np.round(grasp.position, 3).tolist()} in {{O_0}})"
        )

    def goal(
        self, stance: Stance, grasp: GraspPose, pose, seed, raise_unstable: bool = False
    ) -> TorsoGoal:
        """The goal at ``pose``, checked exactly: IK, leg limits, stability."""
        pose = np.asarray(pose, dtype=float)
        leaned, error = self.grasp_at(stance, pose, grasp)
        ik = self.kin.solve_ik(leaned, seed=seed)
        if not ik.ok:
            raise WholeBodyError(f"leaned grasp unreachable ({ik.status.value}): {ik.reason}")
        if self.lift_height > 0.0:
            lift = self.kin.solve_ik(leaned.translated(dz=self.lift_height), seed=ik.theta)
            if not lift.ok:
                raise WholeBodyError(
                    f"the lift after the leaned grasp is unreachable: {lift.reason}"
                )
        try:
            legs = self.legs_at(stance, pose)
        except LegIKError as exc:
            raise WholeBodyError(f"torso pose out of the legs' reach: {exc}") from None
        margin = self.margin(stance, pose, ik.theta, legs)
        if margin < self.config.stability_margin - MARGIN_TOL:
            if raise_unstable:
                raise _Unstable(pose, ik.theta)
            raise WholeBodyError(
                f"torso pose statically unstable: centre of mass {margin * 100:.1f} cm inside "
                f"the support polygon (needs {self.config.stability_margin * 100:.0f} cm)"
            )
        return TorsoGoal(pose, leaned, ik, margin, error)

    def may_reach(self, grasp: GraspPose) -> bool:
        """A quick bound: could any lean within the bounds bring this grasp into reach? (Skips
        the solve for targets metres away.)"""
        shift = math.hypot(self.upper[0], self.upper[1]) + abs(self.lower[2])
        extent = self._reach + self.kin.geometry.d5 + shift + 0.5 * self.upper[5]
        return float(np.linalg.norm(grasp.position)) < extent

    def gaze_freedom(self, pose, target_n) -> TorsoFreedom:
        """Eq. 22's torso variables at a waypoint whose torso stands at ``pose``: the target
        (``target_n``, stance frame) as the arm sees it after the turn, N's height row, the
        bounds (the config's, within the pose bounds)."""
        cfg, pose = self.config, np.asarray(pose, dtype=float)
        target_n = np.asarray(target_n, dtype=float)

        def target(delta):
            return self.point_in_arm(with_gaze(pose, delta), target_n)

        def camera_row(delta):
            rotation, origin = self.arm_frame(with_gaze(pose, delta))
            return rotation[2].copy(), float(origin[2])

        yaw = (
            max(-cfg.gaze_torso_yaw, self.lower[5] - pose[5]),
            min(cfg.gaze_torso_yaw, self.upper[5] - pose[5]),
        )
        pitch = (
            max(-cfg.gaze_torso_pitch, self.lower[4] - pose[4]),
            min(cfg.gaze_torso_pitch, self.upper[4] - pose[4]),
        )
        return TorsoFreedom(target, camera_row, (yaw, pitch), cfg.gaze_torso_weight)

    def waypoint_poses(self, start, goal, fractions) -> np.ndarray:
        """Eq. 15 for the torso: the pose at each waypoint's time fraction (k, 6)."""
        f = np.clip(np.asarray(fractions, dtype=float), 0.0, 1.0)[:, None]
        start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        return start + (goal - start) * f
