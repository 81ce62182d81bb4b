"""The detector the GDC calls: letterbox -> network -> confidence filter -> class-aware NMS.

`Detector.from_files(model, names)` loads either

- an ONNX model with YOLOv5's export layout — input ``[1, 3, H, W]`` RGB in [0, 1], first output
  ``[1, N, 5 + C]`` = ``cx, cy, w, h`` (input pixels), objectness, C class scores (after the
  sigmoid) — run with ONNX Runtime; this covers this project's export and an Ultralytics
  YOLOv5 ``export.py --include onnx`` model, or
- a checkpoint of :mod:`des_lgcnn_grasp.yolo.model` (``.pt``), run with torch. An ``.onnx`` whose
  ONNX Runtime is missing falls back to the ``.pt`` of the same stem, if there is one.

Class names come from a text file (one name per line, line i = class i) or, for an ONNX model
without one, from the ``names`` metadata that Ultralytics writes. Boxes are returned in the
pixels of the image that was passed in.
"""

from __future__ import annotations

import ast
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

PAD_VALUE = 114  # YOLOv5's letterbox grey
MAX_WH = 7680.0  # class offset for batched NMS (larger than any box coordinate)


@dataclass(frozen=True)
class Detection:
    """One box in original-image pixels (x1, y1, x2, y2; pixel edges)."""

    box_xyxy: tuple[float, float, float, float]
    score: float  # objectness * class score
    class_id: int
    class_name: str


@dataclass(frozen=True)
class DetectorConfig:
    """Thresholds and runtime settings (YOLOv5 detect.py defaults for the thresholds)."""

    conf_threshold: float = 0.25
    iou_threshold: float = 0.45
    max_detections: int = 100
    max_candidates: int = 3000  # top-scoring boxes that enter NMS
    # Intra-op threads. On a loaded 2-core host 1 thread measured faster (ORT 9 vs 20 ms,
    # torch 19 vs ~400 ms with 2 busy-waiting OpenMP threads); see docs/detector.md.
    num_threads: int = 1
    input_size: int | None = None  # only for models with a dynamic input shape

    def __post_init__(self) -> None:
        if not 0.0 <= self.conf_threshold <= 1.0 or not 0.0 < self.iou_threshold <= 1.0:
            raise ValueError("conf_threshold must be in [0, 1] and iou_threshold in (0, 1]")
        if self.max_detections < 1 or self.max_candidates < 1 or self.num_threads < 1:
            raise ValueError("max_detections, max_candidates and num_threads must be >= 1")


# --- geometry ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Letterbox:
    """How an image was fitted into the network input: scale, then integer padding."""

    scale: float
    pad_x: int
    pad_y: int

    def to_original(self, boxes_xyxy: np.ndarray, width: int, height: int) -> np.ndarray:
        """Input-pixel boxes -> original-image pixels, clipped to the image."""
        b = (np.asarray(boxes_xyxy, dtype=np.float64) - [self.pad_x, self.pad_y] * 2) / self.scale
        b[:, [0, 2]] = b[:, [0, 2]].clip(0, width)
        b[:, [1, 3]] = b[:, [1, 3]].clip(0, height)
        return b

    def to_input(self, boxes_xyxy: np.ndarray) -> np.ndarray:
        return np.asarray(boxes_xyxy, dtype=np.float64) * self.scale + [self.pad_x, self.pad_y] * 2


def letterbox(
    image: np.ndarray, shape: int | tuple[int, int], pad_value: int = PAD_VALUE
) -> tuple[np.ndarray, Letterbox]:
    """Resize keeping the aspect ratio and pad (centred) to ``shape`` = (H, W) or S."""
    out_h, out_w = (shape, shape) if isinstance(shape, int) else shape
    h, w = image.shape[:2]
    scale = min(out_h / h, out_w / w)
    new_w, new_h = round(w * scale), round(h * scale)
    pad_x, pad_y = (out_w - new_w) // 2, (out_h - new_h) // 2
    resized = image if (new_w, new_h) == (w, h) else cv2.resize(image, (new_w, new_h))
    out = np.full((out_h, out_w, image.shape[2]), pad_value, dtype=image.dtype)
    out[pad_y : pad_y + new_h, pad_x : pad_x + new_w] = resized
    return out, Letterbox(scale, pad_x, pad_y)


