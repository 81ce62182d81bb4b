"""Colour, aligned depth and CameraInfo of one camera frame, matched by stamp (GDC's input).

A RealSense-style driver publishes the three on separate topics with the same stamp; they
arrive in any order and some may be lost. ``FrameMatcher`` keeps the last few of each and
hands out the newest colour frame that has a depth image and a CameraInfo within
``stamp_tolerance`` of its stamp. Messages are opaque here (ROS messages in the node, anything
in the tests): only their stamps, given as seconds, matter.
"""

from __future__ import annotations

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
    """The last ``depth`` messages of each stream; a match empties all three queues."""

    def __init__(self, stamp_tolerance: float, depth: int = 5):
        if not stamp_tolerance >= 0.0:
            raise ValueError(f"stamp_tolerance must be >= 0, got {stamp_tolerance}")
        self.stamp_tolerance = float(stamp_tolerance)
        self._queues: dict[Stream, deque[tuple[float, Any]]] = {
            s: deque(maxlen=depth) for s in Stream
        }

    def __len__(self) -> int:
        return sum(len(q) for q in self._queues.values())

    def clear(self) -> None:
        for q in self._queues.values():
            q.clear()

    def add(self, stream: Stream, stamp: float, msg: Any) -> MatchedFrame | None:
        """Queue one message; the newest complete frame when this completes one, else None."""
        self._queues[stream].append((float(stamp), msg))
        return self._match()

    def _partner(self, stream: Stream, t: float) -> Any:
        return next(
            (m for s, m in self._queues[stream] if abs(s - t) <= self.stamp_tolerance), None
        )

    def _match(self) -> MatchedFrame | None:
        for t, color in reversed(self._queues[Stream.COLOR]):
            depth = self._partner(Stream.DEPTH, t)
            info = self._partner(Stream.INFO, t)
            if depth is not None and info is not None:
                self.clear()
                return MatchedFrame(t, color, depth, info)
        return None
