"""The strongest simple rule for a top-down grasp: no learning (issue 16's baseline row).

Fit the table plane to the depth of the image border (the border being table where the object
sits inside; for a pinhole camera a plane's inverse depth is linear in the pixel, 1/z = a u + b v
+ c, which holds at any camera tilt), keep the pixels standing more than 4 mm above it, take the largest connected blob, and grasp across its minor axis at its centroid,
the jaw opening the blob's extent along that axis plus a margin. A learned grasp detector
earns its place only by beating this on the same evaluator (``des_lgcnn eval --baseline
depth-rule``).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..grasp import Grasp, wrap_jaw_angle

# Tuned on a set of its own (des_lgcnn dataset --preset v2 --n 120 --seed 7), never on an evaluation set:
# 4 mm and 1.3 gave 97.5 % (GG-CNN protocol) and 100 % (project) there; wider openings trade
# the strict criterion for the standard one.
HEIGHT_THRESHOLD_M = 0.004
BORDER_PX = 4
WIDTH_MARGIN = 1.3  # the opening: the blob's extent across the grasp times this


def table_plane(depth: np.ndarray, border: int = BORDER_PX) -> np.ndarray | None:
    """(a, b, c) of 1/z = a u + b v + c from the border's valid depth; None without enough."""
    h, w = depth.shape
    mask = np.zeros_like(depth, dtype=bool)
    mask[:border], mask[-border:], mask[:, :border], mask[:, -border:] = True, True, True, True
    mask &= np.isfinite(depth) & (depth > 0)
    if mask.sum() < 10:
        return None
    v, u = np.nonzero(mask)
    a = np.stack([u, v, np.ones_like(u)], axis=1).astype(float)
    coef, *_ = np.linalg.lstsq(a, 1.0 / depth[mask].astype(float), rcond=None)
    return coef


def depth_rule_grasp(depth: np.ndarray) -> Grasp | None:
    """The rule's grasp on a depth image (metres), or None when nothing stands out."""
    plane = table_plane(depth)
    if plane is None:
        return None
    h, w = depth.shape
    vv, uu = np.mgrid[0:h, 0:w]
    inverse = plane[0] * uu + plane[1] * vv + plane[2]
    with np.errstate(divide="ignore"):
        table = np.where(inverse > 0, 1.0 / inverse, np.inf)
    valid = np.isfinite(depth) & (depth > 0)
    above = valid & (table - depth > HEIGHT_THRESHOLD_M)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(above.astype(np.uint8), 8)
    if count <= 1:
        return None
    blob = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    v, u = np.nonzero(labels == blob)
    pts = np.stack([u, v], axis=1).astype(float)
    centre = pts.mean(axis=0)
    cov = np.cov((pts - centre).T)
    evals, evecs = np.linalg.eigh(cov)
    minor = evecs[:, 0]  # smallest spread: across the object
    extent = np.ptp((pts - centre) @ minor) + 1.0
    theta = float(
        wrap_jaw_angle(np.arctan2(minor[1], minor[0]))
    )  # closing direction, atan2(dv, du)
    width = float(extent * WIDTH_MARGIN)
    return Grasp(float(centre[0]), float(centre[1]), theta, width, width / 2.0, 1.0)
