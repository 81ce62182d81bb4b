"""Detection on a region around the last box once the target is tracked.

The full-frame detector letterboxes the 640 x 480 frame into its input at one scale (0.5 for a
320 px input). A second detector with a smaller input (160 px) sees a square window of the
frame at that same scale (320 x 320 frame pixels), so the object is as large to it as to the
full-frame one, at a quarter of the pixels. The window is centred on the last box; the frame is
searched whole again every ``redetect_every`` frames, when the window would not hold the box
with ``margin`` around it, when the window shows no target, or when the box it finds touches a
window edge inside the image (the object may reach beyond it).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from des_lgcnn_grasp.runtime.detector import Detection, Detector

EDGE_PX = 2.0  # a box this close to a window edge inside the image may be cut by it


def shift_box(det: Detection, dx: float, dy: float) -> Detection:
    """``det`` with its box moved by (dx, dy) pixels: from a crop's pixels to the frame's."""
    x0, y0, x1, y1 = det.box_xyxy
    return replace(det, box_xyxy=(x0 + dx, y0 + dy, x1 + dx, y1 + dy))


@dataclass(frozen=True)
class Window:
    """A square of the frame: its top-left corner and side, in frame pixels."""

    x0: int
    y0: int
    side: int

    def crop(self, rgb: np.ndarray) -> np.ndarray:
        """The window's pixels (a view, no copy)."""
        return rgb[self.y0 : self.y0 + self.side, self.x0 : self.x0 + self.side]

    def to_frame(self, det: Detection) -> Detection:
        return shift_box(det, self.x0, self.y0)

    def from_frame(self, det: Detection) -> Detection:
        return shift_box(det, -self.x0, -self.y0)

    def cuts(self, det: Detection, width: int, height: int) -> bool:
        """Whether ``det`` (window pixels) touches a window edge that is not the frame's."""
        x0, y0, x1, y1 = det.box_xyxy
        s = self.side
        return (
            (x0 < EDGE_PX and self.x0 > 0)
            or (y0 < EDGE_PX and self.y0 > 0)
            or (x1 > s - EDGE_PX and self.x0 + s < width)
            or (y1 > s - EDGE_PX and self.y0 + s < height)
        )


def window_around(
    box: tuple[float, float, float, float], side: int, width: int, height: int, margin: float
) -> Window | None:
    """The ``side`` square centred on ``box`` and moved inside the frame, or None when the frame
    is smaller than it or the box grown by ``margin`` x its longer side would not fit in it."""
    if side > width or side > height:
        return None
    x0, y0, x1, y1 = box
    grow = margin * max(x1 - x0, y1 - y0)
    lo_x, lo_y, hi_x, hi_y = x0 - grow, y0 - grow, x1 + grow, y1 + grow
    if hi_x - lo_x > side or hi_y - lo_y > side:
        return None
    wx = int(np.clip(round((x0 + x1 - side) / 2), 0, width - side))
    wy = int(np.clip(round((y0 + y1 - side) / 2), 0, height - side))
    # the grown box may pass a window edge only where that edge is the frame's
    if (lo_x < wx and wx > 0) or (lo_y < wy and wy > 0):
        return None
    if (hi_x > wx + side and wx + side < width) or (hi_y > wy + side and wy + side < height):
        return None
    return Window(wx, wy, side)


class RegionTracker:
    """The last box of the target and the region detector that looks around it.

    :meth:`detect` gives the target's box from the window or None (the caller then searches the
    whole frame and reports what it found with :meth:`found` or :meth:`lost`)."""

    def __init__(
        self,
        detector: Detector,
        full_input: tuple[int, int],
        redetect_every: int = 10,
        margin: float = 0.25,
    ):
        if redetect_every < 1:
            raise ValueError("redetect_every must be >= 1")
        self.detector = detector
        self.full_input = full_input  # (H, W) of the full-frame detector's input
        self.redetect_every = int(redetect_every)
        self.margin = float(margin)
        self.box: tuple[float, float, float, float] | None = None
        self.target_type: str | None = None
        self.since_full = 0  # frames searched in the window since the last full-frame search

    def side(self, width: int, height: int) -> int:
        """The window side in frame pixels: the region input at the full frame's scale."""
        scale = min(self.full_input[0] / height, self.full_input[1] / width)
        return int(round(max(self.detector.input_shape) / scale))

    def detect(
        self,
        rgb: np.ndarray,
        target_type: str,
        select: Callable[[Sequence[Detection], str], Detection | None],
    ) -> Detection | None:
        """The target's box (frame pixels) found in the window around the last box, or None
        when the whole frame must be searched. ``select`` picks the target among the window's
        detections, given in frame pixels (None: there is none)."""
        if self.box is None or target_type != self.target_type:
            return None
        if self.since_full + 1 >= self.redetect_every:
            return None
        h, w = rgb.shape[:2]
        window = window_around(self.box, self.side(w, h), w, h, self.margin)
        if window is None:
            return None
        seen = [window.to_frame(d) for d in self.detector.detect(window.crop(rgb))]
        det = select(seen, target_type)
        if det is None or window.cuts(window.from_frame(det), w, h):
            return None
        self.since_full += 1
        self.box = det.box_xyxy
        return det

    def found(self, det: Detection, target_type: str) -> None:
        """The whole frame was searched and showed the target at ``det``."""
        self.box, self.target_type, self.since_full = det.box_xyxy, target_type, 0

    def lost(self) -> None:
        """The target is not in view (or a new one is asked for): search whole frames."""
        self.box, self.target_type, self.since_full = None, None, 0
