"""Algorithm 1 (high-visibility motion planning), one plan: a pure function of its inputs.

    plan = make_plan(PlanContext(...), theta_real, grasp, leg_joints, now)

Step 1 IK (eq. 13-14, ``kinematics.solve_ik``), with the squat when Z_r is below the dexterous
workspace (eq. 24-25, ``squat.plan_squat``), and when the arm with the squat cannot reach, the
whole body's lean over planted feet (``whole_body``; the lean moves on the arm's waypoints and
its waypoints that lose the target get eq. 22 with the torso's yaw and pitch too); step 2
eq. 15 (``interpolation``); step 3 the
tool-to-target distance d; steps 5-12 per waypoint while d >= d_min (``visibility``, eq. 16-23);
within d_min (steps 13-19) the waypoints stay as eq. 15 made them. Not in the paper: eq. 15 ends
at a pre-grasp pose back along the grasp's approach axis and the jaw descends along the axis
from there (``pregrasp``; eq. 22 leaves the descent alone). Nothing here has state: the
phase machine (``planner``) decides when to plan and what to aim at (``target_estimator``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from jtp_planner.interpolation import ReplanPolicy, TimingConfig, interpolate_joints, segment_times
from jtp_planner.kinematics import ArmKinematics, IKResult
from jtp_planner.pregrasp import (
    Descent,
    PregraspConfig,
    along_axis_times,
    approach_axis,
    plan_descent,
)
from jtp_planner.squat import SquatConfig, SquatPlan, plan_squat, required_drop
from jtp_planner.visibility import (
    OptStatus,
    VisibilityConfig,
    VisibilityOptimizer,
    WaypointResult,
)
from jtp_planner.whole_body import (
    MARGIN_TOL,
    Stance,
    TorsoGoal,
    WholeBody,
    WholeBodyConfig,
    WholeBodyError,
    with_gaze,
)
from quadruped_grasp import names
from quadruped_grasp.approach import D_MIN_M
from quadruped_grasp.grasp_pose import GraspPose
from quadruped_grasp.leg_kinematics import LegGeometry, LegIKError
from quadruped_grasp.params import param
from quadruped_grasp.wire import RejectionKind


@dataclass(frozen=True)
class PlanConfig:
    """What one Algorithm-1 plan depends on."""

    policy: ReplanPolicy = ReplanPolicy()
    timing: TimingConfig = TimingConfig()
    visibility: VisibilityConfig = VisibilityConfig()
    squat: SquatConfig = SquatConfig()
    whole_body: WholeBodyConfig = WholeBodyConfig()
    pregrasp: PregraspConfig = PregraspConfig()
    optimise_visibility: bool = field(
        default=True, metadata=param("eq. 22 on waypoints that lose the target (false: eq. 15)")
    )
    d_min: float = field(
        default=D_MIN_M,
        metadata=param("m: tool-to-target distance below which replanning stops", min=0.0),
    )


@dataclass(frozen=True)
class Plan:
    """One Algorithm-1 plan: waypoints (eq. 15 + eq. 22 replacements) and their times."""

    start_time: float
    start: np.ndarray  # theta_real the plan starts from
    waypoints: np.ndarray  # (alpha, 5)
    times: np.ndarray  # (alpha,) seconds from start_time
    targets: np.ndarray  # (alpha, 3) target in {O_0} at each waypoint's time
    distances: np.ndarray  # (alpha,) tool-to-target distance at each waypoint
    goal: np.ndarray
    grasp: GraspPose
    squat: SquatPlan | None
    statuses: tuple[OptStatus | None, ...]  # None: not checked (d < d_min)
    optimised: tuple[WaypointResult, ...] = ()  # eq. 22's result at every checked waypoint
    torso: TorsoPlan | None = None  # a whole-body plan's lean (then ``squat`` is None)
    descent_start: int | None = None  # index of the descent's first waypoint (None: no descent)

    @property
    def end_time(self) -> float:
        return self.start_time + float(self.times[-1])

    @property
    def duration(self) -> float:
        return float(self.times[-1])


@dataclass(frozen=True)
class TorsoPlan:
    """A whole-body plan's torso: its pose in the stance frame N at each arm waypoint (eq. 15 in
    pose coordinates from ``start`` to ``goal.pose``, plus eq. 22's torso variables where they
    were used), the 12 leg joints there (per-leg IK) and the static stability margins."""

    goal: TorsoGoal
    start: np.ndarray  # (6,) the torso pose the plan starts from
    poses: np.ndarray  # (alpha, 6)
    legs: np.ndarray  # (alpha, 12), names.LEG_JOINTS order
    margins: np.ndarray  # (alpha,) m
    gazed: int = 0  # waypoints where eq. 22 turned the torso


class PlanningError(Exception):
    """A grasp the planner cannot execute; the message is the logged reason."""

    def __init__(self, kind: RejectionKind, message: str):
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class PlanContext:
    """The models a plan is made with (built once by the planner)."""

    config: PlanConfig
    kin: ArmKinematics
    optimizer: VisibilityOptimizer
    legs: LegGeometry
    whole_body: WholeBody | None = None  # None: the paper's squat only


def solve_goal(
    ctx: PlanContext, grasp: GraspPose, seed: np.ndarray, leg_joints: Mapping[str, float] | None
) -> tuple[IKResult, SquatPlan | None]:
    """Step 1 (eq. 14), with the squat when Z_r is below the dexterous workspace."""
    squat = None
    target = grasp
    cfg = ctx.config
    if required_drop(grasp.z, cfg.squat) > 0.0:
        if leg_joints is None:
            raise PlanningError(
                RejectionKind.NO_LEG_STATE,
                "target below the arm's workspace and no leg joint state",
            )
        try:
            squat = plan_squat(grasp.z, leg_joints, ctx.legs, cfg.squat)
        except LegIKError as exc:
            raise PlanningError(
                RejectionKind.SQUAT_IMPOSSIBLE, f"squat impossible: {exc}"
            ) from None
        target = grasp.translated(dz=squat.delta_z)
    ik = ctx.kin.solve_ik(target, seed=seed)
    if not ik.ok:
        raise PlanningError(
            RejectionKind.UNREACHABLE, f"grasp pose unreachable ({ik.status.value}): {ik.reason}"
        )
    return ik, squat


def solve_lean(
    ctx: PlanContext,
    grasp: GraspPose,
    seed: np.ndarray,
    leg_joints: Mapping[str, float],
    warm: np.ndarray | None,
    why: PlanningError | None,
) -> tuple[Stance, TorsoGoal]:
    """Step 1 for the whole body: the torso's goal pose (``whole_body.WholeBody.solve``);
    ``why``: the arm's own failure, named in the error when leaning fails too."""
    wb = ctx.whole_body
    stance = wb.stance(leg_joints)
    try:
        return stance, wb.solve(stance, grasp, seed, warm)
    except WholeBodyError as exc:
        kind = RejectionKind.UNREACHABLE if why is None else why.kind
        prefix = "" if why is None else f"{why}; "
        now = ", ".join(f"{v:.3f}" for v in stance.pose)
        raise PlanningError(kind, f"{prefix}leaning: {exc}; torso now at ({now})") from None


