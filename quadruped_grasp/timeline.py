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
