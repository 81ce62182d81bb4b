"""Procedural texture images and colours for the synthetic grasp scenes (numpy and OpenCV only).

The images become in-memory PNG files of an MJCF model (:func:`.scene.add_surface_textures`);
every draw comes from the caller's generator, so a scene's look depends only on its seed.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from quadruped_grasp.robot_model import models_dir


def camo_texture_path() -> Path:
    """models/robot/textures/camo.png, found the same way the robot description is."""
    return models_dir() / "robot" / "textures" / "camo.png"


def png(img_rgb: np.ndarray) -> bytes:
    """PNG file bytes of an RGB image."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img_rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def smooth_noise(rng: np.random.Generator, size: int, scales=(4, 8, 16)) -> np.ndarray:
    """(size, size) noise in [0, 1]: Gaussian grids of ``scales`` cells, upsampled and summed
    with halving weights."""
    field_ = np.zeros((size, size), np.float32)
    for i, s in enumerate(scales):
        coarse = rng.normal(size=(s, s)).astype(np.float32)
        field_ += cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC) / (2**i)
    field_ -= field_.min()
    return field_ / max(float(field_.max()), 1e-6)


def two_tone(rng: np.random.Generator, t: np.ndarray) -> np.ndarray:
    """RGB image blending two random colours by ``t`` (values in [0, 1])."""
    a, b = rng.uniform(0.15, 1.0, 3), rng.uniform(0.15, 1.0, 3)
    img = (a[None, None] * (1 - t[..., None]) + b[None, None] * t[..., None]) * 255
    return np.clip(img, 0, 255).astype(np.uint8)


def camo(rng: np.random.Generator, size: int = 128) -> np.ndarray:
    """The supply bag's camouflage (``camo.png``), or a four-colour woodland pattern without it."""
    path = camo_texture_path()
    if path.is_file():
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is not None:
            return np.ascontiguousarray(img[:, :, ::-1])
    palette = np.array([[74, 83, 51], [107, 112, 66], [56, 48, 36], [30, 36, 28]], np.uint8)
    t = smooth_noise(rng, size)
    return palette[np.digitize(t, np.quantile(t, [0.35, 0.6, 0.82]))]


def stripes(rng: np.random.Generator, size: int = 128) -> np.ndarray:
    """Wavy two-tone stripes (wood grain, fabric)."""
    y = np.linspace(0, 1, size, dtype=np.float32)[:, None]
    t = 0.5 + 0.5 * np.sin(2 * np.pi * rng.uniform(3, 10) * y + 3 * smooth_noise(rng, size))
    return two_tone(rng, t)


def hsv_rgba(rng: np.random.Generator, s=(0.15, 1.0), v=(0.2, 1.0)) -> np.ndarray:
    """An opaque RGBA colour of random hue, saturation in ``s`` and value in ``v``."""
    hsv = np.array(
        [[[rng.uniform(0, 180), rng.uniform(*s) * 255, rng.uniform(*v) * 255]]], np.uint8
    )
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0].astype(float) / 255
    return np.array([*rgb, 1.0])
