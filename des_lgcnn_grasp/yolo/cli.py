"""Command line: render a dataset, train, export, evaluate and benchmark the detector.

python -m des_lgcnn_grasp.yolo.cli dataset --out DIR --n N --seed S
python -m des_lgcnn_grasp.yolo.cli train --data DIR --val DIR --out DIR [--epochs ...]
python -m des_lgcnn_grasp.yolo.cli export --checkpoint PT --onnx ONNX
python -m des_lgcnn_grasp.yolo.cli eval --model ONNX|PT --names TXT --data DIR --json PATH
python -m des_lgcnn_grasp.yolo.cli bench --model ONNX --names TXT --json PATH
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from quadruped_grasp.cli_common import add_options, parse_args
from quadruped_grasp.results import write_results

DEFAULT_ONNX = "models/nets/yolo_supply.onnx"
DEFAULT_NAMES = "models/nets/yolo_classes.txt"


def _cmd_dataset(args: argparse.Namespace) -> int:
    from des_lgcnn_grasp.yolo.data import SceneConfig, write_dataset

    config = SceneConfig(width=args.width, height=args.height)
    summary = write_dataset(args.out, args.n, args.seed, config, progress=not args.quiet)
    print(json.dumps({k: v for k, v in summary.items() if k != "config"}, indent=2))
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from des_lgcnn_grasp.yolo.train import TrainConfig, train

    cfg = TrainConfig(
        data_dir=args.data,
        out_dir=args.out,
        val_dir=args.val,
        variant=args.variant,
        input_size=args.imgsz,
        epochs=args.epochs,
        batch_size=args.batch,
        optimizer=args.optimizer,
        lr=args.lr,
        warmup_steps=args.warmup_steps,
        val_every=args.val_every,
        seed=args.seed,
        threads=args.threads,
        max_minutes=args.max_minutes,
    )
    summary = train(cfg, progress=not args.quiet)
    print(json.dumps({k: v for k, v in summary.items() if k != "history"}, indent=2))
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from des_lgcnn_grasp.yolo.export import export_checkpoint
    from des_lgcnn_grasp.yolo.model import load_checkpoint

    info = export_checkpoint(args.checkpoint, args.onnx)
    if args.names:
        model, _ = load_checkpoint(args.checkpoint)
        Path(args.names).write_text("".join(n + "\n" for n in model.config.names))
    if args.copy_pt:
        shutil.copyfile(args.checkpoint, args.copy_pt)
    print(json.dumps(info, indent=2))
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from des_lgcnn_grasp.runtime.detector import Detector, DetectorConfig
    from des_lgcnn_grasp.yolo.evaluate import evaluate_folder, write_json

    det = Detector.from_files(
        args.model, args.names, DetectorConfig(num_threads=args.threads), backend=args.backend
    )
    result = evaluate_folder(
        det, args.data, args.conf, interpolation=args.interpolation, limit=args.limit
    )
    extra = {
        "model": str(args.model),
        "backend": det.backend,
        "data": str(args.data),
        "conf_threshold": args.conf,
        "nms_iou_threshold": det.config.iou_threshold,
    }
    data_json = Path(args.data) / "dataset.json"
    if data_json.is_file():
        extra["data_seed"] = json.loads(data_json.read_text()).get("seed")
    if args.json:
        write_json(result, args.json, extra)
    print(json.dumps({**result.to_dict(), **extra}, indent=2))
    return 0


def _bench_one(det, frame: np.ndarray, warmup: int, runs: int) -> dict:
    for _ in range(warmup):
        det.detect(frame)
    total, net = [], []
    batch, _ = det.preprocess(frame)
    for _ in range(runs):
        t0 = time.perf_counter()
        det.detect(frame)
        t1 = time.perf_counter()
        det._backend(batch)
        t2 = time.perf_counter()
        total.append((t1 - t0) * 1e3)
        net.append((t2 - t1) * 1e3)
    return {
        "detect_ms_median": float(np.median(total)),
        "detect_ms_p90": float(np.percentile(total, 90)),
        "network_ms_median": float(np.median(net)),
        "network_ms_p90": float(np.percentile(net, 90)),
        "runs": runs,
    }


def _cmd_bench(args: argparse.Namespace) -> int:
    import cv2

    from des_lgcnn_grasp.runtime.detector import Detector, DetectorConfig

    if args.runs < 50:
        raise SystemExit("--runs must be >= 50")
    if args.image:
        frame = cv2.cvtColor(cv2.imread(args.image, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    else:
        from des_lgcnn_grasp.yolo.data import SceneGenerator

        gen = SceneGenerator(seed=args.seed)
        frame = gen.next_scene().rgb
        gen.close()
    results: dict = {
        "image_shape": list(frame.shape),
        "warmup": args.warmup,
        "load_average_1min_at_start": os.getloadavg()[0],
    }
    for threads in args.threads:
        for backend in ("onnx", "torch"):
            cfg = DetectorConfig(num_threads=threads)
            det = Detector.from_files(args.model, args.names, cfg, backend=backend)
            results[f"{det.backend}@{threads}"] = _bench_one(det, frame, args.warmup, args.runs)
            results["input_shape"] = list(det.input_shape)
    write_results(results, args.json)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="des_lgcnn_grasp.yolo.cli", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("dataset", help="render a labelled dataset (PNG + YOLO txt)")
    d.add_argument("--out", required=True)
    d.add_argument("--n", type=int, required=True)
    add_options(d, seed=0, quiet=False)
    d.add_argument("--width", type=int, default=640)
    d.add_argument("--height", type=int, default=480)
    d.set_defaults(func=_cmd_dataset)

    t = sub.add_parser("train", help="train on a rendered dataset")
    t.add_argument("--data", required=True)
    t.add_argument("--val", default=None)
    t.add_argument("--out", required=True)
    t.add_argument("--variant", default="n", choices=["n", "s", "m"])
    t.add_argument("--imgsz", type=int, default=320)
    t.add_argument("--epochs", type=int, default=30)
    t.add_argument("--batch", type=int, default=16)
    t.add_argument("--optimizer", default="adamw", choices=["adamw", "sgd"])
    t.add_argument("--lr", type=float, default=2e-3)
    t.add_argument("--warmup-steps", type=int, default=60)
    t.add_argument("--val-every", type=int, default=5)
    add_options(t, seed=0, threads=1, quiet=False)
    t.add_argument("--max-minutes", type=float, default=None)
    t.set_defaults(func=_cmd_train)

    e = sub.add_parser("export", help="checkpoint -> ONNX (checked against torch)")
    e.add_argument("--checkpoint", required=True)
    e.add_argument("--onnx", default=DEFAULT_ONNX)
    e.add_argument("--names", default=None, help="also write the class-name file here")
    e.add_argument("--copy-pt", default=None, help="also copy the checkpoint here")
    e.set_defaults(func=_cmd_export)

    v = sub.add_parser("eval", help="mAP@0.5 on a labelled folder")
    v.add_argument("--model", default=DEFAULT_ONNX)
    v.add_argument("--names", default=DEFAULT_NAMES)
    v.add_argument("--data", required=True)
    add_options(v, json=None, threads=1)
    v.add_argument("--conf", type=float, default=0.001)
    v.add_argument("--interpolation", default="all", choices=["all", "101"])
    v.add_argument("--backend", default="auto", choices=["auto", "onnx", "torch"])
    v.add_argument("--limit", type=int, default=None)
    v.set_defaults(func=_cmd_eval)

    b = sub.add_parser("bench", help="latency of detect(): ONNX Runtime vs torch")
    b.add_argument("--model", default=DEFAULT_ONNX, help=".onnx; its .pt sibling is the torch one")
    b.add_argument("--names", default=DEFAULT_NAMES)
    add_options(b, json=None, seed=12345)
    b.add_argument("--image", default=None, help="a 640x480 frame (default: one rendered scene)")
    b.add_argument("--threads", type=int, nargs="+", default=[2], help="one or more counts")
    b.add_argument("--runs", type=int, default=100)
    b.add_argument("--warmup", type=int, default=10)
    b.set_defaults(func=_cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parse_args(build_parser(), argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
