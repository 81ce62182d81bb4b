"""gdc's fast models: the detector exported at the region input size, and int8 versions of the
detectors and the grasp network (ONNX Runtime static quantisation), calibrated on rendered sim
frames of placements that gdc_eval does not score (seed 7000 on; gdc_eval uses 1000 on).

``python -m grasp_eval.gdc_models`` writes, under ``models/nets/``:

- ``yolo_supply_160.onnx``: ``yolo_supply.pt`` traced at a 160 px input (the region detector of
  ``des_lgcnn_grasp.runtime.region_tracker``: a 320 px window at the full frame's scale);
- ``yolo_supply_int8.onnx``, ``yolo_supply_160_int8.onnx``: the detectors in int8 (QDQ,
  per-channel weights) up to the head's last convolutions; the box decoding after them stays
  in float (box pixels and scores share one tensor, which a single int8 scale cannot hold);
- ``des_lgcnn_rgbd_int8.onnx``: the grasp network in int8 (QDQ, per-channel weights);

with the source models' metadata. ``--grasp-net nets/v4/des_lgcnn_rgbd.onnx`` quantises only
that grasp network, beside it (``nets/v4/des_lgcnn_rgbd_int8.onnx``), on the same calibration
crops. Calibration: min-max over the network inputs the float pipeline builds on the
calibration frames (whole frames, windows around the found box, crops).
Everything is deterministic: the same files on the same machine and library versions.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path

import numpy as np

from des_lgcnn_grasp.encoding import network_input
from des_lgcnn_grasp.runtime.models import file_sha256
from des_lgcnn_grasp.runtime.pipeline import GdcPipeline, GdcRejected
from des_lgcnn_grasp.runtime.region_tracker import RegionTracker, window_around
from grasp_eval.gdc_eval import placements, process_frame

CALIBRATION_SEED = 7000
REGION_INPUT = 160


def export_detector_at(checkpoint: Path, size: int, out: Path) -> Path:
    """The detector checkpoint traced at a ``size`` px input (same weights, same layout)."""
    from des_lgcnn_grasp.yolo.export import export_model
    from des_lgcnn_grasp.yolo.model import load_checkpoint

    model, extra = load_checkpoint(checkpoint)
    model.config = replace(model.config, input_size=size)  # the tracer reads the input size
    return export_model(model, out, training=extra)


def calibration_inputs(pipeline: GdcPipeline, region_side: int, n: int, seed: int) -> dict:
    """Network inputs of the float pipeline on ``n`` placements: whole frames (detector),
    ``region_side`` windows around the found box (region detector), crops (grasp network)."""
    full, region, crops = [], [], []
    for _, _, sim, _ in placements(n, seed):
        frame = sim.render_camera()
        full.append(pipeline.detector.preprocess(frame.rgb)[0])
        try:
            result = process_frame(pipeline, sim, (frame.rgb.shape[1], frame.rgb.shape[0]))
        except GdcRejected:
            continue
        h, w = frame.rgb.shape[:2]
        window = window_around(result.detection.box_xyxy, region_side, w, h, 0.0)
        if window is not None:
            region.append(window.crop(frame.rgb))
        crops.append(
            network_input(result.crop.rgb, result.crop.depth, pipeline.predictor.modality)[None]
        )
    return {"full": full, "region": region, "crops": crops}


def _head_decoding(model) -> list[str]:
    """The nodes after the detector head's last convolutions (those feeding a Reshape)."""
    consumers: dict[str, list] = {}
    for node in model.graph.node:
        for name in node.input:
            consumers.setdefault(name, []).append(node)
    heads = [
        n
        for n in model.graph.node
        if n.op_type == "Conv"
        and any(c.op_type == "Reshape" for o in n.output for c in consumers.get(o, []))
    ]
    seen: dict[str, None] = {}
    todo = [c for h in heads for o in h.output for c in consumers.get(o, [])]
    while todo:
        node = todo.pop()
        if node.name in seen:
            continue
        seen[node.name] = None
        todo.extend(c for o in node.output for c in consumers.get(o, []))
    return sorted(seen)


def quantize(src: Path, out: Path, input_name: str, batches: Iterable[np.ndarray], detector: bool):
    """Static int8 quantisation (QDQ, per-channel int8 weights, uint8 activations, min-max
    calibration on ``batches``), the source's metadata kept."""
    import onnx
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quant_pre_process,
        quantize_static,
    )

    class Reader(CalibrationDataReader):
        def __init__(self):
            self.items = iter([{input_name: b} for b in batches])

        def get_next(self):
            return next(self.items, None)

    with tempfile.TemporaryDirectory() as tmp:
        pre = Path(tmp) / "pre.onnx"
        quant_pre_process(str(src), str(pre))
        exclude = _head_decoding(onnx.load(str(pre))) if detector else []
        quantize_static(
            str(pre),
            str(out),
            Reader(),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            nodes_to_exclude=exclude,
        )
    source, model = onnx.load(str(src)), onnx.load(str(out))
    del model.metadata_props[:]
    for prop in source.metadata_props:
        model.metadata_props.add(key=prop.key, value=prop.value)
    model.metadata_props.add(key="quantized_from", value=src.name)
    onnx.save(model, str(out))
    return out


