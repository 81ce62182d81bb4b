"""``jtp_bench``: the paper's JTP experiments (Fig. 9, Table 4) and the solver timings.

    python -m grasp_eval.jtp_bench sweep      --json results/jtp_sweep.json      (Fig. 9)
    python -m grasp_eval.jtp_bench visibility --json results/jtp_visibility.json (Table 4)
    python -m grasp_eval.jtp_bench timing     --json results/jtp_timing.json

Progress goes to stderr; the JSON is written at the end (and on a time limit, marked
``"complete": false``). See docs/jtp.md for the protocols.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from grasp_eval.baselines import ArmValidity, PlannerFailure, plan_baseline
from grasp_eval.ground_truth import GroundTruthGrasp
from grasp_eval.kinematic_sim import EpisodeResult, evaluate_path, in_view, run_ours
from jtp_planner.algorithm1 import PlanningError
from jtp_planner.kinematics import ArmKinematics, GraspPose
from jtp_planner.planner import JointTrajectoryPlanner
from jtp_planner.planner_config import PlannerConfig
from jtp_planner.squat import DexterousWorkspace
from jtp_planner.visibility import VisibilityConfig, VisibilityOptimizer
from quadruped_grasp import names
from quadruped_grasp.camera import camera_fovy_deg
from quadruped_grasp.cli_common import add_options, parse_args
from quadruped_grasp.grasp_pose import approach_yaw
from quadruped_grasp.results import write_results
from quadruped_grasp.robot_model import ARM_HOME, NOMINAL_TORSO_HEIGHT
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.world_model import target_half_height

TABLE_Z = -0.35  # the sorting box's bag centre in {O_0} with the robot standing (sim_bridge)
OBJECT_HALF_HEIGHT = target_half_height()
BASELINES = ("astar", "rrt", "rrtstar")


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def home_theta() -> np.ndarray:
    return np.array([ARM_HOME[j] for j in names.ARM_JOINTS])


# --- Fig. 9 -----------------------------------------------------------------------------------
def sweep_points(ws: DexterousWorkspace, step: float, h_min: float, h_max: float):
    """Targets on D's lower plane every ``step`` in X-Y, the tool ``h`` above them (Fig. 9a)."""
    xy = ws.horizontal_grid(step)
    hs = np.arange(h_min, h_max + 1e-9, step)
    hs = hs[ws.z_min + hs <= ws.z_max + 1e-9]
    targets = np.column_stack([np.repeat(xy, len(hs), axis=0), np.full(len(xy) * len(hs), 0.0)])
    targets[:, 2] = ws.z_min
    heights = np.tile(hs, len(xy))
    return targets, heights


def hover_waypoints(kin: ArmKinematics, targets: np.ndarray, heights: np.ndarray):
    """Unoptimised waypoints: the tool straight above each target, pointing down, roll 0."""
    tool = targets.copy()
    tool[:, 2] += heights
    thetas, reach = kin.ik_candidates(tool, -math.pi / 2, 0.0, approach_yaw(tool[:, 0], tool[:, 1]))
    ok = reach & kin.within_limits(thetas)
    branch = np.argmax(ok, axis=1)  # the first valid branch: base yaw = eq. 13, elbow up
    return thetas[np.arange(len(tool)), branch], ok.any(axis=1)


