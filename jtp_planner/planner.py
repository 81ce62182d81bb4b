"""The JTP's phase machine around Algorithm 1: a stateful, ROS-free planner (``docs/jtp.md``).

The ``jtp_node`` wires it to ROS; everything it decides is here, so that tests and the
kinematic benchmark run the same code. This module takes the inputs (joint states, grasp poses,
target points), validates them and dispatches the timer to the phase under way; each phase is
a unit in ``jtp_planner/phases/`` over the shared ``PhaseContext``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from jtp_planner.algorithm1 import Plan, PlanningError
from jtp_planner.kinematics import ArmKinematics, GraspPose
from jtp_planner.measured_joints import MeasuredJoints
from jtp_planner.phases.context import PhaseContext, PhaseUnit
from jtp_planner.phases.grasping import Approach, BlindApproach, Closing, Done, Lifting
from jtp_planner.phases.placing import Carry, CarryMemory, DoneOrCarry, Place, Placed
from jtp_planner.phases.recovery import Failed, Hold, Retreat, Search
from jtp_planner.phases.walking import (
    WALKING_PHASES,
    Idle,
    Scan,
    Walk,
    WalkStop,
    walk_target,
    walks_closer,
    walks_to,
)
from jtp_planner.planner_config import PlannerConfig
from jtp_planner.planner_output import PlannerOutput
from quadruped_grasp import names
from quadruped_grasp.joint_states import JointStateSelector
from quadruped_grasp.leg_kinematics import LegGeometry
from quadruped_grasp.robot_model import NOMINAL_TORSO_HEIGHT
from quadruped_grasp.timeline import Stamp, Timeline
from quadruped_grasp.wire import Phase, PlannerEvent, RejectionKind

# Phases in which grasp poses are not used: they are not even validated.
_POSES_UNUSED = (
    Phase.BLIND_APPROACH,
    Phase.CLOSING,
    Phase.LIFTING,
    Phase.RETREAT,
    Phase.DONE,
    Phase.CARRY,
    Phase.PLACE,
    Phase.PLACED,
)


def phase_table(ctx: PhaseContext, carry: CarryMemory) -> dict[Phase, PhaseUnit]:
    """Phase -> the unit that enters it and runs its timer ticks (``carry``: what carry and
    place share)."""
    hold, search = Hold(ctx), Search(ctx)
    return {
        Phase.IDLE: Idle(ctx),
        Phase.SCAN: Scan(ctx),
        Phase.WALK: Walk(ctx),
        Phase.WALK_STOP: WalkStop(ctx),
        Phase.APPROACH: Approach(ctx, hold, search),
        Phase.BLIND_APPROACH: BlindApproach(ctx),
        Phase.CLOSING: Closing(ctx),
        Phase.LIFTING: Lifting(ctx),
        Phase.RETREAT: Retreat(ctx, search),
        Phase.DONE: DoneOrCarry(ctx, Done(ctx), carry),
        Phase.FAILED: Failed(ctx),
        Phase.CARRY: Carry(ctx, carry),
        Phase.PLACE: Place(ctx, carry),
        Phase.PLACED: Placed(ctx),
    }


class JointTrajectoryPlanner:
    """Algorithm 1 as a phase machine: it plans and replans an approach from grasp poses and
    the measured joints, follows the last plan blind within d_min, closes the jaw, checks the
    grasp and lifts, retries an empty grasp, walks to a far target, and counts and ignores bad
    input. Each call returns a ``PlannerOutput`` to publish; the phases, their transitions and
    the API are described in ``docs/jtp.md`` ("The phase machine")."""

    def __init__(
        self,
        config: PlannerConfig | None = None,
        kinematics: ArmKinematics | None = None,
        legs: LegGeometry | None = None,
    ):
        self.config = config or PlannerConfig()
        self.kin = kinematics or ArmKinematics()
        self.legs = legs or LegGeometry.from_robot_model(self.kin.robot)
        self.context = PhaseContext(self.config, self.kin, self.legs)
        self.carry = CarryMemory()  # the drop box (a clearing run), the bag's mass
        self.phases = self.context.phases = phase_table(self.context, self.carry)
        self.optimizer, self.whole_body = self.context.optimizer, self.context.whole_body
        self.stats, self.estimator = self.context.stats, self.context.estimator
        self.timeline = Timeline()
        self._select = JointStateSelector((), names.ALL_JOINTS)
        self.reset()

    # --- state ------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to idle, everything about the target and the joints forgotten."""
        self._pending: tuple[GraspPose, float] | None = None  # a pose that came before the arm
        self.context.reset()
        self.carry.reset()

    @property
    def phase(self) -> Phase:
        return self.context.phase

    @phase.setter
    def phase(self, phase: Phase) -> None:
        self.context.phase = phase

    @property
    def scan_allowed(self) -> bool:
        """May idle turn into a scan (the node clears it while no grasp is requested)."""
        return self.context.scan_allowed

    @scan_allowed.setter
    def scan_allowed(self, allowed: bool) -> None:
        self.context.scan_allowed = allowed

    @property
    def plan(self) -> Plan | None:
        """The plan being followed (None: the next valid pose plans afresh)."""
        return self.context.episode.plan

    @plan.setter
    def plan(self, plan: Plan | None) -> None:
        self.context.episode.plan = plan

    @property
    def grasp(self) -> GraspPose | None:
        return self.context.episode.grasp

    @property
    def grasp_stamp(self) -> float:
        return self.context.episode.grasp_stamp

    @property
    def attempt(self) -> int:
        return self.context.episode.attempt

    @property
    def holding(self) -> bool:
        return self.context.episode.holding

    @property
    def joints(self) -> MeasuredJoints:
        return self.context.joints

    @property
    def theta_real(self) -> np.ndarray | None:
        return self.context.theta

    @property
    def leg_joints(self) -> dict[str, float] | None:
        return self.context.leg_joints

    def current_grasp(self) -> GraspPose | None:
        """The latest G_r in the current {O_0} (the torso's motion since taken out)."""
        return self.context.current_grasp()

    def visibility_angle(self) -> float | None:
        return self.context.visibility_angle()

    def target_velocity(self) -> np.ndarray:
        """Horizontal velocity (m/s) of the target from the recent grasp poses."""
        return self.estimator.velocity()

    def _out(self, event: PlannerEvent = PlannerEvent.NONE, **kw) -> PlannerOutput:
        return self.context.out(event, **kw)

    def _reject(self, kind: RejectionKind, reason: str) -> PlannerOutput:
        """A bad grasp pose: counted and ignored (the phase and the motion stay)."""
        self.stats.rejected_poses += 1
        return self._out(PlannerEvent.POSE_REJECTED, rejection=kind, reason=reason)

    def ignore_input(self, what: str, why: str) -> PlannerOutput:
        """A grasp pose or target point the node does not plan on (``why``: no grasp requested,
        e-stop): counted with the ignored poses, and said."""
        return self._out(PlannerEvent.POSE_IGNORED, reason=f"{what} ignored: {why}")

    # --- joint states -----------------------------------------------------------------------
    def on_joint_state(
        self,
        joint_names: Sequence[str],
        positions: Sequence[float],
        stamp: float,
        velocities: Sequence[float] = (),
    ) -> PlannerOutput | None:
        """Store measured joint positions (unknown names ignored). A state naming a joint twice
        or none, with a NaN in a robot joint or a bad stamp, is rejected whole; a stamp far
        older than the newest is ignored, unless time went back for good (then reset).
        Returns an output to log (and publish: a reset changes the phase) or None."""
        state = self._select(joint_names, positions, velocities)
        verdict = Stamp.INVALID if isinstance(state, str) else self.timeline.observe(stamp)
        if isinstance(state, str) or verdict is Stamp.INVALID:
            self.stats.rejected_joint_states += 1
            why = state if isinstance(state, str) else f"stamp {stamp}"
            return self._out(PlannerEvent.STATE_REJECTED, reason=f"joint state rejected: {why}")
        if verdict.ignored:
            self.stats.old_joint_states += 1
            gap = self.timeline.newest - stamp
            when = f"{gap:.3f} s before" if gap > 0 else f"{-gap:.3f} s after"
            return self._out(
                PlannerEvent.STATE_REJECTED,
                reason=f"joint state stamped {when} the newest ignored (late, or another clock)",
            )
        out = None
        if verdict is Stamp.RESET:
            was = self.phase
            self.reset()
            self.stats.time_resets += 1
            out = self._out(
                PlannerEvent.RESET,
                reason=f"time went back to {stamp:.3f} s (a reset): {was} -> {self.phase}, "
                "everything forgotten",
            )
        self.joints.add(list(state.all_positions), list(state.all_positions.values()), stamp)
        return out

    def on_joint_efforts(
        self,
        joint_names: Sequence[str],
        positions: Sequence[float],
        efforts: Sequence[float],
        stamp: float,
    ) -> None:
        """The efforts of a joint state the planner accepted: the arm's, for the carried bag's
        mass (``jtp_planner.payload``)."""
        self.carry.efforts.add(stamp, joint_names, positions, efforts)

    def place_in(self, box_base: Sequence[float] | None) -> None:
        """Where a lifted bag goes (clearing, every tick): its place in the drop box, in
        base_link (x, y) as the robot stands now, and optionally how much higher than
        ``place_height`` it is released (m: a bag on bags) and the heading its long axis is
        given there (rad, base_link; without it the bag goes down as it hangs); None: no
        place, a lift ends in ``done``."""
        if box_base is None:
            self.carry.box = None
            return
        box = np.asarray(box_base, dtype=float)
        self.carry.box, self.carry.raise_m = box[:2], float(box[2]) if box.size > 2 else 0.0
        self.carry.axis = float(box[3]) if box.size > 3 else None

    # --- grasp poses ------------------------------------------------------------------------
    def on_grasp_pose(
        self,
        position: Sequence[float],
        quat_xyzw: Sequence[float],
        stamp: float,
        frame_id: str = names.ARM_BASE_FRAME,
    ) -> PlannerOutput:
        """A /gdc/grasp_pose (G_r in arm_base_link). Validates, then plans (Algorithm 1)."""
        if self.phase in _POSES_UNUSED:
            return self._out(
                PlannerEvent.POSE_IGNORED, reason=f"grasp pose ignored in phase {self.phase}"
            )
        if frame_id != names.ARM_BASE_FRAME:
            return self._reject(
                RejectionKind.WRONG_FRAME,
                f"grasp pose in frame '{frame_id}', expected '{names.ARM_BASE_FRAME}'",
            )
        try:
            grasp = GraspPose.from_position_quaternion(position, quat_xyzw)
        except (ValueError, TypeError) as exc:
            return self._reject(RejectionKind.MALFORMED, f"malformed grasp pose: {exc}")
        return self.on_grasp(grasp, stamp)

    def on_grasp(self, grasp: GraspPose, stamp: float) -> PlannerOutput:
        """Same as ``on_grasp_pose`` for an already decoded G_r."""
        ctx, cfg = self.context, self.config
        ep = ctx.episode
        ignored = PlannerEvent.POSE_IGNORED
        if self.phase in _POSES_UNUSED:
            return self._out(ignored, reason=f"grasp pose ignored in phase {self.phase}")
        if not grasp.is_finite() or not math.isfinite(stamp):
            return self._reject(RejectionKind.NON_FINITE, "grasp pose is not finite")
        known = self.joints.stamp  # -inf before the first joint state: checked when replayed
        if math.isfinite(known) and stamp > known + cfg.target.stamp_tolerance:
            return self._reject(
                RejectionKind.FUTURE_STAMP,
                f"grasp pose stamped {stamp - known:.3f} s after the joint state "
                f"(stamp_tolerance {cfg.target.stamp_tolerance:g} s)",
            )
        if math.isfinite(known) and stamp < known - cfg.target.max_pose_age:
            return self._reject(
                RejectionKind.STALE,
                f"grasp pose {known - stamp:.3f} s older than the joint state "
                f"(max_pose_age {cfg.target.max_pose_age:g} s)",
            )
        if stamp < ep.grasp_stamp:
            return self._out(ignored, reason="grasp pose older than the last one ignored")
        if walks_to(ctx, grasp):  # a far target, or walking: the pose is where to walk to
            return self._walk_to_pose(grasp, stamp)
        theta = self.theta_real
        if theta is None:  # planned by the first tick with the arm's state, if still fresh
            self._pending = (grasp, float(stamp))
            return self._out(ignored, reason="no arm joint state yet: grasp pose kept for later")
        ep.seen, ep.seen_feet = np.asarray(grasp.position, dtype=float), ctx.feet()
        gated = ctx.current_grasp() if self.phase is Phase.APPROACH else None
        jump = self.estimator.outlier_jump(grasp, float(stamp), gated, ep.grasp_stamp)
        if jump is not None:
            self.stats.outlier_poses += 1
            return self._out(
                PlannerEvent.OUTLIER,
                reason=f"grasp pose {jump:.3f} m from the last one: outlier ignored",
            )
        previous = (ep.grasp, ep.grasp_stamp, ep.grasp_feet)
        self.estimator.remember(ctx.in_stance(grasp, ctx.stance()), float(stamp))
        ep.grasp, ep.grasp_stamp = grasp, float(stamp)
        ep.grasp_feet = ctx.feet()
        if self.phase is Phase.APPROACH and ep.plan is not None and not ep.holding:
            return self._out(PlannerEvent.POSE_UPDATED, reason="grasp pose updated")
        now = max(self.joints.stamp, float(stamp))
        try:
            plan = ctx.make_plan(theta, grasp, now)
        except PlanningError as exc:
            ep.grasp, ep.grasp_stamp, ep.grasp_feet = previous
            if walks_closer(ctx, exc, grasp):  # out of reach before a grasp: walk up to it
                return self._walk_to_pose(grasp, stamp, force=True)
            return ctx.enter(Phase.FAILED, now, kind=exc.kind, reason=str(exc))
        return ctx.enter(Phase.APPROACH, now, plan=plan, theta=theta)

    def _walk_to_pose(self, grasp: GraspPose, stamp: float, force: bool = False) -> PlannerOutput:
        """The grasp pose as the walk's target (``walk_target``); one older than the walk's
        target (a target point of a later state) is ignored with a reason."""
        out = walk_target(
            self.context, np.asarray(grasp.position, dtype=float), float(stamp), force=force
        )
        if out is None:
            return self._out(
                PlannerEvent.POSE_IGNORED, reason="grasp pose older than the walk's target ignored"
            )
        return out

    # --- target points ----------------------------------------------------------------------
    def on_target_point(
        self,
        position: Sequence[float],
        stamp: float,
        frame_id: str = names.ARM_BASE_FRAME,
        force: bool = False,
    ) -> PlannerOutput | None:
        """A gdc target point: where the target is (arm_base_link, any distance) in a frame
        that gave no grasp pose (gdc sends one or the other per frame, so their order never
        matters). Before a grasp (idle, scan, failed) a far one starts the walk; while walking
        it steers, as grasp poses do. ``force``: a near one walks too (jtp's look at a
        remembered bag outside the camera's view: the walk turns to it, gazing)."""
        p = np.asarray(position, dtype=float)
        reason = None
        if frame_id != names.ARM_BASE_FRAME:
            reason = f"target point in frame '{frame_id}', expected '{names.ARM_BASE_FRAME}'"
        elif p.shape != (3,) or not np.all(np.isfinite(p)) or not math.isfinite(stamp):
            reason = "target point is not finite"
        else:
            base = self.context.in_base(p)
            hip = self.context.hip_height()
            floor = -(hip if hip is not None else NOMINAL_TORSO_HEIGHT)
            if base[2] < floor - 0.3 or np.hypot(base[0], base[1]) > 8.0:
                reason = f"target point {np.round(base, 2).tolist()} (base_link) is implausible"
            elif stamp > self.joints.stamp + self.config.target.stamp_tolerance:
                reason = "target point stamped in the future"
        if reason is not None:
            self.stats.rejected_target_points += 1
            return self._out(PlannerEvent.POSE_REJECTED, reason=reason)
        if self.phase in WALKING_PHASES or self.phase in (Phase.IDLE, Phase.FAILED):
            return walk_target(self.context, p, float(stamp), force=force)
        return None

    # --- the timer --------------------------------------------------------------------------
    def update(self, now: float) -> PlannerOutput:
        """One timer tick: a pose that came before the arm's state is planned now; else the
        phase under way advances (replan, the blind approach, the jaw, the walk, ...)."""
        if self._pending is not None and self.theta_real is not None:
            grasp, stamp = self._pending
            self._pending = None
            return self.on_grasp(grasp, stamp)
        return self.phases[self.phase].update(now)

    # --- Algorithm 1 ------------------------------------------------------------------------
    def make_plan(self, theta_real: np.ndarray, grasp: GraspPose, now: float) -> Plan:
        """Algorithm 1's plan for ``grasp`` as the estimator aims it (``PhaseContext``)."""
        return self.context.make_plan(theta_real, grasp, now)

    def plan_from(self, theta_real: np.ndarray, grasp: GraspPose, now: float = 0.0) -> Plan:
        """One Algorithm-1 plan without changing the planner's phase (tests, benchmarks).

        Raises PlanningError with the reason when the grasp cannot be planned.
        """
        if not grasp.is_finite():
            raise PlanningError(RejectionKind.NON_FINITE, "grasp pose is not finite")
        return self.make_plan(np.asarray(theta_real, dtype=float), grasp, now)
