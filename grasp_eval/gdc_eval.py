"""GDC accuracy and latency on rendered sim frames with ground truth (issue: GDC node, section 5).

For randomised target placements (scenario layouts, seeds) and arm poses near home, the wrist
camera frame is rendered and the full pipeline runs on it. The grasp is scored against the bag's
true grasp region in arm_base_link: the segment of its long axis (within ``REGION_HALF_LENGTH``
of the centre) ``grasp depth`` below the top face; roll error = angle between the predicted jaw
axis and the bag's short side, modulo pi. ``python -m grasp_eval.gdc_eval --json PATH``
writes results/gdc_latency.json-style output (`make bench`).

``--approach``: the same pipeline on frames taken along the JTP's own plans from home to the bag
(static layouts), binned by the tool-to-target distance d: how close GDC still gives good poses,
which sets gdc's ``d_min`` (JSON ``results/gdc_approach.json``).

``--depth-noise d435|off``: the camera's depth model (sim_bridge's ``depth_noise``; d435, the
default, is what the closed loop sees; off gives the perfect rendered depth, for comparison).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from des_lgcnn_grasp.runtime.pipeline import STAGES, GdcPipeline, GdcRejected
from grasp_eval.ground_truth import BAG_HALF_HEIGHT, GroundTruthGrasp, pose_se3
from quadruped_grasp.cli_common import add_options, parse_args
from quadruped_grasp.depth_sensor import DEPTH_NOISE_MODELS
from quadruped_grasp.results import write_results
from quadruped_grasp.robot_model import ARM_HOME
from sim_bridge.scenarios import make_scenario
from sim_bridge.simulation import SimConfig, Simulation, WorldLayout

REGION_HALF_LENGTH = 0.09  # m along the bag's 0.25 m long axis where a top grasp holds it


@dataclass
class GdcSample:
    scenario: str
    seed: int
    detected: bool
    reason: str = ""
    position_error_m: float = math.nan
    roll_error_deg: float = math.nan
    stage_ms: dict[str, float] = field(default_factory=dict)


@dataclass
class GdcSummary:
    n: int
    recall: float
    position_error_median_m: float
    roll_error_median_deg: float
    stages_ms: dict[str, float]
    total_ms_median: float
    total_ms_p90: float
    samples: list[GdcSample]


def grasp_offset(pipeline_result, arm_T_target, grasp_depth: float) -> np.ndarray:
    """The predicted grasp point minus the bag's centre grasp point (``grasp_depth`` below its
    top face), in the bag's frame: x along its long axis."""
    p = arm_T_target.actInv(pipeline_result.grasp_pose.position)
    return p - np.array([0.0, 0.0, BAG_HALF_HEIGHT - grasp_depth])


def process_frame(pipeline: GdcPipeline, sim: Simulation, image_size: tuple[int, int]):
    """Render the wrist camera and run the pipeline on it (raises ``GdcRejected``)."""
    frame = sim.render_camera()
    k = frame.intrinsics
    js = sim.joint_state()
    joint_map = dict(zip(js.names, js.position, strict=True))
    return pipeline.process(frame.rgb, frame.depth_m, k, joint_map)


def score(pipeline_result, arm_T_target, grasp_depth: float) -> tuple[float, float]:
    """(position error to the true grasp region, roll error in degrees modulo 180)."""
    off = grasp_offset(pipeline_result, arm_T_target, grasp_depth)
    dx = max(0.0, abs(off[0]) - REGION_HALF_LENGTH)
    pos_err = math.sqrt(dx * dx + off[1] ** 2 + off[2] ** 2)
    jaw = arm_T_target.rotation.T @ pipeline_result.grasp_pose.rotation()[:, 1]  # bag frame
    ang = math.degrees(math.atan2(jaw[0], jaw[1]))  # 0 when the jaw closes along the bag's Y
    roll_err = abs((ang + 90.0) % 180.0 - 90.0)
    return pos_err, roll_err


def _camera_config(image_size: tuple[int, int], depth_noise: str) -> SimConfig:
    return SimConfig(
        camera_width=image_size[0], camera_height=image_size[1], depth_noise=depth_noise
    )


