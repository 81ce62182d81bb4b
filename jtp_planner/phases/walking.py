"""The phases before a grasp: idle, scan (nothing in view: the camera sweeps the ground), walk
(cmd_vel towards the standoff of a far target, the camera gazing at it) and walk_stop (the gait
squares up, the arm goes home), with the decisions that start a walk (``walk_to.py``).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from jtp_planner.algorithm1 import PlanningError
from jtp_planner.episode import Episode
from jtp_planner.gaze import gaze_joints
from jtp_planner.kinematics import GraspPose
from jtp_planner.phases.context import PhaseContext
from jtp_planner.phases.motions import ARM_MOVE_SPEED, stand_up
from jtp_planner.planner_output import JointTrajectory, PlannerOutput
from jtp_planner.walk_to import (
    SCAN_POINTS,
    StandWatch,
    bearing_and_range,
    should_walk,
    walk_command,
)
from quadruped_grasp.leg_kinematics import feet_in_base
from quadruped_grasp.names import ARM_JOINTS, LEG_JOINTS
from quadruped_grasp.robot_model import ARM_HOME, NOMINAL_TORSO_HEIGHT
from quadruped_grasp.wire import Phase, PlannerEvent, RejectionKind

WALKING_PHASES = (Phase.SCAN, Phase.WALK, Phase.WALK_STOP)
HOME = np.array([ARM_HOME[j] for j in ARM_JOINTS])
HOME_TOLERANCE_RAD = 0.01  # without the gaze: an arm this near home is left alone


def gaze_trajectory(
    ctx: PhaseContext, now: float, target_arm: np.ndarray
) -> JointTrajectory | None:
    """The arm aiming the camera at ``target_arm`` ({O_0}), at most every ``gaze_period``;
    without ``gaze`` the arm goes home (and then nothing)."""
    w, theta = ctx.walk, ctx.theta
    if theta is None or now - w.last_gaze < ctx.config.walk.gaze_period:
        return None
    if not ctx.config.walk.gaze:
        if float(np.abs(theta - HOME).max()) < HOME_TOLERANCE_RAD:
            return None
        goal = HOME
    else:
        goal, _ = gaze_joints(ctx.kin, target_arm, start=theta)
    w.last_gaze = now
    duration = max(0.3, float(np.abs(goal - theta).max()) / ARM_MOVE_SPEED)
    return JointTrajectory(ARM_JOINTS, now, np.array([duration]), goal[None, :])


class Idle:
    """Waiting for a target; with ``scan_after``, nothing seen for that long starts the scan."""

    def __init__(self, ctx: PhaseContext):
        self.ctx = ctx

    def enter(self, now: float) -> PlannerOutput:
        self.ctx.phase = Phase.IDLE
        return self.ctx.out()

    def update(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        if ctx.config.walk.scan_after > 0.0 and ctx.scan_allowed:
            w = ctx.walk
            seen = max(w.target_stamp, ctx.episode.grasp_stamp)
            if w.idle_since is None:
                w.idle_since = now
            if now - max(seen, w.idle_since) > ctx.config.walk.scan_after:
                return ctx.enter(Phase.SCAN, now, reason="nothing in view: scanning")
        return ctx.out()


class Scan:
    """The camera looks at the scan points in turn until a target is seen."""

    def __init__(self, ctx: PhaseContext):
        self.ctx = ctx

    def enter(self, now: float, reason: str, stop_base: bool = False) -> PlannerOutput:
        """``stop_base``: the base was walking (a zero velocity goes out)."""
        ctx = self.ctx
        ctx.phase = Phase.SCAN
        ctx.stats.scans += 1
        ctx.walk.scan_next = now
        return ctx.out(
            PlannerEvent.SCANNING, base_velocity=np.zeros(3) if stop_base else None, reason=reason
        )

    def update(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        w, cfg, theta = ctx.walk, ctx.config.walk, ctx.theta
        if w.target is not None and now - w.target_stamp < cfg.target_timeout:
            return ctx.enter(Phase.IDLE, now)  # seen, near: the grasp poses take it from here
        arm = None
        if now >= w.scan_next and theta is not None:
            x, y = SCAN_POINTS[w.scan_index % len(SCAN_POINTS)]
            w.scan_index += 1
            w.scan_next = now + cfg.scan_dwell
            hip = ctx.hip_height() or NOMINAL_TORSO_HEIGHT
            ground = np.asarray(ctx.base_T_arm.actInv(np.array([x, y, -hip + 0.06])))
            w.last_gaze = -math.inf
            arm = gaze_trajectory(ctx, now, ground)
        return ctx.out(arm_trajectory=arm)


class Walk:
    """cmd_vel towards the standoff of the newest target, the camera gazing at it; the target
    unseen for ``lost_timeout`` is lost (scan, or failed)."""

    def __init__(self, ctx: PhaseContext):
        self.ctx = ctx

    def enter(self, now: float, base: np.ndarray) -> PlannerOutput:
        """Start walking to ``base`` (base_link): a new episode; a leaning torso stands up."""
        ctx = self.ctx
        ctx.phase = Phase.WALK
        ctx.episode = Episode()
        ctx.estimator.reset()
        ctx.stats.walks += 1
        b, r = math.degrees(math.atan2(base[1], base[0])), math.hypot(base[0], base[1])
        return ctx.out(
            PlannerEvent.WALKING,
            leg_trajectory=stand_up(ctx, now),
            reason=f"target {r:.2f} m away at {b:.0f} deg: walking to it",
        )

    def update(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        w, cfg = ctx.walk, ctx.config.walk
        if w.target is None:
            return ctx.out(base_velocity=np.zeros(3))
        age = now - w.target_stamp
        if age > cfg.lost_timeout:
            return self._lost(now)
        arm = gaze_trajectory(ctx, now, np.asarray(ctx.base_T_arm.actInv(w.target), dtype=float))
        if age > cfg.target_timeout:  # not seen for a while: stand and look
            return ctx.out(arm_trajectory=arm, base_velocity=np.zeros(3))
        cmd, arrived = walk_command(cfg, w.target[:2])
        if arrived:
            return ctx.enter(Phase.WALK_STOP, now, arm=arm)
        return ctx.out(arm_trajectory=arm, base_velocity=cmd)

    def _lost(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        ctx.walk.target = None
        if ctx.config.walk.scan_after > 0.0 and ctx.scan_allowed:
            return ctx.enter(
                Phase.SCAN, now, reason="target lost while walking: scanning", stop_base=True
            )
        return ctx.enter(
            Phase.FAILED,
            now,
            kind=RejectionKind.TARGET_LOST,
            reason="target lost while walking",
            base_velocity=np.zeros(3),
        )


class WalkStop:
    """At the standoff: the gait finishes its step and squares up; then the arm goes home and
    the planner idles (the next grasp pose plans Algorithm 1). A target that moved away again
    is walked to."""

    def __init__(self, ctx: PhaseContext):
        self.ctx = ctx

    def enter(self, now: float, arm: JointTrajectory | None = None) -> PlannerOutput:
        """``arm``: the gaze trajectory of this tick."""
        ctx = self.ctx
        ctx.phase = Phase.WALK_STOP
        walk = ctx.config.walk
        ctx.walk.stand = StandWatch(ctx.stand_feet, walk.stand_tolerance, walk.stand_timeout)
        ctx.walk.home_end = None
        self._standing()
        return ctx.out(
            PlannerEvent.WALK_ARRIVED,
            arm_trajectory=arm,
            base_velocity=np.zeros(3),
            reason="at the standoff: stopping",
        )

    def update(self, now: float) -> PlannerOutput:
        ctx = self.ctx
        w, cfg, theta = ctx.walk, ctx.config.walk, ctx.theta
        if w.target is None:
            return ctx.out(base_velocity=np.zeros(3))
        age = now - w.target_stamp
        if should_walk(cfg, w.target[:2]) and age < cfg.target_timeout:
            _, arrived = walk_command(
                replace(
                    cfg, stop_distance=3 * cfg.stop_distance, stop_bearing=3 * cfg.stop_bearing
                ),
                w.target[:2],
            )
            if not arrived:  # it moved away again (far-dtbs): walk on, the same episode
                ctx.phase, w.home_end = Phase.WALK, None
                return ctx.out(
                    PlannerEvent.WALKING,
                    base_velocity=np.zeros(3),
                    reason="the target moved away: walking again",
                )
        if w.home_end is None:
            if not self._standing() or theta is None:
                return ctx.out(base_velocity=np.zeros(3))
            note = w.stand.off_stance_note() if w.stand.off_stance else ""
            duration = max(1.0, float(np.abs(HOME - theta).max()) / ARM_MOVE_SPEED)
            w.home_end = now + duration
            home = JointTrajectory(ARM_JOINTS, now, np.array([duration]), HOME[None, :])
            return ctx.out(arm_trajectory=home, base_velocity=np.zeros(3), reason=note)
        if now < w.home_end:
            return ctx.out(base_velocity=np.zeros(3))
        ctx.phase = Phase.IDLE
        ctx.stats.walks_arrived += 1
        w.idle_since = now
        ctx.estimator.reset()
        ctx.episode = Episode()
        return ctx.out(
            PlannerEvent.WALK_ARRIVED,
            base_velocity=np.zeros(3),
            reason="standing at the standoff, arm home: grasping",
        )

    def _standing(self) -> bool:
        """The newest leg state into the stand watch: do the legs stand still on their places?"""
        ctx = self.ctx
        legs = ctx.leg_joints
        if legs is None:
            return False
        vector = np.array([legs[j] for j in LEG_JOINTS])
        return ctx.walk.stand.add(ctx.joints.stamp, vector, feet_in_base(ctx.legs, legs))


# --- where a target is: the inputs that start and steer a walk ---------------------------------
def walks_to(ctx: PhaseContext, grasp: GraspPose) -> bool:
    """A grasp pose that is where to walk to: while walking, or before a grasp (idle, failed)
    a far one that no lean may reach (a grasp that leaning may reach is planned first;
    unplannable, it walks: ``walks_closer``)."""
    if ctx.phase in WALKING_PHASES:
        return True
    return (
        ctx.phase in (Phase.IDLE, Phase.FAILED)
        and should_walk(ctx.config.walk, ctx.in_base(grasp.position)[:2])
        and not _lean_may_reach(ctx, grasp)
    )


def _lean_may_reach(ctx: PhaseContext, grasp: GraspPose) -> bool:
    """A grasp beyond the walk trigger's distance (not its bearing: a target to the side is
    turned to) that the torso's lean might still bring into reach (``whole_body``)."""
    wb = ctx.config.plan.whole_body
    if not wb.whole_body or ctx.leg_joints is None or not ctx.whole_body.may_reach(grasp):
        return False
    bearing, _ = bearing_and_range(ctx.in_base(grasp.position)[:2])
    return abs(bearing) <= ctx.config.walk.walk_trigger_bearing


