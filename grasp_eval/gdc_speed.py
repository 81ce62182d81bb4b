"""gdc's per-frame latency, today's pipeline against the fast one, in one process (issue 31).

Frames: ``--placements`` randomised target placements (gdc_eval's, seed 1000 on), each seen in
``--frames`` consecutive frames while the arm sweeps (the first two joints ``SWEEP_RAD`` along
a sine): the box moves in the image as it does while gdc tracks a target. Every variant of the
pipeline (:data:`VARIANTS`, one lever added at a time from today's to gdc's defaults) processes
the same frames, interleaved frame by frame, in ``--rounds`` rounds; each placement starts a
new target (``forget_target``). Per variant: the median per-frame latency (the time of
``GdcPipeline.process``) with a bootstrap interval, the median per-frame ratio to today's, the
detection recall (Wilson interval) and the median position and roll errors against the ground
truth (gdc_eval's ``score``, bootstrap intervals) of the first round; later rounds must give the
same grasps (determinism), else the bench fails.

``--squeeze`` runs the same measurement a second time in a child pinned to one core beside a
busy process (``grasp_eval.squeeze``, a slow machine), so one JSON holds both figures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace

import numpy as np

from des_lgcnn_grasp.runtime.config import GdcNodeConfig
from des_lgcnn_grasp.runtime.models import build_pipeline
from des_lgcnn_grasp.runtime.pipeline import GdcRejected
from grasp_eval.gdc_eval import placements, score
from grasp_eval.ground_truth import GroundTruthGrasp, pose_se3
from grasp_eval.stats import bootstrap_interval, wilson_interval
from quadruped_grasp import names
from quadruped_grasp.results import write_results

SWEEP_RAD = 0.06  # amplitude of the arm's sweep over a placement's frames


@dataclass(frozen=True)
class Variant:
    name: str
    lever: str  # what it adds to the variant before it
    detector_model: str
    detector_region_model: str
    grasp_model: str


_GDC = GdcNodeConfig()  # gdc's defaults: the last variant
OLD = Variant("today", "-", "nets/yolo_supply.onnx", "", "nets/des_lgcnn_rgbd.onnx")
VARIANTS = (
    OLD,
    replace(OLD, name="int8_cnn", lever="grasp network in int8",
            grasp_model="nets/des_lgcnn_rgbd_int8.onnx"),
    replace(OLD, name="int8_cnn+region", lever="the 160 px window around the last box (float)",
            grasp_model="nets/des_lgcnn_rgbd_int8.onnx",
            detector_region_model="nets/yolo_supply_160.onnx"),
    replace(OLD, name="int8_cnn+region_int8", lever="the window's detector in int8",
            grasp_model="nets/des_lgcnn_rgbd_int8.onnx",
            detector_region_model="nets/yolo_supply_160_int8.onnx"),
    replace(OLD, name="all_int8", lever="the whole-frame detector in int8",
            grasp_model="nets/des_lgcnn_rgbd_int8.onnx",
            detector_region_model="nets/yolo_supply_160_int8.onnx",
            detector_model="nets/yolo_supply_int8.onnx"),
    # gdc's defaults: since issue 31's in-loop A/B the v4 grasp net (int8), the same
    # architecture as v2's, so the same time and other grasps
    Variant("shipped", "gdc's defaults (the v4 grasp net, int8)", _GDC.detector_model,
            _GDC.detector_region_model, _GDC.grasp_model),
)  # fmt: skip


def render_frames(n_placements: int, frames: int, seed: int) -> list[list[dict]]:
    """Per placement, ``frames`` rendered frames of the arm's sweep with what scoring needs."""
    from quadruped_grasp.robot_model import RobotModel

    truth = GroundTruthGrasp(RobotModel(), grasp_depth=GdcNodeConfig().pipeline.grasp_depth_offset)
    out = []
    for _, _, sim, layout in placements(n_placements, seed):
        start = dict(layout.joint_positions)
        seq = []
        for k in range(frames):
            joints = dict(start)
            phase = math.sin(2 * math.pi * k / frames)
            for j in names.ARM_JOINTS[:2]:
                joints[j] = start[j] + SWEEP_RAD * phase
            sim.reset(replace(layout, joint_positions=joints))
            f = sim.render_camera()
            js = sim.joint_state()
            seq.append(
                {
                    "rgb": f.rgb,
                    "depth": f.depth_m,
                    "k": f.intrinsics,
                    "joints": dict(zip(js.names, js.position, strict=True)),
                    "arm_T_target": truth.arm_T_target(
                        pose_se3(*sim.base_pose()), pose_se3(*sim.target_pose())
                    ),
                }
            )
        out.append(seq)
    return out


def _interval(values, statistic=np.median) -> list[float]:
    return [float(v) for v in bootstrap_interval(values, statistic)]


