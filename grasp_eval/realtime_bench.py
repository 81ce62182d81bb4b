"""``make bench`` real-time figures (issue 29): what the whole graph costs and how it keeps time,
idle and squeezed, with the drive interface and with the effort interface beside it, in one run
(results/realtime.json).

Each case runs the graph (sim_bridge paced to the wall clock on its own clock, both controllers,
gdc, jtp; the camera at 15 Hz in its own process) through a dts episode with the episode
recorder of ``grasp_scenario`` in this process. Over a fixed window after the first joint state
(20 s of wall time) the CPU of every process is read from /proc and divided by the wall time
(cores) and by the sim time that passed (CPU s per sim s: what real time costs, however fast
the sim ran); at its end each node's /diagnostics: the real-time factor, missed and dropped
periods, the state-to-command latency at the drives (wall and sim), the controllers' delay
estimate, the camera's skipped frames, gdc's frame rate, and whether the robot fell (the
recorder's ground truth). The cases:

- ``drive`` (the default) and ``effort`` (the PID across the middleware), each idle and
  ``squeezed`` (grasp_eval.squeeze: the graph on one core beside a busy process, about a
  machine 3x slower per core);
- optionally (``--executors``) the same with rclpy's Python executor (the EventsExecutor's
  baseline).

Lockstep: one perception-in-the-loop episode; its real-time factor is the sim time over the
wall time from the first state to the end.

    python -m grasp_eval.realtime_bench --json results/realtime.json
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from std_msgs.msg import String

from grasp_eval.episode_graph import ALL_NODES
from grasp_eval.episode_recorder import EpisodeRecorder
from grasp_eval.episode_runner import run_episode
from grasp_eval.graph import CAMERA_PROCESS, graph_processes, launch_graph, stop_graph
from grasp_eval.squeeze import Squeeze
from grasp_launch.launch import with_dds_profile
from quadruped_grasp import names
from quadruped_grasp.camera import camera_fovy_deg
from quadruped_grasp.cli_common import add_options, command_line, parse_args
from quadruped_grasp.results import write_results
from quadruped_grasp.ros.entry import EXECUTOR_ENV, make_executor
from quadruped_grasp.wire import Phase

CLK_TCK = os.sysconf("SC_CLK_TCK")
DIAG_KEYS = (
    "missed_periods",
    "state_lag_p50_ms",
    "state_lag_p99_ms",
    "state_lag_max_ms",
    "compute_p50_ms",
    "compute_p99_ms",
    "delay_estimate_ms",
    "real_time_factor",
    "step_late_p99_ms",
    "camera_skipped_frames",
)


def _cpu_ticks(pid: int) -> int | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return int(fields[11]) + int(fields[12])  # utime + stime


def _rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


def measure_realtime(
    scenario: str,
    seed: int,
    window_s: float,
    executor: str,
    domain: int,
    extra_params: tuple[str, ...] = (),
    sample_s: float = 0.5,
    squeeze: bool = False,
) -> dict:
    """One real-time episode's graph, ``window_s`` of it measured (see the module docstring)."""
    with contextlib.ExitStack() as stack:
        sq = stack.enter_context(Squeeze()) if squeeze else None
        out = _measure_realtime(
            scenario,
            seed,
            window_s,
            executor,
            domain,
            extra_params,
            sample_s,
            tuple(sq.prefix()) if sq else (),
        )
        out["squeeze"] = sq.record() if sq else None
        return out


