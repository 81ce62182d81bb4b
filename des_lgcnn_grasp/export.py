"""ONNX export of the grasp networks, checked against torch.

The graph takes ``input`` (N, C, S, S) float32 (dynamic N) and returns ``quality``,
``cos2theta``, ``sin2theta``, ``width``. The model config is stored as JSON in the ONNX
metadata (key ``des_lgcnn_config``), so an ONNX file alone is enough to run and decode it.
"""

from __future__ import annotations

import io
import json
import warnings
from pathlib import Path

import numpy as np
import onnx
import torch

from .networks import GraspNet
from .runtime.model_config import MAP_NAMES, METADATA_KEY, ModelConfig
from .runtime.onnx_session import ort_session

OPSET = 17
TOLERANCE = 1e-4


def onnx_bytes(model: GraspNet, opset: int = OPSET) -> bytes:
    """Serialised ONNX model of ``model`` (evaluation mode, float32)."""
    cfg = model.config
    model = model.eval().to(memory_format=torch.contiguous_format)
    x = torch.zeros(1, cfg.in_channels, cfg.input_size, cfg.input_size)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        # The TorchScript exporter is deprecated in favour of the dynamo one, which needs
        # onnxscript (not a dependency here); its output is equivalent for these graphs.
        warnings.simplefilter("ignore")
        torch.onnx.export(
            model,
            (x,),
            buf,
            dynamo=False,
            opset_version=opset,
            input_names=["input"],
            output_names=list(MAP_NAMES),
            dynamic_axes={"input": {0: "batch"}, **{n: {0: "batch"} for n in MAP_NAMES}},
        )
    proto = onnx.load_from_string(buf.getvalue())
    entry = proto.metadata_props.add()
    entry.key = METADATA_KEY
    entry.value = json.dumps(cfg.to_dict())
    onnx.checker.check_model(proto)
    return proto.SerializeToString()


def config_from_onnx(data: bytes) -> ModelConfig:
    proto = onnx.load_from_string(data)
    for entry in proto.metadata_props:
        if entry.key == METADATA_KEY:
            return ModelConfig.from_dict(json.loads(entry.value))
    raise ValueError(f"ONNX model has no '{METADATA_KEY}' metadata")


@torch.no_grad()
def max_abs_difference(model: GraspNet, data: bytes, seed: int = 0, batch: int = 2) -> float:
    """Largest |torch - ONNX Runtime| over all four maps on a random input."""
    cfg = model.config
    x = torch.from_numpy(
        np.random.default_rng(seed)
        .standard_normal((batch, cfg.in_channels, cfg.input_size, cfg.input_size))
        .astype(np.float32)
    )
    ref = [t.numpy() for t in model.eval()(x)]
    got = ort_session(data, threads=1).run(list(MAP_NAMES), {"input": x.numpy()})
    return float(max(np.abs(a - b).max() for a, b in zip(ref, got, strict=True)))


def export_onnx(model: GraspNet, path: str | Path, tolerance: float = TOLERANCE) -> dict:
    """Write ``path`` and verify it against torch; raises when outputs differ by > tolerance."""
    data = onnx_bytes(model)
    diff = max_abs_difference(model, data)
    if not diff <= tolerance:
        raise RuntimeError(f"ONNX outputs differ from torch by {diff:.3g} > {tolerance:g}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return {
        "onnx": str(path),
        "max_abs_diff": diff,
        "tolerance": tolerance,
        "config": model.config.to_dict(),
    }