def _waypoints(
    ctx: PlanContext, theta_real: np.ndarray, goal: np.ndarray, descent: Descent | None
) -> tuple[np.ndarray, int]:
    """Step 2: eq. 15 to ``goal``, or to the pre-grasp pose and then the descent (no eq. 15
    part when the tool is already descending); and how many of them are eq. 15's."""
    alpha = ctx.config.policy.alpha
    if descent is None:
        return interpolate_joints(theta_real, goal, alpha), alpha
    if descent.pregrasp is None:
        return descent.waypoints, 0
    head = interpolate_joints(theta_real, descent.pregrasp, alpha)
    return np.vstack([head, descent.waypoints]), alpha


def _lean_waypoints(
    ctx: PlanContext,
    stance: Stance,
    goal: TorsoGoal,
    theta_real: np.ndarray,
    grasp: GraspPose,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Descent | None, float, int]:
    """Eq. 15 for arm and torso together, then the descent with the torso at its goal: (arm
    waypoints, torso poses, targets in each waypoint's {O_0}, the target in the stance frame,
    the descent, its start depth, how many waypoints are eq. 15's). The torso reaches its k-th
    pose with the arm's k-th waypoint; with no eq. 15 part (the tool already descending) it
    moves on with the descent."""
    wb = ctx.whole_body
    target_n = wb.to_stance(stance, grasp.position)
    # the tool now, seen from {O_0} at the goal's torso pose, where the descent is planned
    tool_n = wb.to_stance(stance, ctx.kin.tool_point(theta_real))
    to_grasp = goal.grasp.position - wb.point_in_arm(goal.pose, tool_n)
    descent = plan_descent(ctx.kin, ctx.config.pregrasp, goal.grasp, goal.ik.theta, to_grasp)
    wps, n_approach = _waypoints(ctx, theta_real, goal.ik.theta, descent)
    frac = np.minimum(np.arange(1, len(wps) + 1) / (n_approach or len(wps)), 1.0)
    poses = wb.waypoint_poses(stance.pose, goal.pose, frac)
    targets = np.array([wb.point_in_arm(p, target_n) for p in poses])
    return wps, poses, targets, target_n, descent, _start_depth(ctx, descent, to_grasp), n_approach


