"""Joint-space PID control and trajectory sampling shared by the leg and arm controllers.

Plain Python (no ROS) so that unit tests and the MuJoCo closed-loop test run the same control law
as the nodes. The paper's LJC and MJC "utilize a PID algorithm" (Section 3.1); this module is
that PID, per joint and vectorised:

    tau = clamp(kp * (q_ref - q) + kd * (qd_ref - qd) + i_term + tau_ff, -effort, effort)
    i_term <- clamp(i_term + dt * ki * (q_ref - q) [+ back-calculation], -i_clamp, i_clamp)

* The D term acts on the measured joint velocity against the reference velocity (the slope of
  the active trajectory segment), so a step in the reference gives no derivative kick.
* Anti-windup follows ros-controls control_toolbox: ``conditional_integration`` freezes the
  integral of a joint whose output is saturated while its error would push it further into
  saturation; ``back_calculation`` bleeds the integral by (tau_sat - tau) / tracking_time_constant;
  ``none`` only applies ``i_clamp``. Saturation is judged on the total effort (PID + feed-forward),
  which is what the actuator receives.
* Trajectories beyond the position limits (more than a tolerance) or faster than the velocity
  limits are refused (:class:`TrajectoryLimits`); points within the tolerance, and references,
  are clamped to the position limits; efforts to the effort limits.

Safety behaviour of :class:`JointController` (the node adds the watchdog and the e-stop service):

* Until the first joint state arrives nothing is commanded. The first state sets the reference
  to the measured position ("hold").
* Stale states (``on_stale``): the active trajectory is aborted, the integral is reset and the
  reference is frozen at the last measured position with zero reference velocity. When states
  resume the controller holds that position until a new trajectory arrives.
* E-stop engaged: reference := measured position at engagement, trajectory aborted, integral
  reset, feed-forward zero (the PID keeps holding), new trajectories and gripper commands
  rejected until released. On release the controller keeps holding that position, with the
  feed-forward back on and the integral reset again.
* Time going backwards (a simulator reset) is treated like a fresh start: hold the measured
  position, integral reset.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np

from quadruped_grasp.joint_states import (  # noqa: F401 (re-exported: the controllers' API)
    JointStateSelector,
    MeasuredState,
    duplicated_names,
    select_joint_state,
)
from quadruped_grasp.params import build_config, param, parameter_fields
from quadruped_grasp.robot_model import JointLimits
from quadruped_grasp.rolling_stats import RollingStats


class AntiWindup(StrEnum):
    """Anti-windup strategies, named as in control_toolbox's ``AntiWindupStrategy``."""

    NONE = "none"
    CONDITIONAL_INTEGRATION = "conditional_integration"
    BACK_CALCULATION = "back_calculation"


@dataclass(frozen=True)
class PidGains:
    """Gains of one joint (or one joint group). ``i_clamp`` bounds the integral term, in N*m or N."""

    p: float
    i: float = 0.0
    d: float = 0.0
    i_clamp: float = 0.0

    def __post_init__(self) -> None:
        values = (self.p, self.i, self.d, self.i_clamp)
        if not all(np.isfinite(v) and v >= 0.0 for v in values):
            raise ValueError(f"PID gains must be finite and >= 0, got {self}")


