"""Grasp rectangles computed from an object's silhouette, for a parallel-jaw gripper.

The gripper approaches along the camera axis and closes in the image plane. For every closing
direction theta (``n_angles`` over 180 degrees) and every offset of the jaws across that
direction, the closing jaws (``jaw_size_m`` long) stop at the outermost object points inside the
band they sweep; that fixes the contact width W and the grasp centre (mid-way between the
contacts, on the band's centre line). A candidate is kept when

1. the band's centre line crosses the object, W is at least ``min_width_m``, and the band
   covers at least ``min_engagement`` of the most object rows any band at this angle covers
   (no pinching of corners or tips);
2. the opening W + 2 * ``clearance_m`` fits the gripper (``max_opening_m``, 300 mm);
3. it is antipodal: the contact patches on the two jaws (object points within
   ``contact_tol_m`` of each jaw) overlap across the band, or are offset by at most
   ``max_contact_offset`` * W (a friction cone of about 15 degrees);
4. theta is a local minimum of the width function W(theta) at that centre (within
   ``width_min_tol_m`` or ``width_min_tol_px``, over +-``neighbour_steps`` angle steps): the orientation a part settles
   in when squeezed by parallel jaws (Goldberg's squeeze function), so the grasp does not twist.

The rectangle is [u, v, theta, W + 2 * clearance, jaw size] in pixels. Jacquard's labels, by
contrast, come from physics trials with several jaw sizes and openings and accept any grasp that
lifted the object, so they cover a wider range of angles per location.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d, uniform_filter1d

from quadruped_grasp.names import GRIPPER_MAX_OPENING_M


@dataclass(frozen=True)
class GripperSpec:
    """The SDU-150 arm's two-finger gripper (models/robot/sdu150_arm.xml): 300 mm stroke,
    finger pads 70 mm across the closing direction."""

    max_opening_m: float = GRIPPER_MAX_OPENING_M
    jaw_size_m: float = 0.07
    clearance_m: float = 0.01
    min_width_m: float = 0.005


@dataclass(frozen=True)
class LabelConfig:
    n_angles: int = 36
    row_stride: int = 2
    contact_tol_m: float = 0.003
    max_contact_offset: float = float(np.tan(np.deg2rad(15.0)))
    width_min_tol_m: float = 0.002
    width_min_tol_px: float = 1.5
    neighbour_steps: int = 2
    min_engagement: float = 0.9
    max_grasps: int = 300


def antipodal_grasps(
    mask: np.ndarray,
    px_per_m: float,
    gripper: GripperSpec | None = None,
    config: LabelConfig | None = None,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Rectangles (N, 5) [u, v, theta, w, h] in pixels for the object ``mask`` (H, W bool).

    ``px_per_m`` converts the gripper's metric sizes at the object's depth (focal length over
    depth). When more than ``max_grasps`` are found, a random subset (``rng``) or an evenly
    spaced one is kept.
    """
    g = gripper or GripperSpec()
    cfg = config or LabelConfig()
    mask = np.asarray(mask).astype(bool)
    if mask.ndim != 2:
        raise ValueError(f"mask must be (H, W), got {mask.shape}")
    if px_per_m <= 0 or not np.isfinite(px_per_m):
        raise ValueError(f"px_per_m must be positive, got {px_per_m}")
    if not mask.any():
        return np.zeros((0, 5))
    h_img, w_img = mask.shape
    side = int(np.ceil(np.hypot(h_img, w_img))) + 4
    cc = (side - 1) / 2.0
    ci = np.array([(w_img - 1) / 2.0, (h_img - 1) / 2.0])
    k_n = int(cfg.n_angles)
    thetas = -np.pi / 2 + np.pi * np.arange(k_n) / k_n
    left = np.full((k_n, side), np.inf)
    right = np.full((k_n, side), -np.inf)
    m8 = mask.astype(np.uint8)
    for k, th in enumerate(thetas):
        # Rotate by -theta so the closing direction becomes +x (canvas columns).
        c, s = np.cos(th), np.sin(th)
        rot = np.array([[c, s], [-s, c]])
        m = np.hstack([rot, (np.array([cc, cc]) - rot @ ci)[:, None]])
        canvas = cv2.warpAffine(m8, m, (side, side), flags=cv2.INTER_NEAREST) > 0
        rows = canvas.any(axis=1)
        first = np.argmax(canvas, axis=1)
        last = side - 1 - np.argmax(canvas[:, ::-1], axis=1)
        left[k, rows] = first[rows] - 0.5
        right[k, rows] = last[rows] + 0.5

    jaw_px = g.jaw_size_m * px_per_m
    hb = max(1, int(round(jaw_px / 2)))
    band = 2 * hb + 1
    lb = minimum_filter1d(left, band, axis=1, mode="constant", cval=np.inf)
    rb = maximum_filter1d(right, band, axis=1, mode="constant", cval=-np.inf)
    with np.errstate(invalid="ignore"):
        width = rb - lb
    width = np.where(np.isfinite(width), width, np.inf)

    # Contact patches: rows of the band whose extreme point is within tol of the jaw.
    tol = cfg.contact_tol_m * px_per_m
    lwin = np.lib.stride_tricks.sliding_window_view(
        np.pad(left, ((0, 0), (hb, hb)), constant_values=np.inf), band, axis=1
    )
    rwin = np.lib.stride_tricks.sliding_window_view(
        np.pad(right, ((0, 0), (hb, hb)), constant_values=-np.inf), band, axis=1
    )
    cl = lwin <= lb[..., None] + tol
    cr = rwin >= rb[..., None] - tol
    idx = np.arange(band)
    big = band + 1
    lmin = np.where(cl, idx, big).min(axis=2)
    lmax = np.where(cl, idx, -big).max(axis=2)
    rmin = np.where(cr, idx, big).min(axis=2)
    rmax = np.where(cr, idx, -big).max(axis=2)
    gap = np.maximum(0, np.maximum(lmin, rmin) - np.minimum(lmax, rmax))

    # Engagement: the jaws must cover (nearly) as much of the object as a band at this angle
    # can, which rules out pinching a corner or the very tip of a part.
    occupied = np.isfinite(left).astype(np.float64)
    occupancy = np.rint(uniform_filter1d(occupied, band, axis=1, mode="constant") * band)
    engaged = occupancy >= cfg.min_engagement * occupancy.max(axis=1, keepdims=True)

    opening = width + 2 * g.clearance_m * px_per_m
    ok = np.isfinite(left) & engaged  # the band's centre line crosses the object
    ok &= np.isfinite(width) & (width >= g.min_width_m * px_per_m)
    ok &= opening <= g.max_opening_m * px_per_m
    with np.errstate(invalid="ignore"):
        ok &= gap <= cfg.max_contact_offset * width
    stride_mask = np.zeros(side, bool)
    stride_mask[:: max(1, cfg.row_stride)] = True
    ok &= stride_mask[None, :]
    ks, rs = np.nonzero(ok)
    if len(ks) == 0:
        return np.zeros((0, 5))

    # Candidate centres in image coordinates.
    a_mid = 0.5 * (lb[ks, rs] + rb[ks, rs]) - cc
    b = rs - cc
    th = thetas[ks]
    cos, sin = np.cos(th), np.sin(th)
    u = ci[0] + a_mid * cos - b * sin
    v = ci[1] + a_mid * sin + b * cos

    # Local minimum of the width function at that centre (squeeze-stable orientation).
    w_here = width[ks, rs]
    slack = max(cfg.width_min_tol_m * px_per_m, cfg.width_min_tol_px)  # raster widths are +-1 px
    stable = np.ones(len(ks), bool)
    for step in range(1, cfg.neighbour_steps + 1):
        for j in (step, -step):
            # theta and theta - pi sweep the same band: wrap the index, project on its normal.
            kj = (ks + j) % k_n
            tj = thetas[kj]
            rj = np.round(cc - (u - ci[0]) * np.sin(tj) + (v - ci[1]) * np.cos(tj)).astype(int)
            inside = (rj >= 0) & (rj < side)
            w_other = np.full(len(ks), np.inf)
            w_other[inside] = width[kj[inside], rj[inside]]
            stable &= w_here <= w_other + slack
    keep = np.nonzero(stable)[0]
    rects = np.column_stack(
        [u[keep], v[keep], th[keep], opening[ks[keep], rs[keep]], np.full(len(keep), jaw_px)]
    )
    if len(rects) > cfg.max_grasps:
        if rng is not None:
            sel = np.sort(rng.choice(len(rects), cfg.max_grasps, replace=False))
        else:
            sel = np.linspace(0, len(rects) - 1, cfg.max_grasps).round().astype(int)
        rects = rects[sel]
    return rects
