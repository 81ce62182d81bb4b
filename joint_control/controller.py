"""One joint controller, plain Python (no ROS) so that unit tests and the MuJoCo closed-loop test
run the same control law as the nodes. It composes:

* the PID law and the two command interfaces (``joint_control.pid``),
* the references it tracks: trajectories, directly set references, holds
  (``joint_control.references``; trajectory validation, limits and sampling:
  ``joint_control.trajectory``),
* the joint-state clock and the delay schedule of the gains (``joint_control.timing``),
* the safety states: hold, e-stop, stale states, time going back (``joint_control.safety``),
* the feed-forward (gravity or stance), off under e-stop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from joint_control.pid import DriveSetpoint, Pid, PidConfig
from joint_control.references import References
from joint_control.safety import ControllerCounters, Safety
from joint_control.timing import MAX_INTEGRATION_DT, DelayEstimator, DelaySchedule, StateClock
from joint_control.trajectory import TrajectoryLimits, validate_trajectory
from quadruped_grasp.robot_model import JointLimits

FeedForward = Callable[[Mapping[str, float]], np.ndarray]
"""Feed-forward efforts in controller joint order from all measured joint positions by name."""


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
        self.joints = tuple(joints)
        self.limits = limits
        self.counters = ControllerCounters()
        self.pid = Pid(pid_config)
        self.clock = StateClock(len(self.joints))
        self.delay = DelayEstimator(delay_schedule or DelaySchedule())
        self.reference = References(self.joints, limits, trajectory_limits or TrajectoryLimits())
        self.safety = Safety(self.reference, self.pid, self.clock, self.counters)
        self.feedforward = feedforward
        self.feedforward_enabled = feedforward is not None
        # the effort each joint gets for the newest state: the effort interface's command, or
        # the drive's law at the measured state (what a gripper's result reports)
        self.last_effort = np.zeros(len(self.joints))

    # --- state ----------------------------------------------------------------------------
    @property
    def has_state(self) -> bool:
        return self.clock.last_positions is not None

    @property
    def last_time(self) -> float | None:
        return self.clock.last_time

    @property
    def last_positions(self) -> np.ndarray | None:
        return self.clock.last_positions

    @property
    def q_ref(self) -> np.ndarray | None:
        return self.reference.q_ref

    @property
    def qd_ref(self) -> np.ndarray:
        return self.reference.qd_ref

    @property
    def trajectory_active(self) -> bool:
        """A trajectory is in force or waits for its start time."""
        return self.reference.trajectory_active

    @property
    def estop_engaged(self) -> bool:
        return self.safety.estop_engaged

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
        ``now - t`` is the state's lag, which schedules the gains (``DelaySchedule``).
        """
        q, qd, dt, tau_ff, scale = self._advance(t, positions, velocities, all_positions, now)
        dt_i = min(dt, MAX_INTEGRATION_DT)
        effort = self.pid.compute(self.q_ref - q, self.qd_ref - qd, dt_i, tau_ff, scale)
        self.last_effort = effort
        return effort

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
        stiffness and damping are the PID's kp and kd (``Pid.drive_gains``): its P and D run in
        the drive, beside the joint, so the loop's delay does not reach them and only the
        integral is scheduled for it."""
        q, qd, dt, tau_ff, scale = self._advance(t, positions, velocities, all_positions, now)
        dt_i = min(dt, MAX_INTEGRATION_DT)
        effort = self.pid.drive_effort(self.q_ref - q, self.qd_ref - qd, dt_i, tau_ff, scale[1])
        kp, kd, limit = self.pid.drive_gains()
        drive = kp * (self.q_ref - q) + kd * (self.qd_ref - qd) + effort
        self.last_effort = np.clip(drive, -limit, limit)
        return DriveSetpoint(self.q_ref.copy(), self.qd_ref.copy(), effort)

    def set_effort_limit(self, joint: str, limit: float) -> bool:
        """One joint's effort limit (the gripper's grip force of a command); True when it
        changed (the drive interface then sends the drives' loop again)."""
        i = self.joints.index(joint)
        config = self.pid.config
        if config.effort_limit[i] == limit:
            return False
        effort = config.effort_limit.copy()
        effort[i] = limit
        self.pid.set_config(dataclasses.replace(config, effort_limit=effort))
        return True

    def _advance(self, t, positions, velocities, all_positions, now):
        """The state at ``t`` taken in: time, velocity estimate, trajectory and ramps sampled,
        feed-forward and delay schedule; (q, qd, dt, tau_ff, gain scale)."""
        q = np.asarray(positions, dtype=float)
        dt, qd, time_reset = self.clock.take(t, q, velocities)
        if time_reset:
            self.safety.on_time_reset(q)
        elif self.reference.q_ref is None:
            self.safety.hold(q)
        self.reference.advance(t, dt)
        tau_ff = None
        if self.feedforward_enabled and not self.estop_engaged and self.feedforward is not None:
            tau_ff = self.feedforward(all_positions or dict(zip(self.joints, q, strict=True)))
        return q, qd, dt, tau_ff, self.delay.update(t, now, dt)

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
        if reason is None:
            reason = self.safety.refusal()
        if reason is None:
            reason, clamped = self.reference.set_trajectory(
                joint_names, times_from_start, positions, start_time, velocities, self.last_time
            )
            self.counters.clamped_trajectory_points += clamped
        if reason is not None:
            self.counters.rejected_trajectories += 1
        return reason

    def set_joint_reference(self, joint: str, position: float) -> str | None:
        """Send one joint's reference to ``position`` (the gripper) at the joint's velocity
        limit; it leaves trajectory control. Returns the rejection reason or None."""
        reason = self._reference_refusal(position)
        if reason is None:
            self.reference.set_joint_reference(joint, position)
        return reason

    def set_joint_reference_at(
        self, joint: str, position: float, start_time: float | None
    ) -> str | None:
        """``set_joint_reference`` from the first state after ``start_time`` (None: the next
        state): a stamped command takes effect at a state its stamp fixes, not at whichever
        state happened to be handled when it arrived."""
        reason = self._reference_refusal(position)
        if reason is None:
            self.reference.set_joint_reference_at(joint, position, start_time)
        return reason

    def _reference_refusal(self, position: float) -> str | None:
        reason = None
        if self.estop_engaged:
            reason = "e-stop engaged"
        elif not np.isfinite(position):
            reason = f"non-finite reference {position}"
        elif not self.has_state:
            reason = "no joint state received yet"
        if reason is not None:
            self.counters.rejected_gripper_commands += 1
        return reason

    def hold_joints(self, indices) -> None:
        """Freeze the joints ``indices`` where they were last measured (an action goal's end:
        cancel, a tolerance violated); the others keep their references."""
        if self.last_positions is not None:
            self.reference.hold_joints(indices, self.last_positions)

    # --- safety states (joint_control.safety) ---------------------------------------------
    def on_stale(self) -> None:
        self.safety.on_stale()

    def on_fault(self) -> None:
        self.safety.on_fault()

    def engage_estop(self) -> None:
        self.safety.engage_estop()

    def release_estop(self) -> None:
        self.safety.release_estop()