def cmd_sweep(args) -> int:
    kin = ArmKinematics()
    ws = DexterousWorkspace()
    fov = args.fov if args.fov is not None else camera_fovy_deg()
    opt = VisibilityOptimizer(kin, VisibilityConfig(fov_deg=fov))
    targets, heights = sweep_points(ws, args.step, args.h_min, args.h_max)
    total = len(targets)
    if args.limit and args.limit < total:
        idx = np.sort(np.random.default_rng(args.seed).choice(total, args.limit, replace=False))
        targets, heights = targets[idx], heights[idx]
    thetas, reachable = hover_waypoints(kin, targets, heights)
    _log(
        f"sweep: {len(targets)} of {total} points, FOV {fov:.1f} deg, "
        f"{int((~reachable).sum())} without a hover IK"
    )
    t0 = time.perf_counter()
    in_fov = np.zeros(len(targets), dtype=bool)
    before = np.zeros(len(targets), dtype=bool)
    done = np.zeros(len(targets), dtype=bool)
    fallbacks = 0
    half = opt.config.half_angle
    next_report = t0 + 10.0
    for i in range(len(targets)):
        if not reachable[i]:
            done[i] = True
            continue
        res = opt.process(thetas[i], targets[i], force=True)  # solve eq. 22 at every point
        before[i] = res.angle_before <= half
        in_fov[i] = res.angle_after <= half + 1e-9
        fallbacks += res.status.value == "fallback"
        done[i] = True
        now = time.perf_counter()
        if now >= next_report:
            next_report = now + 10.0
            _log(
                f"  {i + 1}/{len(targets)} ({100 * (i + 1) / len(targets):.0f} %), "
                f"{int((done & ~in_fov).sum())} outside so far, {now - t0:.0f} s"
            )
        if args.max_seconds and now - t0 > args.max_seconds:
            _log(f"  time limit {args.max_seconds:.0f} s reached at {i + 1} points")
            break
    elapsed = time.perf_counter() - t0
    n = int(done.sum())
    fail = done & ~in_fov
    data = {
        "points": n,
        "in_fov": int((done & in_fov).sum()),
        "ratio": float((done & in_fov).sum() / max(n, 1)),
        "fov_deg": float(fov),
        "fov_kind": "vertical",
        "in_fov_before_optimisation": int((done & before).sum()),
        "fallbacks": int(fallbacks),
        "grid_points_total": int(total),
        "complete": bool(n == len(targets) and (not args.limit or args.limit >= total)),
        "step_m": args.step,
        "target_z_m": ws.z_min,
        "height_range_m": [args.h_min, args.h_max],
        "workspace": {
            "r_m": [ws.r_min, ws.r_max],
            "azimuth_deg": math.degrees(ws.azimuth_max),
            "z_m": [ws.z_min, ws.z_max],
        },
        "elapsed_s": round(elapsed, 2),
        "ms_per_point": round(1e3 * elapsed / max(n, 1), 3),
        "failures": [
            [*targets[i].round(3).tolist(), round(float(heights[i]), 3)]
            for i in np.flatnonzero(fail)[:50]
        ],
    }
    if args.png:
        _plot_sweep(args.png, targets[done], heights[done], fail[done], fov)
        data["png"] = args.png
    write_results(data, args.json)
    return 0


