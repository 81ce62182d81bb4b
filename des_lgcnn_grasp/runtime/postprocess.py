"""From the four network maps to grasps (section 3.2, eq. 8-10).

* quality map Gaussian-filtered (sigma 2 px) before the arg-max, which removes single-pixel
  outliers (as GG-CNN does);
* best pixel (eq. 8) and top-k local maxima with a minimum distance;
* angle from the filtered cos 2θ / sin 2θ maps as 0.5 * atan2(sin 2θ, cos 2θ). Eq. 9 as printed
  divides sin(2·ASM) by sin(2·ACM), a typo: the maps already hold sin 2θ and cos 2θ;
* width map times ``width_scale_px`` gives the opening in pixels; with depth and focal lengths,
  in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from quadruped_grasp.grasp_pose import wrap_jaw_angle

from ..grasp import Grasp


@dataclass(frozen=True)
class PostprocessConfig:
    """Filtering and peak picking; ``jaw_ratio`` sets h = jaw_ratio * w when the jaw size in
    metres is not given (GG-CNN's convention for the rectangle metric)."""

    quality_sigma: float = 2.0
    angle_sigma: float = 2.0
    width_sigma: float = 1.0
    peak_min_distance: int = 10
    peak_threshold: float = 0.1
    jaw_ratio: float = 0.5


@dataclass(frozen=True)
class GraspMaps:
    """Filtered maps in network-input pixels: quality, angle (rad, eq. 9) and opening (px)."""

    quality: np.ndarray
    angle: np.ndarray
    width_px: np.ndarray


def _blur(img: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0:
        return img.astype(np.float32, copy=True)
    return cv2.GaussianBlur(img.astype(np.float32), (0, 0), sigma, borderType=cv2.BORDER_REFLECT)


def process_maps(
    quality: np.ndarray,
    cos2theta: np.ndarray,
    sin2theta: np.ndarray,
    width: np.ndarray,
    width_scale_px: float,
    config: PostprocessConfig | None = None,
) -> GraspMaps:
    """Raw (H, W) network outputs -> :class:`GraspMaps`."""
    cfg = config or PostprocessConfig()
    maps = [
        np.asarray(m, dtype=np.float32).squeeze() for m in (quality, cos2theta, sin2theta, width)
    ]
    shapes = {m.shape for m in maps}
    if len(shapes) != 1 or maps[0].ndim != 2:
        raise ValueError(f"expected four (H, W) maps of one size, got {[m.shape for m in maps]}")
    q = _blur(maps[0], cfg.quality_sigma)
    angle = 0.5 * np.arctan2(
        _blur(maps[2], cfg.angle_sigma), _blur(maps[1], cfg.angle_sigma)
    )  # eq. 9
    width_px = np.clip(_blur(maps[3], cfg.width_sigma), 0.0, None) * float(width_scale_px)
    return GraspMaps(quality=q, angle=wrap_jaw_angle(angle).astype(np.float32), width_px=width_px)


def _grasp_at(maps: GraspMaps, v: int, u: int, jaw_ratio: float) -> Grasp:
    w = float(maps.width_px[v, u])
    return Grasp(
        u=float(u),
        v=float(v),
        theta=float(maps.angle[v, u]),
        w=w,
        h=jaw_ratio * w,
        quality=float(maps.quality[v, u]),
    )


def best_grasp(maps: GraspMaps, config: PostprocessConfig | None = None) -> Grasp:
    """The grasp at the maximum of the filtered quality map (eq. 8)."""
    cfg = config or PostprocessConfig()
    v, u = np.unravel_index(int(np.argmax(maps.quality)), maps.quality.shape)
    return _grasp_at(maps, int(v), int(u), cfg.jaw_ratio)


def top_k_grasps(maps: GraspMaps, k: int, config: PostprocessConfig | None = None) -> list[Grasp]:
    """Up to ``k`` local maxima of the quality map, best first, at least ``peak_min_distance``
    pixels apart and above ``peak_threshold``. The first one is always the eq. 8 grasp when it
    passes the threshold."""
    if k < 1:
        raise ValueError("k must be >= 1")
    cfg = config or PostprocessConfig()
    q = maps.quality
    d = max(1, int(cfg.peak_min_distance))
    dilated = cv2.dilate(
        q,
        np.ones((2 * d + 1, 2 * d + 1), np.uint8),
        borderType=cv2.BORDER_CONSTANT,
        borderValue=-np.inf,
    )
    vs, us = np.nonzero((q >= dilated) & (q >= cfg.peak_threshold))
    order = np.argsort(-q[vs, us], kind="stable")
    chosen: list[tuple[int, int]] = []
    for i in order:
        v, u = int(vs[i]), int(us[i])
        if all((v - cv) ** 2 + (u - cu) ** 2 >= d * d for cv, cu in chosen):
            chosen.append((v, u))
            if len(chosen) == k:
                break
    return [_grasp_at(maps, v, u, cfg.jaw_ratio) for v, u in chosen]


DEPTH_WINDOW_RADIUS = 2  # px: a grasp's depth is the median of a (2r+1)^2 window


def depth_at(depth: np.ndarray, u: float, v: float, radius: int = DEPTH_WINDOW_RADIUS) -> float:
    """Median of the valid depth values in a (2r+1)^2 window; NaN when none is valid."""
    depth = np.asarray(depth, dtype=np.float32)
    h, w = depth.shape
    ui, vi = int(round(u)), int(round(v))
    patch = depth[
        max(0, vi - radius) : min(h, vi + radius + 1), max(0, ui - radius) : min(w, ui + radius + 1)
    ]
    patch = patch[np.isfinite(patch) & (patch > 0)]
    return float(np.median(patch)) if patch.size else float("nan")


def measurable(depth: np.ndarray, radius: int = DEPTH_WINDOW_RADIUS) -> np.ndarray:
    """Pixels whose :func:`depth_at` window holds a valid depth: a grasp there can be placed
    (a stereo camera's small holes and speckle do not rule a grasp out; a hole larger than
    the window does)."""
    valid = (np.isfinite(depth) & (np.asarray(depth) > 0)).astype(np.uint8)
    return cv2.dilate(valid, np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)) > 0


def pixels_to_metres(length_px: float, theta: float, depth_m: float, fx: float, fy: float) -> float:
    """Length of an image segment at angle ``theta`` on a fronto-parallel plane at ``depth_m``
    (pinhole model, eq. 11): length_px * z * |(cos θ / fx, sin θ / fy)|."""
    if fx <= 0 or fy <= 0:
        raise ValueError("focal lengths must be positive")
    return float(length_px * depth_m * np.hypot(np.cos(theta) / fx, np.sin(theta) / fy))


def metres_to_pixels(length_m: float, theta: float, depth_m: float, fx: float, fy: float) -> float:
    """Inverse of :func:`pixels_to_metres`."""
    return float(length_m / pixels_to_metres(1.0, theta, depth_m, fx, fy))