def _measure_realtime(
    scenario, seed, window_s, executor, domain, extra_params, sample_s, prefix
) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env[EXECUTOR_ENV] = executor
    with_dds_profile(env)
    params = [
        f"sim_bridge:scenario:={scenario}",
        f"sim_bridge:seed:={seed}",
        "gdc:image_reliability:=reliable",
        *extra_params,
    ]
    graph = launch_graph("realtime", params, env=env, nodes=ALL_NODES, prefix=prefix)
    context = Context()
    saved = os.environ.get(EXECUTOR_ENV)
    os.environ[EXECUTOR_ENV] = executor  # the recorder in this process, like the nodes
    with_dds_profile(os.environ)
    rclpy.init(context=context, domain_id=domain)
    rec = EpisodeRecorder(camera_fovy_deg(), context=context)
    diag: dict[str, dict[str, str]] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            node = status.name.split(":")[0]
            diag[node] = {kv.key: kv.value for kv in status.values}
            diag[node]["_level"] = str(int.from_bytes(status.level, "little"))

    rec.create_subscription(DiagnosticArray, names.DIAGNOSTICS, on_diag, 10)
    ex = make_executor(context)
    ex.add_node(rec)
    rec.target_pub.publish(String(data="supply_bag"))
    try:
        deadline = time.monotonic() + 120.0
        while rec.first_state_wall is None or len(graph_processes(graph.pid)) < len(ALL_NODES):
            if time.monotonic() > deadline or graph.poll() is not None:
                raise RuntimeError("the real-time graph did not come up")
            ex.spin_once(timeout_sec=0.05)
        deadline = time.monotonic() + 30.0
        while CAMERA_PROCESS not in graph_processes(graph.pid, camera=True):
            if time.monotonic() > deadline:
                break
            ex.spin_once(timeout_sec=0.05)
        procs = graph_processes(graph.pid, camera=True)
        # (wall, episode time, own CPU s, per-node CPU ticks) every sample_s
        samples = [(time.monotonic(), rec.now, time.process_time(), _ticks(procs))]
        while samples[-1][0] - samples[0][0] < window_s:
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() - samples[-1][0] >= sample_s:
                samples.append((time.monotonic(), rec.now, time.process_time(), _ticks(procs)))
        rss = {n: round(_rss_mb(p), 1) for n, p in procs.items()}
        ex.spin_once(timeout_sec=1.2)  # the next round of diagnostics
    finally:
        ex.shutdown()
        rec.destroy_node()
        context.try_shutdown()
        stop_graph(graph)
        if saved is None:
            os.environ.pop(EXECUTOR_ENV, None)
        else:
            os.environ[EXECUTOR_ENV] = saved
    cpu, wall, recorder = _usage(samples[0], samples[-1])
    sim_s = samples[-1][1] - samples[0][1]
    # the part with perception at work: from the first grasp pose to the last jaw closing
    closing = [t for t, p in rec.phases if p == Phase.CLOSING]
    active = None
    if rec.first_detection is not None and closing:
        inside = [s for s in samples if rec.first_detection <= s[1] <= closing[-1]]
        if len(inside) >= 2:
            a_cpu, a_wall, a_rec = _usage(inside[0], inside[-1])
            active = {
                "episode_time_s": [round(inside[0][1], 2), round(inside[-1][1], 2)],
                "cpu_percent": a_cpu,
                "graph_cores": round(sum(a_cpu.values()) / 100.0, 3),
                "recorder_cpu_percent": a_rec,
            }
    graph_total = sum(cpu.values())
    per_sim = {n: round(v / 100.0 * wall / sim_s, 3) for n, v in cpu.items()} if sim_s > 0 else {}
    return {
        "executor": executor,
        "params": list(extra_params),
        "window_s": round(wall, 2),
        "sim_s": round(sim_s, 2),
        "real_time_factor": round(sim_s / wall, 3) if wall > 0 else None,
        "fell": rec.fallen()
        or any(
            v.get("fell", "none") != "none" for k, v in diag.items() if k == names.SIM_BRIDGE_NODE
        ),
        "cpu_percent": cpu,
        "cpu_s_per_sim_s": per_sim,
        "graph_cpu_s_per_sim_s": round(sum(per_sim.values()), 3),
        "graph_cores": round(graph_total / 100.0, 3),
        "recorder_cpu_percent": recorder,
        "graph_and_recorder_cores": round((graph_total + recorder) / 100.0, 3),
        "perception_active": active,
        "rss_mb": rss,
        "phases": [p for _, p in rec.phases],
        "diagnostics": {
            node: {
                k: v
                for k, v in values.items()
                if k in DIAG_KEYS
                or "latency" in k
                or "fallback" in k
                or k == "_level"
                or k.startswith("real_time")
                or k in ("dropped_periods", "frame_rate_hz", "fell")
            }
            for node, values in diag.items()
        },
    }


