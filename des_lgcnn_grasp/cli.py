"""``des_lgcnn``: dataset generation, training, evaluation, benchmark and ONNX export.

Every subcommand prints its result as JSON and, with ``--json PATH``, writes it there.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from quadruped_grasp.cli_common import REQUIRED, add_options, parse_args
from quadruped_grasp.results import write_results

from .networks import MODALITY_CHANNELS, REGISTRY


def _cmd_dataset(args) -> dict:
    from .datasets.synthetic import SyntheticConfig, generate

    cfg = SyntheticConfig(
        n=args.n,
        seed=args.seed,
        image_size=args.image_size,
        preset=args.preset,
        catalogue_seed=args.catalogue_seed,
    )
    summary = generate(cfg, args.out, workers=args.workers, progress=not args.quiet)
    summary.pop("families")
    summary["heldout_objects"] = len(summary["heldout_objects"])
    summary["out"] = str(args.out)
    return summary


def _cmd_train(args) -> dict:
    from .train import TrainConfig, train

    cfg = TrainConfig(
        model=args.model,
        modality=args.modality,
        input_size=args.input_size,
        schedule_scale=args.schedule_scale,
        lr=args.lr,
        optimizer=args.optimizer,
        batch_size=args.batch_size,
        seed=args.seed,
        split_seed=args.split_seed,
        val_images=args.val_images,
        threads=args.threads,
        workers=args.workers,
        bf16=args.bf16,
        max_train_images=args.max_train_images,
        max_steps=args.max_steps,
        depth=args.depth,
        max_epochs=args.epochs,
        schedule=args.schedule,
        keep=args.keep,
        patience=args.patience,
    )
    summary = train(cfg, args.data, args.out, resume=args.resume, progress=not args.quiet)
    summary.pop("history")
    return summary


def _cmd_eval(args) -> dict:
    import torch

    from .datasets import open_dataset
    from .evaluate import ExportedGraspNet, evaluate
    from .networks import load_checkpoint

    torch.set_num_threads(args.threads)
    if (args.weights is None) == (args.baseline is None):
        raise SystemExit("des_lgcnn eval: give --weights or --baseline depth-rule (one)")
    if args.weights is None:
        model = None
    elif str(args.weights).endswith(".onnx"):  # an export (gdc's int8 net): ONNX Runtime
        model = ExportedGraspNet(args.weights, threads=args.threads)
    else:
        model = load_checkpoint(args.weights)[0]
    dataset = open_dataset(
        args.data, model.config.input_size if model else args.input_size, depth=args.depth
    )
    splits = dataset.splits(args.split_seed)
    if args.fresh and args.split == "iw":
        # A set never used in training: every image of a non-held-out object is unseen.
        indices = sorted(splits.train + splits.iw_val)
    else:
        indices = splits.get(args.split)
    if args.max_images:
        indices = indices[: args.max_images]
    if model is None:
        from .evaluate import evaluate_depth_rule

        result = evaluate_depth_rule(dataset, indices, args.split, args.protocol).to_dict()
    else:
        result = evaluate(
            model, dataset, indices, args.split, progress=not args.quiet, protocol=args.protocol
        ).to_dict()
    result.update(
        weights=str(args.weights) if args.weights else None,
        baseline=args.baseline,
        data=str(args.data),
        input_size=model.config.input_size if model else args.input_size,
        fresh=args.fresh,
        depth=getattr(dataset, "depth_source", "native"),
        label=args.label,
    )
    return result


def _cmd_bench(args) -> dict:
    from .bench import BenchConfig, benchmark
    from .networks import load_checkpoint

    cfg = BenchConfig(
        networks=tuple(args.networks),
        modalities=tuple(args.modalities),
        input_size=args.input_size,
        threads=args.threads,
        warmup=args.warmup,
        runs=args.runs,
        rounds=args.rounds,
    )
    weights = {}
    if args.weights_dir:
        # <network>_<modality>.pt only: models/nets also holds other checkpoints (the detector)
        candidates = [
            Path(args.weights_dir) / f"{name}_{modality}.pt"
            for name in REGISTRY
            for modality in MODALITY_CHANNELS
        ]
        for path in (c for c in candidates if c.is_file()):
            model, _ = load_checkpoint(path)
            if model.config.input_size == cfg.input_size:
                weights[(model.config.name, model.config.modality)] = model
    result = benchmark(cfg, weights, progress=not args.quiet)
    result["trained_weights"] = sorted(f"{n}/{m}" for n, m in weights)
    return result


def _cmd_export(args) -> dict:
    from .export import export_onnx
    from .networks import load_checkpoint

    model, _ = load_checkpoint(args.weights)
    out = args.out or str(Path(args.weights).with_suffix(".onnx"))
    return export_onnx(model, out)


def _cmd_table(args) -> dict:
    from .report import collect, markdown

    rows = collect(args.evals, args.bench)
    text = markdown(rows, args.reference_label)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
    return {"rows": rows, "markdown": text}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="des_lgcnn", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp):
        return add_options(sp, json=None, quiet=False, help={"json": "also write the result here"})

    d = common(
        sub.add_parser("dataset", help="generate a synthetic grasp dataset (Jacquard format)")
    )
    d.add_argument("--out", required=True, type=Path)
    d.add_argument("--n", type=int, required=True, help="number of images")
    add_options(d, seed=REQUIRED)
    d.add_argument("--image-size", type=int, default=192)
    d.add_argument("--workers", type=int, default=1)
    d.add_argument(
        "--preset",
        choices=["v2", "hard"],
        default="hard",
        help="hard: cluttered scenes, whole held-out families, stereo depth "
        "(generator 3); v2: one object per image (generator 2)",
    )
    d.add_argument(
        "--catalogue-seed",
        type=int,
        default=None,
        help="object catalogue seed (default: v2's fixed seed; hard: from --seed)",
    )
    d.set_defaults(func=_cmd_dataset)

    def depth_option(sp):
        sp.add_argument(
            "--depth",
            choices=["auto", "stereo", "perfect"],
            default="auto",
            help="Jacquard depth images: stereo (_stereo_depth.tiff), perfect, or "
            "auto (stereo when the set has it)",
        )

    t = common(sub.add_parser("train", help="train a network on a dataset's training split"))
    t.add_argument("--data", required=True, type=Path)
    t.add_argument(
        "--out", required=True, type=Path, help="run folder (model.pt, last.pt, train.json)"
    )
    t.add_argument("--model", choices=sorted(REGISTRY), default="des_lgcnn")
    t.add_argument("--modality", choices=sorted(MODALITY_CHANNELS), default="rgbd")
    t.add_argument("--input-size", type=int, default=128)
    t.add_argument(
        "--schedule-scale", type=float, default=1.0, help="x 400 epochs, x 100-epoch lr steps"
    )
    t.add_argument("--lr", type=float, default=0.01)
    t.add_argument("--optimizer", choices=["sgd", "adam"], default="sgd")
    t.add_argument("--batch-size", type=int, default=16)
    add_options(t, seed=0, threads=1)
    t.add_argument("--split-seed", type=int, default=0)
    t.add_argument(
        "--val-images", type=int, default=200, help="IW validation images scored per epoch"
    )
    t.add_argument("--workers", type=int, default=0, help="data loader processes")
    t.add_argument("--bf16", choices=["auto", "on", "off"], default="auto")
    t.add_argument("--max-train-images", type=int, default=0)
    t.add_argument(
        "--max-steps", type=int, default=0, help="stop after this many steps (0: no limit)"
    )
    t.add_argument(
        "--epochs", type=int, default=0, help="epochs (0: 400 x --schedule-scale, the paper's)"
    )
    t.add_argument(
        "--schedule",
        choices=["step", "cosine"],
        default="step",
        help="step: the paper's lr / 10 steps; cosine: lr -> lr/1000 over the epochs",
    )
    t.add_argument(
        "--keep",
        choices=["last", "best"],
        default="last",
        help="model.pt: the last epoch, or the best on the never-augmented IW validation split",
    )
    t.add_argument(
        "--patience", type=int, default=0, help="stop after N epochs without a better val score"
    )
    t.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    depth_option(t)
    t.set_defaults(func=_cmd_train)

    e = common(sub.add_parser("eval", help="top-1 rectangle-metric accuracy on a split"))
    e.add_argument(
        "--weights",
        type=Path,
        help="a trained checkpoint or an ONNX export, e.g. an int8 one (or --baseline)",
    )
    e.add_argument(
        "--baseline",
        choices=["depth-rule"],
        help="the non-learned rule (plane fit, blob, minor axis) instead of a net",
    )
    e.add_argument(
        "--protocol",
        choices=["project", "ggcnn"],
        default="project",
        help="jaw size: the gripper's 70 mm at the grasp's depth (project) or half "
        "the opening (ggcnn, GG-CNN's convention)",
    )
    e.add_argument("--input-size", type=int, default=128, help="with --baseline")
    e.add_argument("--data", required=True, type=Path)
    e.add_argument("--split", choices=["iw", "ow"], required=True)
    e.add_argument("--split-seed", type=int, default=0)
    e.add_argument("--max-images", type=int, default=0)
    e.add_argument(
        "--fresh",
        action="store_true",
        help="DATA was never used in training: iw scores all images of non-held-out objects",
    )
    add_options(e, threads=2)
    depth_option(e)
    e.add_argument(
        "--label",
        default="",
        help="a row label for des_lgcnn table, e.g. the set the net was trained on",
    )
    e.set_defaults(func=_cmd_eval)

    b = common(sub.add_parser("bench", help="params, FLOPs, torch and ONNX Runtime latency"))
    b.add_argument("--networks", nargs="+", choices=sorted(REGISTRY), default=list(REGISTRY))
    b.add_argument(
        "--modalities",
        nargs="+",
        choices=sorted(MODALITY_CHANNELS),
        default=list(MODALITY_CHANNELS),
    )
    b.add_argument("--input-size", type=int, default=128)
    add_options(b, threads=2)
    b.add_argument("--warmup", type=int, default=10)
    b.add_argument("--runs", type=int, default=60)
    b.add_argument("--rounds", type=int, default=5)
    b.add_argument("--weights-dir", type=Path, help="use the trained *.pt found here")
    b.set_defaults(func=_cmd_bench)

    x = common(sub.add_parser("export", help="export a checkpoint to ONNX (checked against torch)"))
    x.add_argument("--weights", required=True, type=Path)
    x.add_argument("--out", help="default: the checkpoint path with .onnx")
    x.set_defaults(func=_cmd_export)

    r = common(sub.add_parser("table", help="Markdown results table from eval/bench JSON files"))
    r.add_argument("--evals", required=True, type=Path, help="folder of eval_*.json")
    r.add_argument("--bench", type=Path, help="bench JSON")
    r.add_argument("--out", type=Path, help="write the Markdown table here")
    r.add_argument(
        "--reference-label",
        default="",
        help="McNemar tests against the DES-LGCNN RGB-D row of this --label",
    )
    r.set_defaults(func=_cmd_table)
    return p


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    args = parse_args(build_parser(), argv)
    try:
        result = args.func(args)
    except (FileNotFoundError, FileExistsError, ValueError, RuntimeError) as exc:
        print(f"des_lgcnn {args.command}: error: {exc}", file=sys.stderr)
        return 2
    write_results(result, args.json, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