@dataclass(frozen=True)
class PidConfig:
    """Per-joint gains, effort limits and the anti-windup strategy, as arrays in joint order."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    i_clamp: np.ndarray
    effort_limit: np.ndarray
    antiwindup: AntiWindup = AntiWindup.CONDITIONAL_INTEGRATION
    # Back-calculation only; 0 picks control_toolbox's default: sqrt(kd/ki), or kp/ki if kd = 0.
    tracking_time_constant: float = 0.0

    @classmethod
    def from_gains(
        cls,
        gains: Sequence[PidGains],
        effort_limit: Sequence[float],
        antiwindup: AntiWindup | str = AntiWindup.CONDITIONAL_INTEGRATION,
        tracking_time_constant: float = 0.0,
    ) -> PidConfig:
        effort = np.asarray(effort_limit, dtype=float)
        if effort.shape != (len(gains),) or np.any(~(effort > 0.0)):
            raise ValueError("need one positive effort limit per joint")
        if not (np.isfinite(tracking_time_constant) and tracking_time_constant >= 0.0):
            raise ValueError("tracking_time_constant must be >= 0")
        return cls(
            kp=np.array([g.p for g in gains]),
            ki=np.array([g.i for g in gains]),
            kd=np.array([g.d for g in gains]),
            i_clamp=np.array([g.i_clamp for g in gains]),
            effort_limit=effort,
            antiwindup=AntiWindup(antiwindup),
            tracking_time_constant=float(tracking_time_constant),
        )

    @property
    def size(self) -> int:
        return len(self.kp)


class Pid:
    """Vectorised PID with integral clamp, anti-windup and output saturation."""

    def __init__(self, config: PidConfig):
        self.config = config
        self.i_term = np.zeros(config.size)
        self._trk_tc = self._tracking_time_constants(config)

    @staticmethod
    def _tracking_time_constants(config: PidConfig) -> np.ndarray:
        if config.tracking_time_constant > 0.0:
            return np.full(config.size, config.tracking_time_constant)
        with np.errstate(divide="ignore", invalid="ignore"):
            default = np.where(
                config.kd > 0.0, np.sqrt(config.kd / config.ki), config.kp / config.ki
            )
        # ki = 0: nothing integrates, the value is never used; keep it finite.
        return np.where(config.ki > 0.0, default, 1.0)

    def reset(self) -> None:
        self.i_term[:] = 0.0

    def set_config(self, config: PidConfig) -> None:
        """New gains from the next update on (a runtime parameter change); the integral term is
        kept, within the new clamp, so a gain change does not kick the joint."""
        if config.size != self.config.size:
            raise ValueError(
                f"PID config for {config.size} joints, the controller has {self.config.size}"
            )
        self.config = config
        self._trk_tc = self._tracking_time_constants(config)
        self.i_term = np.clip(self.i_term, -config.i_clamp, config.i_clamp)

    def compute(
        self,
        error: np.ndarray,
        error_dot: np.ndarray,
        dt: float,
        feedforward: np.ndarray | None = None,
        scale: tuple[float, float, float] = (1.0, 1.0, 1.0),
    ) -> np.ndarray:
        """Saturated effort for position error ``q_ref - q`` and velocity error ``qd_ref - qd``.

        ``dt <= 0`` (a repeated time stamp) computes the output without integrating. ``scale``
        multiplies kp, ki and kd (the delay schedule, :class:`DelaySchedule`).
        """
        cfg = self.config
        sp, si, sd = scale
        ff = np.zeros(cfg.size) if feedforward is None else np.asarray(feedforward, dtype=float)
        kp, kd = (cfg.kp, cfg.kd) if sp == sd == 1.0 else (cfg.kp * sp, cfg.kd * sd)
        pd = kp * error + kd * error_dot + ff
        unsaturated = pd + self.i_term
        saturated = np.clip(unsaturated, -cfg.effort_limit, cfg.effort_limit)
        if dt > 0.0:
            increment = dt * (cfg.ki if si == 1.0 else cfg.ki * si) * error
            if cfg.antiwindup is AntiWindup.CONDITIONAL_INTEGRATION:
                # control_toolbox: integrate when unsaturated or when the error points back.
                integrate = (unsaturated == saturated) | (error * unsaturated <= 0.0)
                increment = np.where(integrate, increment, 0.0)
            elif cfg.antiwindup is AntiWindup.BACK_CALCULATION:
                increment = increment + dt * (saturated - unsaturated) / self._trk_tc
                increment = np.where(cfg.ki > 0.0, increment, 0.0)
            self.i_term = np.clip(self.i_term + increment, -cfg.i_clamp, cfg.i_clamp)
        return saturated

    def drive_effort(
        self,
        error: np.ndarray,
        error_dot: np.ndarray,
        dt: float,
        feedforward: np.ndarray | None = None,
        scale_i: float = 1.0,
    ) -> np.ndarray:
        """The drive interface's feed-forward: ``feedforward`` + the integral term, the
        integral updated as ``compute`` does (anti-windup judged on the effort the drive's
        PD with these gains would give), within the effort limits. The drive closes the P and
        D parts itself at the physics rate (``sim_bridge.drives``)."""
        cfg = self.config
        saturated = self.compute(error, error_dot, dt, feedforward, (1.0, scale_i, 1.0))
        del saturated  # (the integral is what it updates)
        ff = np.zeros(cfg.size) if feedforward is None else np.asarray(feedforward, dtype=float)
        return np.clip(ff + self.i_term, -cfg.effort_limit, cfg.effort_limit)


@dataclass(frozen=True)
class DriveSetpoint:
    """One drive-interface command (controller joint order): the drive tracks ``position``
    and ``velocity`` with ``stiffness`` and ``damping`` and adds ``effort``."""

    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


# A directly set reference (the gripper) moves at this fraction of the joint's velocity limit:
# the joint lags its moving reference and catches up a little faster at the end.
REFERENCE_SPEED_FRACTION = 0.8

# --- trajectories ------------------------------------------------------------------------------


def validate_trajectory(
    joint_names: Sequence[str],
    times_from_start: Sequence[float],
    positions: Sequence[Sequence[float]],
    controller_joints: Sequence[str],
    velocities: Sequence[Sequence[float]] | None = None,
) -> str | None:
    """Why a trajectory cannot be executed, or None when it can.

    ``velocities`` (per point, may be empty) are checked for size here; when every point has
    them the controller interpolates a cubic spline through positions and velocities (checked
    against the velocity limits), else linearly through the positions.
    """
    if len(joint_names) == 0:
        return "no joint names"
    unknown = sorted(set(joint_names) - set(controller_joints))
    if unknown:
        return f"unknown joint names {unknown} (this controller has {list(controller_joints)})"
    if len(set(joint_names)) != len(joint_names):
        return f"duplicated joint names in {list(joint_names)}"
    if len(positions) == 0:
        return "no points"
    if len(times_from_start) != len(positions):
        return f"{len(times_from_start)} times for {len(positions)} points"
    times = np.asarray(times_from_start, dtype=float)
    if not np.all(np.isfinite(times)):
        return "non-finite time_from_start"
    if times[0] < 0.0:
        return f"negative time_from_start {times[0]:.6f} s"
    if np.any(np.diff(times) <= 0.0):
        k = int(np.argmax(np.diff(times) <= 0.0)) + 1
        return (
            f"time_from_start not strictly increasing at point {k} "
            f"({times[k - 1]:.6f} s then {times[k]:.6f} s)"
        )
    n = len(joint_names)
    for k, point in enumerate(positions):
        if len(point) != n:
            return f"point {k} has {len(point)} positions for {n} joints"
        if not np.all(np.isfinite(np.asarray(point, dtype=float))):
            return f"point {k} has non-finite positions"
    for k, point in enumerate(velocities or ()):
        if len(point) not in (0, n):
            return f"point {k} has {len(point)} velocities for {n} joints"
    return None


@dataclass(frozen=True)
class TrajectoryLimits:
    """What a trajectory may ask of the drives (MoveIt and ros2_control's joint limits refuse
    the same): every point within the position limits plus ``position_tolerance`` (a point inside
    that band is clamped onto the limit and counted), and no segment faster than the joint's
    velocity limit (the robot description's) times ``1 + speed_margin``."""

    position_tolerance: float = field(
        default=0.01,
        metadata=param(
            "rad (m for the gripper) a trajectory point may lie beyond a joint limit "
            "(clamped); further: the trajectory is rejected",
            name="trajectory_position_tolerance",
            min=0.0,
        ),
    )
    speed_margin: float = field(
        default=0.1,
        metadata=param(
            "fraction above a joint's velocity limit a trajectory segment may ask for; "
            "faster: rejected",
            name="trajectory_speed_margin",
            min=0.0,
        ),
    )


def trajectory_limit_violation(
    joint_names: Sequence[str],
    times_from_start: np.ndarray,
    points: np.ndarray,
    start_positions: np.ndarray,
    limits: JointLimits,
    indices: np.ndarray,
    config: TrajectoryLimits,
) -> str | None:
    """Why a (validated) trajectory asks more than the drives allow, or None.

    The first segment runs from ``start_positions`` (the reference when it arrives) to the first
    point over its ``time_from_start``; a first point within ``position_tolerance`` of the
    reference passes at any time (a first point at 0 s further away is a jump).
    """
    lower, upper = limits.lower[indices], limits.upper[indices]
    tol = config.position_tolerance
    outside = (points < lower - tol) | (points > upper + tol)
    if np.any(outside):
        k, j = (int(v[0]) for v in np.nonzero(outside))
        return (
            f"point {k}: {joint_names[j]} = {points[k, j]:.4g} is beyond its limits "
            f"[{lower[j]:.4g}, {upper[j]:.4g}] (tolerance {tol:g})"
        )
    path = np.vstack((start_positions[None, :], points))
    steps = np.abs(np.diff(path, axis=0))
    durations = np.diff(np.concatenate(([0.0], times_from_start)))
    allowed = limits.velocity[indices] * (1.0 + config.speed_margin)
    # A client starts its trajectory from the measured joints, which differ from the reference
    # by the tracking error: a first point within position_tolerance of it is fine at any time.
    moves = steps > 1e-9
    moves[0] &= steps[0] > tol
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(moves, steps / durations[:, None], 0.0)
    too_fast = speed > allowed
    if np.any(too_fast):
        k, j = (int(v[0]) for v in np.nonzero(too_fast))
        asked = "a jump" if durations[k] <= 0.0 else f"{speed[k, j]:.3g}/s"
        frm = "the current reference" if k == 0 else f"point {k - 1}"
        return (
            f"point {k}: {joint_names[j]} from {frm} asks {asked} "
            f"({steps[k, j]:.3g} in {durations[k]:.3g} s), beyond its velocity limit "
            f"{limits.velocity[indices][j]:g}/s (margin {config.speed_margin:g})"
        )
    return None


@dataclass(frozen=True)
class TrajectorySample:
    positions: np.ndarray
    velocities: np.ndarray
    finished: bool


class TrajectorySampler:
    """The position reference through validated points, in absolute time, interpolated as
    ros2_control's joint_trajectory_controller does: piecewise linear through positions only,
    a cubic (Hermite) spline when every point also carries velocities.

    Before the first point the reference moves from ``start_positions`` (the reference held
    when the trajectory arrived, with ``start_velocities``) at ``start_time``; after the last
    point it holds the last point (velocity zero).
    """

    def __init__(
        self,
        start_time: float,
        start_positions: np.ndarray,
        times_from_start: Sequence[float],
        positions: np.ndarray,
        velocities: np.ndarray | None = None,
        start_velocities: np.ndarray | None = None,
    ):
        self.start_time = float(start_time)
        points = np.asarray(positions, dtype=float)
        tfs = np.asarray(times_from_start, dtype=float)
        start = np.asarray(start_positions, dtype=float)[None, :]
        vel = None if velocities is None else np.asarray(velocities, dtype=float)
        if tfs[0] > 0.0:
            tfs = np.concatenate(([0.0], tfs))
            points = np.concatenate((start, points))
            if vel is not None:
                v0 = np.zeros(points.shape[1]) if start_velocities is None else start_velocities
                vel = np.concatenate((np.asarray(v0, dtype=float)[None, :], vel))
        self.times = self.start_time + tfs
        self.points = points
        self.velocities = vel  # None: linear
        self.end_time = float(self.times[-1])

    def sample(self, t: float) -> TrajectorySample:
        zero = np.zeros(self.points.shape[1])
        if t >= self.end_time:
            return TrajectorySample(self.points[-1].copy(), zero, True)
        if t < self.times[0]:
            return TrajectorySample(self.points[0].copy(), zero, False)
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        t0, t1 = self.times[k], self.times[k + 1]
        p0, p1 = self.points[k], self.points[k + 1]
        if self.velocities is None:
            slope = (p1 - p0) / (t1 - t0)
            return TrajectorySample(p0 + slope * (t - t0), slope, False)
        h, s = t1 - t0, (t - t0) / (t1 - t0)
        m0, m1 = self.velocities[k] * h, self.velocities[k + 1] * h
        pos = ((2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * m0
               + (-2 * s**3 + 3 * s**2) * p1 + (s**3 - s**2) * m1)  # fmt: skip
        vel = ((6 * s**2 - 6 * s) * p0 + (3 * s**2 - 4 * s + 1) * m0
               + (-6 * s**2 + 6 * s) * p1 + (3 * s**2 - 2 * s) * m1) / h  # fmt: skip
        return TrajectorySample(pos, vel, False)


# --- the controller core -----------------------------------------------------------------------


@dataclass(frozen=True)
class DelaySchedule:
    """Gains for a delayed loop, from the delay the state stamps show.

    The PID is tuned for the lockstep loop, where a command acts one control period after its
    state. Over a network, or on a loaded machine, the command acts later, and a loop tuned
    that tight oscillates: at 5-50 ms the legs sink and bounce. The controller measures the lag
    of each state (its clock at the callback minus the state's stamp, the sensor time), keeps a
    conservative estimate of the whole loop's delay (twice that lag, the way back unseen; a
    peak that decays with ``decay_time``) and scales kp, ki and kd towards ``p``, ``i``, ``d``
    as that estimate reaches ``full_delay``. With no lag (lockstep) the gains are the tuned
    ones. ``test_controller_closed_loop`` holds the figures with 5-50 ms of jittered delay.
    """

    full_delay: float = field(
        default=0.02,
        metadata=param(
            "s of estimated loop delay at which the delay gains apply fully",
            name="delay_full",
            min=1e-4,
        ),
    )
    p: float = field(
        default=1.0, metadata=param("kp scale at full delay", name="delay_gain_p", min=0.0, max=1.0)
    )
    i: float = field(
        default=1.0, metadata=param("ki scale at full delay", name="delay_gain_i", min=0.0, max=1.0)
    )
    d: float = field(
        default=1.0, metadata=param("kd scale at full delay", name="delay_gain_d", min=0.0, max=1.0)
    )
    decay_time: float = field(
        default=1.0,
        metadata=param(
            "s for the delay estimate's peak to decay by e", name="delay_decay_time", min=1e-3
        ),
    )

    def factors(self, delay: float) -> tuple[float, float, float]:
        u = min(max(delay / self.full_delay, 0.0), 1.0)
        if u == 0.0:
            return 1.0, 1.0, 1.0
        return 1.0 + u * (self.p - 1.0), 1.0 + u * (self.i - 1.0), 1.0 + u * (self.d - 1.0)


# A state that follows the previous one after more than this is a gap (a stalled process, a lost
# message): the integral does not take the whole gap in one step.
MAX_INTEGRATION_DT = 0.02

FeedForward = Callable[[Mapping[str, float]], np.ndarray]
"""Feed-forward efforts in controller joint order from all measured joint positions by name."""


@dataclass
class ControllerCounters:
    """What the controller refused or survived; the node logs and exposes these."""

    rejected_states: int = 0
    rejected_trajectories: int = 0
    rejected_gripper_commands: int = 0
    stale_events: int = 0
    time_resets: int = 0
    clamped_trajectory_points: int = 0  # within the position tolerance of a limit
    old_states: int = 0  # stamped before the newest state (late, injected) or far ahead of it
    fault_holds: int = 0  # holds after an unexpected error in the node


@dataclass
class _ActiveTrajectory:
    sampler: TrajectorySampler
    indices: np.ndarray  # controller joint index of each trajectory column
    owned: np.ndarray = field(init=False)  # columns still driven (others were overridden)

    def __post_init__(self) -> None:
        self.owned = np.ones(len(self.indices), dtype=bool)


class JointController:
    """References, trajectory, PID, feed-forward and the safety states of one joint controller."""

    def __init__(
        self,
        joints: Sequence[str],
        limits: JointLimits,
        pid_config: PidConfig,
        feedforward: FeedForward | None = None,
        delay_schedule: DelaySchedule | None = None,
        trajectory_limits: TrajectoryLimits | None = None,
    ):
        if tuple(limits.names) != tuple(joints) or pid_config.size != len(joints):
            raise ValueError("limits and gains must be given in the controller's joint order")
        self.delay_schedule = delay_schedule or DelaySchedule()
        self.trajectory_limits = trajectory_limits or TrajectoryLimits()
        self.delay_estimate = 0.0  # s, the loop delay the gains are scheduled for
        self._min_gap = math.inf  # s, the shortest gap between two states: their period
        self.joints = tuple(joints)
        self.index = {name: i for i, name in enumerate(self.joints)}
        self.limits = limits
        self.pid = Pid(pid_config)
        self.feedforward = feedforward
        self.feedforward_enabled = feedforward is not None
        self.counters = ControllerCounters()
        self.estop_engaged = False
        self.q_ref: np.ndarray | None = None
        self.qd_ref = np.zeros(len(self.joints))
        self.last_time: float | None = None
        self.last_positions: np.ndarray | None = None
        # the velocities the last update used: measured, or estimated for a position-only state
        self.last_velocities: np.ndarray = np.zeros(len(self.joints))
        self._trajectory: _ActiveTrajectory | None = None
        self._ramps: dict[int, float] = {}  # joint index -> reference target (set_joint_reference)
        self._pending: tuple | None = None  # a validated trajectory waiting for its start
        self._pending_refs: list[tuple[str, float, float | None]] = []  # stamped references
        # Accepted trajectories are numbered: an action goal follows its own (TrajectoryGoal)
        self.trajectory_serial = 0  # the newest accepted
        self.finished_serial = 0  # the newest that ran to its end
        self.aborted_serial = 0  # the newest stopped by a hold (stale states, e-stop)
        self._running_serial = 0  # the one in force or pending

    # --- state ----------------------------------------------------------------------------
    @property
    def has_state(self) -> bool:
        return self.last_positions is not None

    @property
    def trajectory_active(self) -> bool:
        """A trajectory is in force or waits for its start time."""
        return self._trajectory is not None or self._pending is not None

    def update(
        self,
        t: float,
        positions: np.ndarray,
        velocities: np.ndarray | None,
        all_positions: Mapping[str, float] | None = None,
        now: float | None = None,
    ) -> np.ndarray:
        """Effort command (the effort interface) for a measured state at time ``t`` (s);
        inputs validated by the caller.

        ``velocities`` None (a position-only state) is estimated by a backward difference.
        ``all_positions`` (every joint in the state, by name) feeds the feed-forward model.
        ``now`` is the controller's clock when the state is handled (same time base as ``t``):
        ``now - t`` is the state's lag, which schedules the gains (:class:`DelaySchedule`).
        """
        q, qd, dt, tau_ff, scale = self._advance(t, positions, velocities, all_positions, now)
        dt_i = min(dt, MAX_INTEGRATION_DT)
        return self.pid.compute(self.q_ref - q, self.qd_ref - qd, dt_i, tau_ff, scale)

    def update_drive(
        self,
        t: float,
        positions: np.ndarray,
        velocities: np.ndarray | None,
        all_positions: Mapping[str, float] | None = None,
        now: float | None = None,
    ) -> DriveSetpoint:
        """The drive interface's set-points for a measured state at ``t``: the reference
        (position and velocity) and the feed-forward with the integral term. The drive's
        stiffness and damping are the PID's kp and kd (``drive_gains``): its P and D run in the
        drive, beside the joint, so the loop's delay does not reach them and only the integral
        is scheduled for it."""
        q, qd, dt, tau_ff, scale = self._advance(t, positions, velocities, all_positions, now)
        dt_i = min(dt, MAX_INTEGRATION_DT)
        effort = self.pid.drive_effort(self.q_ref - q, self.qd_ref - qd, dt_i, tau_ff, scale[1])
        return DriveSetpoint(self.q_ref.copy(), self.qd_ref.copy(), effort)

    def drive_gains(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(stiffness, damping, effort limit) of the drive interface, per joint."""
        cfg = self.pid.config
        return cfg.kp.copy(), cfg.kd.copy(), cfg.effort_limit.copy()

    def _advance(self, t, positions, velocities, all_positions, now):
        """The state at ``t`` taken in: time, velocity estimate, trajectory and ramps sampled,
        feed-forward and delay schedule; (q, qd, dt, tau_ff, gain scale)."""
        q = np.asarray(positions, dtype=float)
        if self.last_time is not None and t < self.last_time:
            self.counters.time_resets += 1
            self.last_time = None
            self._hold(q)
        if self.q_ref is None:
            self._hold(q)
        dt = 0.0 if self.last_time is None else max(t - self.last_time, 0.0)
        if velocities is not None:
            qd = np.asarray(velocities, dtype=float)
        elif dt > 0.0 and self.last_positions is not None:
            qd = (q - self.last_positions) / dt
        else:
            qd = np.zeros(len(self.joints))
        self.last_time = t
        self.last_positions = q.copy()
        self.last_velocities = qd
        self._activate_pending(t)
        self._activate_pending_refs(t)
        self._sample_trajectory(t)
        self._advance_ramps(dt)
        tau_ff = None
        if self.feedforward_enabled and not self.estop_engaged and self.feedforward is not None:
            tau_ff = self.feedforward(all_positions or dict(zip(self.joints, q, strict=True)))
        return q, qd, dt, tau_ff, self._schedule(t, now, dt)

    def _schedule(self, t: float, now: float | None, dt: float) -> tuple[float, float, float]:
        """Update the loop-delay estimate from this state's lag and from the gap to the state
        before beyond the shortest gap seen (the state period: a controller that could not
        answer the states in between acts that much later than its states); the gain scale."""
        sched = self.delay_schedule
        lag = 0.0 if now is None or not math.isfinite(now) else max(now - t, 0.0)
        if dt > 0.0:
            self._min_gap = min(self._min_gap, dt)
            excess = dt - self._min_gap  # (stamps' rounding makes equal gaps differ by ~1e-18)
            if excess > 0.25 * self._min_gap:
                lag = max(lag, excess)
        decayed = (
            self.delay_estimate * math.exp(-dt / sched.decay_time)
            if dt > 0
            else (self.delay_estimate)
        )
        self.delay_estimate = max(2.0 * lag, decayed)
        return sched.factors(self.delay_estimate)

    def _sample_trajectory(self, t: float) -> None:
        active = self._trajectory
        if active is None:
            return
        sample = active.sampler.sample(t)
        idx = active.indices[active.owned]
        self.q_ref[idx] = sample.positions[active.owned]
        self.qd_ref[idx] = sample.velocities[active.owned]
        if sample.finished:
            self._trajectory = None
            if self._pending is None:
                self.finished_serial = self._running_serial

    def _advance_ramps(self, dt: float) -> None:
        """Move each directly set reference towards its target at the joint's velocity limit."""
        for i, target in list(self._ramps.items()):
            v = REFERENCE_SPEED_FRACTION * float(self.limits.velocity[i])
            gap = target - self.q_ref[i]
            step = gap if not math.isfinite(v) else float(np.clip(gap, -v * dt, v * dt))
            self.q_ref[i] += step
            self.qd_ref[i] = step / dt if dt > 0.0 else 0.0
            if abs(target - self.q_ref[i]) <= 1e-12:
                self.q_ref[i], self.qd_ref[i] = target, 0.0
                del self._ramps[i]

    def _hold(self, q: np.ndarray) -> None:
        if self.trajectory_active:
            self.aborted_serial = self._running_serial
        self._trajectory = None
        self._pending = None
        self._pending_refs = []
        self._ramps.clear()
        self.q_ref = self.limits.clamp_position(np.asarray(q, dtype=float).copy())
        self.qd_ref = np.zeros(len(self.joints))
        self.pid.reset()

    # --- commands -------------------------------------------------------------------------
    def set_trajectory(
        self,
        joint_names: Sequence[str],
        times_from_start: Sequence[float],
        positions: Sequence[Sequence[float]],
        start_time: float | None = None,
        velocities: Sequence[Sequence[float]] | None = None,
    ) -> str | None:
        """Start a trajectory (``start_time`` None: now). Returns the rejection reason or None.

        Joints the trajectory does not name keep their current reference.
        """
        reason = validate_trajectory(
            joint_names, times_from_start, positions, self.joints, velocities
        )
        if reason is None and self.estop_engaged:
            reason = "e-stop engaged"
        if reason is None and not self.has_state:
            reason = "no joint state received yet"
        indices = points = None
        if reason is None:
            for n in joint_names:  # a trajectory takes a directly set joint back
                self._ramps.pop(self.index[n], None)
            indices = np.array([self.index[n] for n in joint_names])
            points = np.asarray(positions, dtype=float)
            reason = trajectory_limit_violation(
                joint_names,
                np.asarray(times_from_start, dtype=float),
                points,
                self.q_ref[indices],
                self.limits,
                indices,
                self.trajectory_limits,
            )
        point_velocities = None
        if reason is None and velocities and all(len(v) for v in velocities):
            point_velocities = np.asarray(velocities, dtype=float)  # sizes validated above
            limit = self.limits.velocity[indices] * (1.0 + self.trajectory_limits.speed_margin)
            over = np.abs(point_velocities) > limit
            if np.any(~np.isfinite(point_velocities)) or np.any(over):
                k, j = (int(v[0]) for v in np.nonzero(over | ~np.isfinite(point_velocities)))
                reason = (
                    f"point {k}: {joint_names[j]} velocity {point_velocities[k, j]:.3g}/s beyond "
                    f"its limit {self.limits.velocity[indices][j]:g}/s"
                )
        if reason is not None:
            self.counters.rejected_trajectories += 1
            return reason
        lower, upper = self.limits.lower[indices], self.limits.upper[indices]
        clamped = np.clip(points, lower, upper)
        self.counters.clamped_trajectory_points += int(np.any(clamped != points, axis=1).sum())
        # It takes over at the first state after its start time (ros2_control's JTC queues a
        # trajectory until its start time too): which state that is depends on the stamps
        # only, not on whether it arrived just before or just after a state was handled.
        stamped = start_time is not None
        t0 = float(start_time) if stamped else self.last_time
        self._pending = (
            indices, np.asarray(times_from_start, dtype=float), clamped, t0, stamped,
            point_velocities,
        )  # fmt: skip
        self.trajectory_serial += 1
        self._running_serial = self.trajectory_serial
        return None

    def _activate_pending(self, t: float) -> None:
        pending = self._pending
        if pending is None:
            return
        indices, times_from_start, points, t0, stamped, velocities = pending
        if stamped and not t > t0:
            return  # not yet: the trajectory in force goes on
        self._pending = None
        start_velocities = self.qd_ref[indices].copy()
        # Joints that the new trajectory does not name freeze at their current reference.
        self.qd_ref = np.zeros(len(self.joints))
        sampler = TrajectorySampler(
            t0, self.q_ref[indices], times_from_start, points, velocities, start_velocities
        )
        self._trajectory = _ActiveTrajectory(sampler, indices)

    def set_joint_reference_at(
        self, joint: str, position: float, start_time: float | None
    ) -> str | None:
        """``set_joint_reference`` from the first state after ``start_time`` (None: the next
        state): a stamped command takes effect at a state its stamp fixes, not at whichever
        state happened to be handled when it arrived."""
        reason = self._reference_refusal(position)
        if reason is not None:
            self.counters.rejected_gripper_commands += 1
            return reason
        self._pending_refs.append((joint, float(position), start_time))
        return None

    def _reference_refusal(self, position: float) -> str | None:
        if self.estop_engaged:
            return "e-stop engaged"
        if not np.isfinite(position):
            return f"non-finite reference {position}"
        if not self.has_state:
            return "no joint state received yet"
        return None

    def _activate_pending_refs(self, t: float) -> None:
        waiting = []
        for ref in self._pending_refs:
            joint, position, start = ref
            if start is None or t > start:
                self.set_joint_reference(joint, position)
            else:
                waiting.append(ref)
        self._pending_refs = waiting

    def set_joint_reference(self, joint: str, position: float) -> str | None:
        """Send one joint's reference to ``position`` (the gripper) at the joint's velocity
        limit; it leaves trajectory control."""
        reason = self._reference_refusal(position)
        if reason is not None:
            self.counters.rejected_gripper_commands += 1
            return reason
        i = self.index[joint]
        active = self._trajectory
        if active is not None:
            active.owned &= active.indices != i
        # The reference moves there at the joint's velocity limit (a step would drive the joint
        # as fast as the effort limit allows: the gripper closed at ~2.7 m/s, limit 0.3).
        self._ramps[i] = float(np.clip(position, self.limits.lower[i], self.limits.upper[i]))
        return None

    def hold_measured(self) -> None:
        """Abort, reset the integral, freeze the reference at the last measured position."""
        if self.last_positions is not None:
            self._hold(self.last_positions)
        else:
            self.pid.reset()

    def on_stale(self) -> None:
        """Joint states stopped: hold where the joints were last measured."""
        self.counters.stale_events += 1
        self.hold_measured()

    def on_fault(self) -> None:
        """An unexpected error in the node: hold where the joints were last measured."""
        self.counters.fault_holds += 1
        self.hold_measured()

    def engage_estop(self) -> None:
        self.estop_engaged = True
        self.hold_measured()

    def release_estop(self) -> None:
        """Back to normal; the integral restarts so it does not add to the returning feed-forward."""
        self.estop_engaged = False
        self.pid.reset()


class TrajectoryGoal:
    """One trajectory followed to its end, as FollowJointTrajectory's goal: ``status()`` is
    ``running``, ``succeeded`` (it ran to its last point), ``preempted`` (a newer trajectory
    replaced it) or ``aborted`` (a hold: e-stop, stale joint states). Plain, so the action
    server (joint_control.actions, where control_msgs exists) is a thin wrapper of it."""

    def __init__(self, controller: JointController, serial: int):
        self.controller = controller
        self.serial = serial

    def status(self) -> str:
        c = self.controller
        if c.finished_serial == self.serial:
            return "succeeded"
        if c.aborted_serial == self.serial:
            return "aborted"
        if c.trajectory_serial > self.serial:
            return "preempted"
        return "running"


def joint_type_group(joint: str) -> str:
    """Gains shared per joint type: ``lf_kfe`` -> ``kfe`` (the legs)."""
    return joint.rsplit("_", 1)[1]


def own_group(joint: str) -> str:
    """Every joint its own gains (the arm)."""
    return joint


def gains_from_flat(flat: Mapping[str, Any], groups: Sequence[str]) -> dict[str, PidGains]:
    """Per-group gains from ``gains.<group>.<p|i|d|i_clamp>``; p is required (no default: the
    gains' one source is config/*.yaml)."""
    gains = {}
    for group in groups:
        keys = [f"gains.{group}.{f}" for f in GAIN_FIELDS]
        if flat.get(keys[0]) is None:
            raise ValueError(f"missing parameter {keys[0]} (start with the config/*.yaml)")
        gains[group] = PidGains(*[float(flat.get(k) or 0.0) for k in keys])
    return gains


def gains_for_joints(
    joints: Sequence[str], groups: Mapping[str, PidGains], group_of: Callable[[str], str]
) -> list[PidGains]:
    """Per-joint gains from per-group gains (e.g. all ``*_kfe`` joints share ``kfe``)."""
    missing = sorted({group_of(j) for j in joints} - set(groups))
    if missing:
        raise ValueError(f"no gains for joint groups {missing}")
    return [groups[group_of(j)] for j in joints]


# --- deadline accounting -------------------------------------------------------------------------


class LoopTiming:
    """A controller's timing for /diagnostics: the lag of the states it answered (its clock at
    the callback minus the stamp), its compute time, and the control periods it missed (a gap
    between the stamps of consecutive answered states longer than 1.5 periods; the period is
    the median gap of the last 200, refreshed every 200 states: the state rate)."""

    def __init__(self, window: int = 1000) -> None:
        self.lag = RollingStats(window)
        self.compute = RollingStats(window)
        self.missed_periods = 0
        self._gaps = RollingStats(200)
        self._period = math.nan
        self._last_stamp: float | None = None

    def add(self, stamp: float, lag: float | None, compute_s: float) -> None:
        if lag is not None:
            self.lag.add(lag)
        self.compute.add(compute_s)
        last = self._last_stamp
        if last is not None and stamp > last:
            gap = stamp - last
            self._gaps.add(gap)
            if self._gaps.count % 200 == 1 or not self._period > 0.0:
                self._period = self._gaps.percentile(50)
            if gap > 1.5 * self._period:
                self.missed_periods += int(round(gap / self._period)) - 1
        self._last_stamp = stamp

    def values(self) -> dict[str, str]:
        return {
            "missed_periods": str(self.missed_periods),
            **self.lag.summary_ms("state_lag"),
            **self.compute.summary_ms("compute"),
        }


# --- parameters --------------------------------------------------------------------------------

GAIN_FIELDS = ("p", "i", "d", "i_clamp")
INITIAL_POSES = ("hold", "stand")
COMMAND_INTERFACES = ("drive", "effort")


@dataclass(frozen=True)
class ControllerParams:
    """Parameters common to both controllers (ROS names: the fields', gains.<group>.<p|i|d|i_clamp>)."""

    gains: dict[str, PidGains] = field(default_factory=dict)  # gains.<group>.{p,i,d,i_clamp}
    command_interface: str = field(
        default="drive",
        metadata=param(
            "drive (position and velocity set-points, feed-forward, the drive's stiffness and "
            "damping: kp and kd run at the physics rate) | effort (the whole PID here)",
            choices=COMMAND_INTERFACES,
            read_only=True,
        ),
    )
    antiwindup: AntiWindup = field(
        default=AntiWindup.CONDITIONAL_INTEGRATION,
        metadata=param(
            "conditional_integration | back_calculation | none",
            choices=tuple(a.value for a in AntiWindup),
            read_only=True,
        ),
    )
    tracking_time_constant: float = field(
        default=0.0,
        metadata=param(
            "s, back_calculation only; 0 = control_toolbox's default", min=0.0, read_only=True
        ),
    )
    gravity_feedforward: bool = field(
        default=True, metadata=param("gravity / stance feed-forward on", read_only=True)
    )
    state_timeout: float = field(
        default=0.1,
        metadata=param("s (steady clock) without a usable /joint_states -> hold", min=1e-6),
    )
    initial_pose: str = field(
        default="hold",
        metadata=param(
            "hold (measured position) or stand (ramp to the standing pose)",
            choices=INITIAL_POSES,
            read_only=True,
        ),
    )
    initial_pose_duration: float = field(
        default=2.0,
        metadata=param("s, ramp duration for initial_pose: stand", min=1e-6, read_only=True),
    )
    state_publish_rate: float = field(
        default=50.0,
        metadata=param(
            "Hz (state stamps) of <controller>/controller_state/{reference,feedback,error}, "
            "as joint_trajectory_controller's state_publish_rate; 0 = off",
            min=0.0,
            read_only=True,
        ),
    )
    delay: DelaySchedule = DelaySchedule()
    trajectory_limits: TrajectoryLimits = TrajectoryLimits()

    def __post_init__(self) -> None:
        if not self.state_timeout > 0.0:
            raise ValueError("state_timeout must be > 0")
        if self.initial_pose not in INITIAL_POSES:
            raise ValueError(f"initial_pose must be one of {INITIAL_POSES}")
        if self.command_interface not in COMMAND_INTERFACES:
            raise ValueError(f"command_interface must be one of {COMMAND_INTERFACES}")
        if not self.initial_pose_duration > 0.0:
            raise ValueError("initial_pose_duration must be > 0")

    @classmethod
    def from_flat(cls, flat: Mapping[str, Any], groups: Sequence[str]) -> ControllerParams:
        """From ROS-style flat names (``gains.kfe.p``; other keys ignored); raises ValueError
        naming what is wrong."""
        scalars = {f.name for f in parameter_fields(cls)}
        params = build_config(cls, {k: v for k, v in flat.items() if k in scalars})
        return dataclasses.replace(params, gains=gains_from_flat(flat, groups))

    def pid_config(
        self, joints: Sequence[str], group_of: Callable[[str], str], effort_limit: np.ndarray
    ) -> PidConfig:
        return PidConfig.from_gains(
            gains_for_joints(joints, self.gains, group_of),
            effort_limit,
            self.antiwindup,
            self.tracking_time_constant,
        )
