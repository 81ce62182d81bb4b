"""The JTP's phase machine around Algorithm 1: a stateful, ROS-free planner.

The ``jtp_node`` wires it to ROS; everything it decides is here so that tests and the
kinematic benchmark run the same code. It has three parts:

- ``target_estimator.TargetEstimator``: the outlier gate, the robust fit and the lead (where to
  aim);
- ``algorithm1.make_plan``: one Algorithm-1 plan, a pure function (IK, eq. 15, eq. 16-23, squat);
- this module: the phases, when to plan and replan, the blind final approach, closing, the grasp
  check, lift, retreat and search.

API (all times in seconds of the node's clock, sim time in simulation)::

    planner = JointTrajectoryPlanner(PlannerConfig())
    planner.on_joint_state(names, positions, stamp)            # /joint_states
    out = planner.on_grasp_pose(position, quat_xyzw, stamp, frame_id)   # /gdc/grasp_pose
    out = planner.update(now)                                  # timer, e.g. 50 Hz

Every call that can change something returns a ``PlannerOutput``: the phase (publish it on
/jtp/phase when it changes), optionally a new arm and/or leg ``JointTrajectory`` (publish on
/arm_controller/joint_trajectory and /leg_controller/joint_trajectory, header.stamp =
``start_time``), optionally a gripper opening in metres (/gripper/command), the eq. 16 view
angle at the current state (/jtp/visibility), what happened (``event``, a
``quadruped_grasp.wire.PlannerEvent``; ``rejection`` names the kind of a refusal) and a
human-readable ``reason`` to log.

Phases (``quadruped_grasp.wire.Phase``): idle -> approach (replanning) -> blind_approach (within
d_min: follow the last plan) -> closing (jaw closes at the end of the plan) -> lifting (the tool
rises ``lift_height``) -> done. Grasp check: when the jaw has closed (or during the lift) further
than ``empty_opening``, it holds nothing (the target moved while the camera was blind, a finger
landed on it): retreat (jaw open, tool up ``retreat_height``) -> approach again, up to
``max_attempts`` grasps.

Bad input is counted and ignored, never acted on: a grasp pose that is malformed, non-finite, in
the wrong frame, stamped in the future (beyond the joint state + ``stamp_tolerance``) or stale
(older than ``max_pose_age``) is rejected (``POSE_REJECTED``, ``stats.rejected_poses``) and the
phase stays; poses are not even looked at in blind_approach, closing, lifting, retreat and done. A
joint state that names a joint twice, names none or carries a NaN is rejected whole
(``STATE_REJECTED``). Failed is for the planner itself: an unreachable grasp, an impossible squat,
a lost target (during an approach the arm is told to hold where it is); a new valid pose after
failed starts over. Time going back (``quadruped_grasp.timeline``: a simulator reset) resets the
planner to idle (``RESET``); ``reset()`` does the same on request.

Algorithm 1 mapping: step 1 IK (kinematics.solve_ik), step 2 eq. 15 (interpolation), step 3
the tool-to-target distance d, steps 5-12 per waypoint (visibility.VisibilityOptimizer) while
d >= d_min, steps 14-19 follow the plan and close the jaw at k = n. Replanning: after
``ReplanPolicy.waypoints_before_replan`` waypoints of the current plan have been passed, a new
plan with the same number of waypoints is made from the measured joints and the latest grasp.
Squat (squat.py): a target below the dexterous workspace also gets a leg trajectory on the
arm's time stamps, and the arm plans for the target as it will be seen after the squat. Lean
(whole_body.py, issue 18): a grasp the arm cannot reach even with the squat gets the torso's
pose over planted feet and a leg trajectory with per-leg IK at every waypoint; the approach goes
on leaning; a failed replan leaves the plan under way running (``replan_failed``) until its end;
the estimator fits in the stance frame; a leaning torso stands up before a walk and, when the
arm cannot lift, to lift.

Config: ``PlannerConfig`` groups ``plan`` (Algorithm 1), ``target`` (the estimator), ``grasp``
(closing to search) and ``hold``; the ROS parameters keep flat names (``max_attempts``, not
``grasp.max_attempts``), see ``quadruped_grasp.params``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from jtp_planner.algorithm1 import Plan, PlanContext, PlanningError, make_plan
from jtp_planner.episode import Episode, WalkMemory
from jtp_planner.gaze import gaze_joints
from jtp_planner.interpolation import interpolate_joints, segment_times
from jtp_planner.kinematics import ArmKinematics, GraspPose
from jtp_planner.measured_joints import MeasuredJoints
from jtp_planner.planner_config import PlannerConfig
from jtp_planner.planner_output import JointTrajectory, PlannerOutput, PlannerStats
from jtp_planner.target_estimator import TargetEstimator
from jtp_planner.visibility import VisibilityOptimizer, view_angle
from jtp_planner.walk_to import (
    SCAN_POINTS,
    StandWatch,
    bearing_and_range,
    should_walk,
    walk_command,
)
from jtp_planner.whole_body import WholeBody, feasible_grasp
from quadruped_grasp import names
from quadruped_grasp.approach import approach_distance, point_now
from quadruped_grasp.joint_states import JointStateSelector
from quadruped_grasp.leg_kinematics import (
    LegGeometry,
    LegIKError,
    base_motion_from_feet,
    current_hip_height,
    feet_in_base,
)
from quadruped_grasp.robot_model import ARM_HOME, NOMINAL_TORSO_HEIGHT, standing_joint_positions
from quadruped_grasp.timeline import Stamp, Timeline
from quadruped_grasp.wire import Phase, PlannerEvent, RejectionKind

__all__ = ["JointTrajectoryPlanner"]

ARM_JOINTS = names.ARM_JOINTS
LEG_JOINTS = names.LEG_JOINTS
# Phases in which grasp poses are not used: they are not even validated.
_POSES_UNUSED = (Phase.BLIND_APPROACH, Phase.CLOSING, Phase.LIFTING, Phase.RETREAT, Phase.DONE)
WALKING_PHASES = (Phase.SCAN, Phase.WALK, Phase.WALK_STOP)
# arm moves of the walk (gaze, home): slow enough for every joint's speed limit
ARM_MOVE_SPEED = 0.6  # rad/s on the joint that moves most
HOME = np.array([ARM_HOME[j] for j in names.ARM_JOINTS])


REPLAN_RETRY_S = 0.1  # s after a failed replan before the next try (the plan under way goes on)


class JointTrajectoryPlanner:
    """Algorithm 1 with replanning, the blind final approach and the squat."""

    def __init__(
        self,
        config: PlannerConfig | None = None,
        kinematics: ArmKinematics | None = None,
        legs: LegGeometry | None = None,
    ):
        self.config = config or PlannerConfig()
        self.kin = kinematics or ArmKinematics()
        self.legs = legs or LegGeometry.from_robot_model(self.kin.robot)
        self.optimizer = VisibilityOptimizer(self.kin, self.config.plan.visibility)
        self.whole_body = WholeBody(
            self.kin,
            self.legs,
            self.config.plan.whole_body,
            self.config.plan.squat,
            self.config.grasp.lift_height,
        )
        self._ctx = PlanContext(
            self.config.plan, self.kin, self.optimizer, self.legs, self.whole_body
        )
        self.stats = PlannerStats()
        self.estimator = TargetEstimator(self.config.target)
        self.timeline = Timeline()
        self._select = JointStateSelector((), names.ALL_JOINTS)
        # arm_base_link in base_link (fixed): target points arrive in the first
        standing = standing_joint_positions()
        stand = self.kin.robot.q_from_joints(standing)
        self._base_T_arm = self.kin.robot.relative_pose(stand, names.BASE_FRAME,
                                                        names.ARM_BASE_FRAME)  # fmt: skip
        # the feet standing (a walk squares up to them): where the stand check expects them
        self._stand_feet = feet_in_base(self.legs, standing)
        self.scan_allowed = True  # the node clears it while no grasp is requested
        self.reset()

    # --- state ------------------------------------------------------------------------------
    def reset(self) -> None:
        self.phase = Phase.IDLE
        self._pending: tuple[GraspPose, float] | None = None  # a pose that came before the arm
        self._ep = Episode()
        self._walk = WalkMemory()
        self.joints = MeasuredJoints(self.config.grasp.stall_window)
        self.estimator.reset()

    @property
    def plan(self) -> Plan | None:
        """The plan being followed (None: the next valid pose plans afresh)."""
        return self._ep.plan

    @plan.setter
    def plan(self, plan: Plan | None) -> None:
        self._ep.plan = plan

    @property
    def grasp(self) -> GraspPose | None:
        return self._ep.grasp

    @property
    def grasp_stamp(self) -> float:
        return self._ep.grasp_stamp

    @property
    def attempt(self) -> int:
        return self._ep.attempt

    @property
    def holding(self) -> bool:
        return self._ep.holding

    @property
    def theta_real(self) -> np.ndarray | None:
        return self.joints.arm

    @property
    def leg_joints(self) -> dict[str, float] | None:
        return self.joints.legs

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

    def arm_stalled(self) -> bool:
        """The arm joints moved less than ``stall_tolerance`` over the last ``stall_window``."""
        return self.joints.stalled(self.config.grasp.stall_tolerance)

    def gripper_opening(self) -> float | None:
        """Measured jaw opening (m): twice gripper_joint, one finger's travel."""
        travel = self.joints.positions.get(names.GRIPPER_JOINT)
        return None if travel is None else 2.0 * travel

    def hip_height(self) -> float | None:
        legs = self.leg_joints
        return None if legs is None else current_hip_height(self.legs, legs)

    def _feet(self) -> dict[str, np.ndarray] | None:
        legs = self.leg_joints
        return None if legs is None else feet_in_base(self.legs, legs)

    def _gdc_detects(self, tool: np.ndarray) -> bool:
        """The tool beyond gdc's resume distance from the last pose gdc sent (``approach``):
        there gdc publishes poses, so their absence means no target in view and the approach
        may hold; nearer, gdc has stopped by design and the approach goes on."""
        ep = self._ep
        if ep.seen is None:
            return True
        seen = point_now(ep.seen, ep.seen_feet, self._feet(), self._base_T_arm)
        return approach_distance(tool, seen) > self.config.approach.hold_beyond

    def current_grasp(self) -> GraspPose | None:
        """The latest G_r in the current {O_0}: the torso's motion since it was measured (a
        squat lifts it, a lean shifts and turns it), from the planted feet."""
        ep = self._ep
        if ep.grasp is None:
            return None
        now, then = self._feet(), ep.grasp_feet
        if now is None or then is None:
            return ep.grasp
        rotation, shift = base_motion_from_feet(then, now)  # the present base in the earlier
        rot_ba = self._base_T_arm.rotation
        r_arm = rot_ba.T @ rotation @ rot_ba  # the present {O_0} in the earlier one
        position = point_now(ep.grasp.position, then, now, self._base_T_arm)
        turned = math.acos(max(-1.0, min(1.0, (float(np.trace(r_arm)) - 1.0) / 2.0)))
        if turned < 2e-3:  # a squat (its legs' tracking errors tilt the body by a mrad or so)
            return ep.grasp.translated(*(position - ep.grasp.position))
        # turned: the same approach in the world, as the 5-DoF arm can take it (eq. 13)
        return feasible_grasp(position, r_arm.T @ ep.grasp.rotation())[0]

    def visibility_angle(self) -> float | None:
        theta, grasp = self.theta_real, self.current_grasp()
        if theta is None or grasp is None:
            return None
        return float(view_angle(self.kin, theta, grasp.position))

    def target_velocity(self) -> np.ndarray:
        """Horizontal velocity (m/s) of the target from the recent grasp poses."""
        return self.estimator.velocity()

    def _out(self, event: PlannerEvent = PlannerEvent.NONE, **kw) -> PlannerOutput:
        if event is PlannerEvent.POSE_IGNORED:
            self.stats.ignored_poses += 1
        return PlannerOutput(self.phase, visibility=self.visibility_angle(), event=event, **kw)

    def ignore_input(self, what: str, why: str) -> PlannerOutput:
        """A grasp pose or target point the node does not plan on (``why``: no grasp requested,
        e-stop): counted with the ignored poses, and said."""
        return self._out(PlannerEvent.POSE_IGNORED, reason=f"{what} ignored: {why}")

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
        ep, cfg = self._ep, self.config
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
        if self.phase in WALKING_PHASES or (
            self.phase in (Phase.IDLE, Phase.FAILED)
            and self._far(grasp.position)
            and not self._lean_may_reach(grasp)
        ):  # a far target, or walking: the pose is where to walk to (a grasp that leaning may
            # reach is planned first; unplannable, it walks: _walk_closer)
            return self._walk_target(np.asarray(grasp.position, dtype=float), float(stamp))
        theta = self.theta_real
        if theta is None:  # planned by the first tick with the arm's state, if still fresh
            self._pending = (grasp, float(stamp))
            return self._out(ignored, reason="no arm joint state yet: grasp pose kept for later")
        ep.seen, ep.seen_feet = np.asarray(grasp.position, dtype=float), self._feet()
        gated = self.current_grasp() if self.phase is Phase.APPROACH else None
        jump = self.estimator.outlier_jump(grasp, float(stamp), gated, ep.grasp_stamp)
        if jump is not None:
            self.stats.outlier_poses += 1
            return self._out(
                PlannerEvent.OUTLIER,
                reason=f"grasp pose {jump:.3f} m from the last one: outlier ignored",
            )
        previous = (ep.grasp, ep.grasp_stamp, ep.grasp_feet)
        self.estimator.remember(self._in_stance(grasp, self._stance()), float(stamp))
        ep.grasp, ep.grasp_stamp = grasp, float(stamp)
        ep.grasp_feet = self._feet()
        if self.phase is Phase.APPROACH and ep.plan is not None and not ep.holding:
            return self._out(PlannerEvent.POSE_UPDATED, reason="grasp pose updated")
        try:
            plan = self.make_plan(theta, grasp, max(self.joints.stamp, float(stamp)))
        except PlanningError as exc:
            ep.grasp, ep.grasp_stamp, ep.grasp_feet = previous
            if self._walk_closer(exc, grasp):  # out of reach before a grasp: walk up to it
                return self._walk_target(np.asarray(grasp.position, dtype=float), float(stamp),
                                         force=True)  # fmt: skip
            return self._fail(exc.kind, str(exc))
        resumed = ep.holding
        if ep.observe is None:
            ep.observe = theta.copy()
        ep.waiting_since = None
        self.phase, ep.holding = Phase.APPROACH, False
        if resumed:
            return self._publish(
                plan, event=PlannerEvent.RESUMED, reason="fresh grasp pose: approach resumed"
            )
        return self._publish(
            plan, gripper=cfg.grasp.gripper_open, event=PlannerEvent.PLANNED, reason="planned"
        )

    # --- walking to a far target (walk_to.py) ------------------------------------------------
    def _far(self, position_arm) -> bool:
        base = np.asarray(self._base_T_arm.act(np.asarray(position_arm, dtype=float)))
        return should_walk(self.config.walk, base[:2])

    def _lean_may_reach(self, grasp: GraspPose) -> bool:
        """A grasp beyond the walk trigger's distance (not its bearing: a target to the side is
        turned to) that the torso's lean might still bring into reach (``whole_body``)."""
        wb = self.config.plan.whole_body
        if not wb.whole_body or self.leg_joints is None or not self.whole_body.may_reach(grasp):
            return False
        base = np.asarray(self._base_T_arm.act(np.asarray(grasp.position, dtype=float)))
        bearing, _ = bearing_and_range(base[:2])
        return abs(bearing) <= self.config.walk.walk_trigger_bearing

    def _target_in_arm(self) -> np.ndarray:
        return np.asarray(self._base_T_arm.actInv(self._walk.target), dtype=float)

    def on_target_point(
        self, position: Sequence[float], stamp: float, frame_id: str = names.ARM_BASE_FRAME
    ) -> PlannerOutput | None:
        """A gdc target point: where the target is (arm_base_link, any distance) in a frame
        that gave no grasp pose (gdc sends one or the other per frame, so their order never
        matters). Before a grasp (idle, scan, failed) a far one starts the walk; while walking
        it steers, as grasp poses do."""
        p = np.asarray(position, dtype=float)
        reason = None
        if frame_id != names.ARM_BASE_FRAME:
            reason = f"target point in frame '{frame_id}', expected '{names.ARM_BASE_FRAME}'"
        elif p.shape != (3,) or not np.all(np.isfinite(p)) or not math.isfinite(stamp):
            reason = "target point is not finite"
        else:
            base = np.asarray(self._base_T_arm.act(p), dtype=float)
            hip = self.hip_height()
            floor = -(hip if hip is not None else NOMINAL_TORSO_HEIGHT)
            if base[2] < floor - 0.3 or np.hypot(base[0], base[1]) > 8.0:
                reason = f"target point {np.round(base, 2).tolist()} (base_link) is implausible"
            elif stamp > self.joints.stamp + self.config.target.stamp_tolerance:
                reason = "target point stamped in the future"
        if reason is not None:
            self.stats.rejected_target_points += 1
            return self._out(PlannerEvent.POSE_REJECTED, reason=reason)
        if self.phase in WALKING_PHASES or self.phase in (Phase.IDLE, Phase.FAILED):
            return self._walk_target(p, float(stamp))
        return None

    def _walk_closer(self, exc: PlanningError, grasp: GraspPose) -> bool:
        """A grasp that cannot be planned from here, before a grasp started, on a target the
        walk can bring to the standoff (farther than it, on the floor): walk instead of
        failing (a bag 1.43 m away was out of reach yet not beyond walk_trigger_distance)."""
        if self.config.walk.walk_trigger_distance <= 0.0:
            return False
        if exc.kind not in (RejectionKind.UNREACHABLE, RejectionKind.SQUAT_IMPOSSIBLE):
            return False
        if self.phase not in (Phase.IDLE, Phase.FAILED):
            return False
        base = np.asarray(self._base_T_arm.act(np.asarray(grasp.position, dtype=float)))
        _, arrived = walk_command(self.config.walk, base[:2])
        return not arrived and float(np.hypot(base[0], base[1])) > self.config.walk.standoff

    def _walk_target(
        self, position_arm: np.ndarray, stamp: float, force: bool = False
    ) -> PlannerOutput | None:
        """Where the target is now (from a target point or a grasp pose): steers the walk;
        before a grasp, a far one starts it (a near one in a scan ends the scan); ``force``:
        walk to it however near (its grasp could not be planned)."""
        w, cfg = self._walk, self.config.walk
        if stamp < w.target_stamp:
            return None
        base = np.asarray(self._base_T_arm.act(position_arm), dtype=float)
        self.stats.target_points += 1
        w.target, w.target_stamp = base, stamp
        if self.phase in (Phase.IDLE, Phase.SCAN, Phase.FAILED) and (
            force or should_walk(cfg, base[:2])
        ):
            self.phase = Phase.WALK
            self._ep = Episode()
            self.estimator.reset()
            self.stats.walks += 1
            b, r = math.degrees(math.atan2(base[1], base[0])), math.hypot(base[0], base[1])
            return self._out(PlannerEvent.WALKING, leg_trajectory=self._stand_up(self.joints.stamp),
                             reason=f"target {r:.2f} m away at {b:.0f} deg: walking to it")  # fmt: skip
        if self.phase is Phase.SCAN:
            self.phase = Phase.IDLE  # near: its grasp poses start Algorithm 1
            w.idle_since = None
        return self._out(PlannerEvent.POSE_UPDATED, reason="walk target updated")

    def _stand_up(self, now: float, min_duration: float = 0.5) -> JointTrajectory | None:
        """A leaning torso back to the stand over its planted feet: before a walk (the leg
        controller refuses cmd_vel until it is done), or to lift when the arm cannot; None when
        it stands already."""
        stance = self._stance()
        if stance is None or np.abs(stance.pose).max() < 0.01:
            return None
        try:
            legs = self.whole_body.legs_at(stance, np.zeros(6))
        except LegIKError:
            return None
        start = np.array([self.leg_joints[j] for j in LEG_JOINTS])
        goal = np.array([legs[j] for j in LEG_JOINTS])
        duration = max(min_duration, float(np.abs(goal - start).max()) / ARM_MOVE_SPEED)
        return JointTrajectory(LEG_JOINTS, now, np.array([duration]), goal[None, :])

    def _gaze(self, now: float, target_arm: np.ndarray) -> JointTrajectory | None:
        w, theta = self._walk, self.theta_real
        if theta is None or now - w.last_gaze < self.config.walk.gaze_period:
            return None
        w.last_gaze = now
        goal, _ = gaze_joints(self.kin, target_arm, start=theta)
        duration = max(0.3, float(np.abs(goal - theta).max()) / ARM_MOVE_SPEED)
        return JointTrajectory(ARM_JOINTS, now, np.array([duration]), goal[None, :])

    def _walk_update(self, now: float) -> PlannerOutput:
        w, cfg = self._walk, self.config.walk
        theta = self.theta_real
        if self.phase is Phase.SCAN:
            if w.target is not None and now - w.target_stamp < cfg.target_timeout:
                self.phase = Phase.IDLE  # seen, near: the grasp poses take it from here
                return self._out()
            arm = None
            if now >= w.scan_next and theta is not None:
                x, y = SCAN_POINTS[w.scan_index % len(SCAN_POINTS)]
                w.scan_index += 1
                w.scan_next = now + cfg.scan_dwell
                hip = self.hip_height() or NOMINAL_TORSO_HEIGHT
                ground = np.asarray(self._base_T_arm.actInv(np.array([x, y, -hip + 0.06])))
                w.last_gaze = -math.inf
                arm = self._gaze(now, ground)
            return self._out(arm_trajectory=arm)
        if w.target is None:
            return self._out(base_velocity=np.zeros(3))
        age = now - w.target_stamp
        if self.phase is Phase.WALK:
            if age > cfg.lost_timeout:
                return self._walk_lost(now)
            arm = self._gaze(now, self._target_in_arm())
            if age > cfg.target_timeout:  # not seen for a while: stand and look
                return self._out(arm_trajectory=arm, base_velocity=np.zeros(3))
            cmd, arrived = walk_command(cfg, w.target[:2])
            if arrived:
                self.phase = Phase.WALK_STOP
                w.stand, w.home_end = StandWatch(self._stand_feet, cfg.stand_tolerance), None
                self._standing()
                return self._out(PlannerEvent.WALK_ARRIVED, arm_trajectory=arm,
                                 base_velocity=np.zeros(3), reason="at the standoff: stopping")  # fmt: skip
            return self._out(arm_trajectory=arm, base_velocity=cmd)
        # WALK_STOP: the gait finishes its step and squares up; then the arm goes home
        if should_walk(cfg, w.target[:2]) and age < cfg.target_timeout:
            _, arrived = walk_command(replace(cfg, stop_distance=3 * cfg.stop_distance,
                                              stop_bearing=3 * cfg.stop_bearing), w.target[:2])  # fmt: skip
            if not arrived:  # it moved away again (far-dtbs): walk on
                self.phase, w.home_end = Phase.WALK, None
                return self._out(PlannerEvent.WALKING, base_velocity=np.zeros(3),
                                 reason="the target moved away: walking again")  # fmt: skip
        if w.home_end is None:
            if not self._standing() or theta is None:
                return self._out(base_velocity=np.zeros(3))
            duration = max(1.0, float(np.abs(HOME - theta).max()) / ARM_MOVE_SPEED)
            w.home_end = now + duration
            home = JointTrajectory(ARM_JOINTS, now, np.array([duration]), HOME[None, :])
            return self._out(arm_trajectory=home, base_velocity=np.zeros(3))
        if now < w.home_end:
            return self._out(base_velocity=np.zeros(3))
        self.phase = Phase.IDLE
        self.stats.walks_arrived += 1
        w.idle_since = now
        self.estimator.reset()
        self._ep = Episode()
        return self._out(PlannerEvent.WALK_ARRIVED, base_velocity=np.zeros(3),
                         reason="standing at the standoff, arm home: grasping")  # fmt: skip

    def _start_scan(self, now: float, reason: str, stop_base: bool = False) -> PlannerOutput:
        """Into the scan; ``stop_base``: the base was walking (a zero velocity goes out)."""
        self.phase = Phase.SCAN
        self.stats.scans += 1
        self._walk.scan_next = now
        return self._out(
            PlannerEvent.SCANNING, base_velocity=np.zeros(3) if stop_base else None, reason=reason
        )

    def _walk_lost(self, now: float) -> PlannerOutput:
        w = self._walk
        w.target = None
        if self.config.walk.scan_after > 0.0 and self.scan_allowed:
            return self._start_scan(now, "target lost while walking: scanning", stop_base=True)

        self.phase = Phase.FAILED
        self.stats.failures += 1
        return self._out(PlannerEvent.FAILED, rejection=RejectionKind.TARGET_LOST,
                         base_velocity=np.zeros(3), reason="target lost while walking")  # fmt: skip

    def _standing(self) -> bool:
        """The newest leg state into the stand watch: do the legs stand still on their places?"""
        legs = self.leg_joints
        if legs is None:
            return False
        vector = np.array([legs[j] for j in LEG_JOINTS])
        return self._walk.stand.add(self.joints.stamp, vector, feet_in_base(self.legs, legs))

    def _hold_trajectories(self) -> tuple[JointTrajectory | None, JointTrajectory | None]:
        """Stop where we are: one-point trajectories at the measured joints (legs only while a
        squat is under way)."""
        hold = legs = None
        theta, stamp, plan = self.theta_real, self.joints.stamp, self._ep.plan
        if theta is not None:
            hold = JointTrajectory(ARM_JOINTS, stamp, np.array([0.1]), theta[None, :])
            leg_now = self.leg_joints
            moves_legs = plan is not None and (plan.squat is not None or plan.torso is not None)
            if moves_legs and leg_now is not None:
                legs = JointTrajectory(
                    LEG_JOINTS,
                    stamp,
                    np.array([0.1]),
                    np.array([[leg_now[j] for j in LEG_JOINTS]]),
                )
        return hold, legs

    def _reject(self, kind: RejectionKind, reason: str) -> PlannerOutput:
        """A bad grasp pose: counted and ignored (the phase and the motion stay)."""
        self.stats.rejected_poses += 1
        return self._out(PlannerEvent.POSE_REJECTED, rejection=kind, reason=reason)

    def _fail(self, kind: RejectionKind, reason: str) -> PlannerOutput:
        """The planner cannot go on (no plan for the grasp): hold and fail."""
        self.stats.failures += 1
        hold = legs = None
        if self.phase is Phase.APPROACH:
            hold, legs = self._hold_trajectories()
        self.phase = Phase.FAILED
        self._ep.plan = None
        return self._out(
            PlannerEvent.FAILED,
            arm_trajectory=hold,
            leg_trajectory=legs,
            rejection=kind,
            reason=reason,
        )

    # --- the timer --------------------------------------------------------------------------
    def update(self, now: float) -> PlannerOutput:
        """Advance Algorithm 1: replan, switch to the blind approach, close the jaw."""
        ep, cfg = self._ep, self.config
        theta = self.theta_real
        if self._pending is not None and theta is not None:
            grasp, stamp = self._pending
            self._pending = None
            return self.on_grasp(grasp, stamp)
        if self.phase in WALKING_PHASES:
            return self._walk_update(now)
        if self.phase is Phase.IDLE and self.config.walk.scan_after > 0.0 and self.scan_allowed:
            w = self._walk
            seen = max(w.target_stamp, ep.grasp_stamp)
            if w.idle_since is None:
                w.idle_since = now
            if now - max(seen, w.idle_since) > self.config.walk.scan_after:
                return self._start_scan(now, "nothing in view: scanning")
        if self.phase is Phase.CLOSING:
            if ep.close_start is not None and now - ep.close_start >= cfg.grasp.close_duration:
                if self._jaw_empty():
                    return self._start_retreat(now, "the jaw closed on nothing")
                return self._start_lift(now)
            return self._out()
        if self.phase is Phase.RETREAT:
            if ep.retreat_end is not None and now >= ep.retreat_end:
                self.phase, ep.plan, ep.holding = Phase.APPROACH, None, False
                ep.waiting_since, ep.searched = now, False
                return self._out(
                    PlannerEvent.WAITING, reason=f"attempt {ep.attempt}: waiting for a grasp pose"
                )
            return self._out()
        if self.phase is Phase.APPROACH and ep.plan is None and ep.waiting_since is not None:
            return self._search(now)
        if self.phase is Phase.LIFTING:
            if self._jaw_empty():
                return self._start_retreat(now, "the target slipped out of the jaw")
            if ep.lift_end is not None and now >= ep.lift_end:
                self.phase = Phase.DONE
                return self._out(PlannerEvent.LIFTED, reason="lifted")
            return self._out()
        if self.phase not in (Phase.APPROACH, Phase.BLIND_APPROACH) or ep.plan is None:
            return self._out()
        if theta is None:
            return self._out()
        plan = ep.plan
        tool = self.kin.tool_point(theta)
        d = approach_distance(tool, self.current_grasp().position)  # to jtp's estimate
        if self.phase is Phase.APPROACH and d < cfg.plan.d_min:
            self.phase = Phase.BLIND_APPROACH  # steps 13-19: follow the last plan
            return self._out(
                PlannerEvent.BLIND, reason=f"within d_min ({d:.3f} m): following the last plan"
            )
        if self.phase is Phase.BLIND_APPROACH:
            return self._blind(now, theta, plan)
        if ep.holding:
            return self._out()
        if (
            cfg.hold.pose_timeout > 0
            and now - ep.grasp_stamp > cfg.hold.pose_timeout
            and self._gdc_detects(tool)
        ):
            ep.holding = True
            arm, legs = self._hold_trajectories()
            return self._out(
                PlannerEvent.HOLDING,
                arm_trajectory=arm,
                leg_trajectory=legs,
                reason=f"no grasp pose for {now - ep.grasp_stamp:.1f} s: holding",
            )
        passed = int(np.searchsorted(plan.times, now - plan.start_time, side="right"))
        due = passed >= cfg.plan.policy.waypoints_before_replan or now >= plan.end_time
        if due and now >= ep.replan_retry_at:
            try:
                new = self.make_plan(theta, self.current_grasp(), now)
            except PlanningError as exc:
                if now < plan.end_time:  # the plan under way still runs: follow it, retry soon
                    self.stats.replan_failures += 1
                    ep.replan_retry_at = now + REPLAN_RETRY_S
                    return self._out(PlannerEvent.REPLAN_FAILED, rejection=exc.kind,
                                     reason=f"replan failed, following the plan under way: {exc}")  # fmt: skip
                return self._fail(exc.kind, str(exc))
            ep.replan_retry_at = -math.inf
            return self._publish(new, event=PlannerEvent.REPLANNED, reason="replanned")
        return self._out()

    def _blind(self, now: float, theta: np.ndarray, plan: Plan) -> PlannerOutput:
        """Steps 14-19: at the plan's end (arrived, stalled or timed out) close the jaw."""
        g = self.config.grasp
        at_goal = np.abs(theta - plan.goal).max() <= g.arrival_tolerance
        if now >= plan.end_time and (
            at_goal or self.arm_stalled() or now >= plan.end_time + g.arrival_timeout
        ):
            self.phase = Phase.CLOSING  # step 15: close jaw
            self._ep.close_start = now
            return self._out(
                PlannerEvent.CLOSING,
                gripper_command=g.gripper_closed,
                reason="end of the plan: closing the jaw",
            )
        return self._out()

    def _search(self, now: float) -> PlannerOutput:
        """No grasp pose since the retreat: back to where the first approach started, then
        failed (target lost)."""
        ep, g, theta = self._ep, self.config.grasp, self.theta_real
        if now - ep.waiting_since < g.search_timeout:  # update() calls it while waiting
            return self._out()
        if ep.searched or ep.observe is None or theta is None:
            self.phase, ep.waiting_since = Phase.FAILED, None
            self.stats.failures += 1
            return self._out(
                PlannerEvent.FAILED,
                rejection=RejectionKind.TARGET_LOST,
                reason="target lost: no grasp pose after the retreat and the search",
            )
        ep.searched, ep.waiting_since = True, now
        wps = interpolate_joints(theta, ep.observe, 10)  # eq. 15, at full speed
        times = segment_times(theta, wps, np.full(len(wps), np.inf), self.config.plan.timing)
        return self._out(
            PlannerEvent.SEARCHING,
            arm_trajectory=JointTrajectory(ARM_JOINTS, now, times, wps),
            reason=f"no grasp pose for {g.search_timeout:.1f} s: back to the first approach's start",
        )

    def _jaw_empty(self) -> bool:
        """The closed jaw holds nothing and another attempt is allowed."""
        opening = self.gripper_opening()
        g = self.config.grasp
        return (
            opening is not None and opening < g.empty_opening and self._ep.attempt < g.max_attempts
        )

    def _rise(
        self, height: float, duration: float, now: float
    ) -> tuple[JointTrajectory | None, str]:
        """Raise the tool by ``height`` from ``now``, keeping its orientation (eq. 15 in joint
        space); None and the reason when the raised pose is unreachable."""
        theta = self.theta_real
        if theta is None:
            return None, "no arm joint state"
        here = GraspPose.from_position_rotation(
            self.kin.tool_point(theta), self.kin.tool_rotation(theta)
        )
        ik = self.kin.solve_ik(here.translated(dz=height), seed=theta)
        if not ik.ok:
            return None, ik.reason
        steps = 10
        wps = interpolate_joints(theta, ik.theta, steps)
        times = duration * np.arange(1, steps + 1) / steps
        return JointTrajectory(ARM_JOINTS, now, times, wps), ""

    def _start_retreat(self, now: float, why: str) -> PlannerOutput:
        """Empty grasp: open the jaw, raise the tool and approach again (next attempt)."""
        ep, g = self._ep, self.config.grasp
        arm, failure = self._rise(g.retreat_height, g.retreat_duration, now)
        if arm is None:  # cannot rise: open where we are and let the next pose replan
            arm, _ = self._hold_trajectories()
        ep.attempt += 1
        self.phase, ep.plan = Phase.RETREAT, None
        ep.retreat_end = now + g.retreat_duration
        self.estimator.reset()  # the target may have been pushed: fit it afresh
        return self._out(
            PlannerEvent.RETREAT,
            arm_trajectory=arm,
            gripper_command=g.gripper_open,
            reason=f"{why}: retreating for attempt {ep.attempt} of {g.max_attempts}"
            + (f" (cannot rise: {failure})" if failure else ""),
        )

    def _start_lift(self, now: float) -> PlannerOutput:
        """After the jaw closed: raise the tool by ``lift_height`` keeping its orientation."""
        g = self.config.grasp
        if g.lift_height <= 0.0 or self.theta_real is None:
            self.phase = Phase.DONE
            return self._out(PlannerEvent.GRASP_CLOSED, reason="grasp closed")
        arm, failure = self._rise(g.lift_height, g.lift_duration, now)  # eq. 15 here too
        if arm is None:
            legs = self._stand_up(now, min_duration=g.lift_duration)
            if legs is None or self._ep.lean is None:
                self.phase = Phase.DONE
                return self._out(
                    PlannerEvent.GRASP_CLOSED, reason=f"grasp closed; lift unreachable ({failure})"
                )
            # a lean at the edge of its reach: the torso stands up and lifts the bag with it
            self.phase = Phase.LIFTING
            self._ep.lift_end = now + legs.duration
            return self._out(PlannerEvent.LIFTING, leg_trajectory=legs,
                             reason=f"grasp closed; the arm cannot lift ({failure}): the torso "
                             "stands up and lifts")  # fmt: skip
        self.phase = Phase.LIFTING
        self._ep.lift_end = now + g.lift_duration
        return self._out(
            PlannerEvent.LIFTING,
            arm_trajectory=arm,
            reason=f"grasp closed: lifting {g.lift_height} m",
        )

    def _publish(
        self,
        plan: Plan,
        gripper: float | None = None,
        event: PlannerEvent = PlannerEvent.NONE,
        reason: str = "",
    ) -> PlannerOutput:
        self._ep.plan = plan
        arm = JointTrajectory(ARM_JOINTS, plan.start_time, plan.times.copy(), plan.waypoints)
        legs = None
        if plan.torso is not None:  # a lean: per-leg IK at every waypoint's torso pose
            if self._ep.lean is None:
                self.stats.leans += 1
            self._ep.lean = plan.torso.goal.pose
            self.stats.torso_gazes += plan.torso.gazed
            legs = JointTrajectory(LEG_JOINTS, plan.start_time, plan.times.copy(), plan.torso.legs)
        elif plan.squat is not None and self.leg_joints is not None:
            legs = JointTrajectory(
                LEG_JOINTS,
                plan.start_time,
                plan.times.copy(),
                plan.squat.leg_waypoints(self.leg_joints),
            )
        return self._out(
            event, arm_trajectory=arm, leg_trajectory=legs, gripper_command=gripper, reason=reason
        )

    # --- Algorithm 1 ------------------------------------------------------------------------
    def _plan_for(self, theta_real: np.ndarray, grasp: GraspPose, now: float) -> Plan:
        plan = make_plan(self._ctx, theta_real, grasp, self.leg_joints, now, self._ep.lean)
        for res in plan.optimised:
            self.stats.visibility.add(res)
        self.stats.plans += 1
        return plan

    def make_plan(self, theta_real: np.ndarray, grasp: GraspPose, now: float) -> Plan:
        """Algorithm 1's plan for ``grasp`` as the estimator aims it: at the robust fit's
        position when ``smooth_target`` (orientation and height from the newest pose), led by
        the target's motion when it moves."""
        stance = self._stance()
        aimed, v = self.estimator.aim(self._in_stance(grasp, stance))
        aimed = self._from_stance(aimed, grasp, stance)
        plan = self._plan_for(theta_real, aimed, now)
        lead = self.estimator.lead(v, now - self._ep.grasp_stamp, plan.duration)
        if lead is None:  # not moving
            return plan
        offset = np.array([lead[0], lead[1], 0.0])
        if stance is not None:  # the lead is in the stance frame: turn it into {O_0}
            offset = self.whole_body.arm_frame(stance.pose)[0].T @ offset
        return self._plan_for(theta_real, aimed.translated(*offset), now)

    # The estimator fits the target's motion in the stance frame (fixed in the world while the
    # feet stand): in {O_0} a leaning torso would read as a moving target.
    def _stance(self):
        legs = self.leg_joints
        return None if legs is None else self.whole_body.stance(legs)

    def _in_stance(self, grasp: GraspPose, stance) -> GraspPose:
        if stance is None:
            return grasp
        p = self.whole_body.to_stance(stance, grasp.position)
        return GraspPose(*(float(v) for v in p), grasp.roll, grasp.yaw, grasp.pitch)

    def _from_stance(self, aimed: GraspPose, grasp: GraspPose, stance) -> GraspPose:
        """The estimator's aim (stance frame) back in {O_0}, with ``grasp``'s orientation."""
        if stance is None:
            return aimed
        p = self.whole_body.point_in_arm(stance.pose, aimed.position)
        return GraspPose(*(float(v) for v in p), grasp.roll, grasp.yaw, grasp.pitch)

    def plan_from(self, theta_real: np.ndarray, grasp: GraspPose, now: float = 0.0) -> Plan:
        """One Algorithm-1 plan without changing the planner's phase (tests, benchmarks).

        Raises PlanningError with the reason when the grasp cannot be planned.
        """
        if not grasp.is_finite():
            raise PlanningError(RejectionKind.NON_FINITE, "grasp pose is not finite")
        return self.make_plan(np.asarray(theta_real, dtype=float), grasp, now)
