"""Stamped velocity commands (geometry_msgs/TwistStamped on cmd_vel), no ROS here.

A command takes effect at the first joint state after its stamp, not when DDS happens to
deliver it: a planner that answers the state of stamp k starts the gait at state k + 1 whether
its command reached the controller before or after the controller handled k. An unset stamp
(0) means "now": the newest state handled. A stamp further than ``horizon`` seconds from the
joint states' time is another clock's and is refused with that reason (the command would
otherwise wait forever, or be stale on arrival)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class StampedCommands:
    horizon: float  # s: how far a stamp may lie from the newest joint state's time
    pending: list[tuple[float, tuple[float, float, float]]] = field(default_factory=list)

    def receive(
        self, stamp: float, values: tuple[float, float, float], last_state: float | None
    ) -> str | None:
        """Hold a command until its state; returns why it was refused, or None."""
        if stamp == 0.0:
            stamp = last_state if last_state is not None else -math.inf
        elif not math.isfinite(stamp):
            return f"cmd_vel stamp must be finite, got {stamp}"
        elif last_state is not None and abs(stamp - last_state) > self.horizon:
            return (
                f"cmd_vel stamped {stamp:.3f} s, {stamp - last_state:+.3f} s from the joint "
                f"states' time (another clock?): refused"
            )
        self.pending.append((stamp, values))
        return None

    def due(self, t: float) -> list[tuple[float, tuple[float, float, float]]]:
        """(stamp, command) of the held commands stamped before the state of time ``t``, in
        arrival order (the newest last, so it is the one in force), removed from the queue; a
        command received before any state is stamped ``t``."""
        now = [(s if math.isfinite(s) else t, v) for s, v in self.pending if s < t]
        self.pending = [c for c in self.pending if c[0] >= t]
        return now

    def clear(self) -> None:
        self.pending.clear()
