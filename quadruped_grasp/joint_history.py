"""Recent joint states by stamp: a camera frame is placed with the arm pose of its own time.

A frame processed late (a loaded machine, a queue, a real robot's transport) must not be mapped
to the arm base with the newest joint state: with the arm moving at 0.3 rad/s, 0.1 s of lag at
0.4 m puts the grasp point 1 cm off, and more when the lag grows. ``JointHistory.at`` gives the
joint positions at a stamp, interpolated between the two samples around it.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable

from quadruped_grasp.timeline import Stamp, Timeline


class JointHistory:
    """Joint positions over the last ``horizon_s`` seconds of stamps (the newest sample's)."""

    def __init__(self, horizon_s: float = 2.0) -> None:
        if not horizon_s > 0.0:
            raise ValueError(f"horizon_s must be positive, got {horizon_s}")
        self.horizon_s = float(horizon_s)
        self._stamps: list[float] = []
        self._states: list[dict[str, float]] = []
        self.timeline = Timeline()

    def __len__(self) -> int:
        return len(self._stamps)

    def clear(self) -> None:
        self._stamps.clear()
        self._states.clear()
        self.timeline.clear()

    def add(self, stamp: float, names: Iterable[str], positions: Iterable[float]) -> Stamp:
        """One /joint_states message. Joints it leaves out (or gives as NaN) keep their last
        value. A stamp before the newest is ignored (``Stamp.OLD``: late or injected), as is one
        far after it (``Stamp.AHEAD``: another clock), unless
        time went back for good (``Stamp.RESET``, see ``quadruped_grasp.timeline``: a simulator
        reset, a new episode), which restarts the history."""
        verdict = self.timeline.observe(stamp)
        if verdict.ignored:
            return verdict
        if verdict is Stamp.RESET:
            self._stamps.clear()
            self._states.clear()
        elif self._stamps and stamp < self._stamps[-1]:
            return Stamp.OLD  # reordered: the newest sample stays the newest
        state = dict(self._states[-1]) if self._states else {}
        for n, v in zip(names, positions, strict=True):
            if math.isfinite(v):
                state[n] = float(v)
        if self._stamps and stamp == self._stamps[-1]:
            self._states[-1] = state
        else:
            self._stamps.append(float(stamp))
            self._states.append(state)
        cut = bisect.bisect_left(self._stamps, stamp - self.horizon_s)
        if cut:
            del self._stamps[:cut], self._states[:cut]
        return verdict

    @property
    def latest(self) -> tuple[float, dict[str, float]] | None:
        return (self._stamps[-1], self._states[-1]) if self._stamps else None

    def at(self, stamp: float) -> tuple[dict[str, float], float] | None:
        """(joint positions at ``stamp``, distance in s to the nearest sample), or None when
        empty. Between two samples each joint is interpolated linearly; outside the history the
        nearest sample is returned, and the distance says how far it is."""
        if not self._stamps:
            return None
        i = bisect.bisect_left(self._stamps, stamp)
        if i == 0:
            return dict(self._states[0]), self._stamps[0] - stamp
        if i == len(self._stamps):
            return dict(self._states[-1]), stamp - self._stamps[-1]
        t0, t1 = self._stamps[i - 1], self._stamps[i]
        s0, s1 = self._states[i - 1], self._states[i]
        u = (stamp - t0) / (t1 - t0)
        out = {n: v + (s1[n] - v) * u if n in s1 else v for n, v in s0.items()}
        for n, v in s1.items():
            out.setdefault(n, v)
        return out, min(stamp - t0, t1 - stamp)
