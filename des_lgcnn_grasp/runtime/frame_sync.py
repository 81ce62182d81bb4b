"""Colour, aligned depth and CameraInfo of one camera frame, matched by stamp (GDC's input).

A RealSense-style driver publishes the three on separate topics with the same stamp; they
arrive in any order and some may be lost. ``FrameMatcher`` keeps the last few of each and
hands out the newest colour frame that has a depth image and a CameraInfo within
``stamp_tolerance`` of its stamp. A match takes its three messages and everything older out of
the queues; a message still waiting for its partner stays until the partner comes, ``depth``
newer ones push it out or it is ``max_age`` older than the newest message (a stray or injected
message never drops a real frame). Messages are opaque here (ROS messages in the node, anything
in the tests): only their stamps, given as seconds, matter.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import Enum
from typing import Any


class Stream(Enum):
    COLOR = "color"
    DEPTH = "depth"
    INFO = "info"


@dataclass(frozen=True)
class MatchedFrame:
    stamp: float  # the colour image's
    color: Any
    depth: Any
    info: Any


class FrameMatcher:
    """The last ``depth`` messages of each stream, none older than ``max_age`` (s) before the
    newest; a match removes its messages and older ones."""

    def __init__(self, stamp_tolerance: float, depth: int = 5, max_age: float = 1.0):
        if not stamp_tolerance >= 0.0:
            raise ValueError(f"stamp_tolerance must be >= 0, got {stamp_tolerance}")
        if not max_age > 0.0:
            raise ValueError(f"max_age must be > 0, got {max_age}")
        self.stamp_tolerance = float(stamp_tolerance)
        self.max_age = float(max_age)
        self.newest = -math.inf
        self.dropped = 0  # messages that left the queues without a match (counted on /diagnostics)
        self._queues: dict[Stream, deque[tuple[float, Any]]] = {
            s: deque(maxlen=depth) for s in Stream
        }

    def __len__(self) -> int:
        return sum(len(q) for q in self._queues.values())

    def clear(self) -> None:
        for q in self._queues.values():
            q.clear()
        self.newest = -math.inf

    def add(self, stream: Stream, stamp: float, msg: Any) -> MatchedFrame | None:
        """Queue one message; the newest complete frame when this completes one, else None.
        A message with a non-finite stamp is dropped."""
        stamp = float(stamp)
        if not math.isfinite(stamp):
            return None
        queue = self._queues[stream]
        self.dropped += len(queue) == queue.maxlen  # the oldest is pushed out
        queue.append((stamp, msg))
        if stamp > self.newest:
            self.newest = stamp
            self._drop_before(stamp - self.max_age)
        return self._match()

    def _drop_before(self, t: float) -> None:
        for q in self._queues.values():
            kept = [e for e in q if e[0] >= t]
            if len(kept) != len(q):
                self.dropped += len(q) - len(kept)
                q.clear()
                q.extend(kept)

    def _partner(self, stream: Stream, t: float) -> Any:
        return next(
            (m for s, m in self._queues[stream] if abs(s - t) <= self.stamp_tolerance), None
        )

    def _match(self) -> MatchedFrame | None:
        for t, color in reversed(self._queues[Stream.COLOR]):
            depth = self._partner(Stream.DEPTH, t)
            info = self._partner(Stream.INFO, t)
            if depth is not None and info is not None:
                self._take(t, (color, depth, info))
                return MatchedFrame(t, color, depth, info)
        return None

    def _take(self, t: float, matched: tuple) -> None:
        """Remove the matched messages and every message older than the frame (less the
        tolerance: a partner of a newer frame stays)."""
        horizon = t - self.stamp_tolerance
        for q in self._queues.values():
            kept, taken = [], 0
            for e in q:
                if any(e[1] is m for m in matched):
                    taken += 1
                elif e[0] > horizon:
                    kept.append(e)
            self.dropped += len(q) - len(kept) - taken
            q.clear()
            q.extend(kept)
