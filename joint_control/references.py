"""The reference the PID tracks, per joint: a trajectory in force (or waiting for its start
time), a directly set reference ramping to its target (the gripper), or a held position.

Points within the position tolerance of a limit, and references, are clamped to the position
limits. Accepted trajectories are numbered, so an action goal follows its own
(``joint_control.goals``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from joint_control.trajectory import (
    TrajectoryLimits,
    TrajectorySampler,
    point_velocity_violation,
    trajectory_limit_violation,
)
from quadruped_grasp.robot_model import JointLimits

# A directly set reference (the gripper) moves at this fraction of the joint's velocity limit:
# the joint lags its moving reference and catches up a little faster at the end.
REFERENCE_SPEED_FRACTION = 0.8


@dataclass
class _ActiveTrajectory:
    sampler: TrajectorySampler
    indices: np.ndarray  # controller joint index of each trajectory column
    owned: np.ndarray = field(init=False)  # columns still driven (others were overridden)

    def __post_init__(self) -> None:
        self.owned = np.ones(len(self.indices), dtype=bool)


class References:
    """``q_ref`` and ``qd_ref`` of one controller's joints (None until the first hold) and what
    moves them."""

    def __init__(
        self, joints: Sequence[str], limits: JointLimits, trajectory_limits: TrajectoryLimits
    ):
        self.joints = tuple(joints)
        self.index = {name: i for i, name in enumerate(self.joints)}
        self.limits = limits
        self.trajectory_limits = trajectory_limits
        self.q_ref: np.ndarray | None = None
        self.qd_ref = np.zeros(len(self.joints))
        self._trajectory: _ActiveTrajectory | None = None
        self._ramps: dict[int, float] = {}  # joint index -> reference target (set_joint_reference)
        self._pending: tuple | None = None  # a validated trajectory waiting for its start
        self._pending_refs: list[tuple[str, float, float | None]] = []  # stamped references
        self.trajectory_serial = 0  # the newest accepted
        self.finished_serial = 0  # the newest that ran to its end
        self.aborted_serial = 0  # the newest stopped by a hold (stale states, e-stop)
        self._running_serial = 0  # the one in force or pending
        self._running_end: float | None = None  # its end time, once in force

    @property
    def trajectory_active(self) -> bool:
        """A trajectory is in force or waits for its start time."""
        return self._trajectory is not None or self._pending is not None

    def hold(self, q: np.ndarray) -> None:
        """Abort whatever moves the references and freeze them at ``q`` (clamped), still."""
        if self.trajectory_active:
            self.aborted_serial = self._running_serial
        self._trajectory = None
        self._pending = None
        self._pending_refs = []
        self._ramps.clear()
        self.q_ref = self.limits.clamp_position(np.asarray(q, dtype=float).copy())
        self.qd_ref = np.zeros(len(self.joints))

    def hold_joints(self, indices: np.ndarray, q: np.ndarray) -> None:
        """Freeze the joints ``indices`` at ``q`` (their measured positions, clamped), still; a
        trajectory driving any of them is aborted, the other joints keep their references."""
        indices = np.asarray(indices, dtype=int)
        active = self._trajectory
        if self._pending is not None or (
            active is not None and np.any(np.isin(active.indices[active.owned], indices))
        ):
            self.aborted_serial = self._running_serial
            if active is not None:  # the joints it drove stop where their reference is
                self.qd_ref[active.indices[active.owned]] = 0.0
            self._trajectory = None
            self._pending = None
        for i in indices:
            self._ramps.pop(int(i), None)
        self._pending_refs = [r for r in self._pending_refs if self.index[r[0]] not in indices]
        q = np.asarray(q, dtype=float)
        lower, upper = self.limits.lower[indices], self.limits.upper[indices]
        self.q_ref[indices] = np.clip(q[indices], lower, upper)
        self.qd_ref[indices] = 0.0

    def advance(self, t: float, dt: float) -> None:
        """The references at the state at ``t``, ``dt`` after the one before: what waited for
        this state starts, the trajectory is sampled, the ramps move on."""
        self._activate_pending(t)
        self._activate_pending_refs(t)
        self._sample_trajectory(t)
        self._advance_ramps(dt)

    # --- trajectories -----------------------------------------------------------------------
    def set_trajectory(
        self,
        joint_names: Sequence[str],
        times_from_start: Sequence[float],
        positions: Sequence[Sequence[float]],
        start_time: float | None,
        velocities: Sequence[Sequence[float]] | None,
        last_time: float | None,
    ) -> tuple[str | None, int]:
        """A validated trajectory, to start at ``start_time`` (None: at the next state after
        ``last_time``): (why the limits refuse it or None, the points clamped onto a limit).

        A trajectory takes the joints it names back from a directly set reference (even when
        the limits refuse it); the joints it does not name keep their current reference.
        """
        for n in joint_names:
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
            reason = point_velocity_violation(
                joint_names, point_velocities, self.limits, indices, self.trajectory_limits
            )
        if reason is not None:
            return reason, 0
        lower, upper = self.limits.lower[indices], self.limits.upper[indices]
        clamped = np.clip(points, lower, upper)
        # It takes over at the first state after its start time (ros2_control's JTC queues a
        # trajectory until its start time too): which state that is depends on the stamps
        # only, not on whether it arrived just before or just after a state was handled.
        stamped = start_time is not None
        t0 = float(start_time) if stamped else last_time
        self._pending = (
            indices,
            np.asarray(times_from_start, dtype=float),
            clamped,
            t0,
            stamped,
            point_velocities,
        )
        self.trajectory_serial += 1
        self._running_serial = self.trajectory_serial
        self._running_end = None
        return None, int(np.any(clamped != points, axis=1).sum())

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
        self._running_end = sampler.end_time

    def end_time_of(self, serial: int) -> float | None:
        """When trajectory ``serial`` ends (state time), once it is in force; None before, or
        when another one replaced it."""
        return self._running_end if serial == self._running_serial else None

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

    # --- directly set references ------------------------------------------------------------
    def set_joint_reference_at(self, joint: str, position: float, start_time: float | None):
        """``set_joint_reference`` at the first state after ``start_time`` (None: the next)."""
        self._pending_refs.append((joint, float(position), start_time))

    def _activate_pending_refs(self, t: float) -> None:
        waiting = []
        for ref in self._pending_refs:
            joint, position, start = ref
            if start is None or t > start:
                self.set_joint_reference(joint, position)
            else:
                waiting.append(ref)
        self._pending_refs = waiting

    def set_joint_reference(self, joint: str, position: float) -> None:
        """Send one joint's reference to ``position`` (clamped) at the joint's velocity limit;
        it leaves trajectory control."""
        i = self.index[joint]
        active = self._trajectory
        if active is not None:
            active.owned &= active.indices != i
        # The reference moves there at the joint's velocity limit (a step would drive the joint
        # as fast as the effort limit allows: the gripper closed at ~2.7 m/s, limit 0.3).
        self._ramps[i] = float(np.clip(position, self.limits.lower[i], self.limits.upper[i]))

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
