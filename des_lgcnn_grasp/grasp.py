"""Grasp rectangles (the 5-D grasp of eq. 10) and the rectangle metric.

Conventions, used everywhere in this package:

* image coordinates: ``u`` right (column), ``v`` down (row), pixels;
* ``theta`` is the direction in which the fingers close, ``atan2(dv, du)``, wrapped to
  [-pi/2, pi/2): a rotation about the optical +Z axis of ``camera_color_optical_frame``. This is
  the angle Jacquard's ``*_grasps.txt`` stores (in degrees);
* ``w`` is the opening (distance between the jaws), ``h`` the jaw size, both in pixels.

The metric is the standard one (Jiang et al. 2011, used by the paper's section 4.2): a grasp is
correct when, for some ground-truth rectangle, the angle difference modulo pi is < 30 degrees and
the IoU is > 25 %. IoU here is **exact** (convex polygon clipping), not rasterised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadruped_grasp.grasp_pose import wrap_jaw_angle

ANGLE_THRESHOLD_RAD = np.deg2rad(30.0)
IOU_THRESHOLD = 0.25


def angle_difference(a, b):
    """Absolute difference of two grasp angles modulo pi, in [0, pi/2]."""
    return np.abs(wrap_jaw_angle(np.asarray(a, dtype=float) - np.asarray(b, dtype=float)))


@dataclass(frozen=True)
class Grasp:
    """g = {u, v, theta, h, w} (eq. 10), with an optional quality score."""

    u: float
    v: float
    theta: float
    w: float
    h: float
    quality: float = 1.0

    def corners(self) -> np.ndarray:
        """(4, 2) corners in (u, v); see :func:`rectangle_corners`."""
        return rectangle_corners(np.array([[self.u, self.v, self.theta, self.w, self.h]]))[0]

    def as_array(self) -> np.ndarray:
        return np.array([self.u, self.v, self.theta, self.w, self.h], dtype=float)


def rectangle_corners(rects: np.ndarray) -> np.ndarray:
    """Corners (N, 4, 2) of rectangles given as rows [u, v, theta, w, h].

    The first edge (corner 0 -> 1) runs along the closing direction, the second along the jaw.
    """
    rects = np.asarray(rects, dtype=float).reshape(-1, 5)
    c = rects[:, :2]
    d = np.stack([np.cos(rects[:, 2]), np.sin(rects[:, 2])], axis=1)  # closing direction
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)  # along the jaw
    hw = rects[:, 3:4] / 2
    hh = rects[:, 4:5] / 2
    return np.stack(
        [c - hw * d - hh * n, c + hw * d - hh * n, c + hw * d + hh * n, c - hw * d + hh * n], axis=1
    )


def rectangles_from_corners(corners: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rectangle_corners`: rows [u, v, theta, w, h] from (N, 4, 2) corners.

    Edge 0 -> 1 is the opening (as GG-CNN reads Cornell's files), edge 1 -> 2 the jaw.
    """
    corners = np.asarray(corners, dtype=float).reshape(-1, 4, 2)
    e1 = corners[:, 1] - corners[:, 0]
    e2 = corners[:, 2] - corners[:, 1]
    centre = corners.mean(axis=1)
    theta = wrap_jaw_angle(np.arctan2(e1[:, 1], e1[:, 0]))
    return np.column_stack([centre, theta, np.linalg.norm(e1, axis=1), np.linalg.norm(e2, axis=1)])


