"""Algorithm 1 (high-visibility motion planning), one plan: a pure function of its inputs.

    plan = make_plan(PlanContext(...), theta_real, grasp, leg_joints, now)

Step 1 IK (eq. 13-14, ``kinematics.solve_ik``), with the squat when Z_r is below the dexterous
workspace (eq. 24-25, ``squat.plan_squat``); step 2 eq. 15 (``interpolation``); step 3 the
tool-to-target distance d; steps 5-12 per waypoint while d >= d_min (``visibility``, eq. 16-23);
within d_min (steps 13-19) the waypoints stay as eq. 15 made them. Nothing here has state: the
phase machine (``planner``) decides when to plan and what to aim at (``target_estimator``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from jtp_planner.interpolation import ReplanPolicy, TimingConfig, interpolate_joints, segment_times
from jtp_planner.kinematics import ArmKinematics, IKResult
from jtp_planner.squat import SquatConfig, SquatPlan, plan_squat, required_drop
from jtp_planner.visibility import (
    OptStatus,
    VisibilityConfig,
    VisibilityOptimizer,
    WaypointResult,
)
from quadruped_grasp.grasp_pose import D_MIN_M, GraspPose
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

    @property
    def end_time(self) -> float:
        return self.start_time + float(self.times[-1])

    @property
    def duration(self) -> float:
        return float(self.times[-1])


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


def make_plan(
    ctx: PlanContext,
    theta_real: np.ndarray,
    grasp: GraspPose,
    leg_joints: Mapping[str, float] | None,
    now: float,
) -> Plan:
    """Algorithm 1's plan from ``theta_real`` for ``grasp`` starting at ``now``; raises
    PlanningError (with its kind) when the grasp cannot be planned."""
    cfg = ctx.config
    ik, squat = solve_goal(ctx, grasp, theta_real, leg_joints)
    goal = ik.theta
    wps = interpolate_joints(theta_real, goal, cfg.policy.alpha)  # step 2, eq. 15
    # During a squat the target rises in {O_0} as the hips go down at v_h = h / t, i.e. in
    # proportion to time: estimate the waypoint times first, then place the targets.
    drop = 0.0 if squat is None else squat.delta_z
    frac = np.arange(1, len(wps) + 1) / len(wps)
    for _ in range(2):
        targets = grasp.position[None, :] + np.outer(frac, [0.0, 0.0, drop])
        distances = np.linalg.norm(ctx.kin.tool_point(wps) - targets, axis=1)  # step 3
        times = segment_times(theta_real, wps, distances, cfg.timing)
        frac = times / times[-1]
    targets = grasp.position[None, :] + np.outer(frac, [0.0, 0.0, drop])
    statuses: list[OptStatus | None] = [None] * len(wps)
    optimised: list[WaypointResult] = []
    if cfg.optimise_visibility:
        correction = np.zeros(5)
        for k in range(len(wps)):
            if distances[k] < cfg.d_min:  # steps 14-19: no optimisation near the target
                continue
            res = ctx.optimizer.process(wps[k], targets[k], x0=wps[k] + correction)
            optimised.append(res)
            statuses[k] = res.status
            if res.status in (OptStatus.OPTIMISED, OptStatus.IMPROVED):
                correction = res.theta - wps[k]
                wps[k] = res.theta
            else:
                correction = np.zeros(5)
        distances = np.linalg.norm(ctx.kin.tool_point(wps) - targets, axis=1)
    times = segment_times(theta_real, wps, distances, cfg.timing)
    if squat is not None:
        # The legs follow eq. 15 at the fractions the targets were placed with, on the
        # arm's time stamps: base and arm arrive together, v_h = h / t on average.
        squat = SquatPlan(
            squat.delta_z,
            squat.hip_height_now,
            squat.hip_height_ref,
            squat.leg_goal,
            float(times[-1]),
            squat.delta_z / float(times[-1]),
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
    )