def placements(
    n: int,
    seed: int,
    scenarios: tuple[str, ...] = ("static", "dbs", "dts"),
    arm_jitter: float = 0.08,
    image_size: tuple[int, int] = (640, 480),
    depth_noise: str = "d435",
) -> Iterator[tuple[str, int, Simulation, WorldLayout]]:
    """``n`` randomised target placements: (scenario, index, the simulation reset to it, its
    layout: the scenario's of seed ``seed + index``, the first four arm joints ``arm_jitter``
    rad around home)."""
    sim = Simulation(_camera_config(image_size, depth_noise), seed=seed)
    rng = np.random.default_rng(seed)
    try:
        for i in range(n):
            name = scenarios[i % len(scenarios)]
            scenario = make_scenario(name, seed + i)
            joints = dict(scenario.layout.joint_positions)
            for j in list(ARM_HOME)[:4]:
                joints[j] = ARM_HOME[j] + float(rng.uniform(-arm_jitter, arm_jitter))
            layout = replace(scenario.layout, joint_positions=joints)
            sim.reset(layout)
            yield name, i, sim, layout
    finally:
        sim.close()


def evaluate(
    pipeline: GdcPipeline,
    n: int = 60,
    seed: int = 1000,
    scenarios: tuple[str, ...] = ("static", "dbs", "dts"),
    arm_jitter: float = 0.08,
    image_size: tuple[int, int] = (640, 480),
    depth_noise: str = "d435",
) -> GdcSummary:
    truth = GroundTruthGrasp(pipeline.robot, grasp_depth=pipeline.config.grasp_depth_offset)
    samples: list[GdcSample] = []
    for name, i, sim, _ in placements(n, seed, scenarios, arm_jitter, image_size, depth_noise):
        pipeline.forget_target()  # a new scene
        try:
            result = process_frame(pipeline, sim, image_size)
        except GdcRejected as exc:
            samples.append(GdcSample(name, seed + i, False, exc.reason))
            continue
        arm_T_target = truth.arm_T_target(pose_se3(*sim.base_pose()), pose_se3(*sim.target_pose()))
        pos_err, roll_err = score(result, arm_T_target, pipeline.config.grasp_depth_offset)
        samples.append(GdcSample(name, seed + i, True, "", pos_err, roll_err, result.stage_ms))
    hits = [s for s in samples if s.detected]
    totals = [sum(s.stage_ms.values()) for s in hits]

    def med(values) -> float:
        return float(np.median(values)) if values else math.nan

    return GdcSummary(
        n=len(samples),
        recall=len(hits) / max(len(samples), 1),
        position_error_median_m=med([s.position_error_m for s in hits]),
        roll_error_median_deg=med([s.roll_error_deg for s in hits]),
        stages_ms={st: med([s.stage_ms[st] for s in hits]) for st in STAGES},
        total_ms_median=med(totals),
        total_ms_p90=float(np.percentile(totals, 90)) if totals else math.nan,
        samples=samples,
    )


APPROACH_BINS = ((0.12, 0.20), (0.20, 0.25), (0.25, 0.30), (0.30, 0.40), (0.40, 0.60), (0.60, 2.0))