def model_entry(path: Path) -> dict:
    """A written model's size and SHA-256 (as gdc reports the files it loaded)."""
    return {"bytes": path.stat().st_size, "sha256": file_sha256(path)}


def build(out_dir: Path, n: int = 24, seed: int = CALIBRATION_SEED) -> dict:
    """Write the four models into ``out_dir``; their sizes and SHA-256."""
    from des_lgcnn_grasp.runtime.detector import Detector, DetectorConfig
    from des_lgcnn_grasp.runtime.inference import GraspPredictor
    from quadruped_grasp.robot_model import resolve_model_path

    nets = resolve_model_path("nets")
    out_dir.mkdir(parents=True, exist_ok=True)
    classes = nets / "yolo_classes.txt"
    region_model = export_detector_at(
        nets / "yolo_supply.pt", REGION_INPUT, out_dir / "yolo_supply_160.onnx"
    )
    full = Detector.from_files(nets / "yolo_supply.onnx", classes, DetectorConfig(num_threads=1))
    region = Detector.from_files(region_model, classes, DetectorConfig(num_threads=1))
    pipeline = GdcPipeline(full, GraspPredictor(nets / "des_lgcnn_rgbd.onnx", threads=1))
    side = RegionTracker(region, full.input_shape).side(640, 480)
    data = calibration_inputs(pipeline, side, n, seed)
    made = [
        quantize(nets / "yolo_supply.onnx", out_dir / "yolo_supply_int8.onnx", "images",
                 data["full"], detector=True),
        quantize(region_model, out_dir / "yolo_supply_160_int8.onnx", "images",
                 [region.preprocess(w)[0] for w in data["region"]], detector=True),
        quantize(nets / "des_lgcnn_rgbd.onnx", out_dir / "des_lgcnn_rgbd_int8.onnx", "input",
                 data["crops"], detector=False),
    ]  # fmt: skip
    return {
        "calibration": {"seed": seed, "placements": n, **{k: len(v) for k, v in data.items()}},
        "models": {p.name: model_entry(p) for p in (region_model, *made)},
    }


def build_grasp_net(src: Path, n: int = 24, seed: int = CALIBRATION_SEED) -> dict:
    """``src`` (a grasp network's ONNX) in int8 beside it as ``<stem>_int8.onnx``, calibrated on
    the crops of the shipped float pipeline (the crops do not depend on the grasp network)."""
    from des_lgcnn_grasp.runtime.detector import Detector, DetectorConfig
    from des_lgcnn_grasp.runtime.inference import GraspPredictor
    from quadruped_grasp.robot_model import resolve_model_path

    nets = resolve_model_path("nets")
    full = Detector.from_files(
        nets / "yolo_supply.onnx", nets / "yolo_classes.txt", DetectorConfig(num_threads=1)
    )
    pipeline = GdcPipeline(full, GraspPredictor(src, threads=1))
    # the windows calibration_inputs also cuts are not used here: any side does
    data = calibration_inputs(
        pipeline, RegionTracker(full, full.input_shape).side(640, 480), n, seed
    )
    out = quantize(src, src.with_name(f"{src.stem}_int8.onnx"), "input", data["crops"], False)
    return {
        "calibration": {"seed": seed, "placements": n, "crops": len(data["crops"])},
        "models": {out.name: {**model_entry(out), "quantized_from": str(src)}},
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=None, help="default: models/nets")
    parser.add_argument("--n", type=int, default=24, help="calibration placements")
    parser.add_argument("--seed", type=int, default=CALIBRATION_SEED)
    parser.add_argument(
        "--grasp-net",
        metavar="PATH",
        help="quantise only this grasp network's ONNX (under models/ or a path), beside it",
    )
    args = parser.parse_args(argv)
    from quadruped_grasp.robot_model import resolve_model_path

    if args.grasp_net:
        src = Path(args.grasp_net)
        src = src if src.is_file() else resolve_model_path(args.grasp_net)
        print(json.dumps(build_grasp_net(src, args.n, args.seed), indent=2))
        return 0

    print(json.dumps(build(args.out or resolve_model_path("nets"), args.n, args.seed), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
