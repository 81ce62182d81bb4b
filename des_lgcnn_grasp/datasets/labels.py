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

from ..runtime.gripper import GripperSpec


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


@dataclass(frozen=True)
class SurfaceCheckConfig:
    """Checks of silhouette grasps against the rendered scene (:func:`check_grasps_on_surface`).

    ``finger_depth_m``: the finger footprint's extent outside each contact, along the closing
    direction (the jaw covers ``jaw_size`` across it). ``depth_margin_m``: how much nearer to
    the camera than the grasp's contact depth a pixel must be to block a finger. ``friction``:
    the friction coefficient; a contact normal more than atan(friction) off the closing
    direction slips. ``normal_sigma_px``: smoothing of the mask before its gradient is taken.
    """

    finger_depth_m: float = 0.015
    depth_margin_m: float = 0.005
    friction: float = 0.4
    normal_sigma_px: float = 1.5
    contact_tol_px: float = 1.5


def outline_normals(mask: np.ndarray, sigma_px: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """Boundary pixels (K, 2) [u, v] of ``mask`` and their outward unit normals (K, 2), from
    the gradient of the Gaussian-smoothed mask."""
    m8 = np.asarray(mask).astype(np.uint8)
    inner = cv2.erode(m8, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    vs, us = np.nonzero(m8 & (1 - inner))
    smooth = cv2.GaussianBlur(m8.astype(np.float32), (0, 0), max(sigma_px, 0.3))
    gy, gx = np.gradient(smooth)
    n = -np.column_stack([gx[vs, us], gy[vs, us]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)
    return np.column_stack([us, vs]).astype(np.float64), n


def check_grasps_on_surface(
    rects: np.ndarray,
    object_mask: np.ndarray,
    depth: np.ndarray,
    px_per_m: float,
    gripper: GripperSpec | None = None,
    config: SurfaceCheckConfig | None = None,
) -> np.ndarray:
    """Which grasps (N, 5) of the object ``object_mask`` survive the scene (bool (N,)).

    A grasp is dropped when (a) a finger's footprint (jaw size x ``finger_depth_m``, just
    outside each contact along the closing direction) holds a pixel of anything else that is
    nearer to the camera than the grasp's contact depth (the median depth of the object inside
    the rectangle) minus ``depth_margin_m`` (no free space for the jaw: it would hit a
    neighbour), or leaves the image (the space cannot be checked); (b) the outline normal at a
    contact (the mean outward normal of the boundary pixels the jaw touches) is more than
    atan(``friction``) off the closing direction (outside the friction cone).
    """
    g = gripper or GripperSpec()
    cfg = config or SurfaceCheckConfig()
    rects = np.asarray(rects, dtype=float).reshape(-1, 5)
    mask = np.asarray(object_mask).astype(bool)
    depth = np.asarray(depth, dtype=np.float32)
    n_g = len(rects)
    if n_g == 0 or not mask.any():
        return np.zeros(n_g, bool)
    h_img, w_img = mask.shape
    c = rects[:, :2]
    d = np.column_stack([np.cos(rects[:, 2]), np.sin(rects[:, 2])])
    nrm = np.column_stack([-d[:, 1], d[:, 0]])
    half_w = np.maximum(rects[:, 3] / 2 - g.clearance_m * px_per_m, 0.5)
    half_h = rects[:, 4] / 2
    ns = max(2, int(np.ceil(half_h.max() * 2)) + 1)
    across = np.linspace(-1.0, 1.0, ns)[None, :] * half_h[:, None]  # (N, ns)
    z_all = depth[mask]
    z_fallback = float(np.median(z_all[np.isfinite(z_all)])) if np.isfinite(z_all).any() else 0.0

    def sample(along: np.ndarray):  # along (N, na) -> pixel coords (N, na, ns) and inside flag
        p = (
            c[:, None, None, :]
            + along[:, :, None, None] * d[:, None, None, :]
            + across[:, None, :, None] * nrm[:, None, None, :]
        )
        ui, vi = np.rint(p[..., 0]).astype(int), np.rint(p[..., 1]).astype(int)
        inside = (ui >= 0) & (ui < w_img) & (vi >= 0) & (vi < h_img)
        return np.clip(ui, 0, w_img - 1), np.clip(vi, 0, h_img - 1), inside

    # Contact depth: the object's median depth inside the rectangle.
    na = max(3, int(np.ceil(half_w.max() * 2)) + 1)
    ui, vi, inside = sample(np.linspace(-1.0, 1.0, na)[None, :] * half_w[:, None])
    own = mask[vi, ui] & inside
    z_in = np.where(own, depth[vi, ui], np.nan).reshape(n_g, -1)
    with np.errstate(all="ignore"):
        z_contact = np.nanmedian(np.where(np.isfinite(z_in), z_in, np.nan), axis=1)
    z_contact = np.where(np.isfinite(z_contact), z_contact, z_fallback)

    # (a) free space for both fingers.
    finger_px = max(1.0, cfg.finger_depth_m * px_per_m)
    steps = np.linspace(0.5, finger_px, max(2, int(np.ceil(finger_px)) + 1))
    keep = np.ones(n_g, bool)
    for side in (1.0, -1.0):
        ui, vi, inside = sample(side * (half_w[:, None] + steps[None, :]))
        zz = depth[vi, ui]
        blocked = ~mask[vi, ui] & (zz < (z_contact - cfg.depth_margin_m)[:, None, None])
        keep &= inside.all(axis=(1, 2)) & ~blocked.any(axis=(1, 2))

    # (b) friction cone at both contacts.
    pts, normals = outline_normals(mask, cfg.normal_sigma_px)
    if len(pts) == 0:
        return np.zeros(n_g, bool)
    rel = pts[None, :, :] - c[:, None, :]  # (N, K, 2)
    a = np.einsum("nkj,nj->nk", rel, d)
    b = np.einsum("nkj,nj->nk", rel, nrm)
    band = np.abs(b) <= half_h[:, None] + 0.5
    cos_cone = np.cos(np.arctan(cfg.friction))
    for side in (1.0, -1.0):
        sa = side * a
        ext = np.where(band, sa, -np.inf).max(axis=1)
        touch = band & (sa >= ext[:, None] - cfg.contact_tol_px)
        mean_n = np.einsum("nk,kj->nj", touch.astype(float), normals)
        norm = np.linalg.norm(mean_n, axis=1)
        cosang = np.einsum("nj,nj->n", mean_n, side * d) / np.maximum(norm, 1e-9)
        keep &= np.isfinite(ext) & (norm > 1e-9) & (cosang >= cos_cone)
    return keep
