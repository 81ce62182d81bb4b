"""Size and speed of every network and modality, in torch and in ONNX Runtime (one process).

Parameters are counted from the model; FLOPs are 2 x the multiply-accumulates of every
convolution, transposed convolution and linear layer, counted from the actual layer shapes with
forward hooks (batch norm, activations, pooling and upsampling are not counted). Latency is for
one image at the network's input size, ``threads`` intra-op threads, after ``warmup`` runs: the
median and 90th percentile of ``runs`` runs, taken round-robin over all models in ``rounds``
rounds, so load changes on a shared machine hit every model alike. Every ONNX export is checked
against torch (max |difference| <= 1e-4); a mismatch fails the benchmark.
"""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from .export import TOLERANCE, max_abs_difference, onnx_bytes, ort_session
from .networks import (
    MAP_NAMES,
    MODALITY_CHANNELS,
    REGISTRY,
    GraspNet,
    ModelConfig,
    build_model,
    count_parameters,
)


@dataclass(frozen=True)
class BenchConfig:
    networks: tuple[str, ...] = tuple(REGISTRY)
    modalities: tuple[str, ...] = tuple(MODALITY_CHANNELS)
    input_size: int = 128
    threads: int = 2
    warmup: int = 10
    runs: int = 60
    rounds: int = 5
    seed: int = 0


def count_flops(model: nn.Module, x: torch.Tensor) -> int:
    """2 x MACs of Conv2d / ConvTranspose2d / Linear layers for input ``x``."""
    macs = 0

    def hook(mod, inp, out):
        nonlocal macs
        if isinstance(mod, nn.Conv2d):
            k = mod.kernel_size[0] * mod.kernel_size[1] * (mod.in_channels // mod.groups)
            macs += out.numel() * k
        elif isinstance(mod, nn.ConvTranspose2d):
            k = mod.kernel_size[0] * mod.kernel_size[1] * (mod.out_channels // mod.groups)
            macs += inp[0].numel() * k
        elif isinstance(mod, nn.Linear):
            macs += out.numel() * mod.in_features

    handles = [
        m.register_forward_hook(hook)
        for m in model.modules()
        if isinstance(m, nn.Conv2d | nn.ConvTranspose2d | nn.Linear)
    ]
    try:
        with torch.no_grad():
            model.eval()(x)
    finally:
        for h in handles:
            h.remove()
    return 2 * macs


def _cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _percentiles(ts: list[float]) -> tuple[float, float]:
    a = np.asarray(ts) * 1e3
    return float(np.median(a)), float(np.percentile(a, 90))


def benchmark(
    cfg: BenchConfig, weights: dict[tuple[str, str], GraspNet] | None = None, progress: bool = True
) -> dict:
    """Run the benchmark; ``weights`` optionally supplies trained models by (name, modality)."""
    from tqdm import tqdm

    if cfg.runs < 1 or cfg.rounds < 1:
        raise ValueError("runs and rounds must be >= 1")
    torch.set_num_threads(cfg.threads)
    rng = np.random.default_rng(cfg.seed)
    entries = []
    for name in cfg.networks:
        for modality in cfg.modalities:
            model = (weights or {}).get((name, modality))
            if model is None:
                model = build_model(
                    ModelConfig(name, modality, cfg.input_size, float(cfg.input_size))
                )
            model.eval()
            c = model.config
            x = rng.standard_normal((1, c.in_channels, c.input_size, c.input_size)).astype(
                np.float32
            )
            data = onnx_bytes(model)
            entries.append(
                {
                    "model": model,
                    "x": x,
                    "session": ort_session(data, cfg.threads),
                    "diff": max_abs_difference(model, data, cfg.seed),
                    "torch": [],
                    "onnx": [],
                    "row": {
                        "name": name,
                        "modality": modality,
                        "input_size": c.input_size,
                        "params": count_parameters(model),
                        "gflops": count_flops(model, torch.from_numpy(x)) / 1e9,
                        "onnx_bytes": len(data),
                    },
                }
            )
    per_round = max(1, int(np.ceil(cfg.runs / cfg.rounds)))
    bar = tqdm(
        total=len(entries) * cfg.rounds, desc="bench", unit="model-round", disable=not progress
    )
    with torch.inference_mode():
        for e in entries:  # warm-up (also triggers lazy initialisation)
            xt = torch.from_numpy(e["x"])
            for _ in range(cfg.warmup):
                e["model"](xt)
                e["session"].run(list(MAP_NAMES), {"input": e["x"]})
        for _ in range(cfg.rounds):
            for e in entries:
                xt = torch.from_numpy(e["x"])
                for _ in range(per_round):
                    t = time.perf_counter()
                    e["model"](xt)
                    e["torch"].append(time.perf_counter() - t)
                for _ in range(per_round):
                    t = time.perf_counter()
                    e["session"].run(list(MAP_NAMES), {"input": e["x"]})
                    e["onnx"].append(time.perf_counter() - t)
                bar.update(1)
    bar.close()
    rows, bad = [], []
    for e in entries:
        row = dict(e["row"])
        row["torch_ms_median"], row["torch_ms_p90"] = _percentiles(e["torch"])
        row["onnx_ms_median"], row["onnx_ms_p90"] = _percentiles(e["onnx"])
        row["runs"] = len(e["onnx"])
        row["onnx_max_abs_diff"] = e["diff"]
        row["onnx_matches_torch"] = bool(e["diff"] <= TOLERANCE)
        if not row["onnx_matches_torch"]:
            bad.append(f"{row['name']}/{row['modality']}: {e['diff']:.3g}")
        rows.append(row)
    result = {
        "networks": rows,
        "threads": cfg.threads,
        "warmup": cfg.warmup,
        "rounds": cfg.rounds,
        "flops": "2 x MACs of conv / transposed conv / linear layers",
        "tolerance": TOLERANCE,
        "torch_version": torch.__version__,
        "onnxruntime_version": __import__("onnxruntime").__version__,
        "cpu": _cpu_name(),
        "cpu_count": __import__("os").cpu_count(),
    }
    if bad:
        raise RuntimeError(
            f"ONNX outputs differ from torch by more than {TOLERANCE}: {', '.join(bad)}"
        )
    return result