def measure(n_placements: int, frames: int, rounds: int, seed: int, threads: int) -> dict:
    """Every variant on the same frames, interleaved; latencies, ratios, accuracy."""
    sequences = render_frames(n_placements, frames, seed)
    base = GdcNodeConfig(threads=threads)
    built = []
    for v in VARIANTS:
        params = replace(
            base,
            detector_model=v.detector_model,
            grasp_model=v.grasp_model,
            detector_region_model=v.detector_region_model,
        )
        built.append(build_pipeline(params)[0])
    n_frames = sum(len(s) for s in sequences)
    ms = np.full((len(VARIANTS), rounds, n_frames), np.nan)
    outputs: list[list[list]] = [[[] for _ in range(rounds)] for _ in VARIANTS]
    stages: list[dict[str, list[float]]] = [{} for _ in VARIANTS]  # each stage's ms per frame
    depth_offset = base.pipeline.grasp_depth_offset
    for r in range(rounds):
        i = 0
        for seq in sequences:
            for p in built:
                p.forget_target()
            for fr in seq:
                for vi, p in enumerate(built):
                    t = time.perf_counter()
                    try:
                        res = p.process(fr["rgb"], fr["depth"], fr["k"], fr["joints"])
                    except GdcRejected as exc:
                        res = exc
                    ms[vi, r, i] = 1e3 * (time.perf_counter() - t)
                    if isinstance(res, GdcRejected):
                        outputs[vi][r].append(("rejected", res.reason))
                    else:
                        outputs[vi][r].append(score(res, fr["arm_T_target"], depth_offset))
                        for stage, t_ms in res.stage_ms.items():
                            stages[vi].setdefault(stage, []).append(t_ms)
                i += 1
    rows = {}
    per_frame = np.median(ms, axis=1)  # per variant and frame: the median over the rounds
    for vi, v in enumerate(VARIANTS):
        deterministic = all(outputs[vi][r] == outputs[vi][0] for r in range(rounds))
        if not deterministic:
            raise RuntimeError(f"variant {v.name}: the rounds gave different grasps")
        hits = [o for o in outputs[vi][0] if o[0] != "rejected"]
        pos = [h[0] for h in hits]
        roll = [h[1] for h in hits]
        ratio = per_frame[0] / per_frame[vi]
        rows[v.name] = {
            "lever": v.lever,
            "models": {
                "detector_model": v.detector_model,
                "detector_region_model": v.detector_region_model,
                "grasp_model": v.grasp_model,
            },
            "ms_median": float(np.median(per_frame[vi])),
            "ms_median_ci95": _interval(per_frame[vi]),
            "ms_p90": float(np.percentile(per_frame[vi], 90)),
            "ratio_to_today_median": float(np.median(ratio)),
            "ratio_to_today_ci95": _interval(ratio),
            "recall": len(hits) / n_frames,
            "recall_ci95": list(wilson_interval(len(hits), n_frames)),
            "position_error_median_m": float(np.median(pos)) if pos else math.nan,
            "position_error_median_ci95_m": _interval(pos),
            "roll_error_median_deg": float(np.median(roll)) if roll else math.nan,
            "roll_error_median_ci95_deg": _interval(roll),
            "rejections": _count([o[1] for o in outputs[vi][0] if o[0] == "rejected"]),
            # where the time goes: each stage's median over the frames with a grasp (the rest
            # of a frame's time is the checks before detection: the depth mask, the camera pose)
            "stage_ms_median": {k: float(np.median(v)) for k, v in stages[vi].items()},
        }
    names_ = [v.name for v in VARIANTS]
    for a, b in zip(names_, names_[1:], strict=False):  # each lever's share of the saving
        rows[b]["saves_ms_vs_previous"] = rows[a]["ms_median"] - rows[b]["ms_median"]
    return {
        "frames": n_frames,
        "placements": n_placements,
        "frames_per_placement": frames,
        "rounds": rounds,
        "threads": threads,
        "load_average": list(os.getloadavg()),
        "variants": rows,
    }


def _count(values) -> dict[str, int]:
    out: dict[str, int] = {}
    for v in values:
        out[v] = out.get(v, 0) + 1
    return out


def _squeezed(argv: list[str]) -> dict:
    """:func:`measure` in a child pinned to one core beside a busy process."""
    from grasp_eval.squeeze import Squeeze

    with tempfile.TemporaryDirectory() as tmp, Squeeze() as sq:
        out = os.path.join(tmp, "squeezed.json")
        cmd = [*sq.prefix(), sys.executable, "-m", "grasp_eval.gdc_speed", *argv, "--part", out]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        result = json.loads(open(out).read())
        result["squeeze"] = sq.record()
    return result


def summary(result: dict) -> dict:
    """The lines to print: per run and variant, latency, ratio and accuracy."""
    keys = (
        "ms_median",
        "ms_median_ci95",
        "ratio_to_today_median",
        "ratio_to_today_ci95",
        "recall",
        "recall_ci95",
        "position_error_median_m",
        "roll_error_median_deg",
    )
    return {
        run: {name: {k: row[k] for k in keys} for name, row in result[run]["variants"].items()}
        for run in ("idle", "squeezed")
        if run in result
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="gdc latency: today's pipeline vs the fast one")
    parser.add_argument("--placements", type=int, default=12)
    parser.add_argument("--frames", type=int, default=10, help="frames per placement")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--squeeze", action="store_true", help="also measure squeezed")
    parser.add_argument("--json", default=None)
    parser.add_argument("--part", default=None, help=argparse.SUPPRESS)  # the squeezed child's
    args = parser.parse_args(argv)
    run = (args.placements, args.frames, args.rounds, args.seed, args.threads)
    if args.part:
        with open(args.part, "w") as f:
            json.dump(measure(*run), f)
        return 0
    result = {"idle": measure(*run)}
    if args.squeeze:
        child = [
            f"--{k}={v}"
            for k, v in zip(("placements", "frames", "rounds", "seed", "threads"), run, strict=True)
        ]
        result["squeezed"] = _squeezed(child)
    write_results(result, args.json, show=summary, summary_line=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