def _plot_sweep(path: str, targets, heights, fail, fov) -> None:
    """Fig. 9: (a) all points coloured, (b-d) failure counts projected on each plane."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(18, 4.8))
    ax = fig.add_subplot(1, 4, 1, projection="3d")
    ok = ~fail
    ax.scatter(targets[ok, 0], targets[ok, 1], heights[ok], s=0.3, c="tab:blue", alpha=0.15)
    ax.scatter(targets[fail, 0], targets[fail, 1], heights[fail], s=8, c="red")
    ax.set(xlabel="X (m)", ylabel="Y (m)", zlabel="h (m)")
    ax.set_title(
        f"(a) FOV {fov:.0f} deg: {int(ok.sum())} in view, {int(fail.sum())} not", fontsize=10
    )
    planes = [
        ((0, 1), "X (m)", "Y (m)", "(b) X-Y"),
        ((0, 2), "X (m)", "h: EE height above target (m)", "(c) X-h"),
        ((1, 2), "Y (m)", "h: EE height above target (m)", "(d) Y-h"),
    ]
    coords = np.column_stack([targets[:, 0], targets[:, 1], heights])
    for k, ((i, j), xl, yl, title) in enumerate(planes):
        ax2 = fig.add_subplot(1, 4, k + 2)
        ax2.scatter(coords[:, i], coords[:, j], s=0.2, c="lightgray")
        if fail.any():
            h = ax2.hist2d(coords[fail, i], coords[fail, j], bins=30, cmin=1, cmap="Reds")
            fig.colorbar(h[3], ax=ax2, label="unsolved points")
        ax2.set(xlabel=xl, ylabel=yl, title=title + ("" if fail.any() else " (no failures)"))
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --- Table 4 ----------------------------------------------------------------------------------
def table4_cases(kins, positions: int, grasps: int, seed: int, ws: DexterousWorkspace):
    """Seeded (start, grasp) pairs: targets in D on the table, visible at 60 deg from the start
    with every camera model in ``kins`` (t of eq. 26 starts at the first detection)."""
    kin = kins[0]
    rng = np.random.default_rng(seed)
    home = home_theta()
    cases = []
    attempts = 0
    while len(cases) < positions * grasps:
        attempts += 1
        if attempts > 10000 * positions:
            raise RuntimeError("could not place the Table 4 targets")
        r = rng.uniform(ws.r_min, ws.r_max)
        a = rng.uniform(-ws.azimuth_max, ws.azimuth_max)
        target = np.array([r * math.cos(a), r * math.sin(a), TABLE_Z])
        group = []
        for _ in range(grasps):
            for _try in range(50):
                start = np.clip(
                    home + rng.normal(0.0, 0.05, 5), kin.geometry.lower, kin.geometry.upper
                )
                grasp = GraspPose.top_down(*target, roll=float(rng.uniform(-1.5, 1.5)))
                seen = all(bool(in_view(k, start, target, 60.0)) for k in kins)
                if seen and kin.solve_ik(grasp, seed=start).ok:
                    group.append((start, grasp))
                    break
        if len(group) == grasps:
            cases.extend(group)
    return cases


def cmd_visibility(args) -> int:
    fovs = [float(f) for f in args.fovs]
    ws = DexterousWorkspace()
    models = ("offset", "tool_axis") if args.camera == "both" else (args.camera,)
    kins = {m: ArmKinematics(camera_on_tool_axis=(m == "tool_axis")) for m in models}
    validity = ArmValidity(floor_z=TABLE_Z - OBJECT_HALF_HEIGHT)
    cases = table4_cases(list(kins.values()), args.positions, args.grasps, args.seed, ws)
    _log(f"visibility: {len(cases)} episodes x {len(fovs)} FOVs, cameras {', '.join(models)}")
    results: dict[str, dict[str, list[EpisodeResult]]] = {m: {} for m in models}
    # Variant: centre the target at every waypoint with d >= d_min (eq. 17's aim), not only
    # when it has left the view (Algorithm 1 step 7, the default).
    centred = PlannerConfig.flat(trigger_fraction=0.0)
    failures: dict[str, int] = {}
    t0 = time.perf_counter()
    for c, (start, grasp) in enumerate(cases):
        goal = kins[models[0]].solve_ik(grasp, seed=start).theta
        for name in BASELINES:
            try:
                path = plan_baseline(kins[models[0]], validity, start, goal, name, args.seed + c)
            except PlannerFailure as exc:
                failures[name] = failures.get(name, 0) + 1
                _log(f"  {name} failed on episode {c}: {exc}")
                continue
            for m in models:
                for r in evaluate_path(kins[m], name, path, grasp, fovs, validity):
                    results[m].setdefault(name, []).append(r)
        for m in models:
            variants = [("ours", None)]
            if m == models[0] and not args.no_variants:
                variants.append(("ours_centred", centred))
            for label, pcfg in variants:
                for fov in fovs:
                    r = run_ours(kins[m], start, grasp, fov, validity, pcfg)
                    results[m].setdefault(label, []).append(r)
                    if not r.reached:
                        failures[label] = failures.get(label, 0) + 1
        _log(f"  episode {c + 1}/{len(cases)}, {time.perf_counter() - t0:.0f} s")
        if args.max_seconds and time.perf_counter() - t0 > args.max_seconds:
            _log(f"  time limit reached after {c + 1} episodes")
            break

    def table(m: str, labels=("ours", *BASELINES)) -> dict[str, list[float]]:
        out = {}
        for name in labels:
            rows = results[m].get(name, [])
            out[name] = [
                round(100.0 * float(np.mean([r.ratio for r in rows if r.fov_deg == f])), 2)
                if any(r.fov_deg == f for r in rows)
                else None
                for f in fovs
            ]
        return out

    def extra(m: str, attr: str) -> dict[str, float]:
        return {
            name: round(float(np.mean([getattr(r, attr) for r in rows])), 3)
            for name, rows in results[m].items()
        }

    def loss_split(m: str, attr: str) -> dict[str, list[float]]:
        """Mean share (%) of each episode spent out of view within / beyond d_min, per FOV:
        with ``table``'s ratio the two add up to 100 %."""
        return {
            name: [
                round(
                    100.0
                    * float(
                        np.mean([getattr(r, attr) / r.duration for r in rows if r.fov_deg == f])
                    ),
                    2,
                )
                if any(r.fov_deg == f for r in rows)
                else None
                for f in fovs
            ]
            for name, rows in results[m].items()
        }

    data = {
        "fov_deg": fovs,
        "ratio": table(models[0]),
        # where ϑ is lost: out of view with the tool within d_min (the final approach that
        # Algorithm 1 does not optimise) or beyond it
        "out_of_view_within_d_min": loss_split(models[0], "out_of_view_near"),
        "out_of_view_beyond_d_min": loss_split(models[0], "out_of_view_far"),
        "unit": "percent",
        "camera_model": models[0],
        "episodes": c + 1,
        "complete": c + 1 == len(cases),
        "planner_failures": failures,
        "mean_duration_s": extra(models[0], "duration"),
        "mean_invalid_time_s": extra(models[0], "invalid_time"),
        "seed": args.seed,
        "elapsed_s": round(time.perf_counter() - t0, 1),
    }
    if "ours_centred" in results[models[0]]:
        data["ratio_variants"] = table(models[0], ("ours_centred",))
    for m in models[1:]:
        data[f"ratio_{m}_camera"] = table(m)
    write_results(data, args.json)
    return 0