def make_plan(
    ctx: PlanContext,
    theta_real: np.ndarray,
    grasp: GraspPose,
    leg_joints: Mapping[str, float] | None,
    now: float,
    lean: np.ndarray | None = None,
) -> Plan:
    """Algorithm 1's plan from ``theta_real`` for ``grasp`` starting at ``now``; raises
    PlanningError (with its kind) when the grasp cannot be planned. ``lean``: the torso goal
    of the approach's earlier plan (an approach that leans goes on leaning, warm-started)."""
    cfg = ctx.config
    leaning = ctx.whole_body is not None and cfg.whole_body.whole_body
    if lean is not None and leaning and leg_joints is not None:
        return _lean_plan(ctx, theta_real, grasp, leg_joints, now, lean, None)
    try:
        ik, squat = solve_goal(ctx, grasp, theta_real, leg_joints)
    except PlanningError as exc:
        lean_may_help = exc.kind in (RejectionKind.UNREACHABLE, RejectionKind.SQUAT_IMPOSSIBLE)
        if not (leaning and lean_may_help and leg_joints is not None):
            raise
        return _lean_plan(ctx, theta_real, grasp, leg_joints, now, None, exc)
    goal = ik.theta
    drop = 0.0 if squat is None else squat.delta_z
    final = grasp.translated(dz=drop)  # the grasp in {O_0} once the squat is done
    to_grasp = final.position - ctx.kin.tool_point(theta_real)
    descent = plan_descent(ctx.kin, cfg.pregrasp, final, goal, to_grasp)
    start_depth = _start_depth(ctx, descent, to_grasp)
    wps, n_approach = _waypoints(ctx, theta_real, goal, descent)  # step 2, eq. 15
    # During a squat the target rises in {O_0} as the hips go down at v_h = h / t, i.e. in
    # proportion to time (to the pre-grasp pose's time when there is one): estimate the
    # waypoint times first, then place the targets.
    frac = np.arange(1, len(wps) + 1) / len(wps)
    for _ in range(2):
        targets = grasp.position[None, :] + np.outer(frac, [0.0, 0.0, drop])
        distances = np.linalg.norm(ctx.kin.tool_point(wps) - targets, axis=1)  # step 3
        times = _plan_times(ctx, theta_real, wps, distances, descent, start_depth)
        frac = _squat_fractions(times, n_approach)
    targets = grasp.position[None, :] + np.outer(frac, [0.0, 0.0, drop])
    statuses, optimised, distances = _optimise_waypoints(ctx, wps, targets, distances, n_approach)
    times = _plan_times(ctx, theta_real, wps, distances, descent, start_depth)
    if squat is not None:
        # The legs follow eq. 15 at the fractions the targets were placed with, on the
        # arm's time stamps: base and arm arrive together, v_h = h / t on average.
        squat = SquatPlan(
            squat.delta_z,
            squat.hip_height_now,
            squat.hip_height_ref,
            squat.leg_goal,
            float(times[-1]),
            squat.delta_z / float(times[max(n_approach, 1) - 1]),
            frac.copy(),
        )
    return Plan(
        now,
        np.asarray(theta_real, dtype=float).copy(),
        wps,
        times,
        targets,
        distances,
        goal,
        grasp,
        squat,
        tuple(statuses),
        tuple(optimised),
        descent_start=None if descent is None else n_approach,
    )


