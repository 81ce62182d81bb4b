"""Dataset base class: three hooks per format, geometry and targets in one place.

A subclass lists its images and implements ``load_rgb``, ``load_depth``, ``load_grasps`` (raw
image pixels) and ``crop_window`` (which square of the raw image the network sees). The base
class maps that square to the network input with one affine warp (plus a random quarter turn and
zoom when augmenting), moves the rectangles with the same transform, and draws the targets with
:func:`des_lgcnn_grasp.encoding.draw_grasp_maps`.

Splits (:func:`make_splits`): a held-out 20 % of the objects forms the object-wise (OW)
validation set; 20 % of the remaining images, drawn at random, form the image-wise (IW)
validation set; the rest is the training set. One trained model is therefore evaluated on both
splits without leakage. Augmentation is applied to training views only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from quadruped_grasp.grasp_pose import wrap_jaw_angle

from ..encoding import draw_grasp_maps, inpaint_depth, network_input
from ..networks import input_channels


@dataclass(frozen=True)
class AugmentConfig:
    """Training-time augmentation: random quarter turns and a random centre zoom."""

    rotate: bool = True
    zoom_range: tuple[float, float] = (0.7, 1.0)


@dataclass(frozen=True)
class Sample:
    """One image as the network sees it, with its rectangles in network pixels."""

    index: int
    rgb: np.ndarray | None  # (S, S, 3) uint8
    depth: np.ndarray | None  # (S, S) float32 metres
    grasps: np.ndarray  # (N, 5) [u, v, theta, w, h]
    fx: float | None  # focal lengths of the network image, when the dataset knows them
    fy: float | None


@dataclass
class Splits:
    train: list[int] = field(default_factory=list)
    iw_val: list[int] = field(default_factory=list)
    ow_val: list[int] = field(default_factory=list)

    def get(self, name: str) -> list[int]:
        if name == "train":
            return self.train
        if name == "iw":
            return self.iw_val
        if name == "ow":
            if not self.ow_val:
                raise ValueError(
                    "this dataset has no object-wise validation set (object ids unknown)"
                )
            return self.ow_val
        raise ValueError(f"unknown split '{name}' (expected train, iw or ow)")


def make_splits(
    object_ids: list[str],
    seed: int,
    val_fraction: float = 0.2,
    heldout_objects: set[str] | None = None,
) -> Splits:
    """Train / IW-val / OW-val index lists (see the module docstring).

    Datasets without object ids use a plain image split (:meth:`GraspDataset.splits`).
    ``heldout_objects`` fixes the OW objects (the synthetic catalogue does, so that every
    generated set holds out the same shapes); otherwise a seeded ``val_fraction`` of them.
    """
    if not 0 < val_fraction < 1:
        raise ValueError("val_fraction must be in (0, 1)")
    rng = np.random.default_rng(seed)
    n = len(object_ids)
    if heldout_objects is None:
        unique = sorted(set(object_ids))
        n_out = max(1, int(round(val_fraction * len(unique)))) if len(unique) > 1 else 0
        heldout_objects = set(rng.permutation(unique)[:n_out].tolist())
    ow = [i for i in range(n) if object_ids[i] in heldout_objects]
    rest = [i for i in range(n) if object_ids[i] not in heldout_objects]
    splits = _image_split(rest, rng, val_fraction)
    splits.ow_val = ow
    return splits


def _image_split(indices: list[int], rng: np.random.Generator, val_fraction: float) -> Splits:
    perm = rng.permutation(len(indices))
    n_val = int(round(val_fraction * len(indices)))
    val = sorted(indices[i] for i in perm[:n_val])
    train = sorted(indices[i] for i in perm[n_val:])
    return Splits(train=train, iw_val=val)


def _affine(
    centre: tuple[float, float], crop: float, out: int, quarter_turns: int, zoom: float
) -> np.ndarray:
    """2x3 map raw pixel -> network pixel: the square ``crop`` around ``centre`` (shrunk by
    ``zoom``) onto an ``out`` x ``out`` image, turned by ``quarter_turns`` * 90 degrees."""
    a = quarter_turns * np.pi / 2
    s = out / (crop * zoom)
    rot = s * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    o = (out - 1) / 2.0
    t = np.array([o, o]) - rot @ np.asarray(centre, dtype=float)
    return np.hstack([rot, t[:, None]])


def warp_image(img: np.ndarray, m: np.ndarray, size: int) -> np.ndarray:
    """``cv2.warpAffine`` to ``size`` x ``size`` with edge replication. Strong shrinking (as
    1024 px Jacquard images to 128 px) first area-averages to twice the final scale, so the
    bilinear warp does not alias."""
    scale = float(np.hypot(m[0, 0], m[1, 0]))
    if scale < 0.5:
        pre = 2.0 * scale
        img = cv2.resize(img, None, fx=pre, fy=pre, interpolation=cv2.INTER_AREA)
        # Pixel centres: p_small = (p + 0.5) * pre - 0.5, so p = (p_small + 0.5) / pre - 0.5.
        back = np.array([[1 / pre, 0, 0.5 / pre - 0.5], [0, 1 / pre, 0.5 / pre - 0.5], [0, 0, 1]])
        m = m @ back
    return cv2.warpAffine(
        img, m, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )


def transform_grasps(rects: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Apply a similarity transform (2x3) to rectangles [u, v, theta, w, h]."""
    rects = np.asarray(rects, dtype=float).reshape(-1, 5).copy()
    scale = float(np.hypot(m[0, 0], m[1, 0]))
    rot = float(np.arctan2(m[1, 0], m[0, 0]))
    rects[:, :2] = rects[:, :2] @ m[:, :2].T + m[:, 2]
    rects[:, 2] = wrap_jaw_angle(rects[:, 2] + rot)
    rects[:, 3:5] *= scale
    return rects


