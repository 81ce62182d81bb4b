"""When a grasp goes wrong: hold (no fresh grasp pose during the approach), retreat (the jaw
closed on nothing: open, rise, try again), search (no pose after the retreat: back to where
the first approach started) and failed."""

from __future__ import annotations

import numpy as np

from jtp_planner.interpolation import interpolate_joints, segment_times
from jtp_planner.phases.context import PhaseContext
from jtp_planner.phases.motions import hold_trajectories, rise
from jtp_planner.planner_output import JointTrajectory, PlannerOutput
from quadruped_grasp.approach import approach_distance, point_now
from quadruped_grasp.names import ARM_JOINTS
from quadruped_grasp.wire import Phase, PlannerEvent, RejectionKind


class Hold:
    """Within the approach: no fresh G_r for ``pose_timeout`` where gdc would send them (GDC
    down, target out of view): the measured joints are held until a pose arrives (then
    ``Approach.enter`` resumes); none for ``max_hold``: the target is lost (``Failed``, still
    held; a clearing run goes on to another bag)."""

    def __init__(self, ctx: PhaseContext):
        self.ctx = ctx

    def due(self, now: float, tool: np.ndarray) -> bool:
        """The approach should hold: poses overdue with the tool where gdc detects."""
        ctx = self.ctx
        timeout = ctx.config.hold.pose_timeout
        return timeout > 0 and now - ctx.episode.grasp_stamp > timeout and self._gdc_detects(tool)

    def _gdc_detects(self, tool: np.ndarray) -> bool:
        """The tool beyond gdc's resume distance from the last pose gdc sent (``approach``):
        there gdc publishes poses, so their absence means no target in view and the approach
        may hold; nearer, gdc has stopped by design and the approach goes on."""
        ctx = self.ctx
        ep = ctx.episode
        if ep.seen is None:
            return True
        seen = point_now(ep.seen, ep.seen_feet, ctx.feet(), ctx.base_T_arm)
        return approach_distance(tool, seen) > ctx.config.approach.hold_beyond

    def enter(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        ep = ctx.episode
        ep.holding, ep.hold_since = True, now
        arm, legs = hold_trajectories(ctx)
        return ctx.out(
            PlannerEvent.HOLDING,
            arm_trajectory=arm,
            leg_trajectory=legs,
            reason=f"no grasp pose for {now - ep.grasp_stamp:.1f} s: holding",
        )

    def update(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        ep, limit = ctx.episode, ctx.config.hold.max_hold
        if limit <= 0.0 or now - ep.hold_since < limit:
            return ctx.out()
        ep.holding = False
        return ctx.enter(
            Phase.FAILED,
            now,
            kind=RejectionKind.TARGET_LOST,
            reason=f"target lost: no grasp pose for {now - ep.grasp_stamp:.1f} s "
            f"({now - ep.hold_since:.1f} s held, max_hold {limit:g} s)",
        )


class Retreat:
    """An empty grasp: the jaw opens, the tool rises ``retreat_height`` (above gdc's stop
    distance, so detection resumes), the target's fit starts afresh; then the next attempt
    waits for a grasp pose (``Search``)."""

    def __init__(self, ctx: PhaseContext, search: Search):
        self.ctx, self.search = ctx, search

    def enter(self, now: float, why: str) -> PlannerOutput:
        ctx = self.ctx
        ep, g = ctx.episode, ctx.config.grasp
        arm, failure = rise(ctx, g.retreat_height, g.retreat_duration, now)
        if arm is None:  # cannot rise: open where we are and let the next pose replan
            arm, _ = hold_trajectories(ctx)
        ep.attempt += 1
        ctx.phase, ep.plan = Phase.RETREAT, None
        ep.retreat_end = now + g.retreat_duration
        ctx.estimator.reset()  # the target may have been pushed: fit it afresh
        return ctx.out(
            PlannerEvent.RETREAT,
            arm_trajectory=arm,
            gripper_command=g.gripper_open,
            reason=f"{why}: retreating for attempt {ep.attempt} of {g.max_attempts}"
            + (f" (cannot rise: {failure})" if failure else ""),
        )

    def update(self, now: float) -> PlannerOutput:
        end = self.ctx.episode.retreat_end
        if end is not None and now >= end:
            return self.search.enter(now)
        return self.ctx.out()


class Search:
    """Within the approach, after a retreat: waiting for a grasp pose; none for
    ``search_timeout``: back to where the first approach started (the target was seen from
    there) and wait as long again; then the target is lost (failed)."""

    def __init__(self, ctx: PhaseContext):
        self.ctx = ctx

    def enter(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        ep = ctx.episode
        ctx.phase, ep.plan, ep.holding = Phase.APPROACH, None, False
        ep.waiting_since, ep.searched = now, False
        return ctx.out(
            PlannerEvent.WAITING, reason=f"attempt {ep.attempt}: waiting for a grasp pose"
        )

    def update(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        ep, g, theta = ctx.episode, ctx.config.grasp, ctx.theta
        if now - ep.waiting_since < g.search_timeout:
            return ctx.out()
        if ep.searched or ep.observe is None or theta is None:
            ep.waiting_since = None
            return ctx.enter(
                Phase.FAILED,
                now,
                kind=RejectionKind.TARGET_LOST,
                hold=False,
                reason="target lost: no grasp pose after the retreat and the search",
            )
        ep.searched, ep.waiting_since = True, now
        wps = interpolate_joints(theta, ep.observe, 10)  # eq. 15, at full speed
        times = segment_times(theta, wps, np.full(len(wps), np.inf), ctx.config.plan.timing)
        return ctx.out(
            PlannerEvent.SEARCHING,
            arm_trajectory=JointTrajectory(ARM_JOINTS, now, times, wps),
            reason=f"no grasp pose for {g.search_timeout:.1f} s: "
            "back to the first approach's start",
        )


class Failed:
    """The planner cannot go on: an unreachable grasp, an impossible squat, a lost target. An
    approach under way is told to hold where it is; a new valid pose starts over."""

    def __init__(self, ctx: PhaseContext):
        self.ctx = ctx

    def enter(
        self,
        now: float,
        kind: RejectionKind,
        reason: str,
        hold: bool = True,
        base_velocity: np.ndarray | None = None,
    ) -> PlannerOutput:
        """``hold``: from the approach, send the arm (and legs) a hold at the measured joints;
        ``base_velocity``: from a walk, the base's stop."""
        ctx = self.ctx
        ctx.stats.failures += 1
        arm = legs = None
        if hold and ctx.phase is Phase.APPROACH:
            arm, legs = hold_trajectories(ctx)
        ctx.phase = Phase.FAILED
        ctx.episode.plan = None
        return ctx.out(
            PlannerEvent.FAILED,
            arm_trajectory=arm,
            leg_trajectory=legs,
            base_velocity=base_velocity,
            rejection=kind,
            reason=reason,
        )

    def update(self, now: float) -> PlannerOutput:
        return self.ctx.out()
