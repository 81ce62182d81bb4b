"""Algorithm 1 (high-visibility motion planning) as a stateful, ROS-free planner.

The ``jtp_node`` wires it to ROS; everything it decides is here so that tests and the
kinematic benchmark run the same code.

API (all times in seconds of the node's clock, sim time in simulation)::

    planner = JointTrajectoryPlanner(PlannerConfig())
    planner.on_joint_state(names, positions, stamp)            # /joint_states
    out = planner.on_grasp_pose(position, quat_xyzw, stamp, frame_id)   # /gdc/grasp_pose
    out = planner.update(now)                                  # timer, e.g. 50 Hz

Every call that can change something returns a ``PlannerOutput``: the phase (publish it on
/jtp/phase when it changes), optionally a new arm and/or leg ``JointTrajectory`` (publish on
/arm_controller/joint_trajectory and /leg_controller/joint_trajectory, header.stamp =
``start_time``), optionally a gripper opening in metres (/gripper/command), the eq. 16 view
angle at the current state (/jtp/visibility) and a human-readable ``reason`` to log.

Phases (quadruped_grasp/names has the topics; the phase strings are ``Phase`` values):
idle -> approach (replanning) -> blind_approach (within d_min: follow the last plan) ->
closing (jaw closes at the end of the plan) -> lifting (the tool rises ``lift_height``) -> done.
Grasp check: when the jaw has closed (or during the lift) further than ``empty_opening``, it holds
nothing (the target moved while the camera was blind, a finger landed on it): retreat (jaw
open, tool up ``retreat_height``) -> approach again, up to ``max_attempts`` grasps. Failed on a malformed, non-finite, wrong
frame or unreachable grasp pose (no trajectory is sent for a rejected first pose; during an
approach the arm is told to hold where it is). A new valid pose after failed starts over;
``reset()`` returns to idle.

Algorithm 1 mapping: step 1 IK (kinematics.solve_ik), step 2 eq. 15 (interpolation), step 3
the tool-to-target distance d, steps 5-12 per waypoint (visibility.VisibilityOptimizer) while
d >= d_min, steps 14-19 follow the plan and close the jaw at k = n. Replanning: after
``ReplanPolicy.waypoints_before_replan`` waypoints of the current plan have been passed, a new
plan with the same number of waypoints is made from the measured joints and the latest grasp.
Squat (squat.py): a target below the dexterous workspace also gets a leg trajectory on the
arm's time stamps, and the arm plans for the target as it will be seen after the squat.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from jtp_planner.interpolation import (
    ReplanPolicy,
    TimingConfig,
    interpolate_joints,
    segment_times,
)
from jtp_planner.kinematics import ArmKinematics, GraspPose, IKResult
from jtp_planner.leg_ik import LegGeometry, LegIKError, current_hip_height
from jtp_planner.squat import SquatConfig, SquatPlan, plan_squat, required_drop
from jtp_planner.visibility import (
    OptStatus,
    VisibilityConfig,
    VisibilityOptimizer,
    VisibilityStats,
    view_angle,
)
from quadruped_grasp import names

ARM_JOINTS = names.ARM_JOINTS
LEG_JOINTS = names.LEG_JOINTS


class Phase(enum.StrEnum):
    IDLE = "idle"
    APPROACH = "approach"
    BLIND_APPROACH = "blind_approach"
    CLOSING = "closing"
    LIFTING = "lifting"
    RETREAT = "retreat"
    DONE = "done"
    FAILED = "failed"


@dataclass(frozen=True)
class PlannerConfig:
    policy: ReplanPolicy = ReplanPolicy()
    timing: TimingConfig = TimingConfig()
    visibility: VisibilityConfig = VisibilityConfig()
    squat: SquatConfig = SquatConfig()
    optimise_visibility: bool = True  # False: plain eq. 15 (for comparisons)
    d_min: float = 0.20  # m, tool-to-target distance below which replanning stops
    gripper_open: float = names.GRIPPER_MAX_OPENING_M  # m, /gripper/command
    gripper_closed: float = 0.0
    close_duration: float = 1.0  # s the jaw gets before the grasp counts as done
    arrival_tolerance: float = 0.02  # rad, largest joint error accepted as "at the goal"
    arrival_timeout: float = 1.0  # s after the plan's end before closing anyway (arm blocked)
    # After the plan's end, an arm whose joints moved less than stall_tolerance (rad) over the
    # last stall_window (s) has stopped short of the goal (a finger on the target): close now
    # rather than wait for arrival_timeout, blind. 0 tolerance: wait.
    stall_window: float = 0.2
    stall_tolerance: float = 0.005
    max_pose_age: float = 2.0  # s: grasp poses older than the joint state are ignored
    # Outlier gate: a G_r farther than max_pose_jump + max_target_speed * dt from the last
    # accepted one is ignored, unless outlier_patience such poses come in a row (then the target
    # really moved and the newest is taken). 0 patience: no gate.
    max_pose_jump: float = 0.03  # m
    max_target_speed: float = 0.2  # m/s
    outlier_patience: int = 3
    # No fresh G_r for this long during the approach (GDC down, target out of view): hold the
    # measured joints and replan as soon as a pose arrives. 0: keep following the last plan.
    pose_timeout: float = 1.0  # s
    hold_min_distance: float = 0.30  # m: closer than this the approach goes on without poses
    # Moving targets: plan for where the target will be when the plan ends, from the horizontal
    # velocity of the grasp poses of the last velocity_window (``target_velocity``: a robust
    # line fit, kept when significant); the lead looks ahead at most max_lead_horizon and is
    # capped at max_lead. 0 window: plan for the last pose, as the paper does.
    velocity_window: float = 1.5  # s
    min_target_speed: float = 0.04  # m/s below which the target counts as still
    velocity_significance: float = 2.5  # standard errors a speed must exceed to count
    # Plan for the fit's position (see ``target_fit``) rather than the newest pose's.
    smooth_target: bool = True
    max_lead: float = 0.08  # m
    max_lead_horizon: float = 1.0  # s
    lift_height: float = 0.20  # m the closed gripper rises after the grasp (0: no lift)
    lift_duration: float = 2.0  # s for the lift
    # Grasp check and retry: a jaw closed to less than empty_opening (from the measured
    # gripper_joint) holds nothing; the tool then rises retreat_height with the jaw open (above
    # GDC's d_min + 0.05 hysteresis, so detection resumes) and approaches again, at most
    # max_attempts grasps in all (1: no retry).
    max_attempts: int = 3
    empty_opening: float = 0.03  # m
    retreat_height: float = 0.35  # m
    retreat_duration: float = 1.5  # s
    # After a retreat with no grasp pose for search_timeout, the arm goes back to where the
    # first approach started (the target was seen from there) and waits as long again; then the
    # target counts as lost (failed).
    search_timeout: float = 3.0  # s

    def __post_init__(self) -> None:
        if self.stall_window <= 0.0 or self.stall_tolerance < 0.0:
            raise ValueError("stall_window > 0 and stall_tolerance >= 0 required")
        if self.max_attempts < 1:
            raise ValueError("max_attempts must be >= 1")
        if self.search_timeout <= 0.0:
            raise ValueError("search_timeout must be positive")
        if self.empty_opening < 0.0 or self.retreat_height < 0.0 or self.retreat_duration <= 0.0:
            raise ValueError("empty_opening, retreat_height >= 0 and retreat_duration > 0 required")


@dataclass(frozen=True)
class JointTrajectory:
    """A trajectory_msgs/JointTrajectory without ROS: start_time + times_from_start."""

    joint_names: tuple[str, ...]
    start_time: float
    times_from_start: np.ndarray  # (K,), > 0, increasing
    positions: np.ndarray  # (K, len(joint_names))

    @property
    def duration(self) -> float:
        return float(self.times_from_start[-1])


@dataclass(frozen=True)
class PlannerOutput:
    phase: Phase
    arm_trajectory: JointTrajectory | None = None
    leg_trajectory: JointTrajectory | None = None
    gripper_command: float | None = None
    visibility: float | None = None  # eq. 16 angle at the measured joints (rad)
    reason: str = ""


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

    @property
    def end_time(self) -> float:
        return self.start_time + float(self.times[-1])


@dataclass
class PlannerStats:
    plans: int = 0
    visibility: VisibilityStats = field(default_factory=VisibilityStats)
    rejected_poses: int = 0
    outlier_poses: int = 0  # G_r ignored by the outlier gate


class PlanningError(Exception):
    """A grasp the planner cannot execute; the message is the logged reason."""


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
        self.optimizer = VisibilityOptimizer(self.kin, self.config.visibility)
        self.stats = PlannerStats()
        self.reset()

    # --- state ------------------------------------------------------------------------------
    def reset(self) -> None:
        self.phase = Phase.IDLE
        self.plan: Plan | None = None
        self.grasp: GraspPose | None = None
        self.grasp_stamp = -math.inf
        self._grasp_hip_height: float | None = None  # hip height when G_r was measured
        self._close_start: float | None = None
        self._lift_end: float | None = None
        self._retreat_end: float | None = None
        self.attempt = 1  # grasp attempt under way (see max_attempts)
        self._observe: np.ndarray | None = None  # joints the first approach started from
        self._waiting_since: float | None = None  # after a retreat, no plan yet since then
        self._searched = False  # went back to _observe already
        self._joints: dict[str, float] = {}
        self._state_stamp = -math.inf
        self._arm_log: deque[tuple[float, np.ndarray]] = deque()  # (stamp, theta), stall_window
        self._outliers_in_row = 0
        self.holding = False  # approach paused for want of fresh grasp poses
        self._pose_history: list[tuple[float, np.ndarray]] = []  # (stamp, xy) accepted poses

    @property
    def theta_real(self) -> np.ndarray | None:
        if not all(j in self._joints for j in ARM_JOINTS):
            return None
        return np.array([self._joints[j] for j in ARM_JOINTS])

    @property
    def leg_joints(self) -> dict[str, float] | None:
        if not all(j in self._joints for j in LEG_JOINTS):
            return None
        return {j: self._joints[j] for j in LEG_JOINTS}

    def on_joint_state(
        self, joint_names: Sequence[str], positions: Sequence[float], stamp: float
    ) -> None:
        """Store measured joint positions (finite values only; unknown names ignored)."""
        for name, value in zip(joint_names, positions, strict=False):
            v = float(value)
            if math.isfinite(v):
                self._joints[name] = v
        self._state_stamp = max(self._state_stamp, float(stamp))
        theta = self.theta_real
        if theta is not None and math.isfinite(stamp):
            log = self._arm_log
            log.append((float(stamp), theta))
            while log and log[0][0] < self._state_stamp - 1.5 * self.config.stall_window:
                log.popleft()

    def arm_stalled(self) -> bool:
        """The arm joints moved less than ``stall_tolerance`` over the last ``stall_window``."""
        cfg, log = self.config, self._arm_log
        if cfg.stall_tolerance <= 0.0 or not log:
            return False
        recent = [q for t, q in log if t >= self._state_stamp - cfg.stall_window]
        if log[0][0] > self._state_stamp - cfg.stall_window or len(recent) < 2:
            return False  # not watched for a whole window yet
        q = np.array(recent)
        return float((q.max(axis=0) - q.min(axis=0)).max()) < cfg.stall_tolerance

    def gripper_opening(self) -> float | None:
        """Measured jaw opening (m): twice gripper_joint, one finger's travel."""
        travel = self._joints.get(names.GRIPPER_JOINT)
        return None if travel is None else 2.0 * travel

    def hip_height(self) -> float | None:
        legs = self.leg_joints
        return None if legs is None else current_hip_height(self.legs, legs)

    def current_grasp(self) -> GraspPose | None:
        """The latest G_r in the current {O_0}: a squat since it was measured lifts it."""
        if self.grasp is None:
            return None
        now, then = self.hip_height(), self._grasp_hip_height
        if now is None or then is None:
            return self.grasp
        return self.grasp.translated(dz=then - now)

    def visibility_angle(self) -> float | None:
        theta, grasp = self.theta_real, self.current_grasp()
        if theta is None or grasp is None:
            return None
        return float(view_angle(self.kin, theta, grasp.position))

    def _out(self, **kw) -> PlannerOutput:
        return PlannerOutput(self.phase, visibility=self.visibility_angle(), **kw)

    # --- grasp poses ------------------------------------------------------------------------
    def on_grasp_pose(
        self,
        position: Sequence[float],
        quat_xyzw: Sequence[float],
        stamp: float,
        frame_id: str = names.ARM_BASE_FRAME,
    ) -> PlannerOutput:
        """A /gdc/grasp_pose (G_r in arm_base_link). Validates, then plans (Algorithm 1)."""
        if frame_id != names.ARM_BASE_FRAME:
            return self._reject(
                f"grasp pose in frame '{frame_id}', expected '{names.ARM_BASE_FRAME}'"
            )
        try:
            grasp = GraspPose.from_position_quaternion(position, quat_xyzw)
        except (ValueError, TypeError) as exc:
            return self._reject(f"malformed grasp pose: {exc}")
        return self.on_grasp(grasp, stamp)

    def on_grasp(self, grasp: GraspPose, stamp: float) -> PlannerOutput:
        """Same as ``on_grasp_pose`` for an already decoded G_r."""
        if not grasp.is_finite() or not math.isfinite(stamp):
            return self._reject("grasp pose is not finite")
        if self.phase in (
            Phase.BLIND_APPROACH, Phase.CLOSING, Phase.LIFTING, Phase.RETREAT, Phase.DONE
        ):  # fmt: skip
            return self._out(reason=f"grasp pose ignored in phase {self.phase}")
        if stamp < self.grasp_stamp:
            return self._out(reason="grasp pose older than the last one ignored")
        if stamp < self._state_stamp - self.config.max_pose_age:
            return self._out(reason="stale grasp pose ignored")
        theta = self.theta_real
        if theta is None:
            return self._out(reason="no arm joint state yet: grasp pose ignored")
        jump = self._outlier_jump(grasp, float(stamp))
        if jump is not None:
            return self._out(reason=f"grasp pose {jump:.3f} m from the last one: outlier ignored")
        previous = (self.grasp, self.grasp_stamp, self._grasp_hip_height)
        self._remember(grasp, float(stamp))
        self.grasp, self.grasp_stamp = grasp, float(stamp)
        self._grasp_hip_height = self.hip_height()
        if self.phase is Phase.APPROACH and self.plan is not None and not self.holding:
            return self._out(reason="grasp pose updated")  # used at the next replanning
        try:
            plan = self._make_plan(theta, grasp, max(self._state_stamp, float(stamp)))
        except PlanningError as exc:
            self.grasp, self.grasp_stamp, self._grasp_hip_height = previous
            return self._reject(str(exc))
        resumed = self.holding
        if self._observe is None:
            self._observe = theta.copy()
        self._waiting_since = None
        self.phase, self.holding = Phase.APPROACH, False
        if resumed:
            return self._publish(plan, reason="fresh grasp pose: approach resumed")
        return self._publish(plan, gripper=self.config.gripper_open, reason="planned")

    def _outlier_jump(self, grasp: GraspPose, stamp: float) -> float | None:
        """The jump (m) when ``grasp`` is an outlier to ignore, else None (and the gate resets)."""
        cfg = self.config
        last = self.current_grasp()
        if cfg.outlier_patience <= 0 or last is None or self.phase is not Phase.APPROACH:
            return None
        jump = float(np.linalg.norm(grasp.position - last.position))
        allowed = cfg.max_pose_jump + cfg.max_target_speed * max(0.0, stamp - self.grasp_stamp)
        if jump <= allowed or self._outliers_in_row >= cfg.outlier_patience:
            self._outliers_in_row = 0
            return None
        self._outliers_in_row += 1
        self.stats.outlier_poses += 1
        return jump

    def _hold_trajectories(self) -> tuple[JointTrajectory | None, JointTrajectory | None]:
        """Stop where we are: one-point trajectories at the measured joints (legs only while a
        squat is under way)."""
        hold = legs = None
        if self.theta_real is not None:
            hold = JointTrajectory(
                ARM_JOINTS, self._state_stamp, np.array([0.1]), self.theta_real[None, :]
            )
            leg_now = self.leg_joints
            if self.plan is not None and self.plan.squat is not None and leg_now is not None:
                legs = JointTrajectory(
                    LEG_JOINTS,
                    self._state_stamp,
                    np.array([0.1]),
                    np.array([[leg_now[j] for j in LEG_JOINTS]]),
                )
        return hold, legs

    def _reject(self, reason: str) -> PlannerOutput:
        self.stats.rejected_poses += 1
        hold = legs = None
        if self.phase is Phase.APPROACH:
            hold, legs = self._hold_trajectories()
        self.phase = Phase.FAILED
        self.plan = None
        return self._out(arm_trajectory=hold, leg_trajectory=legs, reason=reason)

    # --- the timer --------------------------------------------------------------------------
    def update(self, now: float) -> PlannerOutput:
        """Advance Algorithm 1: replan, switch to the blind approach, close the jaw."""
        theta = self.theta_real
        if self.phase is Phase.CLOSING:
            if self._close_start is not None and now - self._close_start >= (
                self.config.close_duration
            ):
                if self._jaw_empty():
                    return self._start_retreat(now, "the jaw closed on nothing")
                return self._start_lift(now)
            return self._out()
        if self.phase is Phase.RETREAT:
            if self._retreat_end is not None and now >= self._retreat_end:
                self.phase, self.plan, self.holding = Phase.APPROACH, None, False
                self._waiting_since, self._searched = now, False
                return self._out(reason=f"attempt {self.attempt}: waiting for a grasp pose")
            return self._out()
        if self.phase is Phase.APPROACH and self.plan is None and self._waiting_since is not None:
            return self._search(now)
        if self.phase is Phase.LIFTING:
            if self._jaw_empty():
                return self._start_retreat(now, "the target slipped out of the jaw")
            if self._lift_end is not None and now >= self._lift_end:
                self.phase = Phase.DONE
                return self._out(reason="lifted")
            return self._out()
        if self.phase not in (Phase.APPROACH, Phase.BLIND_APPROACH) or self.plan is None:
            return self._out()
        if theta is None:
            return self._out()
        plan = self.plan
        target = self.current_grasp().position
        d = float(np.linalg.norm(self.kin.tool_point(theta) - target))
        if self.phase is Phase.APPROACH and d < self.config.d_min:
            self.phase = Phase.BLIND_APPROACH  # steps 13-19: follow the last plan
            return self._out(reason=f"within d_min ({d:.3f} m): following the last plan")
        if self.phase is Phase.BLIND_APPROACH:
            at_goal = np.abs(theta - plan.goal).max() <= self.config.arrival_tolerance
            if now >= plan.end_time and (
                at_goal or self.arm_stalled() or now >= plan.end_time + self.config.arrival_timeout
            ):
                self.phase = Phase.CLOSING  # step 15: close jaw
                self._close_start = now
                return self._out(
                    gripper_command=self.config.gripper_closed,
                    reason="end of the plan: closing the jaw",
                )
            return self._out()
        if self.holding:
            return self._out()
        if (
            self.config.pose_timeout > 0
            and now - self.grasp_stamp > self.config.pose_timeout
            and d > self.config.hold_min_distance
        ):
            self.holding = True
            arm, legs = self._hold_trajectories()
            return self._out(
                arm_trajectory=arm,
                leg_trajectory=legs,
                reason=f"no grasp pose for {now - self.grasp_stamp:.1f} s: holding",
            )
        passed = int(np.searchsorted(plan.times, now - plan.start_time, side="right"))
        if passed >= self.config.policy.waypoints_before_replan or now >= plan.end_time:
            try:
                new = self._make_plan(theta, self.current_grasp(), now)
            except PlanningError as exc:
                return self._reject(str(exc))
            return self._publish(new, reason="replanned")
        return self._out()

    def _search(self, now: float) -> PlannerOutput:
        """No grasp pose since the retreat: back to where the first approach started, then
        failed (target lost)."""
        cfg, theta = self.config, self.theta_real
        if now - self._waiting_since < cfg.search_timeout:  # update() calls it while waiting
            return self._out()
        if self._searched or self._observe is None or theta is None:
            self.phase, self._waiting_since = Phase.FAILED, None
            return self._out(reason="target lost: no grasp pose after the retreat and the search")
        self._searched, self._waiting_since = True, now
        wps = interpolate_joints(theta, self._observe, 10)  # eq. 15, at full speed
        times = segment_times(theta, wps, np.full(len(wps), np.inf), cfg.timing)
        return self._out(
            arm_trajectory=JointTrajectory(ARM_JOINTS, now, times, wps),
            reason=f"no grasp pose for {cfg.search_timeout:.1f} s: back to the first approach's start",
        )

    def _jaw_empty(self) -> bool:
        """The closed jaw holds nothing and another attempt is allowed."""
        opening = self.gripper_opening()
        return (
            opening is not None
            and opening < self.config.empty_opening
            and self.attempt < self.config.max_attempts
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
        cfg = self.config
        arm, failure = self._rise(cfg.retreat_height, cfg.retreat_duration, now)
        if arm is None:  # cannot rise: open where we are and let the next pose replan
            arm, _ = self._hold_trajectories()
        self.attempt += 1
        self.phase, self.plan = Phase.RETREAT, None
        self._retreat_end = now + cfg.retreat_duration
        self._pose_history.clear()  # the target may have been pushed: fit it afresh
        return self._out(
            arm_trajectory=arm,
            gripper_command=cfg.gripper_open,
            reason=f"{why}: retreating for attempt {self.attempt} of {cfg.max_attempts}"
            + (f" (cannot rise: {failure})" if failure else ""),
        )

    def _start_lift(self, now: float) -> PlannerOutput:
        """After the jaw closed: raise the tool by ``lift_height`` keeping its orientation."""
        cfg = self.config
        if cfg.lift_height <= 0.0 or self.theta_real is None:
            self.phase = Phase.DONE
            return self._out(reason="grasp closed")
        arm, failure = self._rise(cfg.lift_height, cfg.lift_duration, now)  # eq. 15 here too
        if arm is None:
            self.phase = Phase.DONE
            return self._out(reason=f"grasp closed; lift unreachable ({failure})")
        self.phase = Phase.LIFTING
        self._lift_end = now + cfg.lift_duration
        return self._out(arm_trajectory=arm, reason=f"grasp closed: lifting {cfg.lift_height} m")

    def _publish(self, plan: Plan, gripper: float | None = None, reason: str = "") -> PlannerOutput:
        self.plan = plan
        arm = JointTrajectory(ARM_JOINTS, plan.start_time, plan.times.copy(), plan.waypoints)
        legs = None
        if plan.squat is not None and self.leg_joints is not None:
            legs = JointTrajectory(
                LEG_JOINTS,
                plan.start_time,
                plan.times.copy(),
                plan.squat.leg_waypoints(self.leg_joints),
            )
        return self._out(
            arm_trajectory=arm, leg_trajectory=legs, gripper_command=gripper, reason=reason
        )

    # --- Algorithm 1 ------------------------------------------------------------------------
    def solve_goal(self, grasp: GraspPose, seed: np.ndarray) -> tuple[IKResult, SquatPlan | None]:
        """Step 1 (eq. 14), with the squat when Z_r is below the dexterous workspace."""
        squat = None
        target = grasp
        legs = self.leg_joints
        if required_drop(grasp.z, self.config.squat) > 0.0:
            if legs is None:
                raise PlanningError("target below the arm's workspace and no leg joint state")
            try:
                squat = plan_squat(grasp.z, legs, self.legs, self.config.squat)
            except LegIKError as exc:
                raise PlanningError(f"squat impossible: {exc}") from None
            target = grasp.translated(dz=squat.delta_z)
        ik = self.kin.solve_ik(target, seed=seed)
        if not ik.ok:
            raise PlanningError(f"grasp pose unreachable ({ik.status.value}): {ik.reason}")
        return ik, squat

    def _remember(self, grasp: GraspPose, stamp: float) -> None:
        window = self.config.velocity_window
        self._pose_history.append((stamp, np.asarray(grasp.position[:2], dtype=float)))
        self._pose_history = [(t, p) for t, p in self._pose_history if t >= stamp - window]

    def target_velocity(self) -> np.ndarray:
        """Horizontal velocity (m/s) of the target from the recent grasp poses (``target_fit``)."""
        return self.target_fit()[1]

    def target_fit(self) -> tuple[np.ndarray | None, np.ndarray]:
        """Robust fit of the grasp poses of the last ``velocity_window``: the target's
        horizontal position at the newest pose and its velocity (m/s).

        A Theil-Sen line per axis (the median of all pairwise slopes, so a few bad poses cannot
        fake a motion). The velocity is kept only when significant: at least
        ``min_target_speed`` and more than ``velocity_significance`` standard errors (from the
        residuals' MAD) from zero; otherwise it is zero (no lead), the position still the
        line's at the newest pose. GDC's best grasp can flip between two spots on the bag and
        its last poses before d_min, from close up, can be several cm off: the fit, not the
        newest pose, is what a plan should aim at. (None, 0) with fewer than 6 poses or when
        they span less than half the window."""
        cfg = self.config
        hist = self._pose_history
        none = (None, np.zeros(2))
        if cfg.velocity_window <= 0 or len(hist) < 6:
            return none
        t = np.array([h[0] for h in hist])
        if t[-1] - t[0] < 0.5 * cfg.velocity_window:
            return none
        xy = np.array([h[1] for h in hist])
        i, j = np.triu_indices(len(t), 1)
        dt = t[j] - t[i]
        ok = dt > 1e-6
        if not ok.any():
            return none
        v = np.median((xy[j] - xy[i])[ok] / dt[ok, None], axis=0)
        resid = xy - v * t[:, None]
        intercept = np.median(resid, axis=0)
        sigma = 1.4826 * np.median(np.abs(resid - intercept), axis=0)  # robust scatter (m)
        se = sigma / math.sqrt(float(np.sum((t - t.mean()) ** 2)))  # slope standard errors
        speed = float(np.linalg.norm(v))
        moving = speed >= cfg.min_target_speed and speed > cfg.velocity_significance * float(
            np.linalg.norm(se * v / speed)  # the error along the motion
        )
        # Not significantly moving: still the line's position at the newest pose (a window
        # median would lag a slow drag by half the window), but no lead.
        return intercept + v * t[-1], v if moving else np.zeros(2)

    def _make_plan(self, theta_real: np.ndarray, grasp: GraspPose, now: float) -> Plan:
        """Algorithm 1's plan for ``grasp``: at the robust fit's position when
        ``smooth_target`` (orientation and height from the newest pose), led by the target's
        motion when it moves."""
        fitted, v = self.target_fit()
        if self.config.smooth_target and fitted is not None:
            grasp = grasp.translated(dx=fitted[0] - grasp.x, dy=fitted[1] - grasp.y)
        plan = self._plan_for(theta_real, grasp, now)
        speed = float(np.linalg.norm(v))
        if speed == 0.0:
            return plan
        horizon = min(
            max(0.0, now - self.grasp_stamp) + float(plan.times[-1]), self.config.max_lead_horizon
        )
        lead = min(speed * horizon, self.config.max_lead) * v / speed
        return self._plan_for(theta_real, grasp.translated(dx=lead[0], dy=lead[1]), now)

    def _plan_for(self, theta_real: np.ndarray, grasp: GraspPose, now: float) -> Plan:
        cfg = self.config
        ik, squat = self.solve_goal(grasp, theta_real)
        goal = ik.theta
        wps = interpolate_joints(theta_real, goal, cfg.policy.alpha)  # step 2, eq. 15
        # During a squat the target rises in {O_0} as the hips go down at v_h = h / t, i.e. in
        # proportion to time: estimate the waypoint times first, then place the targets.
        drop = 0.0 if squat is None else squat.delta_z
        frac = np.arange(1, len(wps) + 1) / len(wps)
        for _ in range(2):
            targets = grasp.position[None, :] + np.outer(frac, [0.0, 0.0, drop])
            distances = np.linalg.norm(self.kin.tool_point(wps) - targets, axis=1)  # step 3
            times = segment_times(theta_real, wps, distances, cfg.timing)
            frac = times / times[-1]
        targets = grasp.position[None, :] + np.outer(frac, [0.0, 0.0, drop])
        statuses: list[OptStatus | None] = [None] * len(wps)
        if cfg.optimise_visibility:
            correction = np.zeros(5)
            for k in range(len(wps)):
                if distances[k] < cfg.d_min:  # steps 14-19: no optimisation near the target
                    continue
                res = self.optimizer.process(wps[k], targets[k], x0=wps[k] + correction)
                self.stats.visibility.add(res)
                statuses[k] = res.status
                if res.status in (OptStatus.OPTIMISED, OptStatus.IMPROVED):
                    correction = res.theta - wps[k]
                    wps[k] = res.theta
                else:
                    correction = np.zeros(5)
            distances = np.linalg.norm(self.kin.tool_point(wps) - targets, axis=1)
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
        self.stats.plans += 1
        return Plan(
            now,
            theta_real.copy(),
            wps,
            times,
            targets,
            distances,
            goal,
            grasp,
            squat,
            tuple(statuses),
        )

    def plan_from(self, theta_real: np.ndarray, grasp: GraspPose, now: float = 0.0) -> Plan:
        """One Algorithm-1 plan without changing the planner's phase (tests, benchmarks).

        Raises PlanningError with the reason when the grasp cannot be planned.
        """
        if not grasp.is_finite():
            raise PlanningError("grasp pose is not finite")
        return self._make_plan(np.asarray(theta_real, dtype=float), grasp, now)
