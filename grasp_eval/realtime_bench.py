"""``make bench`` real-time figures: what the whole graph costs and how late it runs, in real time
and in lockstep (results/realtime.json).

Real time: the graph (sim_bridge paced to the wall clock, both controllers, gdc, jtp) runs a dts
episode with the episode recorder of ``grasp_scenario`` in this process; over a fixed window
after the first joint state (20 s) the CPU of every process is read from /proc, and at its end
each node's /diagnostics: missed control periods, the state lag at the controllers and the
state-to-command latency at the drives (p50 / p99 / max), drive fallbacks. The same window is
measured a second time with rclpy's Python SingleThreadedExecutor in every node (the baseline
of the EventsExecutor change), so the saving is a ratio from one run.

Lockstep: one perception-in-the-loop episode (``grasp_scenario run``); its real-time factor is
the sim time over the wall time from the first state to the end.

    python -m grasp_eval.realtime_bench --json results/realtime.json
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from std_msgs.msg import String

from grasp_eval.graph import graph_processes, launch_graph, stop_graph
from grasp_eval.scenario_runner import ALL_NODES, EpisodeRecorder, run_episode
from grasp_launch.launch import with_dds_profile
from quadruped_grasp import names
from quadruped_grasp.camera import camera_fovy_deg
from quadruped_grasp.machine import machine_info
from quadruped_grasp.results import write_results
from quadruped_grasp.ros_entry import EXECUTOR_ENV, make_executor
from quadruped_grasp.wire import Phase

CLK_TCK = os.sysconf("SC_CLK_TCK")
DIAG_KEYS = (
    "missed_periods", "state_lag_p50_ms", "state_lag_p99_ms", "state_lag_max_ms",
    "compute_p50_ms", "compute_p99_ms", "delay_estimate_ms", "real_time_factor",
    "step_late_p99_ms", "camera_skipped_frames",
)  # fmt: skip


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
) -> dict:
    """One real-time episode's graph, ``window_s`` of it measured (see the module docstring)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env[EXECUTOR_ENV] = executor
    with_dds_profile(env)
    params = [f"sim_bridge:scenario:={scenario}", f"sim_bridge:seed:={seed}", *extra_params]
    graph = launch_graph("realtime", params, env=env, nodes=ALL_NODES)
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
        procs = graph_processes(graph.pid)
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
    return {
        "executor": executor,
        "params": list(extra_params),
        "window_s": round(wall, 2),
        "cpu_percent": cpu,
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
                if k in DIAG_KEYS or "latency" in k or "fallback" in k or k == "_level"
            }
            for node, values in diag.items()
        },  # fmt: skip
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
        "real_time_factor": round(r.sim_time_s / r.wall_running_s, 3),
        "perception_waits": {
            k: v
            for k, v in r.diagnostics.get(f"{names.SIM_BRIDGE_NODE}: simulation", {}).items()
            if k.startswith("perception")
        },  # fmt: skip
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", type=Path, default=Path("results/realtime.json"))
    parser.add_argument("--scenario", default="dts")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--window", type=float, default=20.0, help="wall s measured")
    parser.add_argument("--no-baseline", action="store_true", help="skip the Python-executor run")
    args = parser.parse_args(argv)
    machine_info()  # the calibration, measured before the work it is the context of
    s = (args.scenario, args.seed, args.window)
    # the episode as it runs: approach, grasp, lift, then gdc idles within its stop distance
    runs = {"events_executor": measure_realtime(*s, "events", 93)}
    if not args.no_baseline:
        runs["python_executor"] = measure_realtime(*s, "single", 95)
    out = {
        "command": " ".join(["python -m grasp_eval.realtime_bench", *(argv or sys.argv[1:])]),
        "realtime": runs,
        "lockstep": measure_lockstep(args.scenario, 0),
        "load_average_at_end": list(os.getloadavg()),
    }
    if "python_executor" in runs:
        out["events_over_python_executor_cpu"] = round(
            runs["events_executor"]["graph_cores"]
            / max(runs["python_executor"]["graph_cores"], 1e-9),
            3,
        )
    write_results(out, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
