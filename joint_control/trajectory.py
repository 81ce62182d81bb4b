"""Trajectories: their validation, the limits they must keep, and their sampling.

Trajectories beyond the position limits (more than a tolerance) or faster than the velocity
limits are refused (:class:`TrajectoryLimits`); points within the tolerance are clamped onto the
limits by the caller (``joint_control.references``). :class:`TrajectorySampler` interpolates the
reference as ros2_control's joint_trajectory_controller does.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from quadruped_grasp.params import param
from quadruped_grasp.robot_model import JointLimits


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


def point_velocity_violation(
    joint_names: Sequence[str],
    point_velocities: np.ndarray,
    limits: JointLimits,
    indices: np.ndarray,
    config: TrajectoryLimits,
) -> str | None:
    """Why the velocities a spline trajectory carries at its points exceed the joints'
    velocity limits (with ``speed_margin``), or None."""
    limit = limits.velocity[indices] * (1.0 + config.speed_margin)
    over = np.abs(point_velocities) > limit
    if np.any(~np.isfinite(point_velocities)) or np.any(over):
        k, j = (int(v[0]) for v in np.nonzero(over | ~np.isfinite(point_velocities)))
        return (
            f"point {k}: {joint_names[j]} velocity {point_velocities[k, j]:.3g}/s beyond "
            f"its limit {limits.velocity[indices][j]:g}/s"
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
        pos = (
            (2 * s**3 - 3 * s**2 + 1) * p0
            + (s**3 - 2 * s**2 + s) * m0
            + (-2 * s**3 + 3 * s**2) * p1
            + (s**3 - s**2) * m1
        )
        vel = (
            (6 * s**2 - 6 * s) * p0
            + (3 * s**2 - 4 * s + 1) * m0
            + (-6 * s**2 + 6 * s) * p1
            + (3 * s**2 - 2 * s) * m1
        ) / h
        return TrajectorySample(pos, vel, False)
