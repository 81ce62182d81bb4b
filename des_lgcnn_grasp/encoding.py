"""The one place where images become network inputs and grasp rectangles become target maps.

Training, evaluation and the GDC node all call these functions, so the normalisation seen at
inference is the normalisation the network was trained with.

* depth: missing values (NaN, <= 0) inpainted, then mean subtracted and clipped to [-1, 1]
  (metres), as GG-CNN does; the result is independent of the camera height;
* RGB: scaled to [0, 1] and mean subtracted;
* channel order for RGB-D: depth, R, G, B.
"""

from __future__ import annotations

import cv2
import numpy as np

from .grasp import rectangle_corners
from .runtime.model_config import input_channels


def inpaint_depth(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(filled depth, valid mask): NaN / non-positive pixels filled from their farthest valid
    neighbours (a background fill, realsense's "farthest from around" hole filling).

    A stereo camera's largest holes are occlusion shadows beside near edges: the surface behind
    them is the far one, so averaging across the edge (Navier-Stokes inpainting) would widen the
    near object into the shadow. Each pass fills the holes that touch a valid pixel with the
    largest depth among their 8 neighbours, until none is left. Raises ValueError when no pixel
    is valid (nothing to fill from).
    """
    depth = np.asarray(depth, dtype=np.float32)
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W), got shape {depth.shape}")
    valid = np.isfinite(depth) & (depth > 0)
    if valid.all():
        return depth.copy(), valid
    if not valid.any():
        raise ValueError("depth image has no valid pixel")
    filled = np.where(valid, depth, 0.0).astype(np.float32)
    known = valid.copy()
    kernel = np.ones((3, 3), np.uint8)
    while not known.all():
        grown = cv2.dilate(filled, kernel)  # max over the 3 x 3 neighbourhood
        new = ~known & (grown > 0)
        filled[new] = grown[new]
        known |= new
    return filled, valid


def normalise_depth(depth: np.ndarray) -> np.ndarray:
    """Depth (metres) as a network channel: inpainted, mean-subtracted, clipped to [-1, 1]."""
    filled, _ = inpaint_depth(depth)
    return np.clip(filled - filled.mean(), -1.0, 1.0).astype(np.float32)


def normalise_rgb(rgb: np.ndarray) -> np.ndarray:
    """uint8 (H, W, 3) RGB as a (3, H, W) float32 input: [0, 1], mean subtracted."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be (H, W, 3), got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be uint8, got {rgb.dtype}")
    x = rgb.astype(np.float32) / 255.0
    return np.ascontiguousarray((x - x.mean()).transpose(2, 0, 1))


def network_input(rgb: np.ndarray | None, depth: np.ndarray | None, modality: str) -> np.ndarray:
    """(C, H, W) float32 input for ``modality`` ('d', 'rgb', 'rgbd'); checks that the needed
    images are present and have the same size."""
    input_channels(modality)
    parts = []
    if modality in ("d", "rgbd"):
        if depth is None:
            raise ValueError(f"modality '{modality}' needs a depth image")
        parts.append(normalise_depth(depth)[None])
    if modality in ("rgb", "rgbd"):
        if rgb is None:
            raise ValueError(f"modality '{modality}' needs an RGB image")
        parts.append(normalise_rgb(rgb))
    shapes = {p.shape[1:] for p in parts}
    if len(shapes) != 1:
        raise ValueError(f"rgb and depth sizes differ: {sorted(shapes)}")
    return np.concatenate(parts, axis=0)


def draw_grasp_maps(
    rects: np.ndarray, shape: tuple[int, int], width_scale_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Training targets (quality, cos 2θ, sin 2θ, width / width_scale_px) from rectangles.

    Each rectangle marks its centre third along the opening, over the full jaw size (as GG-CNN
    does): quality 1, its angle and its opening there. Where rectangles overlap, the one with
    the smallest opening wins (they are drawn widest first): a box that fits the gripper both ways
    is labelled across its short side, the more robust grasp, whatever the order of the labels.
    (Drawing in label order made the angle at such pixels depend on the labels' angle order,
    i.e. on the object's image orientation.) The width map is clipped to [0, 1].
    """
    quality = np.zeros(shape, np.float32)
    angle = np.zeros(shape, np.float32)
    width = np.zeros(shape, np.float32)
    rects = np.asarray(rects, dtype=float).reshape(-1, 5)
    if len(rects):
        rects = rects[np.argsort(-rects[:, 3], kind="stable")]  # widest first: narrowest wins
        compact = rects.copy()
        compact[:, 3] /= 3.0
        corners = rectangle_corners(compact)
        # Fixed-point corners (4 fractional bits) so small rectangles are drawn accurately.
        pts = np.round(corners * 16).astype(np.int32)
        for rect, poly in zip(rects, pts, strict=True):
            cv2.fillConvexPoly(quality, poly, 1.0, lineType=cv2.LINE_8, shift=4)
            cv2.fillConvexPoly(angle, poly, float(rect[2]), lineType=cv2.LINE_8, shift=4)
            cv2.fillConvexPoly(width, poly, float(rect[3]), lineType=cv2.LINE_8, shift=4)
    cos2 = np.where(quality > 0, np.cos(2 * angle), 0.0).astype(np.float32)
    sin2 = np.where(quality > 0, np.sin(2 * angle), 0.0).astype(np.float32)
    width = np.clip(width / float(width_scale_px), 0.0, 1.0).astype(np.float32)
    return quality, cos2, sin2, width
