"""Where to aim: the grasp poses GDC sends, gated, fitted and led (the closed loop around Alg. 1).

The paper plans for the newest G_r. A real detector's poses are noisy (GDC's best grasp can flip
between two spots on a bag, its last poses before d_min are several cm off) and a dragged target
moves while a plan runs, so the planner aims at an estimate instead:

- **gate**: a G_r farther than ``max_pose_jump + max_target_speed * dt`` from the last accepted
  one is an outlier and ignored, unless ``outlier_patience`` of them come in a row (then the
  target really moved);
- **fit**: a Theil-Sen line per horizontal axis through the accepted poses of the last
  ``velocity_window`` (the median of all pairwise slopes, so a few bad poses cannot fake a
  motion); its velocity counts only when significant;
- **lead**: a moving target is aimed at where it will be when the plan ends, at most
  ``max_lead`` ahead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadruped_grasp.grasp_pose import GraspPose
from quadruped_grasp.params import param


@dataclass(frozen=True)
class TargetConfig:
    max_pose_age: float = field(
        default=2.0,
        metadata=param(
            "s: grasp poses older than this before the joint state are rejected (stale)",
            min=0.0,
        ),
    )
    stamp_tolerance: float = field(
        default=0.5,
        metadata=param(
            "s: grasp poses stamped further than this after the joint state are rejected "
            "(a future stamp)",
            min=0.0,
        ),
    )
    # Outlier gate (0 patience: no gate).
    max_pose_jump: float = field(
        default=0.03,
        metadata=param("m: outlier gate, a G_r farther than this + speed * dt is ignored", min=0.0),
    )
    max_target_speed: float = field(
        default=0.2, metadata=param("m/s the gate allows the target to move", min=0.0)
    )
    outlier_patience: int = field(
        default=3,
        metadata=param("this many outliers in a row are taken as a real move (0: no gate)", min=0),
    )
    # The fit (0 window: plan for the last pose, as the paper does; no lead).
    velocity_window: float = field(
        default=1.5,
        metadata=param("s of grasp poses for the target fit (0: no lead, no fit)", min=0.0),
    )
    min_target_speed: float = field(
        default=0.04, metadata=param("m/s: slower counts as still", min=0.0)
    )
    velocity_significance: float = field(
        default=2.5, metadata=param("standard errors a fitted speed must exceed to count", min=0.0)
    )
    smooth_target: bool = field(
        default=True, metadata=param("plan for the fit's position, not the newest pose's")
    )
    max_lead: float = field(
        default=0.08, metadata=param("m: most the plan leads a moving target by", min=0.0)
    )
    max_lead_horizon: float = field(
        default=1.0, metadata=param("s the lead looks ahead at most", min=0.0)
    )
    # Within d_min gdc sends no poses: the blind approach's plans propagate the last fit for
    # as long as the descent takes, so their lead may look further ahead.
    blind_lead_horizon: float = field(
        default=2.5,
        metadata=param("s the lead looks ahead at most within d_min (blind_replan)", min=0.0),
    )
    blind_max_lead: float = field(
        default=0.15,
        metadata=param("m: most a plan within d_min leads a moving target by", min=0.0),
    )


class TargetEstimator:
    """The gate's state and the window of accepted poses (stamps in the planner's clock)."""

    def __init__(self, config: TargetConfig | None = None):
        self.config = config or TargetConfig()
        self.reset()

    def reset(self) -> None:
        """Forget the window and the gate's run of outliers (a new target, a retreat)."""
        self._outliers_in_row = 0
        self._history: list[tuple[float, np.ndarray]] = []  # (stamp, xy) accepted poses

    def outlier_jump(
        self, grasp: GraspPose, stamp: float, last: GraspPose | None, last_stamp: float
    ) -> float | None:
        """The jump (m) when ``grasp`` is an outlier to ignore, else None (and the gate resets).
        ``last`` is the last accepted pose (in the current frame), None when the gate is off."""
        cfg = self.config
        if cfg.outlier_patience <= 0 or last is None:
            return None
        jump = float(np.linalg.norm(grasp.position - last.position))
        allowed = cfg.max_pose_jump + cfg.max_target_speed * max(0.0, stamp - last_stamp)
        if jump <= allowed or self._outliers_in_row >= cfg.outlier_patience:
            self._outliers_in_row = 0
            return None
        self._outliers_in_row += 1
        return jump

    def remember(self, grasp: GraspPose, stamp: float) -> None:
        """An accepted pose joins the fit's window."""
        window = self.config.velocity_window
        self._history.append((stamp, np.asarray(grasp.position[:2], dtype=float)))
        self._history = [(t, p) for t, p in self._history if t >= stamp - window]

    def fit(self) -> tuple[np.ndarray | None, np.ndarray]:
        """Robust fit of the window's poses: the target's horizontal position at the newest pose
        and its velocity (m/s).

        A Theil-Sen line per axis. The velocity is kept only when significant: at least
        ``min_target_speed`` and more than ``velocity_significance`` standard errors (from the
        residuals' MAD) from zero; otherwise it is zero (no lead), the position still the line's
        at the newest pose. (None, 0) with fewer than 6 poses or when they span less than half
        the window."""
        cfg = self.config
        hist = self._history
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

    def velocity(self) -> np.ndarray:
        """Horizontal velocity (m/s) of the target from the window (``fit``)."""
        return self.fit()[1]

    def aim(self, grasp: GraspPose) -> tuple[GraspPose, np.ndarray]:
        """The grasp to plan for (at the fit's position when ``smooth_target``; orientation and
        height from the newest pose) and the fitted velocity (zero: no lead)."""
        fitted, v = self.fit()
        if self.config.smooth_target and fitted is not None:
            grasp = grasp.translated(dx=fitted[0] - grasp.x, dy=fitted[1] - grasp.y)
        return grasp, v

    def lead(
        self, v: np.ndarray, pose_age: float, plan_duration: float, blind: bool = False
    ) -> np.ndarray | None:
        """The horizontal offset that leads a target moving at ``v`` to where it will be when a
        plan of ``plan_duration`` ends, for a pose ``pose_age`` old (capped; ``blind``: by the
        caps within d_min); None when the target is still (``v`` zero)."""
        speed = float(np.linalg.norm(v))
        if speed == 0.0:
            return None
        cfg = self.config
        most = cfg.blind_max_lead if blind else cfg.max_lead
        ahead = cfg.blind_lead_horizon if blind else cfg.max_lead_horizon
        horizon = min(max(0.0, pose_age) + plan_duration, ahead)
        return min(speed * horizon, most) * v / speed
