"""`grasp_scenario`: one grasp episode (or a batch) of the paper's scenarios in MuJoCo.

``grasp_scenario run --scenario dts --seed 3`` starts the whole graph through grasp_launch
(sim_bridge, gdc, jtp, both controllers), asks GDC for the supply bag and records the episode
from the simulator's ground truth: success (the bag lifted >= 10 cm and held for 2 s), time to
grasp, the visibility ratio theta = t_in / t (eq. 26, real camera pose from FK of the measured
joints and the true base pose), replans, the final grasp error, the EE reference vs actual and
the hip heights over time. ``batch`` runs N seeds and writes the statistics as JSON.
Ground truth is read here for evaluation only; no control node sees it.

This module is the command line; the work is in ``episode_runner`` (one episode),
``episode_recorder``, ``episode_result``, ``episode_graph``, ``scenario_batch`` and
``scenario_summary``.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from dataclasses import asdict
from pathlib import Path

from grasp_eval.episode_graph import (
    ALL_NODES,
    DEFAULT_TIMEOUT_S,
    DISCOVERY_RANGES,
    FAR_TIMEOUT_S,
    Faults,
    episode_timeout,
)
from grasp_eval.episode_record import write_episode
from grasp_eval.episode_runner import run_episode, run_share
from grasp_eval.scenario_batch import (
    BENCH_DISTRACTORS,
    REALTIME_CORES_PER_EPISODE,
    realtime_workers_crowd,
    run_batch,
    run_bench,
    split_baseline_label,
)
from grasp_eval.scenario_summary import episode_line
from grasp_launch.launch import LaunchError, ParamOverride, parse_node_list
from quadruped_grasp import names
from quadruped_grasp.cli_common import REQUIRED, add_options, parse_args
from quadruped_grasp.nodes import NODES_BY_NAME
from quadruped_grasp.results import write_results
from sim_bridge.scenarios import MAX_DISTRACTORS, SCENARIOS

# clear (issue 33): a world of several bags, scored by its clearing figures (one start of
# jtp/clear/start, until no bag is left: grasp_eval.clearing_record)
EPISODE_SCENARIOS = tuple(s for s in SCENARIOS if s != "idle")
PARAM_HELP = "override a node parameter for the episodes (repeatable), e.g. gdc:d_min:=0.25"


def _stop_on_sigterm() -> None:
    """SIGTERM (a timeout, a CI runner) stops like Ctrl-C: the episode's graph is shut down in
    run_episode's ``finally`` instead of outliving this process."""

    def handler(signum, _frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, handler)