def xywh_to_xyxy(b: np.ndarray) -> np.ndarray:
    half = b[..., 2:4] / 2
    return np.concatenate((b[..., 0:2] - half, b[..., 0:2] + half), axis=-1)


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of (N, 4) and (M, 4) xyxy boxes -> (N, M)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(rb - lt, 0, None), axis=2)
    area_a = np.prod(np.clip(a[:, 2:] - a[:, :2], 0, None), axis=1)
    area_b = np.prod(np.clip(b[:, 2:] - b[:, :2], 0, None), axis=1)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def nms(
    boxes: np.ndarray, scores: np.ndarray, iou_threshold: float, max_keep: int | None = None
) -> np.ndarray:
    """Greedy non-maximum suppression; indices of the kept boxes, highest score first.

    A box is dropped when its IoU with an already kept, higher-scoring box exceeds the
    threshold; stops after ``max_keep`` boxes.
    """
    order = np.argsort(-np.asarray(scores), kind="stable")
    keep = []
    while order.size and (max_keep is None or len(keep) < max_keep):
        best = order[0]
        keep.append(best)
        if order.size == 1:
            break
        iou = box_iou(boxes[best : best + 1], boxes[order[1:]])[0]
        order = order[1:][iou <= iou_threshold]
    return np.asarray(keep, dtype=np.int64)


def postprocess(
    prediction: np.ndarray,
    conf_threshold: float,
    iou_threshold: float,
    max_detections: int = 100,
    max_candidates: int = 3000,
    multi_label: bool = False,
) -> np.ndarray:
    """(N, 5 + C) YOLOv5 output -> (K, 6) rows x1, y1, x2, y2, score, class (input pixels).

    score = objectness * class score; NMS runs per class (boxes offset by class * MAX_WH).
    ``multi_label`` keeps every class above the threshold (for mAP), else the best class only.
    """
    pred = np.asarray(prediction, dtype=np.float32)
    if pred.ndim != 2 or pred.shape[1] < 6:
        raise ValueError(f"prediction must be (N, 5 + C) with C >= 1, got {pred.shape}")
    pred = pred[pred[:, 4] > conf_threshold]
    scores = pred[:, 5:] * pred[:, 4:5]
    boxes = xywh_to_xyxy(pred[:, :4])
    if multi_label:
        i, j = np.nonzero(scores > conf_threshold)
        det = np.concatenate((boxes[i], scores[i, j, None], j[:, None].astype(np.float32)), 1)
    else:
        j = scores.argmax(1) if len(scores) else np.zeros(0, dtype=np.int64)
        conf = scores[np.arange(len(scores)), j]
        det = np.concatenate((boxes, conf[:, None], j[:, None].astype(np.float32)), 1)
        det = det[conf > conf_threshold]
    if len(det) > max_candidates:
        det = det[np.argsort(-det[:, 4], kind="stable")[:max_candidates]]
    keep = nms(det[:, :4] + det[:, 5:6] * MAX_WH, det[:, 4], iou_threshold, max_detections)
    return det[keep]