def _ticks(procs: dict[str, int]) -> dict[str, int | None]:
    return {n: _cpu_ticks(p) for n, p in procs.items()}


def _usage(a, b) -> tuple[dict[str, float], float, float]:
    """(per-node CPU %, wall s, this process's CPU %) between two samples."""
    wall = b[0] - a[0]
    cpu = {
        n: round(100.0 * (b[3][n] - a[3][n]) / CLK_TCK / wall, 1)
        for n in a[3]
        if a[3][n] is not None and b[3].get(n) is not None
    }
    return cpu, wall, round(100.0 * (b[2] - a[2]) / wall, 1)


def measure_lockstep(scenario: str, seed: int) -> dict:
    r = run_episode(scenario, seed, mode="lockstep")
    return {
        "scenario": scenario,
        "seed": seed,
        "outcome": r.outcome,
        "sim_s": round(r.sim_time_s, 2),
        "wall_running_s": round(r.wall_running_s, 2),
        "wall_total_s": round(r.wall_time_s, 2),
        "real_time_factor": round(r.real_time_factor, 3),
        "perception_waits": {
            k: v
            for k, v in r.diagnostics.get(f"{names.SIM_BRIDGE_NODE}: simulation", {}).items()
            if k.startswith("perception")
        },
    }


INTERFACES = {
    "drive": (),
    "effort": (
        "leg_controller:command_interface:=effort",
        "arm_controller:command_interface:=effort",
    ),
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_options(parser, json=Path("results/realtime.json"), seed=7)
    parser.add_argument("--scenario", default="dts")
    parser.add_argument("--window", type=float, default=20.0, help="wall s measured")
    parser.add_argument("--no-effort", action="store_true", help="skip the effort interface")
    parser.add_argument("--no-squeeze", action="store_true", help="skip the squeezed runs")
    parser.add_argument(
        "--executors",
        action="store_true",
        help="also rclpy's Python executor (the EventsExecutor's baseline)",
    )
    args = parse_args(parser, argv)
    s = (args.scenario, args.seed, args.window)
    cases = [("drive", "events", False)]
    if not args.no_effort:
        cases.append(("effort", "events", False))
    if not args.no_squeeze:
        cases += [(i, "events", True) for i, *_ in list(cases)]
    if args.executors:
        cases.append(("drive", "single", False))
    runs = {}
    for k, (interface, executor, squeeze) in enumerate(cases):
        name = f"{interface}{'_squeezed' if squeeze else ''}{'_python_executor' if executor == 'single' else ''}"
        runs[name] = measure_realtime(*s, executor, 91 + k, INTERFACES[interface], squeeze=squeeze)
        r = runs[name]
        print(
            f"{name:28s} rtf {r['real_time_factor']}  graph {r['graph_cpu_s_per_sim_s']} CPU s "
            f"per sim s  fell {r['fell']}",
            flush=True,
        )
    out = {
        "command": command_line("python -m grasp_eval.realtime_bench", argv),
        "realtime": runs,
        "lockstep": measure_lockstep(args.scenario, 0),
        "load_average_at_end": list(os.getloadavg()),
    }
    for base in ("effort", "effort_squeezed"):
        now = base.replace("effort", "drive")
        if base in runs and now in runs:
            out[f"{now}_over_{base}_cpu"] = round(
                runs[now]["graph_cpu_s_per_sim_s"] / max(runs[base]["graph_cpu_s_per_sim_s"], 1e-9),
                3,
            )
    write_results(out, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
