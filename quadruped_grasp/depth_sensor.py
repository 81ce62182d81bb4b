"""What an active-stereo depth camera (Intel RealSense D435) makes of a perfect depth image.

One model for every consumer: ``sim_bridge``'s wrist camera (on by default, ``depth_noise``) and
the synthetic grasp datasets (``*_stereo_depth.tiff``), so the networks train on the depth the
closed loop sees. Depth in and out is float32 metres along the optical axis, NaN where invalid
(0 in a 16UC1 image). In the order a D435 produces them:

1. **Stereo occlusion shadows.** Depth is matched between the left imager (the depth frame) and
   the right one, ``baseline_m`` to its +x. A point the right imager cannot see has no depth: a
   band left of every near edge, as wide as the disparity step f*B*(1/z_near - 1/z_far).
2. **Noise** growing with range: sigma(z) = ``sigma_m`` + ``sigma_z2_m`` * z^2 (z in m; a D435's
   RMS error is about 2 % at 2 m), half of it white, half correlated over a matching window.
3. **Edge dropout**: pixels next to a depth step of more than ``edge_step`` * z lose their depth
   with probability ``edge_dropout`` (the matcher's window straddles two surfaces).
4. **Surface holes**: dark (infrared-absorbing) and saturated (specular) pixels of the colour
   image lose depth with probabilities ``dark_dropout`` / ``bright_dropout``; then isolated
   speckle and a few blob-shaped holes.
5. **Range**: nearer than ``min_range_m`` (the D435's minimum Z at 640 x 480) or farther than
   ``max_range_m`` is invalid.
6. **Misregistration** against the colour image: the depth shifted by whole pixels (a
   calibration error of the depth-to-colour alignment; :func:`draw_misregistration`).
7. **Quantisation** to ``quantisation_m`` (1 mm, the 16UC1 unit).

Deterministic for a generator state: the caller seeds ``rng`` (the simulator from its scenario
seed and the frame's sim time, so lockstep episodes stay reproducible).

Cost: the model runs beside every camera frame (15 Hz in the simulator; every image of the
synthetic sets), so it is written for speed (``grasp_eval.camera_bench`` measures it): float32
throughout, the white part of the noise cut at a random offset from one fixed field twice the
image's size (drawing 300 k normals per frame was a third of the model's time), and each
dropout drawn only for the pixels it can hit.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

DEPTH_NOISE_MODELS = ("d435", "off")


@dataclass(frozen=True)
class StereoDepthModel:
    """D435-like settings (see the module docstring for each effect)."""

    baseline_m: float = 0.050
    sigma_m: float = 0.0005
    sigma_z2_m: float = 0.004
    correlated_share: float = 0.5
    window_px: int = 5
    edge_step: float = 0.03
    edge_dropout: float = 0.5
    dark_level: int = 20
    dark_dropout: float = 0.5
    bright_level: int = 252
    bright_dropout: float = 0.8
    speckle_rate: float = 0.002
    holes: tuple[int, int] = (0, 4)  # blob holes per image, [lo, hi)
    hole_radius_px: tuple[float, float] = (1.5, 6.0)
    min_range_m: float = 0.175
    max_range_m: float = 6.0
    quantisation_m: float = 0.001

    def __post_init__(self) -> None:
        if self.baseline_m < 0 or self.sigma_m < 0 or self.sigma_z2_m < 0:
            raise ValueError("baseline and noise terms must be >= 0")
        if not 0.0 <= self.correlated_share <= 1.0:
            raise ValueError("correlated_share must be in [0, 1]")
        for p in (self.edge_dropout, self.dark_dropout, self.bright_dropout, self.speckle_rate):
            if not 0.0 <= p <= 1.0:
                raise ValueError("dropout probabilities must be in [0, 1]")
        if not 0.0 <= self.min_range_m < self.max_range_m:
            raise ValueError("need 0 <= min_range_m < max_range_m")
        if self.window_px < 1 or self.quantisation_m < 0:
            raise ValueError("window_px >= 1 and quantisation_m >= 0")


def stereo_shadow(depth_m: np.ndarray, fx: float, baseline_m: float) -> np.ndarray:
    """Pixels of the left (depth) imager the right imager, ``baseline_m`` along +x, cannot see.

    A pixel at column x and depth z lands at x - fx*B/z in the right image; it is hidden when
    a pixel to its right lands at or left of it (it is nearer: a larger disparity).
    """
    if baseline_m <= 0:
        return np.zeros(depth_m.shape, bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        disparity = np.where(
            np.isfinite(depth_m) & (depth_m > 0), np.float32(fx * baseline_m) / depth_m, 0.0
        )
    w = depth_m.shape[1]
    # right-image columns, the row reversed (column w-1 first) so the scan runs contiguously
    right_rev = (np.arange(w - 1, -1, -1, dtype=np.float32)[None, :] - disparity[:, ::-1]).copy()
    # the smallest right-image column of any pixel strictly right of each pixel
    prefix_min = np.minimum.accumulate(right_rev, axis=1)
    hidden = np.zeros(depth_m.shape, bool)
    hidden[:, ::-1][:, 1:] = right_rev[:, 1:] >= prefix_min[:, :-1] - 0.5
    return hidden


def depth_edges(depth_m: np.ndarray, relative_step: float) -> np.ndarray:
    """Valid pixels with a 4-neighbour whose depth differs by more than ``relative_step`` * z,
    or that has no depth."""
    z = np.where(np.isfinite(depth_m), depth_m, 0.0).astype(np.float32)
    edge = np.zeros(z.shape, bool)
    for a, b, ea, eb in (
        (z[:-1], z[1:], edge[:-1], edge[1:]),
        (z[:, :-1], z[:, 1:], edge[:, :-1], edge[:, 1:]),
    ):
        near = np.minimum(a, b)
        step = np.abs(a - b) > relative_step * near
        step |= (near == 0) & (np.maximum(a, b) > 0)
        ea |= step
        eb |= step
    return edge & (z > 0)


def draw_misregistration(rng: np.random.Generator, px: tuple[int, int] = (1, 3)) -> tuple[int, int]:
    """A depth-to-colour offset (dx, dy) in whole pixels, ``px[0]``-``px[1]`` long along one
    random direction (one draw per camera: a calibration error)."""
    length = rng.uniform(px[0], px[1])
    angle = rng.uniform(-np.pi, np.pi)
    return int(round(length * np.cos(angle))), int(round(length * np.sin(angle)))


def _shift(img: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """``img`` moved by (dx, dy) pixels; what comes in from outside is NaN."""
    out = np.full_like(img, np.nan)
    h, w = img.shape
    ys, yd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
    xs, xd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
    out[yd, xd] = img[ys, xs]
    return out


_WHITE: dict[tuple[int, int], np.ndarray] = {}


def _white_noise(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """(h, w) standard normal float32 noise: a window at a random offset of a fixed field of
    twice the size (seeded once; the offset from ``rng``)."""
    field = _WHITE.get((h, w))
    if field is None:
        field = np.random.default_rng(0x0D435).standard_normal((2 * h, 2 * w), dtype=np.float32)
        _WHITE[(h, w)] = field
    y, x = int(rng.integers(h)), int(rng.integers(w))
    return field[y : y + h, x : x + w]


def _drop(invalid: np.ndarray, where: np.ndarray, p: float, rng: np.random.Generator) -> None:
    """Mark each pixel of ``where`` invalid with probability ``p``."""
    idx = np.flatnonzero(where)
    if len(idx) and p > 0:
        invalid.reshape(-1)[idx[rng.random(len(idx)) < p]] = True


def simulate_stereo_depth(
    depth_m: np.ndarray,
    fx: float,
    rng: np.random.Generator,
    rgb: np.ndarray | None = None,
    model: StereoDepthModel | None = None,
    misregistration_px: tuple[int, int] = (0, 0),
) -> np.ndarray:
    """The D435-like depth (float32 m, NaN invalid) of a perfect ``depth_m`` (H, W; NaN or <= 0
    where there is no surface) seen by a camera with focal length ``fx`` px. ``rgb`` (H, W, 3
    uint8, aligned) drives the surface holes; without it there are none of that kind."""
    m = model or StereoDepthModel()
    z = np.asarray(depth_m, np.float32)
    if z.ndim != 2:
        raise ValueError(f"depth must be (H, W), got {z.shape}")
    if not np.isfinite(fx) or fx <= 0:
        raise ValueError(f"fx must be positive, got {fx}")
    h, w = z.shape
    valid = z > 0  # (NaN > 0 is False)
    z = np.where(valid, z, np.float32(np.nan))
    invalid = stereo_shadow(z, fx, m.baseline_m)
    # noise: white + correlated over the matching window (a coarse field, upsampled)
    zero_filled = np.where(valid, z, np.float32(0.0))
    sigma = np.float32(m.sigma_z2_m) * np.square(zero_filled)
    sigma += np.float32(m.sigma_m)
    noise = np.float32(np.sqrt(1.0 - m.correlated_share)) * _white_noise(h, w, rng)
    if m.correlated_share > 0:
        k = m.window_px
        coarse = rng.standard_normal((h // k + 2, w // k + 2), dtype=np.float32)
        coarse *= np.float32(np.sqrt(m.correlated_share))
        noise += cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)
    noise *= sigma
    out = z + noise
    # each dropout draws only for the pixels it can hit
    if m.edge_dropout > 0:
        _drop(invalid, depth_edges(z, m.edge_step), m.edge_dropout, rng)
    if rgb is not None:
        rgb = np.asarray(rgb)
        if rgb.shape[:2] != (h, w):
            raise ValueError(f"rgb {rgb.shape[:2]} and depth {(h, w)} differ in size")
        luma = cv2.cvtColor(np.ascontiguousarray(rgb[..., :3]), cv2.COLOR_RGB2GRAY)
        _drop(invalid, luma <= m.dark_level, m.dark_dropout, rng)
        _drop(invalid, luma >= m.bright_level, m.bright_dropout, rng)
    if m.speckle_rate > 0:
        n = int(rng.binomial(h * w, m.speckle_rate))
        invalid.reshape(-1)[rng.integers(0, h * w, n)] = True
    n_holes = int(rng.integers(*m.holes)) if m.holes[1] > m.holes[0] else 0
    if n_holes:
        blobs = np.zeros((h, w), np.uint8)
        for _ in range(n_holes):
            centre = (int(rng.integers(w)), int(rng.integers(h)))
            axes = tuple(int(round(rng.uniform(*m.hole_radius_px))) for _ in range(2))
            cv2.ellipse(blobs, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        invalid |= blobs.astype(bool)
    out[invalid | (out < m.min_range_m) | (out > m.max_range_m)] = np.nan
    if misregistration_px != (0, 0):
        out = _shift(out, *misregistration_px)
    if m.quantisation_m > 0:
        q = np.float32(m.quantisation_m)
        np.round(out / q, out=out)
        out *= q
    return out
