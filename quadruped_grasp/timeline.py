"""Telling a reset of the clock from a late message, or one from another clock (no ROS).

A simulator reset (``/sim/reset``), a bag played again or a robot's clock resynchronised sends
time backwards; a message delayed on the network or injected with an old stamp does too, once.
A message stamped by another clock (the wall clock while the graph runs on sim time, or a
driver's stamp a day ahead) jumps far forward, once. ``Timeline`` keeps the newest stamp it saw
and sorts each new one:

- ``ON_TIME``: within ``jump`` of the newest, before or after it (small reorderings are
  normal; so is a stall of the publisher shorter than ``jump``);
- ``OLD``: older than ``newest - jump``: the caller ignores the message;
- ``AHEAD``: more than ``jump`` after the newest: the caller ignores it too. Only the
  ``confirm``-th such stamp in a row, each at or after the one before and within ``jump`` of
  it, moves the timeline there (``ON_TIME``: the clock really jumped forward, seen
  consistently, ``leaps`` counts it; a subscriber that was stopped for a while drops
  ``confirm - 1`` states);
- ``RESET``: the ``confirm``-th old stamp in a row, each at or after the one before: time really
  went back. The caller starts afresh (an idle planner, empty histories), and the timeline
  continues from this stamp.

A single stamp of another clock is therefore dropped, and never moves the timeline (which
would make every later message of the real clock look old, and end in a reset); one accepted
stamp moves it by at most ``jump``, which leaves the real clock's next stamps on time. Every node that
keeps time-indexed state (the controllers, jtp's planner, gdc's joint history and frame matcher,
the leg odometry) uses it, so one stray message is dropped while a reset is followed everywhere.
"""

from __future__ import annotations

import math
from enum import StrEnum


class Stamp(StrEnum):
    ON_TIME = "on_time"
    OLD = "old"
    AHEAD = "ahead"  # far after the newest: another clock, until seen consistently
    RESET = "reset"
    INVALID = "invalid"  # NaN or infinite

    @property
    def ignored(self) -> bool:
        """The message is not used (late, of another clock, or not a time)."""
        return self in (Stamp.OLD, Stamp.AHEAD, Stamp.INVALID)


class Timeline:
    def __init__(self, jump: float = 0.5, confirm: int = 3):
        if not jump > 0.0 or confirm < 1:
            raise ValueError("jump > 0 and confirm >= 1 required")
        self.jump = float(jump)
        self.confirm = int(confirm)
        self.newest: float | None = None
        self.resets = 0
        self.leaps = 0
        self._old: list[float] = []
        self._ahead: list[float] = []

    def observe(self, stamp: float) -> Stamp:
        stamp = float(stamp)
        if not math.isfinite(stamp):
            return Stamp.INVALID
        if self.newest is None:
            self.newest = stamp
            return Stamp.ON_TIME
        if stamp > self.newest + self.jump:
            return self._observe_ahead(stamp)
        if stamp >= self.newest - self.jump:
            self._old.clear()
            self._ahead.clear()
            self.newest = max(self.newest, stamp)
            return Stamp.ON_TIME
        self._ahead.clear()
        if self._old and stamp < self._old[-1]:
            self._old.clear()  # old and out of order: not a clock that restarted
        self._old.append(stamp)
        if len(self._old) < self.confirm:
            return Stamp.OLD
        self._old.clear()
        self.newest = stamp
        self.resets += 1
        return Stamp.RESET

    def _observe_ahead(self, stamp: float) -> Stamp:
        self._old.clear()
        if self._ahead and not (self._ahead[-1] <= stamp <= self._ahead[-1] + self.jump):
            self._ahead.clear()  # not one clock running on: start counting again
        self._ahead.append(stamp)
        if len(self._ahead) < self.confirm:
            return Stamp.AHEAD
        self._ahead.clear()
        self.newest = stamp
        self.leaps += 1
        return Stamp.ON_TIME

    def clear(self) -> None:
        self.newest = None
        self._old.clear()
        self._ahead.clear()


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


class StampPairs:
    """Each message of a sparse stream (side 0: the odometry's joint states) paired with the
    sample of a dense one (side 1: the IMU) nearest to its stamp, within ``tolerance``, as
    message_filters' ApproximateTime pairs them, but decided only once it cannot change: at a
    sample of exactly its stamp, or once the dense stream has passed its stamp. So the same
    pairs come out however the two topics' deliveries interleave: lockstep's odometry does not
    depend on whether the IMU of a stamp came before or after the joint state. ``add(side,
    stamp, value)`` returns the pairs it completed, oldest first, as (stamp, a, b): ``a`` from
    side 0, ``b`` from side 1. A side-0 message with no sample within ``tolerance`` is
    dropped (``dropped``); each side keeps at most ``keep`` messages."""

    EXACT = 1e-6

    def __init__(self, tolerance: float = 0.0025, keep: int = 64):
        self.tolerance = float(tolerance)
        self.keep = int(keep)
        self._states: list[tuple[float, object]] = []
        self._samples: list[tuple[float, object]] = []
        self.dropped = 0  # side-0 messages that found no sample

    def add(self, side: int, stamp: float, value) -> list[tuple[float, object, object]]:
        if not math.isfinite(stamp):
            return []
        queue = self._states if side == 0 else self._samples
        queue.append((float(stamp), value))
        if len(queue) > self.keep:
            queue.pop(0)
            self.dropped += side == 0
        out = []
        while self._states:
            t, a = self._states[0]
            exact = [s for s in self._samples if abs(s[0] - t) <= self.EXACT]
            passed = self._samples and self._samples[-1][0] > t + self.EXACT
            if not exact and not passed:
                break  # the sample of this stamp may still come
            self._states.pop(0)
            near = exact or [s for s in self._samples if abs(s[0] - t) <= self.tolerance]
            if not near:
                self.dropped += 1
                continue
            best = min(near, key=lambda s: abs(s[0] - t))
            out.append((t, a, best[1]))
            self._samples = [s for s in self._samples if s[0] >= best[0]]  # older: not needed
        return out