def evaluate_approach(
    pipeline: GdcPipeline,
    n: int = 8,
    seed: int = 500,
    image_size: tuple[int, int] = (640, 480),
    depth_noise: str = "d435",
) -> list[dict]:
    """GDC on frames along the JTP's plans from home to the bag of ``n`` static layouts; per
    bin of tool-to-target distance: frames, detections, rejection reasons and the position
    error to the bag's centre grasp point (median; its mean along the bag's long axis; the
    median of its size along the long axis, across it and in height)."""
    from jtp_planner.planner import JointTrajectoryPlanner
    from quadruped_grasp import names

    sim = Simulation(_camera_config(image_size, depth_noise), seed=seed)
    depth = pipeline.config.grasp_depth_offset
    truth = GroundTruthGrasp(pipeline.robot, grasp_depth=depth)
    planner = JointTrajectoryPlanner()
    home = np.array([ARM_HOME[j] for j in names.ARM_JOINTS])
    rows: list[tuple[float, np.ndarray | None, str]] = []
    try:
        for i in range(n):
            layout = make_scenario("static", seed + i).layout
            sim.reset(layout)
            pipeline.forget_target()  # a new scene
            base, target = pose_se3(*sim.base_pose()), pose_se3(*sim.target_pose())
            arm_T_target = truth.arm_T_target(base, target)
            plan = planner.plan_from(home, truth.grasp(base, target))
            for k in range(0, len(plan.waypoints), 2):
                joints = dict(layout.joint_positions)
                joints.update(zip(names.ARM_JOINTS, plan.waypoints[k].tolist(), strict=True))
                sim.reset(replace(layout, joint_positions=joints))
                d = float(plan.distances[k])
                try:
                    result = process_frame(pipeline, sim, image_size)
                except GdcRejected as exc:
                    rows.append((d, None, exc.reason))
                    continue
                rows.append((d, grasp_offset(result, arm_T_target, depth), ""))
    finally:
        sim.close()
    out = []
    for lo, hi in APPROACH_BINS:
        sel = [r for r in rows if lo <= r[0] < hi]
        errs = np.array([r[1] for r in sel if r[1] is not None]).reshape(-1, 3)
        reasons: dict[str, int] = {}
        for r in sel:
            if r[1] is None:
                reasons[r[2]] = reasons.get(r[2], 0) + 1
        norms = np.linalg.norm(errs, axis=1)
        out.append(
            {
                "d_m": [lo, hi],
                "frames": len(sel),
                "detected": int(len(errs)),
                "rejected": reasons,
                "error_median_m": float(np.median(norms)) if len(errs) else None,
                "error_max_m": float(norms.max()) if len(errs) else None,
                "long_axis_error_mean_m": float(errs[:, 0].mean()) if len(errs) else None,
                # |error| along the bag's long axis, across it (the jaw's closing direction), height
                "axis_error_median_m": np.median(abs(errs), axis=0).tolist() if len(errs) else None,
            }
        )
    return out


def main(argv=None) -> int:
    from des_lgcnn_grasp.runtime.config import GdcNodeConfig
    from des_lgcnn_grasp.runtime.models import build_pipeline

    shipped = GdcNodeConfig()
    parser = argparse.ArgumentParser(description="GDC accuracy and latency on sim frames")
    parser.add_argument("--n", type=int, default=60)
    add_options(parser, seed=1000, threads=2, json=None)
    parser.add_argument("--detector", default=shipped.detector_model)
    parser.add_argument(
        "--region-detector",
        default=shipped.detector_region_model,
        help="the detector of the window around the last box ('': whole frames only)",
    )
    parser.add_argument("--classes", default=shipped.detector_classes)
    parser.add_argument("--grasp-model", default=shipped.grasp_model)
    parser.add_argument(
        "--approach",
        action="store_true",
        help="error vs tool-to-target distance along JTP plans (--n layouts)",
    )
    parser.add_argument(
        "--depth-noise",
        choices=DEPTH_NOISE_MODELS,
        default="d435",
        help="the camera's depth model (sim_bridge's depth_noise)",
    )
    args = parse_args(parser, argv)
    params = replace(
        shipped,
        detector_model=args.detector,
        detector_region_model=args.region_detector,
        detector_classes=args.classes,
        grasp_model=args.grasp_model,
        threads=args.threads,
    )
    pipeline, models = build_pipeline(params)
    if args.approach:
        bins = evaluate_approach(pipeline, n=args.n, seed=args.seed, depth_noise=args.depth_noise)
        out = {
            "layouts": args.n,
            "seed": args.seed,
            "scenario": "static",
            "bins": bins,
            "models": {m.role: m.line() for m in models},
        }
    else:
        summary = evaluate(pipeline, n=args.n, seed=args.seed, depth_noise=args.depth_noise)
        out = {
            "stages_ms": summary.stages_ms,
            "total_ms_median": summary.total_ms_median,
            "total_ms_p90": summary.total_ms_p90,
            "n": summary.n,
            "recall": summary.recall,
            "position_error_median_m": summary.position_error_median_m,
            "roll_error_median_deg": summary.roll_error_median_deg,
            "threads": args.threads,
            "image": "640x480",
            "models": {m.role: m.line() for m in models},
            "samples": [asdict(s) for s in summary.samples],
        }
    out["depth_noise"] = args.depth_noise
    write_results(out, args.json, show=lambda r: {k: v for k, v in r.items() if k != "samples"})
    return 0


if __name__ == "__main__":
    sys.exit(main())