# --- back ends -----------------------------------------------------------------------------
class _OnnxBackend:
    """ONNX Runtime session; validates YOLOv5's ``[1, N, 5 + C]`` output layout."""

    def __init__(self, path: Path, num_threads: int, input_size: int | None):
        from des_lgcnn_grasp.runtime.onnx_session import ort_session

        self.session = ort_session(str(path), num_threads)
        self.name = "onnxruntime"
        inp = self.session.get_inputs()[0]
        out = self.session.get_outputs()[0]
        self.input_name = inp.name
        self.input_dtype = np.float16 if inp.type == "tensor(float16)" else np.float32
        if len(inp.shape) != 4 or inp.shape[1] not in (3, "3"):
            raise ValueError(f"{path}: input must be [1, 3, H, W], got {inp.shape}")
        h, w = inp.shape[2], inp.shape[3]
        if isinstance(h, int) and isinstance(w, int):
            self.input_shape = (h, w)
        elif input_size is not None:
            self.input_shape = (input_size, input_size)
        else:
            raise ValueError(f"{path}: dynamic input shape {inp.shape}; set input_size")
        if len(out.shape) != 3 or (isinstance(out.shape[0], int) and out.shape[0] != 1):
            raise ValueError(
                f"{path}: output '{out.name}' has shape {out.shape}; expected YOLOv5's "
                "[1, N, 5 + classes] layout (export without NMS / end-to-end heads)"
            )
        last = out.shape[2]
        self.num_classes = last - 5 if isinstance(last, int) else None
        if self.num_classes is not None and self.num_classes < 1:
            raise ValueError(f"{path}: output has {last} columns, needs 5 + classes (>= 6)")
        meta = self.session.get_modelmeta().custom_metadata_map
        self.metadata_names = _names_from_metadata(meta.get("names"))

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        out = self.session.run(None, {self.input_name: batch.astype(self.input_dtype)})[0]
        return np.asarray(out, dtype=np.float32)


class _TorchBackend:
    def __init__(self, model, num_threads: int | None):
        import torch

        if num_threads is not None:
            torch.set_num_threads(num_threads)  # process-wide: torch has no per-model setting
        self.torch = torch
        self.model = model.eval()
        self.name = "torch"
        size = model.config.input_size
        self.input_shape = (size, size)
        self.num_classes = model.config.num_classes
        self.metadata_names = list(model.config.names) or None

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        with self.torch.inference_mode():
            return self.model(self.torch.from_numpy(batch)).numpy()


def _names_from_metadata(text: str | None) -> list[str] | None:
    """Ultralytics stores ``{0: 'person', 1: ...}`` (or a list) as the 'names' metadata."""
    if not text:
        return None
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return None
    if isinstance(value, dict):
        return [str(value[k]) for k in sorted(value)]
    if isinstance(value, list | tuple):
        return [str(v) for v in value]
    return None


def read_names(path: str | Path) -> list[str]:
    """Class names, one per line (blank lines and surrounding spaces ignored)."""
    names = [line.strip() for line in Path(path).read_text().splitlines() if line.strip()]
    if not names:
        raise ValueError(f"{path}: no class names")
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: duplicate class names")
    return names