def walks_closer(ctx: PhaseContext, exc: PlanningError, grasp: GraspPose) -> bool:
    """A grasp that cannot be planned from here, before a grasp started, on a target the
    walk can bring to the standoff (farther than it, on the floor): walk instead of
    failing (a bag 1.43 m away was out of reach yet not beyond walk_trigger_distance)."""
    if ctx.config.walk.walk_trigger_distance <= 0.0:
        return False
    if exc.kind not in (RejectionKind.UNREACHABLE, RejectionKind.SQUAT_IMPOSSIBLE):
        return False
    if ctx.phase not in (Phase.IDLE, Phase.FAILED):
        return False
    base = ctx.in_base(grasp.position)
    _, arrived = walk_command(ctx.config.walk, base[:2])
    return not arrived and float(np.hypot(base[0], base[1])) > ctx.config.walk.standoff


def walk_target(
    ctx: PhaseContext, position_arm: np.ndarray, stamp: float, force: bool = False
) -> PlannerOutput | None:
    """Where the target is now (from a target point or a grasp pose): steers the walk;
    before a grasp, a far one starts it (a near one in a scan ends the scan); ``force``:
    walk to it however near (its grasp could not be planned)."""
    w, cfg = ctx.walk, ctx.config.walk
    if stamp < w.target_stamp:
        return None
    base = ctx.in_base(position_arm)
    ctx.stats.target_points += 1
    w.target, w.target_stamp = base, stamp
    if ctx.phase in (Phase.IDLE, Phase.SCAN, Phase.FAILED) and (
        force or should_walk(cfg, base[:2])
    ):
        return ctx.enter(Phase.WALK, ctx.joints.stamp, base=base)
    if ctx.phase is Phase.SCAN:
        ctx.phase = Phase.IDLE  # near: its grasp poses start Algorithm 1
        w.idle_since = None
    return ctx.out(PlannerEvent.POSE_UPDATED, reason="walk target updated")
