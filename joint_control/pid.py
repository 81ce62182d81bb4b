"""The PID law of both controllers, per joint and vectorised (the paper's LJC and MJC "utilize a
PID algorithm", Section 3.1):

    tau = clamp(kp * (q_ref - q) + kd * (qd_ref - qd) + i_term + tau_ff, -effort, effort)
    i_term <- clamp(i_term + dt * ki * (q_ref - q) [+ back-calculation], -i_clamp, i_clamp)

* The D term acts on the measured joint velocity against the reference velocity (the slope of
  the active trajectory segment), so a step in the reference gives no derivative kick.
* Anti-windup follows ros-controls control_toolbox: ``conditional_integration`` freezes the
  integral of a joint whose output is saturated while its error would push it further into
  saturation; ``back_calculation`` bleeds the integral by (tau_sat - tau) / tracking_time_constant;
  ``none`` only applies ``i_clamp``. Saturation is judged on the total effort (PID + feed-forward),
  which is what the actuator receives.
* Two command interfaces: the effort interface sends the whole PID's output (``Pid.compute``);
  the drive interface sends the reference and the feed-forward with the integral
  (``Pid.drive_effort``, a :class:`DriveSetpoint`), the drive closing P and D at the physics rate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np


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


@dataclass(frozen=True)
class DriveSetpoint:
    """One drive-interface command (controller joint order): the drive tracks ``position``
    and ``velocity`` with ``stiffness`` and ``damping`` and adds ``effort``."""

    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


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
        multiplies kp, ki and kd (the delay schedule, ``joint_control.timing.DelaySchedule``).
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

    def drive_gains(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(stiffness, damping, effort limit) of the drive interface, per joint: kp, kd and the
        effort limits."""
        cfg = self.config
        return cfg.kp.copy(), cfg.kd.copy(), cfg.effort_limit.copy()