# --- the detector --------------------------------------------------------------------------
class Detector:
    """YOLOv5-layout detector on RGB uint8 images of any size."""

    def __init__(self, backend, names: Sequence[str], config: DetectorConfig | None = None):
        self.config = config or DetectorConfig()
        self._backend = backend
        self.names = list(names)
        if backend.num_classes is not None and backend.num_classes != len(self.names):
            raise ValueError(
                f"the model predicts {backend.num_classes} classes but {len(self.names)} class "
                f"names were given ({', '.join(self.names[:5])}{'...' if len(names) > 5 else ''})"
            )
        self.input_shape: tuple[int, int] = backend.input_shape

    @property
    def backend(self) -> str:
        return self._backend.name

    @classmethod
    def from_files(
        cls,
        model_path: str | Path,
        names_path: str | Path | None = None,
        config: DetectorConfig | None = None,
        backend: str = "auto",
    ) -> Detector:
        """Load ``.onnx`` (ONNX Runtime) or ``.pt`` (torch); backend 'auto', 'onnx' or 'torch'."""
        config = config or DetectorConfig()
        path = Path(model_path)
        if not path.is_file():
            raise FileNotFoundError(f"detector model not found: {path}")
        if backend not in ("auto", "onnx", "torch"):
            raise ValueError("backend must be 'auto', 'onnx' or 'torch'")
        impl = None
        if path.suffix == ".onnx" and backend != "torch":
            try:
                impl = _OnnxBackend(path, config.num_threads, config.input_size)
            except ImportError:
                if backend == "onnx" or not path.with_suffix(".pt").is_file():
                    raise ImportError(
                        f"onnxruntime is not installed and there is no {path.with_suffix('.pt')}"
                    ) from None
                path = path.with_suffix(".pt")
        elif path.suffix == ".onnx":
            path = path.with_suffix(".pt")
        if impl is None:
            if path.suffix != ".pt":
                raise ValueError(f"{path}: expected an .onnx or .pt detector model")
            from des_lgcnn_grasp.yolo.model import load_checkpoint

            impl = _TorchBackend(load_checkpoint(path)[0], config.num_threads)
        if names_path is not None:
            names = read_names(names_path)
        elif impl.metadata_names:
            names = impl.metadata_names
        else:
            raise ValueError(f"{model_path}: no class-name file given and none in the model")
        return cls(impl, names, config)

    @classmethod
    def from_model(cls, model, config: DetectorConfig | None = None, num_threads=None):
        """Wrap an in-memory :class:`YoloV5` (training-time validation)."""
        names = list(model.config.names) or [str(i) for i in range(model.config.num_classes)]
        return cls(_TorchBackend(model, num_threads), names, config)

    def preprocess(self, rgb: np.ndarray) -> tuple[np.ndarray, Letterbox]:
        """Check the image, letterbox it, HWC uint8 -> 1x3xHxW float32 in [0, 1]."""
        if not isinstance(rgb, np.ndarray) or rgb.dtype != np.uint8:
            raise TypeError(f"rgb must be a uint8 numpy array, got {getattr(rgb, 'dtype', rgb)}")
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] < 2 or rgb.shape[1] < 2:
            raise ValueError(f"rgb must be (H, W, 3), got shape {rgb.shape}")
        boxed, lb = letterbox(rgb, self.input_shape)
        batch = np.ascontiguousarray(boxed.transpose(2, 0, 1)[None], dtype=np.float32) / 255.0
        return batch, lb

    def detect_array(
        self,
        rgb: np.ndarray,
        conf_threshold: float | None = None,
        multi_label: bool = False,
    ) -> np.ndarray:
        """(K, 6) rows x1, y1, x2, y2, score, class in original pixels, best first."""
        batch, lb = self.preprocess(rgb)
        raw = self._backend(batch)
        if raw.ndim != 3 or raw.shape[0] != 1 or raw.shape[2] != 5 + len(self.names):
            raise ValueError(
                f"model output {raw.shape} is not [1, N, 5 + {len(self.names)}] "
                "(YOLOv5 layout with the names file's class count)"
            )
        c = self.config
        det = postprocess(
            raw[0],
            c.conf_threshold if conf_threshold is None else conf_threshold,
            c.iou_threshold,
            c.max_detections,
            c.max_candidates,
            multi_label,
        )
        det[:, :4] = lb.to_original(det[:, :4], rgb.shape[1], rgb.shape[0])
        return det

    def detect(self, rgb: np.ndarray) -> list[Detection]:
        """Detections above the confidence threshold after NMS, highest score first."""
        return [
            Detection(
                (float(x1), float(y1), float(x2), float(y2)), float(s), int(k), self.names[int(k)]
            )
            for x1, y1, x2, y2, s, k in self.detect_array(rgb)
        ]

    def best(self, rgb: np.ndarray, class_name: str) -> Detection | None:
        """The highest-scoring detection of ``class_name`` (what the GDC crops), or None."""
        if class_name not in self.names:
            raise KeyError(f"unknown class '{class_name}' (known: {', '.join(self.names)})")
        return next((d for d in self.detect(rgb) if d.class_name == class_name), None)