# --- timing -----------------------------------------------------------------------------------
def cmd_timing(args) -> int:
    kin = ArmKinematics()
    ws = DexterousWorkspace()
    fov = camera_fovy_deg()
    targets, heights = sweep_points(ws, 0.02, 0.02, 0.22)  # out of view before optimising
    rng = np.random.default_rng(args.seed)
    idx = rng.choice(len(targets), min(args.waypoints, len(targets)), replace=False)
    thetas, ok = hover_waypoints(kin, targets[idx], heights[idx])
    cases = [(thetas[i], targets[idx][i]) for i in range(len(idx)) if ok[i]]
    out = {}
    for grad in ("analytic", "numeric"):
        opt = VisibilityOptimizer(kin, VisibilityConfig(fov_deg=fov, gradient=grad))
        times, in_fov = [], 0
        for theta, target in cases:
            t = time.perf_counter()
            res = opt.process(theta, target, force=True)
            times.append(time.perf_counter() - t)
            in_fov += res.in_view
        out[f"slsqp_{grad}_ms_median"] = round(1e3 * float(np.median(times)), 4)
        out[f"slsqp_{grad}_ms_p90"] = round(1e3 * float(np.percentile(times, 90)), 4)
        out[f"slsqp_{grad}_in_fov"] = int(in_fov)
        _log(f"{grad}: median {out[f'slsqp_{grad}_ms_median']:.3f} ms")
    planner = JointTrajectoryPlanner(PlannerConfig.flat(fov_deg=fov), kin)
    home = home_theta()
    plan_times, optimised = [], []
    for _ in range(args.plans):
        r, a = rng.uniform(ws.r_min, ws.r_max), rng.uniform(-ws.azimuth_max, ws.azimuth_max)
        grasp = GraspPose.top_down(
            r * math.cos(a), r * math.sin(a), TABLE_Z, float(rng.uniform(-1.5, 1.5))
        )
        before = planner.stats.visibility.optimised + planner.stats.visibility.improved
        t = time.perf_counter()
        planner.plan_from(home, grasp)
        plan_times.append(time.perf_counter() - t)
        optimised.append(
            planner.stats.visibility.optimised + planner.stats.visibility.improved - before
        )
    out.update(
        {
            "plan_ms_median": round(1e3 * float(np.median(plan_times)), 3),
            "plan_ms_p90": round(1e3 * float(np.percentile(plan_times, 90)), 3),
            "plan_waypoints": planner.config.plan.policy.alpha,
            "plan_optimised_waypoints_mean": round(float(np.mean(optimised)), 2),
            "waypoints_timed": len(cases),
            "plans_timed": args.plans,
            "fov_deg": fov,
        }
    )
    out.update(lean_timing(kin, fov, rng, args.plans))
    write_results(out, args.json)
    return 0


