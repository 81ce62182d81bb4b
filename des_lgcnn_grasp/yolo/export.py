"""Export a checkpoint to ONNX in YOLOv5's layout and check it against torch.

The graph has one input ``images`` [1, 3, S, S] (RGB, 0-1) and one output ``output0``
[1, N, 5 + C], the names Ultralytics uses, plus ``names``/``stride`` metadata in the same
format, so tools written for an Ultralytics export read ours too.
"""

from __future__ import annotations

import io
import json
import warnings
from pathlib import Path

import numpy as np
import torch

from des_lgcnn_grasp.yolo.model import YoloV5, load_checkpoint

OPSET = 17
TOLERANCE = 1e-4  # max |onnx - torch| / max(1, |torch|)


def export_model(
    model: YoloV5, path: str | Path, opset: int = OPSET, training: dict | None = None
) -> Path:
    """Trace ``model`` (eval mode, decoded output) into an ONNX file with metadata.

    ``training`` (e.g. the checkpoint's training config and seed) is stored as JSON under the
    ``training`` metadata key, so the weights say how they were made.
    """
    import onnx

    model = model.eval()
    size = model.config.input_size
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # legacy-exporter deprecation / tracer notes
        torch.onnx.export(
            model,
            (torch.zeros(1, 3, size, size),),
            buffer,
            dynamo=False,
            opset_version=opset,
            input_names=["images"],
            output_names=["output0"],
            do_constant_folding=True,
        )
    proto = onnx.load_from_string(buffer.getvalue())
    onnx.checker.check_model(proto)
    names = {i: n for i, n in enumerate(model.config.names)}
    meta = {"stride": "32", "names": repr(names), "producer": "des_lgcnn_grasp.yolo"}
    if training:
        meta["training"] = json.dumps(training, sort_keys=True)
    for key, value in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(proto, str(out))
    return out


def compare_with_torch(
    model: YoloV5, onnx_path: str | Path, images: np.ndarray | None = None, seed: int = 0
) -> float:
    """Largest relative difference between ONNX Runtime and torch outputs on ``images``.

    images: (B, 3, S, S) float32 in [0, 1]; random images of ``seed`` when None.
    """
    import onnxruntime as ort

    size = model.config.input_size
    if images is None:
        images = np.random.default_rng(seed).random((2, 3, size, size), dtype=np.float32)
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    worst = 0.0
    model = model.eval()
    for image in images:
        batch = image[None].astype(np.float32)
        with torch.inference_mode():
            ref = model(torch.from_numpy(batch)).numpy()
        got = session.run(None, {"images": batch})[0]
        if got.shape != ref.shape:
            raise AssertionError(f"ONNX output {got.shape} != torch {ref.shape}")
        worst = max(worst, float(np.max(np.abs(got - ref) / np.maximum(1.0, np.abs(ref)))))
    return worst


def export_checkpoint(checkpoint: str | Path, onnx_path: str | Path) -> dict:
    """Export and verify; raises if ONNX Runtime and torch differ by more than TOLERANCE."""
    model, extra = load_checkpoint(checkpoint)
    export_model(model, onnx_path, training=extra)
    diff = compare_with_torch(model, onnx_path)
    if diff > TOLERANCE:
        raise RuntimeError(f"ONNX output differs from torch by {diff:.2e} (> {TOLERANCE:.0e})")
    return {
        "onnx": str(onnx_path),
        "max_relative_difference": diff,
        "output_shape": [1, model.config.num_predictions, model.config.outputs_per_anchor],
        "names": list(model.config.names),
        "train": extra,
    }
