"""Telling a reset of the clock from a late message (no ROS).

A simulator reset (``/sim/reset``), a bag played again or a robot's clock resynchronised sends
time backwards; a message delayed on the network or injected with an old stamp does too, once.
``Timeline`` keeps the newest stamp it saw and sorts each new one:

- ``ON_TIME``: at or after ``newest - jump`` (small reorderings are normal);
- ``OLD``: older than that: the caller ignores the message;
- ``RESET``: the ``confirm``-th old stamp in a row, each at or after the one before: time really
  went back. The caller starts afresh (an idle planner, empty histories), and the timeline
  continues from this stamp.

Every node that keeps time-indexed state (jtp's planner, gdc's joint history and frame
matcher) uses it, so one late message is dropped while a reset is followed everywhere.
"""

from __future__ import annotations

import math
from enum import StrEnum


class Stamp(StrEnum):
    ON_TIME = "on_time"
    OLD = "old"
    RESET = "reset"
    INVALID = "invalid"  # NaN or infinite


class Timeline:
    def __init__(self, jump: float = 0.5, confirm: int = 3):
        if not jump > 0.0 or confirm < 1:
            raise ValueError("jump > 0 and confirm >= 1 required")
        self.jump = float(jump)
        self.confirm = int(confirm)
        self.newest: float | None = None
        self.resets = 0
        self._old: list[float] = []

    def observe(self, stamp: float) -> Stamp:
        stamp = float(stamp)
        if not math.isfinite(stamp):
            return Stamp.INVALID
        if self.newest is None or stamp >= self.newest - self.jump:
            self._old.clear()
            self.newest = stamp if self.newest is None else max(self.newest, stamp)
            return Stamp.ON_TIME
        if self._old and stamp < self._old[-1]:
            self._old.clear()  # old and out of order: not a clock that restarted
        self._old.append(stamp)
        if len(self._old) < self.confirm:
            return Stamp.OLD
        self._old.clear()
        self.newest = stamp
        self.resets += 1
        return Stamp.RESET

    def clear(self) -> None:
        self.newest = None
        self._old.clear()


class TickClock:
    """A rate on the joint states' stamps (jtp's Algorithm-1 ticks, the controllers' state and
    odometry topics): ``due(stamp)`` is True for the first state at or after each multiple of
    ``period``. Far behind (a gap in the states) it
    ticks once and starts afresh, without a burst; time going back (a reset) restarts it."""

    def __init__(self, period: float):
        if not period > 0.0:
            raise ValueError(f"tick period must be positive, got {period}")
        self.period = float(period)
        self._next: float | None = None

    def due(self, stamp: float) -> bool:
        if not math.isfinite(stamp):
            return False
        if self._next is None or stamp < self._next - 2.0 * self.period:
            self._next = stamp
        if stamp < self._next - 1e-9:
            return False
        self._next += self.period
        if stamp >= self._next:
            self._next = stamp + self.period
        return True