def _add_episode_options(p: argparse.ArgumentParser) -> None:
    """The options of ``run``, ``batch`` and ``bench``: how each episode runs and its faults."""
    add_options(
        p,
        seed=0,
        mode="lockstep",
        json=None,
        domain=None,
        help={
            "domain": "ROS_DOMAIN_ID of the episode's graph (default: 91 + pid %% 9; give "
            "distinct ones to runs side by side)"
        },
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=None,
        help=f"sim seconds per episode (default {DEFAULT_TIMEOUT_S:g}; far scenarios "
        f"{FAR_TIMEOUT_S:g})",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="batch/bench: episodes in N local processes, each graph on a ROS domain of its "
        "own (--domain + slot, default 100 + slot)",
    )
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="batch/bench: episodes as tasks on a Ray cluster: auto (the one `ray start` made "
        "here), local (a private one), HOST:PORT or ray://HOST:10001",
    )
    p.add_argument(
        "--ray-cpus",
        type=float,
        default=1.0,
        metavar="C",
        help="CPUs Ray reserves per episode (default 1; 2 for real time)",
    )
    p.add_argument(
        "--gdc-restart",
        type=float,
        metavar="T",
        help="fault: stop gdc T sim s after jtp's first plan, start it again 2 s later",
    )
    p.add_argument(
        "--squeeze",
        action="store_true",
        help="the graph on one core beside a busy process (about a machine 3x slower per "
        "core; grasp_eval.squeeze)",
    )
    p.add_argument(
        "--kill",
        metavar="NODE:T",
        help="fault: SIGKILL NODE T sim s after jtp's first plan (its launcher respawns it)",
    )
    p.add_argument(
        "--drop-frames",
        type=float,
        default=0.0,
        metavar="RATE",
        help="fault: share of camera frames never published",
    )
    p.add_argument(
        "--hide-target",
        type=float,
        nargs=2,
        metavar=("T0", "T1"),
        help="fault: the target is invisible to the camera from T0 to T1",
    )
    p.add_argument(
        "--param", action="append", default=[], metavar="NODE:NAME:=VALUE", help=PARAM_HELP
    )
    p.add_argument(
        "--distractors",
        type=int,
        default=None,
        metavar="N",
        help="objects of the detector's other classes behind the target, 0-4 "
        f"(default {BENCH_DISTRACTORS} for bench, 0 otherwise)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="grasp_scenario", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="one episode")
    batch = sub.add_parser("batch", help="N episodes, statistics as JSON")
    bench = sub.add_parser("bench", help="batch of each of static, dts, dbs, dtbs (make bench)")
    share = sub.add_parser(
        "share",
        help="the other share of a graph split over hosts (run --nodes on the host with "
        "sim_bridge)",
    )
    for p in (run, batch):
        p.add_argument("--scenario", choices=EPISODE_SCENARIOS, default="dts")
    for p in (run, batch, bench):
        _add_episode_options(p)
    for p in (batch, bench):
        p.add_argument(
            "--keep-failed",
            type=Path,
            metavar="DIR",
            help="write each failed episode's record (episode.json: trace, phases, "
            "diagnostics; trajectory.png) to DIR/<scenario>_<seed>/",
        )
    for p in (run, share):
        p.add_argument(
            "--namespace",
            metavar="NS",
            help="the graph (and the recorder) in namespace NS, e.g. /robot1",
        )
        p.add_argument(
            "--discovery",
            choices=DISCOVERY_RANGES,
            default=None,
            help="ROS_AUTOMATIC_DISCOVERY_RANGE (default localhost; subnet with --nodes)",
        )
    add_options(run, log_dir=None)
    run.add_argument(
        "--nodes",
        default=",".join(ALL_NODES),
        metavar="A,B",
        help="the nodes this host starts (sim_bridge among them); the others run elsewhere "
        "(grasp_scenario share)",
    )
    run.add_argument(
        "--record",
        type=Path,
        metavar="DIR",
        help="write the wrist-camera video (MP4, PNG strip without an encoder), the Fig. 11 "
        "plot of EE reference vs actual and hip heights, and episode.json to DIR",
    )
    batch.add_argument("--episodes", type=int, default=20)
    bench.add_argument(
        "--scenarios",
        default="static,dts,dbs,dtbs",
        help="comma-separated (the paper's four; far,far-dtbs: walking)",
    )
    bench.add_argument("--episodes", type=int, default=20, help="per scenario")
    bench.add_argument(
        "--baseline-param",
        action="append",
        default=[],
        metavar="NODE:NAME:=VALUE",
        help="run each scenario's seeds again with these overrides too (the baseline, "
        "repeatable), e.g. jtp:whole_body:=false; LABEL=NODE:NAME:=VALUE groups overrides into "
        "baselines by label, each run beside the batch (e.g. nearest=jtp:choice_policy:=nearest "
        "home_arm=jtp:gaze:=false)",
    )
    add_options(share, mode="lockstep", log_dir=None, domain=REQUIRED)
    share.add_argument("--duration", type=float, metavar="S", help="stop after S wall seconds")
    share.add_argument("--nodes", required=True, metavar="A,B", help="e.g. gdc,jtp")
    share.add_argument("--param", action="append", default=[], metavar="NODE:NAME:=VALUE")
    return parser


def _faults(args: argparse.Namespace, parser: argparse.ArgumentParser) -> Faults:
    """The faults of ``--kill``, ``--gdc-restart``, ``--drop-frames`` and ``--hide-target``."""
    kill = None
    if args.kill:
        node, _, when = args.kill.partition(":")
        try:
            kill = (node, float(when))
        except ValueError:
            parser.error(f"--kill {args.kill}: NODE:T, e.g. jtp:1.0")
        if node not in NODES_BY_NAME or node == names.SIM_BRIDGE_NODE:
            parser.error(
                f"--kill {args.kill}: one of the respawning nodes "
                f"({', '.join(n for n in NODES_BY_NAME if n != names.SIM_BRIDGE_NODE)})"
            )
    return Faults(
        kill=kill,
        gdc_stop_at=args.gdc_restart,
        camera_drop_rate=args.drop_frames,
        hide_target=tuple(args.hide_target) if args.hide_target else None,
    )


def _episode_params(args: argparse.Namespace, parser: argparse.ArgumentParser) -> tuple[str, ...]:
    """``--param`` and the distractors as node parameters, each checked (``--baseline-param``
    too): NODE:NAME:=VALUE with a node of the graph."""
    if args.distractors is None:
        args.distractors = BENCH_DISTRACTORS if args.command == "bench" else 0
    if not 0 <= args.distractors <= MAX_DISTRACTORS:
        parser.error(f"--distractors {args.distractors}: 0..{MAX_DISTRACTORS}")
    params = tuple(args.param)
    if args.distractors:
        params += (f"sim_bridge:distractors:={args.distractors}",)
    if args.domain is not None and not 0 <= args.domain <= 232:
        parser.error(f"--domain {args.domain}: a ROS domain id is 0..232")
    baseline = tuple(split_baseline_label(i)[1] for i in getattr(args, "baseline_param", ()))
    for item in params + baseline:
        try:
            node = ParamOverride.parse(item).node
        except LaunchError as exc:
            parser.error(str(exc))
        if node not in ALL_NODES:
            parser.error(f"--param {item!r}: NODE:NAME:=VALUE with NODE one of {ALL_NODES}")
    return params


def _check_fan_out(args: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    """Refuse a batch's ``--workers``, ``--ray`` and ``--squeeze`` that cannot go together."""
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    if args.squeeze and (args.workers > 1 or args.ray):
        parser.error(
            "--squeeze runs one graph on one core: one episode at a time (no --workers, no --ray)"
        )
    if args.mode == "realtime" and args.workers > 1 and realtime_workers_crowd(args.workers):
        parser.error(
            f"--mode realtime --workers {args.workers}: a real-time graph needs about "
            f"{REALTIME_CORES_PER_EPISODE} cores and this machine has {os.cpu_count()}; episodes "
            "side by side would measure each other (run them one at a time, or on Ray with "
            "--ray-cpus 2)"
        )
    if args.ray and args.workers > 1:
        parser.error("--ray and --workers: Ray schedules the episodes (give --ray-cpus)")
    if args.ray_cpus <= 0:
        parser.error("--ray-cpus must be > 0")


def _run(
    args: argparse.Namespace,
    parser: argparse.ArgumentParser,
    nodes: tuple[str, ...],
    faults: Faults,
    params: tuple[str, ...],
) -> int:
    """``grasp_scenario run``: one episode, its line, its record and JSON; 0 when it lifted."""
    split = set(nodes) != set(ALL_NODES)
    try:
        r = run_episode(
            args.scenario,
            args.seed,
            episode_timeout(args.scenario, args.timeout),
            mode=args.mode,
            log_dir=args.log_dir,
            record_dir=args.record,
            faults=faults,
            extra_params=params,
            domain=args.domain,
            namespace=args.namespace,
            nodes=nodes,
            discovery=args.discovery or ("subnet" if split else "localhost"),
            squeeze=args.squeeze,
        )
    except ValueError as exc:
        parser.error(str(exc))
    print(episode_line(r))
    if args.record:
        written = write_episode(r, args.record)
        videos = sorted(str(p) for p in args.record.glob("*.mp4")) + sorted(
            str(p) for p in args.record.glob("*_strip.png")
        )
        print("recorded: " + ", ".join([*videos, *(str(p) for p in written)]))
    write_results(asdict(r), args.json, show=None)
    return 0 if r.success else 1


def main(argv=None) -> int:
    _stop_on_sigterm()
    parser = build_parser()
    args = parse_args(parser, argv)
    try:
        nodes = tuple(parse_node_list(args.nodes)) if args.command in ("run", "share") else ()
    except LaunchError as exc:
        parser.error(f"--nodes: {exc}")
    if args.command == "share":
        try:
            return run_share(
                nodes,
                args.mode,
                args.domain,
                args.discovery or "subnet",
                tuple(args.param),
                namespace=args.namespace,
                duration_s=args.duration,
                log_dir=args.log_dir,
            )
        except ValueError as exc:
            parser.error(str(exc))
    faults = _faults(args, parser)
    params = _episode_params(args, parser)
    if args.command == "run":
        return _run(args, parser, nodes, faults, params)
    _check_fan_out(args, parser)
    if args.command == "batch":
        out = run_batch(args.scenario, args, faults, params)
        out["params"] = list(params)
    else:
        scenarios = [n for n in args.scenarios.split(",") if n]
        if not scenarios or set(scenarios) - set(EPISODE_SCENARIOS):
            parser.error(
                f"--scenarios {args.scenarios!r}: a comma-separated list of {EPISODE_SCENARIOS}"
            )
        out = run_bench(scenarios, args, faults, params)
    write_results(out, args.json, summary_line=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
