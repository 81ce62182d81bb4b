"""The grasp itself: approach (Algorithm 1 replanning), blind approach (within d_min: the last
plan followed, steps 13-19), closing (the jaw, the grasp check), lifting, and done."""

from __future__ import annotations

import math

import numpy as np

from jtp_planner.algorithm1 import Plan, PlanningError
from jtp_planner.phases.context import PhaseContext
from jtp_planner.phases.motions import rise, stand_up
from jtp_planner.phases.recovery import Hold, Search
from jtp_planner.planner_output import JointTrajectory, PlannerOutput
from quadruped_grasp.approach import approach_distance
from quadruped_grasp.names import ARM_JOINTS, LEG_JOINTS
from quadruped_grasp.wire import Phase, PlannerEvent

REPLAN_RETRY_S = 0.1  # s after a failed replan before the next try (the plan under way goes on)


def jaw_empty(ctx: PhaseContext) -> bool:
    """The closed jaw holds nothing and another attempt is allowed."""
    opening = ctx.gripper_opening()
    g = ctx.config.grasp
    return (
        opening is not None and opening < g.empty_opening and ctx.episode.attempt < g.max_attempts
    )


class Approach:
    """Following Algorithm 1's plan, replanned after ``waypoints_before_replan`` waypoints from
    the measured joints and the latest grasp; within d_min, the blind approach. Without fresh
    poses it holds (``Hold``); after a retreat it waits for one and searches (``Search``)."""

    def __init__(self, ctx: PhaseContext, hold: Hold, search: Search):
        self.ctx, self.hold, self.search = ctx, hold, search

    def enter(self, now: float, plan: Plan, theta: np.ndarray) -> PlannerOutput:
        """Follow ``plan`` (made from ``theta``, the measured arm): the first plan of the
        approach opens the jaw; one after a hold resumes."""
        ctx = self.ctx
        ep = ctx.episode
        resumed = ep.holding
        if ep.observe is None:
            ep.observe = theta.copy()
        ep.waiting_since = None
        ctx.phase, ep.holding = Phase.APPROACH, False
        if resumed:
            return self._publish(
                plan, event=PlannerEvent.RESUMED, reason="fresh grasp pose: approach resumed"
            )
        return self._publish(
            plan,
            gripper=ctx.config.grasp.gripper_open,
            event=PlannerEvent.PLANNED,
            reason="planned",
        )

    def update(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        ep, cfg = ctx.episode, ctx.config
        if ep.plan is None and ep.waiting_since is not None:
            return self.search.update(now)
        theta = ctx.theta
        if ep.plan is None or theta is None:
            return ctx.out()
        plan = ep.plan
        tool = ctx.kin.tool_point(theta)
        d = approach_distance(tool, ctx.current_grasp().position)  # to jtp's estimate
        if d < cfg.plan.d_min:
            return ctx.enter(Phase.BLIND_APPROACH, now, distance=d)
        if ep.holding:
            return self.hold.update(now)
        if self.hold.due(now, tool):
            return self.hold.enter(now)
        passed = int(np.searchsorted(plan.times, now - plan.start_time, side="right"))
        due = passed >= cfg.plan.policy.waypoints_before_replan or now >= plan.end_time
        if due and now >= ep.replan_retry_at:
            try:
                new = ctx.make_plan(theta, ctx.current_grasp(), now)
            except PlanningError as exc:
                if now < plan.end_time:  # the plan under way still runs: follow it, retry soon
                    ctx.stats.replan_failures += 1
                    ep.replan_retry_at = now + REPLAN_RETRY_S
                    return ctx.out(
                        PlannerEvent.REPLAN_FAILED,
                        rejection=exc.kind,
                        reason=f"replan failed, following the plan under way: {exc}",
                    )
                return ctx.enter(Phase.FAILED, now, kind=exc.kind, reason=str(exc))
            ep.replan_retry_at = -math.inf
            return self._publish(new, event=PlannerEvent.REPLANNED, reason="replanned")
        return ctx.out()

    def _publish(
        self,
        plan: Plan,
        gripper: float | None = None,
        event: PlannerEvent = PlannerEvent.NONE,
        reason: str = "",
    ) -> PlannerOutput:
        return publish_plan(self.ctx, plan, gripper, event, reason)


def publish_plan(
    ctx: PhaseContext,
    plan: Plan,
    gripper: float | None = None,
    event: PlannerEvent = PlannerEvent.NONE,
    reason: str = "",
) -> PlannerOutput:
    """``plan`` becomes the one followed: the arm's trajectory, and the legs' for a lean
    (per-leg IK at every waypoint's torso pose) or a squat."""
    ep = ctx.episode
    ep.plan = plan
    arm = JointTrajectory(ARM_JOINTS, plan.start_time, plan.times.copy(), plan.waypoints)
    legs = None
    if plan.torso is not None:
        if ep.lean is None:
            ctx.stats.leans += 1
        ep.lean = plan.torso.goal.pose
        ctx.stats.torso_gazes += plan.torso.gazed
        legs = JointTrajectory(LEG_JOINTS, plan.start_time, plan.times.copy(), plan.torso.legs)
    elif plan.squat is not None and ctx.leg_joints is not None:
        legs = JointTrajectory(
            LEG_JOINTS,
            plan.start_time,
            plan.times.copy(),
            plan.squat.leg_waypoints(ctx.leg_joints),
        )
    return ctx.out(
        event, arm_trajectory=arm, leg_trajectory=legs, gripper_command=gripper, reason=reason
    )


class BlindApproach:
    """Steps 13-19: within d_min the camera sees no more; the last plan is followed to its end
    (arrived, stalled or timed out), then the jaw closes. With ``blind_replan`` a target the
    last detections show moving (the estimator's fit, in the stance frame: the torso's own
    motion taken out) is propagated instead of frozen: after every ``waypoints_before_replan``
    waypoints the plan is made again for where the fit puts it now plus its lead (no eq. 22
    within d_min), its descent along the jaw's axis from where the tool is."""

    def __init__(self, ctx: PhaseContext):
        self.ctx = ctx

    def enter(self, now: float, distance: float) -> PlannerOutput:
        self.ctx.phase = Phase.BLIND_APPROACH
        return self.ctx.out(
            PlannerEvent.BLIND, reason=f"within d_min ({distance:.3f} m): following the last plan"
        )

    def update(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        plan, theta, g = ctx.episode.plan, ctx.theta, ctx.config.grasp
        if plan is None or theta is None:
            return ctx.out()
        if g.blind_replan and now < plan.end_time:
            propagated = self._propagate(now, theta, plan)
            if propagated is not None:
                return propagated
        at_goal = np.abs(theta - plan.goal).max() <= g.arrival_tolerance
        if now >= plan.end_time and (
            at_goal or ctx.arm_stalled() or now >= plan.end_time + g.arrival_timeout
        ):
            return ctx.enter(Phase.CLOSING, now)  # step 15: close jaw
        return ctx.out()

    def _propagate(self, now: float, theta: np.ndarray, plan: Plan) -> PlannerOutput | None:
        """A new plan for the moving target's propagated position, when one is due."""
        ctx = self.ctx
        ep = ctx.episode
        passed = int(np.searchsorted(plan.times, now - plan.start_time, side="right"))
        due = passed >= ctx.config.plan.policy.waypoints_before_replan
        if not due or now < ep.replan_retry_at or not ctx.target_moving():
            return None
        try:
            new = ctx.make_plan(theta, ctx.current_grasp(), now, blind=True)
        except PlanningError:
            ctx.stats.replan_failures += 1  # the plan under way goes on
            ep.replan_retry_at = now + REPLAN_RETRY_S
            return None
        ep.replan_retry_at = -math.inf
        return publish_plan(
            ctx,
            new,
            event=PlannerEvent.REPLANNED,
            reason="within d_min: replanned for the target's fitted motion",
        )


class Closing:
    """The jaw closes for ``close_duration``; then the grasp check: empty, retreat and try
    again; holding something, lift."""

    def __init__(self, ctx: PhaseContext):
        self.ctx = ctx

    def enter(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        ctx.phase = Phase.CLOSING
        ctx.episode.close_start = now
        return ctx.out(
            PlannerEvent.CLOSING,
            gripper_command=ctx.config.grasp.gripper_closed,
            reason="end of the plan: closing the jaw",
        )

    def update(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        start = ctx.episode.close_start
        if start is not None and now - start >= ctx.config.grasp.close_duration:
            if jaw_empty(ctx):
                return ctx.enter(Phase.RETREAT, now, why="the jaw closed on nothing")
            return ctx.enter(Phase.LIFTING, now)
        return ctx.out()


class Lifting:
    """The closed gripper rises ``lift_height`` keeping its orientation (eq. 15); a leaning
    torso whose arm cannot lift stands up instead and lifts the bag with it. A jaw that closes
    further than ``empty_opening`` lost the target: retreat."""

    def __init__(self, ctx: PhaseContext):
        self.ctx = ctx

    def enter(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        g = ctx.config.grasp
        if g.lift_height <= 0.0 or ctx.theta is None:
            return ctx.enter(
                Phase.DONE, now, event=PlannerEvent.GRASP_CLOSED, reason="grasp closed"
            )
        arm, failure = rise(ctx, g.lift_height, g.lift_duration, now)  # eq. 15 here too
        if arm is None:
            legs = stand_up(ctx, now, min_duration=g.lift_duration)
            if legs is None or ctx.episode.lean is None:
                return ctx.enter(
                    Phase.DONE,
                    now,
                    event=PlannerEvent.GRASP_CLOSED,
                    reason=f"grasp closed; lift unreachable ({failure})",
                )
            # a lean at the edge of its reach: the torso stands up and lifts the bag with it
            ctx.phase = Phase.LIFTING
            ctx.episode.lift_end = now + legs.duration
            return ctx.out(
                PlannerEvent.LIFTING,
                leg_trajectory=legs,
                reason=f"grasp closed; the arm cannot lift ({failure}): the torso "
                "stands up and lifts",
            )
        ctx.phase = Phase.LIFTING
        ctx.episode.lift_end = now + g.lift_duration
        return ctx.out(
            PlannerEvent.LIFTING,
            arm_trajectory=arm,
            reason=f"grasp closed: lifting {g.lift_height} m",
        )

    def update(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        if jaw_empty(ctx):
            return ctx.enter(Phase.RETREAT, now, why="the target slipped out of the jaw")
        end = ctx.episode.lift_end
        if end is not None and now >= end:
            return ctx.enter(Phase.DONE, now, event=PlannerEvent.LIFTED, reason="lifted")
        return ctx.out()


class Done:
    """The grasp closed (and lifted): nothing more to do until a reset."""

    def __init__(self, ctx: PhaseContext):
        self.ctx = ctx

    def enter(self, now: float, event: PlannerEvent, reason: str) -> PlannerOutput:
        self.ctx.phase = Phase.DONE
        return self.ctx.out(event, reason=reason)

    def update(self, now: float) -> PlannerOutput:
        return self.ctx.out()