def lean_timing(kin: ArmKinematics, fov: float, rng: np.random.Generator, plans: int) -> dict:
    """Whole-body plans (issue 18, item 1): a bag on the ground 1.0-1.2 m from the arm base
    (beyond the squat's reach, the ``reach`` scenario's range and a little either side),
    planned cold (the lean's SLSQP from the stand) and again warm (a replan: from the goal
    before), against the baseline measured beside them: the squat plan of a dbs bag."""
    planner = JointTrajectoryPlanner(PlannerConfig.flat(fov_deg=fov), kin)
    joints = {**standing_joint_positions(), **ARM_HOME}
    planner.on_joint_state(list(joints), list(joints.values()), 0.0)
    truth, home = GroundTruthGrasp(kin.robot), home_theta()
    base = pin.SE3(np.eye(3), np.array([0.0, 0.0, NOMINAL_TORSO_HEIGHT]))

    def bag(x: float, y: float) -> GraspPose:
        return truth.grasp(base, pin.SE3(np.eye(3), np.array([x, y, OBJECT_HALF_HEIGHT])))

    def timed(grasp: GraspPose, lean=None):
        planner.context.episode.lean = lean
        t = time.perf_counter()
        plan = planner.plan_from(home, grasp)
        return time.perf_counter() - t, plan

    cold, warm, squat, failed = [], [], [], 0
    for _ in range(plans):
        y = float(rng.uniform(-0.1, 0.1))
        try:
            dt, plan = timed(bag(float(rng.uniform(1.5, 1.7)), y))
        except PlanningError:
            failed += 1
            continue
        cold.append(dt)
        warm.append(timed(plan.grasp.translated(dx=0.005), plan.torso.goal.pose)[0])
        squat.append(timed(bag(float(rng.uniform(1.10, 1.25)), y))[0])
    planner.context.episode.lean = None

    def ms(values, q):
        return round(1e3 * float(np.percentile(values, q)), 3) if values else None

    return {
        "lean_plan_cold_ms_median": ms(cold, 50),
        "lean_plan_cold_ms_p90": ms(cold, 90),
        "lean_plan_warm_ms_median": ms(warm, 50),
        "lean_plan_warm_ms_p90": ms(warm, 90),
        "squat_plan_ms_median": ms(squat, 50),
        "lean_cold_over_squat": round(float(np.median(cold) / np.median(squat)), 2)
        if cold
        else None,
        "lean_plans_timed": len(cold),
        "lean_plans_failed": failed,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="jtp_bench", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("sweep", help="Fig. 9: eq. 22 over the dexterous workspace")
    add_options(p, json=None, seed=0)
    p.add_argument("--png", default="results/jtp_sweep.png")
    p.add_argument("--fov", type=float, default=None, help="deg (default: the camera's fovy)")
    p.add_argument("--step", type=float, default=0.02)
    p.add_argument("--h-min", type=float, default=0.02)
    p.add_argument("--h-max", type=float, default=0.50)
    p.add_argument("--limit", type=int, default=0, help="random subset of this many points")
    p.add_argument("--max-seconds", type=float, default=1800.0)
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("visibility", help="Table 4: theta = t_in / t for ours and baselines")
    add_options(p, json=None, seed=0)
    p.add_argument("--fovs", nargs="+", default=[150, 120, 90, 60])
    p.add_argument("--positions", type=int, default=20)
    p.add_argument("--grasps", type=int, default=5)
    p.add_argument("--camera", choices=("offset", "tool_axis", "both"), default="both")
    p.add_argument("--no-variants", action="store_true", help="skip the ours_centred row")
    p.add_argument("--max-seconds", type=float, default=3600.0)
    p.set_defaults(func=cmd_visibility)
    p = sub.add_parser("timing", help="SLSQP per waypoint (analytic vs numeric) and plan time")
    add_options(p, json=None, seed=0)
    p.add_argument("--waypoints", type=int, default=500)
    p.add_argument("--plans", type=int, default=50)
    p.set_defaults(func=cmd_timing)
    args = parse_args(parser, argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
