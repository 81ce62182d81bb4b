"""Inference API for the GDC node: a crop in, maps and grasps out.

:class:`GraspPredictor` loads a checkpoint (``weights_only=True``), runs it with ONNX Runtime
(the ``.onnx`` next to the checkpoint when its embedded config matches, else an in-memory
export) or with torch as fallback, and decodes the maps with :mod:`.postprocess`.
:func:`crop_for_network` cuts the square around a detection that the network expects (the
object spanning ~55 % of it, as in the synthetic training images), resizes it to the input size,
and returns the crop's intrinsics and the transform back to the full image.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..encoding import network_input
from ..grasp import Grasp
from .gripper import GripperSpec
from .model_config import MAP_NAMES, METADATA_KEY, ModelConfig
from .postprocess import (
    GraspMaps,
    PostprocessConfig,
    best_grasp,
    depth_at,
    measurable,
    metres_to_pixels,
    pixels_to_metres,
    process_maps,
    top_k_grasps,
)


@dataclass(frozen=True)
class PredictedGrasp:
    """A grasp in network-input pixels plus, when depth and intrinsics are known, metric sizes.

    ``grasp.h`` is the gripper's jaw size in pixels when metric data exist, else
    ``jaw_ratio * w``."""

    grasp: Grasp
    depth_m: float | None
    width_m: float | None


@dataclass(frozen=True)
class Prediction:
    maps: GraspMaps
    grasps: list[PredictedGrasp]  # best first; grasps[0] is the eq. 8 grasp


class GraspPredictor:
    """A trained grasp network ready for single crops of its input size."""

    def __init__(
        self,
        weights: str | Path,
        backend: str = "auto",
        threads: int = 2,
        post: PostprocessConfig | None = None,
        gripper: GripperSpec | None = None,
    ) -> None:
        if backend not in ("auto", "onnx", "torch"):
            raise ValueError("backend must be auto, onnx or torch")
        self.post = post or PostprocessConfig()
        self.gripper = gripper or GripperSpec()
        self.threads = int(threads)
        self._session = None
        self.model = None
        weights = Path(weights)
        if weights.suffix == ".onnx":  # an export alone: ONNX Runtime, no torch
            if backend == "torch":
                raise ValueError(f"{weights} is an ONNX model: backend must be auto or onnx")
            from .onnx_session import ort_session

            if not weights.is_file():
                raise FileNotFoundError(f"no ONNX model at {weights}")
            self._session = ort_session(weights.read_bytes(), self.threads)
            meta = self._session.get_modelmeta().custom_metadata_map
            if METADATA_KEY not in meta:
                raise ValueError(f"{weights} has no '{METADATA_KEY}' metadata (not an export)")
            self.config = ModelConfig.from_dict(json.loads(meta[METADATA_KEY]))
            self.backend = "onnx"
            return
        from ..networks import load_checkpoint

        self.model, _ = load_checkpoint(weights)
        self.config = self.model.config
        self.backend = "torch"
        if backend in ("auto", "onnx"):
            try:
                self._session = self._onnx_session(Path(weights))
                self.backend = "onnx"
            except Exception as exc:  # noqa: BLE001 - any ORT/export failure means fall back
                if backend == "onnx":
                    raise RuntimeError(f"ONNX Runtime backend unavailable: {exc}") from exc
        if self.backend == "torch":
            import torch

            torch.set_num_threads(self.threads)

    def _onnx_session(self, weights: Path):
        from ..export import config_from_onnx, onnx_bytes
        from .onnx_session import ort_session

        path = weights.with_suffix(".onnx")
        data = path.read_bytes() if path.is_file() else None
        if data is None or config_from_onnx(data) != self.config:
            data = onnx_bytes(self.model)
        return ort_session(data, self.threads)

    @property
    def input_size(self) -> int:
        return self.config.input_size

    @property
    def modality(self) -> str:
        return self.config.modality

    def batch_maps(self, x: np.ndarray) -> list[np.ndarray]:
        """The four (N, 1, S, S) network outputs for a batch of network inputs (N, C, S, S)."""
        if self._session is not None:
            return self._session.run(list(MAP_NAMES), {"input": np.ascontiguousarray(x)})
        import torch

        with torch.inference_mode():
            return [t.numpy() for t in self.model(torch.from_numpy(x))]

    def raw_maps(self, rgb: np.ndarray | None, depth: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """The four (S, S) network outputs for one crop."""
        s = self.input_size
        for name, img in (("rgb", rgb), ("depth", depth)):
            if img is not None and tuple(np.shape(img)[:2]) != (s, s):
                raise ValueError(
                    f"{name} must be {s}x{s} (the network input size), got {np.shape(img)}"
                )
        x = network_input(rgb, depth, self.modality)[None]
        if self._session is not None:
            outs = self._session.run(list(MAP_NAMES), {"input": x})
        else:
            import torch

            with torch.inference_mode():
                outs = [t.numpy() for t in self.model(torch.from_numpy(x))]
        return tuple(o[0, 0] for o in outs)

    def predict(
        self,
        rgb: np.ndarray | None = None,
        depth: np.ndarray | None = None,
        fx: float | None = None,
        fy: float | None = None,
        k: int = 1,
    ) -> Prediction:
        """Maps and up to ``k`` grasps (best first) for a crop of the input size.

        ``rgb`` uint8 (S, S, 3), ``depth`` float32 metres (S, S), NaN/0 where missing; quality is
        zeroed where depth is missing. ``fx``/``fy`` are the crop's focal lengths in pixels;
        with depth they give metric widths and the jaw size in pixels.
        """
        return self.decode(self.raw_maps(rgb, depth), depth, fx, fy, k)

    def decode(
        self,
        raw: tuple[np.ndarray, ...],
        depth: np.ndarray | None = None,
        fx: float | None = None,
        fy: float | None = None,
        k: int = 1,
        weight: np.ndarray | None = None,
    ) -> Prediction:
        """Eq. 8-10 on the network outputs of :meth:`raw_maps` (see :meth:`predict`).

        ``weight`` (S, S), optional, multiplies the filtered quality map before the best pixel
        is taken (a task prior, e.g. preferring grasps near the object's centre)."""
        maps = process_maps(*raw, width_scale_px=self.config.width_scale_px, config=self.post)
        if weight is not None:
            if np.shape(weight) != maps.quality.shape:
                raise ValueError(f"weight must be {maps.quality.shape}, got {np.shape(weight)}")
            maps = GraspMaps(
                (maps.quality * np.asarray(weight)).astype(np.float32), maps.angle, maps.width_px
            )
        if depth is not None:
            valid = measurable(depth)
            if not valid.all():
                maps = GraspMaps(
                    np.where(valid, maps.quality, 0.0).astype(np.float32), maps.angle, maps.width_px
                )
        best = best_grasp(maps, self.post)
        grasps = [best] + [
            g for g in top_k_grasps(maps, k, self.post) if (g.u, g.v) != (best.u, best.v)
        ]
        return Prediction(maps, [self._metric(g, depth, fx, fy) for g in grasps[:k]])

    def _metric(self, g: Grasp, depth, fx, fy) -> PredictedGrasp:
        if depth is None or not fx or not fy:
            return PredictedGrasp(g, None, None)
        z = depth_at(depth, g.u, g.v)
        if not np.isfinite(z):
            return PredictedGrasp(g, None, None)
        h = metres_to_pixels(self.gripper.jaw_size_m, g.theta + np.pi / 2, z, fx, fy)
        return PredictedGrasp(
            Grasp(g.u, g.v, g.theta, g.w, h, g.quality),
            z,
            pixels_to_metres(g.w, g.theta, z, fx, fy),
        )


@dataclass(frozen=True)
class Crop:
    """A network-size crop of a full image and the way back."""

    rgb: np.ndarray | None
    depth: np.ndarray | None
    fx: float
    fy: float
    affine: np.ndarray  # 2x3, full-image pixel -> crop pixel

    def to_image(self, g: Grasp) -> Grasp:
        """The grasp in full-image pixels (a similarity transform: angle unchanged)."""
        inv = cv2.invertAffineTransform(self.affine)
        u, v = inv @ np.array([g.u, g.v, 1.0])
        s = 1.0 / float(self.affine[0, 0])
        return Grasp(float(u), float(v), g.theta, g.w * s, g.h * s, g.quality)


def crop_for_network(
    rgb: np.ndarray | None,
    depth: np.ndarray | None,
    bbox: tuple[float, float, float, float],
    fx: float,
    fy: float,
    size: int,
    fill: float = 0.55,
) -> Crop:
    """Square crop around ``bbox`` (u0, v0, u1, v1) whose side is max(bbox side) / ``fill``,
    resized to ``size``. Depth is resized with nearest neighbour so missing values stay
    missing; pixels outside the image are missing depth / black RGB."""
    u0, v0, u1, v1 = (float(b) for b in bbox)
    if not (u1 > u0 and v1 > v0):
        raise ValueError(f"empty bounding box {bbox}")
    if not 0 < fill <= 1:
        raise ValueError("fill must be in (0, 1]")
    side = max(u1 - u0, v1 - v0) / fill
    s = size / side
    cu, cv_ = (u0 + u1) / 2, (v0 + v1) / 2
    o = (size - 1) / 2
    m = np.array([[s, 0.0, o - s * cu], [0.0, s, o - s * cv_]])
    out_rgb = out_depth = None
    if rgb is not None:
        out_rgb = cv2.warpAffine(
            np.ascontiguousarray(rgb),
            m,
            (size, size),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
        )
    if depth is not None:
        d = np.asarray(depth, dtype=np.float32)
        out_depth = cv2.warpAffine(
            d,
            m,
            (size, size),
            flags=cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=float("nan"),
        )
    return Crop(out_rgb, out_depth, fx * s, fy * s, m)