class GraspDataset:
    """Base class for grasp datasets in their native file formats."""

    def __init__(self, output_size: int) -> None:
        if output_size <= 0:
            raise ValueError("output_size must be positive")
        self.output_size = int(output_size)

    # --- hooks -----------------------------------------------------------------------------
    def __len__(self) -> int:
        raise NotImplementedError

    def load_rgb(self, idx: int) -> np.ndarray:
        raise NotImplementedError

    def load_depth(self, idx: int) -> np.ndarray:
        raise NotImplementedError

    def load_grasps(self, idx: int) -> np.ndarray:
        raise NotImplementedError

    def crop_window(
        self, idx: int, grasps: np.ndarray, image_shape: tuple[int, int]
    ) -> tuple[tuple[float, float], float]:
        """(centre (u, v), side) of the raw square the network sees; default: whole image."""
        h, w = image_shape
        return ((w - 1) / 2.0, (h - 1) / 2.0), float(min(h, w))

    def intrinsics(self, idx: int) -> tuple[float, float] | None:
        """Raw (fx, fy) in pixels when known."""
        return None

    def object_ids(self) -> list[str] | None:
        """Object identity per image (for the object-wise split), None when unknown."""
        return None

    def heldout_objects(self) -> set[str] | None:
        return None

    def name(self, idx: int) -> str:
        return str(idx)

    # --- shared logic ----------------------------------------------------------------------
    def splits(self, seed: int = 0, val_fraction: float = 0.2) -> Splits:
        ids = self.object_ids()
        if ids is None:
            return _image_split(list(range(len(self))), np.random.default_rng(seed), val_fraction)
        return make_splits(ids, seed, val_fraction, self.heldout_objects())

    def sample(
        self,
        idx: int,
        modality: str,
        rng: np.random.Generator | None = None,
        augment: AugmentConfig | None = None,
    ) -> Sample:
        """Load image ``idx`` at network size; augmented only when ``augment`` and ``rng``."""
        input_channels(modality)
        if not 0 <= idx < len(self):
            raise IndexError(f"index {idx} out of range for {len(self)} images")
        rgb = self.load_rgb(idx) if modality in ("rgb", "rgbd") else None
        depth = self.load_depth(idx) if modality in ("d", "rgbd") else None
        if depth is not None:
            depth, _ = inpaint_depth(depth)  # before warping, so holes do not spread
        ref = depth if depth is not None else rgb
        grasps = self.load_grasps(idx)
        centre, crop = self.crop_window(idx, grasps, ref.shape[:2])
        turns, zoom = 0, 1.0
        if augment is not None and rng is not None:
            turns = int(rng.integers(0, 4)) if augment.rotate else 0
            zoom = float(rng.uniform(*augment.zoom_range))
        m = _affine(centre, crop, self.output_size, turns, zoom)
        if rgb is not None:
            rgb = warp_image(rgb, m, self.output_size)
        if depth is not None:
            depth = warp_image(depth, m, self.output_size)
        fx = fy = None
        k = self.intrinsics(idx)
        if k is not None:
            s = float(np.hypot(m[0, 0], m[1, 0]))
            fx, fy = (k[0] * s, k[1] * s) if turns % 2 == 0 else (k[1] * s, k[0] * s)
        return Sample(idx, rgb, depth, transform_grasps(grasps, m), fx, fy)


class GraspView(Dataset):
    """A torch Dataset over some indices of a :class:`GraspDataset` for one modality.

    Items are (input (C, S, S), (quality, cos, sin, width) each (1, S, S)). Augmentation draws
    from ``np.random.default_rng((seed, epoch, index))``, so runs are repeatable whatever the
    number of loader workers; call :meth:`set_epoch` each epoch.
    """

    def __init__(
        self,
        dataset: GraspDataset,
        indices: list[int],
        modality: str,
        width_scale_px: float,
        augment: AugmentConfig | None = None,
        seed: int = 0,
    ) -> None:
        input_channels(modality)
        self.dataset = dataset
        self.indices = list(indices)
        self.modality = modality
        self.width_scale_px = float(width_scale_px)
        self.augment = augment
        self.seed = int(seed)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int):
        idx = self.indices[i]
        rng = np.random.default_rng((self.seed, self.epoch, idx)) if self.augment else None
        s = self.dataset.sample(idx, self.modality, rng, self.augment)
        x = network_input(s.rgb, s.depth, self.modality)
        maps = draw_grasp_maps(s.grasps, x.shape[1:], self.width_scale_px)
        return torch.from_numpy(x), tuple(torch.from_numpy(m[None]) for m in maps)


def read_depth_tiff(path: Path) -> np.ndarray:
    """A depth TIFF as float32 metres; clear error when missing or not 2-D.

    Float TIFFs hold metres; uint16 TIFFs (a depth camera's 16UC1, the synthetic sets'
    ``_stereo_depth.tiff``) hold millimetres with 0 = no depth, returned as NaN.
    """
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FileNotFoundError(f"cannot read depth image {path}")
    if img.ndim != 2:
        raise ValueError(f"{path}: depth must be single-channel, got shape {img.shape}")
    if img.dtype == np.uint16:
        return np.where(img == 0, np.nan, img.astype(np.float32) / 1000.0).astype(np.float32)
    return img.astype(np.float32)


def read_rgb_png(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(f"cannot read colour image {path}")
    return np.ascontiguousarray(img[:, :, ::-1])