def _plan_times(
    ctx: PlanContext,
    theta_real: np.ndarray,
    wps: np.ndarray,
    distances: np.ndarray,
    descent: Descent | None,
    start_depth: float,
    legs: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """The time law (``segment_times``) on every waypoint, the legs' joints too when ``legs``
    = (now, per waypoint) are given (base and arm arrive together); the descent's at most
    ``descent_speed`` along the axis (from ``start_depth``, where it starts)."""
    cfg = ctx.config
    start, path = theta_real, wps
    if legs is not None:
        start, path = np.concatenate([theta_real, legs[0]]), np.hstack([wps, legs[1]])
    times = segment_times(start, path, distances, cfg.timing)
    if descent is None:
        return times
    dt = np.diff(np.concatenate([[0.0], times]))
    m = len(descent.waypoints)
    dt[-m:] = np.maximum(
        dt[-m:], along_axis_times(descent, start_depth, cfg.pregrasp.descent_speed)
    )
    return np.cumsum(dt)


def _start_depth(ctx: PlanContext, descent: Descent | None, tool_to_grasp: np.ndarray) -> float:
    """How far along the axis the descent starts: the pre-grasp pose, or where the tool is."""
    if descent is None or descent.pregrasp is not None:
        return ctx.config.pregrasp.pregrasp_distance
    return float(tool_to_grasp @ approach_axis(ctx.kin, descent.waypoints[-1]))


def _squat_fractions(times: np.ndarray, n_approach: int) -> np.ndarray:
    """How far the squat has gone at each waypoint: in proportion to time, done when eq. 15
    reaches the pre-grasp pose (with no eq. 15 part: at the descent's end)."""
    end = float(times[n_approach - 1]) if n_approach else float(times[-1])
    return np.minimum(times / end, 1.0)


def _optimise_waypoints(
    ctx: PlanContext,
    wps: np.ndarray,
    targets: np.ndarray,
    distances: np.ndarray,
    n_approach: int,
    torso: Callable[[int, WaypointResult], WaypointResult] | None = None,
) -> tuple[list[OptStatus | None], list[WaypointResult], np.ndarray]:
    """Steps 5-12 on every waypoint of eq. 15's part (the first ``n_approach``; the descent
    after them stays on the axis) with d >= d_min (``wps`` and, through ``torso``, the
    targets change in place): eq. 16, eq. 22 when out of view, warm-started by the previous
    waypoint's correction. ``torso(k, result)``: a whole-body plan's second try with the
    torso's variables. Returns (statuses, results, distances after)."""
    cfg = ctx.config
    statuses: list[OptStatus | None] = [None] * len(wps)
    optimised: list[WaypointResult] = []
    if not cfg.optimise_visibility:
        return statuses, optimised, distances
    correction = np.zeros(5)
    for k in range(n_approach):
        if distances[k] < cfg.d_min:  # steps 14-19: no optimisation near the target
            continue
        res = ctx.optimizer.process(wps[k], targets[k], x0=wps[k] + correction)
        if torso is not None and not res.in_view:
            res = torso(k, res)
        optimised.append(res)
        statuses[k] = res.status
        if res.status in (OptStatus.OPTIMISED, OptStatus.IMPROVED):
            correction = res.theta - wps[k]
            wps[k] = res.theta
        else:
            correction = np.zeros(5)
    after = distances.copy()
    if n_approach:
        head = slice(0, n_approach)
        after[head] = np.linalg.norm(ctx.kin.tool_point(wps[head]) - targets[head], axis=1)
    return statuses, optimised, after


def _lean_plan(
    ctx: PlanContext,
    theta_real: np.ndarray,
    grasp: GraspPose,
    leg_joints: Mapping[str, float],
    now: float,
    warm: np.ndarray | None,
    why: PlanningError | None,
) -> Plan:
    """A whole-body plan: the torso's goal, eq. 15 for arm and torso, steps 5-12 with the
    torso's yaw and pitch where the arm alone loses the target, per-leg IK and the stability
    check at every waypoint, times under the joint speed limit for arm and legs."""
    cfg, wb = ctx.config, ctx.whole_body
    margin_needed = cfg.whole_body.stability_margin - MARGIN_TOL
    stance, goal = solve_lean(ctx, grasp, theta_real, leg_joints, warm, why)
    wps, poses, targets, target_n, descent, start_depth, n_approach = _lean_waypoints(
        ctx, stance, goal, theta_real, grasp
    )
    distances = np.linalg.norm(ctx.kin.tool_point(wps) - targets, axis=1)
    gazed = 0

    def torso(k: int, res: WaypointResult) -> WaypointResult:
        nonlocal gazed
        leaned, delta = ctx.optimizer.process_with_torso(
            wps[k], wb.gaze_freedom(poses[k], target_n), x0=res.theta
        )
        if leaned.status is OptStatus.FALLBACK or leaned.angle_after >= res.angle_after:
            return res
        pose = with_gaze(poses[k], delta)
        try:
            stable = wb.margin(stance, pose, leaned.theta) >= margin_needed
        except LegIKError:
            stable = False
        if not stable:
            return res
        poses[k], targets[k] = pose, wb.point_in_arm(pose, target_n)
        gazed += 1
        return leaned

    statuses, optimised, distances = _optimise_waypoints(
        ctx, wps, targets, distances, n_approach, torso
    )
    legs, margins = [], []
    for k, pose in enumerate(poses):
        try:
            joints = wb.legs_at(stance, pose)
        except LegIKError as exc:
            raise PlanningError(
                RejectionKind.UNREACHABLE, f"leaning: waypoint {k + 1}'s torso pose: {exc}"
            ) from None
        margin = wb.margin(stance, pose, wps[k], joints)
        if margin < margin_needed:
            raise PlanningError(
                RejectionKind.UNREACHABLE,
                f"leaning: waypoint {k + 1} statically unstable ({margin * 100:.1f} cm)",
            )
        legs.append([joints[j] for j in names.LEG_JOINTS])
        margins.append(margin)
    legs = np.array(legs)
    legs_now = np.array([leg_joints[j] for j in names.LEG_JOINTS])
    # the legs under the same joint speed law as the arm: base and arm arrive together
    times = _plan_times(ctx, theta_real, wps, distances, descent, start_depth, (legs_now, legs))
    torso_plan = TorsoPlan(goal, stance.pose, poses, legs, np.array(margins), gazed)
    return Plan(
        now,
        np.asarray(theta_real, dtype=float).copy(),
        wps,
        times,
        targets,
        distances,
        goal.ik.theta,
        grasp,
        None,
        tuple(statuses),
        tuple(optimised),
        torso_plan,
        descent_start=None if descent is None else n_approach,
    )