def _polygon_area(poly: np.ndarray) -> float:
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _clip_convex(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: the part of convex ``subject`` inside convex ``clip`` (any winding)."""
    sign = 1.0 if _signed_area(clip) > 0 else -1.0
    out = subject
    for i in range(len(clip)):
        if len(out) == 0:
            break
        a, b = clip[i], clip[(i + 1) % len(clip)]
        edge = b - a
        side = sign * (edge[0] * (out[:, 1] - a[1]) - edge[1] * (out[:, 0] - a[0]))
        nxt = []
        for j in range(len(out)):
            p, q = out[j], out[(j + 1) % len(out)]
            sp, sq = side[j], side[(j + 1) % len(out)]
            if sp >= 0:
                nxt.append(p)
            if (sp >= 0) != (sq >= 0):
                t = sp / (sp - sq)
                nxt.append(p + t * (q - p))
        out = np.array(nxt) if nxt else np.zeros((0, 2))
    return out


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def rectangle_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Exact IoU of two rectangles [u, v, theta, w, h] (polygon clipping, no rasterisation)."""
    ca, cb = rectangle_corners(a)[0], rectangle_corners(b)[0]
    area_a, area_b = _polygon_area(ca), _polygon_area(cb)
    if area_a <= 0 or area_b <= 0:
        return 0.0
    inter = _polygon_area(_clip_convex(ca, cb))
    return inter / (area_a + area_b - inter)


def max_iou(
    pred: np.ndarray, gts: np.ndarray, angle_threshold: float = ANGLE_THRESHOLD_RAD
) -> float:
    """Largest IoU of ``pred`` with a ground-truth rectangle whose angle is within threshold."""
    pred = np.asarray(pred, dtype=float).reshape(5)
    gts = np.asarray(gts, dtype=float).reshape(-1, 5)
    if len(gts) == 0:
        return 0.0
    ok = angle_difference(pred[2], gts[:, 2]) < angle_threshold
    # Cheap reject: rectangles whose bounding circles do not meet cannot overlap.
    reach = 0.5 * (np.hypot(pred[3], pred[4]) + np.hypot(gts[:, 3], gts[:, 4]))
    ok &= np.hypot(gts[:, 0] - pred[0], gts[:, 1] - pred[1]) < reach
    return max((rectangle_iou(pred, g) for g in gts[ok]), default=0.0)


def is_correct(
    pred: np.ndarray,
    gts: np.ndarray,
    iou_threshold: float = IOU_THRESHOLD,
    angle_threshold: float = ANGLE_THRESHOLD_RAD,
) -> bool:
    """The rectangle metric: IoU > 25 % with a ground truth whose angle differs by < 30 deg."""
    return max_iou(pred, gts, angle_threshold) > iou_threshold


# ------------------------------------------------------------------------------------------
# Jacquard text format: one grasp per line, "x;y;theta_deg;w;h" (pixels, degrees).
# ------------------------------------------------------------------------------------------


def parse_jacquard_grasps(text: str, source: str = "<string>") -> np.ndarray:
    """Rows [u, v, theta, w, h] from the content of a Jacquard ``*_grasps.txt`` file."""
    rows = []
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        parts = line.split(";")
        if len(parts) != 5:
            raise ValueError(f"{source}:{lineno}: expected 'x;y;theta;w;h', got {line!r}")
        try:
            x, y, theta_deg, w, h = (float(p) for p in parts)
        except ValueError:
            raise ValueError(f"{source}:{lineno}: non-numeric value in {line!r}") from None
        if not np.all(np.isfinite([x, y, theta_deg, w, h])) or w <= 0 or h <= 0:
            raise ValueError(f"{source}:{lineno}: invalid grasp {line!r}")
        rows.append([x, y, float(wrap_jaw_angle(np.deg2rad(theta_deg))), w, h])
    return np.array(rows, dtype=float).reshape(-1, 5)


def format_jacquard_grasps(rects: np.ndarray) -> str:
    """Inverse of :func:`parse_jacquard_grasps`."""
    rects = np.asarray(rects, dtype=float).reshape(-1, 5)
    return "".join(
        f"{u:.2f};{v:.2f};{np.rad2deg(t):.2f};{w:.2f};{h:.2f}\n" for u, v, t, w, h in rects
    )


def parse_cornell_grasps(text: str, source: str = "<string>") -> np.ndarray:
    """Rows [u, v, theta, w, h] from a Cornell ``pcdXXXXcpos.txt`` (4 "x y" lines a rectangle).

    Rectangles with NaN corners (present in the real files) are skipped, as is usual.
    """
    values = []
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) != 2:
            raise ValueError(f"{source}:{lineno}: expected 'x y', got {line!r}")
        try:
            values.append([float(parts[0]), float(parts[1])])
        except ValueError:
            raise ValueError(f"{source}:{lineno}: non-numeric value in {line!r}") from None
    if len(values) % 4:
        raise ValueError(f"{source}: {len(values)} corner lines is not a multiple of 4")
    corners = np.array(values, dtype=float).reshape(-1, 4, 2)
    corners = corners[np.all(np.isfinite(corners), axis=(1, 2))]
    rects = rectangles_from_corners(corners)
    return rects[(rects[:, 3] > 0) & (rects[:, 4] > 0)]
