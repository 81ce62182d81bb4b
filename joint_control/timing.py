"""The controller's time: the states' stamps (dt, a reset of time, the velocity of a
position-only state), the loop's delay and the gains it schedules, and the timing that
/diagnostics reports."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadruped_grasp.params import param
from quadruped_grasp.rolling_stats import RollingStats

# A state that follows the previous one after more than this is a gap (a stalled process, a lost
# message): the integral does not take the whole gap in one step.
MAX_INTEGRATION_DT = 0.02


class StateClock:
    """The controller's clock is the joint-state stamps: the last state taken in (its time,
    positions and velocities), the time step to the next one, and a reset of time (a stamp
    before the last one: a simulator reset)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.last_time: float | None = None
        self.last_positions: np.ndarray | None = None
        # the velocities the last update used: measured, or estimated for a position-only state
        self.last_velocities: np.ndarray = np.zeros(size)

    def take(
        self, t: float, q: np.ndarray, velocities: np.ndarray | None
    ) -> tuple[float, np.ndarray, bool]:
        """(dt, qd, time reset) for the state ``q`` at ``t``; ``velocities`` None is estimated
        by a backward difference. After a reset dt is 0, as for the first state."""
        reset = self.last_time is not None and t < self.last_time
        if reset:
            self.last_time = None
        dt = 0.0 if self.last_time is None else max(t - self.last_time, 0.0)
        if velocities is not None:
            qd = np.asarray(velocities, dtype=float)
        elif dt > 0.0 and self.last_positions is not None:
            qd = (q - self.last_positions) / dt
        else:
            qd = np.zeros(self.size)
        self.last_time = t
        self.last_positions = q.copy()
        self.last_velocities = qd
        return dt, qd, reset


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


class DelayEstimator:
    """The loop delay the gains are scheduled for (:class:`DelaySchedule`)."""

    def __init__(self, schedule: DelaySchedule) -> None:
        self.schedule = schedule
        self.estimate = 0.0  # s
        self._min_gap = math.inf  # s, the shortest gap between two states: their period

    def update(self, t: float, now: float | None, dt: float) -> tuple[float, float, float]:
        """Update the loop-delay estimate from this state's lag and from the gap to the state
        before beyond the shortest gap seen (the state period: a controller that could not
        answer the states in between acts that much later than its states); the gain scale."""
        sched = self.schedule
        lag = 0.0 if now is None or not math.isfinite(now) else max(now - t, 0.0)
        if dt > 0.0:
            self._min_gap = min(self._min_gap, dt)
            excess = dt - self._min_gap  # (stamps' rounding makes equal gaps differ by ~1e-18)
            if excess > 0.25 * self._min_gap:
                lag = max(lag, excess)
        decayed = self.estimate * math.exp(-dt / sched.decay_time) if dt > 0 else self.estimate
        self.estimate = max(2.0 * lag, decayed)
        return sched.factors(self.estimate)

    def factors(self) -> tuple[float, float, float]:
        """The gain scale at the present estimate."""
        return self.schedule.factors(self.estimate)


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
