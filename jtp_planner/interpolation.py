"""Joint-space interpolation (eq. 15), its time law and the replanning policy (Algorithm 1).

Eq. 15 as printed, k_theta_ref = (theta_g - theta_real)/alpha * k + theta_g, starts at theta_g
instead of theta_real (a sign slip); we use

    theta_ref(k) = theta_real + (theta_goal - theta_real) * k / alpha,   k = 1..alpha,

so waypoint alpha is the goal. The paper replans when about a tenth of the trajectory has
been executed, always with the same number of waypoints; as the remaining distance shrinks,
the waypoints get denser. Joint speed decreases near the target: each segment's duration is
its largest joint step divided by the joint speed limit scaled by s(d) (``speed_scale``), d
being the tool-to-target distance at the waypoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadruped_grasp.params import param


def interpolate_joints(theta_real, theta_goal, alpha: int) -> np.ndarray:
    """Eq. 15 (corrected): (alpha, n) waypoints k = 1..alpha from theta_real to theta_goal."""
    if alpha < 1:
        raise ValueError(f"alpha must be >= 1, got {alpha}")
    start = np.asarray(theta_real, dtype=float)
    goal = np.asarray(theta_goal, dtype=float)
    if start.shape != goal.shape or not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
        raise ValueError("interpolation needs two finite joint vectors of the same length")
    k = np.arange(1, alpha + 1, dtype=float)[:, None] / alpha
    return start + (goal - start) * k


@dataclass(frozen=True)
class TimingConfig:
    """Time law shared by our planner and the baselines (so Table 4 compares paths, not speeds)."""

    max_joint_speed: float = field(
        default=0.6, metadata=param("rad/s, every arm joint (hydraulic arm, slow)", min=1e-3)
    )
    # Below slow_distance (tool-to-target) the speed scales down, to min_speed_scale at most.
    # Gentle (0.10 m, 0.8): the camera is blind for the last ~10 cm (Table 4 within d_min), and a
    # slow final approach spends that blind time while a dragged target moves on.
    slow_distance: float = field(
        default=0.10,
        metadata=param("m: joints slow down below this tool-to-target distance", min=1e-3),
    )
    min_speed_scale: float = field(
        default=0.8, metadata=param("s(d) never below this (0, 1]", min=1e-3, max=1.0)
    )
    min_segment_time: float = 0.02  # s

    def __post_init__(self):
        if not (self.max_joint_speed > 0 and self.slow_distance > 0):
            raise ValueError("speeds and distances must be positive")
        if not 0.0 < self.min_speed_scale <= 1.0:
            raise ValueError("min_speed_scale must be in (0, 1]")


def speed_scale(distance, config: TimingConfig) -> np.ndarray:
    """s(d) = clip(d / d_slow, s_min, 1): joints slow down as the tool nears the target."""
    d = np.asarray(distance, dtype=float)
    return np.clip(d / config.slow_distance, config.min_speed_scale, 1.0)


def segment_times(
    start, waypoints: np.ndarray, distances: np.ndarray, config: TimingConfig
) -> np.ndarray:
    """Times from start (s) of each waypoint under the joint speed limit and s(d)."""
    path = np.vstack([np.asarray(start, dtype=float)[None], waypoints])
    step = np.abs(np.diff(path, axis=0)).max(axis=1)
    speed = config.max_joint_speed * speed_scale(distances, config)
    dt = np.maximum(step / speed, config.min_segment_time)
    return np.cumsum(dt)


@dataclass(frozen=True)
class ReplanPolicy:
    """Replan after ``fraction`` of the current plan's waypoints (Algorithm 1, Sec. 3.3)."""

    alpha: int = field(
        default=30,
        metadata=param(
            "alpha: waypoints per plan (fixed on every replanning)", name="waypoints", min=1
        ),
    )
    fraction: float = field(
        default=0.1,
        metadata=param(
            "replan after this fraction of the waypoints", name="replan_fraction", min=1e-3, max=1.0
        ),
    )

    def __post_init__(self):
        if self.alpha < 1 or not 0.0 < self.fraction <= 1.0:
            raise ValueError("alpha >= 1 and 0 < fraction <= 1 required")

    @property
    def waypoints_before_replan(self) -> int:
        return max(1, math.ceil(self.alpha * self.fraction))


def sample_trajectory(times: np.ndarray, start, waypoints: np.ndarray, t: float) -> np.ndarray:
    """Joint vector at time ``t`` along the piecewise-linear trajectory (t = 0 at ``start``)."""
    path = np.vstack([np.asarray(start, dtype=float)[None], waypoints])
    knots = np.concatenate([[0.0], np.asarray(times, dtype=float)])
    if t <= 0.0:
        return path[0].copy()
    if t >= knots[-1]:
        return path[-1].copy()
    i = int(np.searchsorted(knots, t, side="right")) - 1
    u = (t - knots[i]) / max(knots[i + 1] - knots[i], 1e-12)
    return path[i] + (path[i + 1] - path[i]) * u
