"""Real-time factor of the simulated robot with both PID controllers running (`make bench`).

For each mode (free-running real time, lockstep) and camera setting (on at 15 Hz, off) the
graph sim_bridge + leg_controller + arm_controller is started through grasp_launch; after a
warm-up, the sim time reported on /diagnostics is compared with the wall clock over a window.
Writes {"rtf": {"free_camera", "free_no_camera", "lockstep_camera", "lockstep_no_camera"}, ...}.
In real-time mode the bridge is paced to the wall clock, so 1.0 means it keeps up.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.node import Node

from grasp_eval.graph import launch_graph, stop_graph
from quadruped_grasp import names
from quadruped_grasp.cli_common import add_options, parse_args
from quadruped_grasp.results import write_results
from quadruped_grasp.ros.entry import make_executor

CASES = {
    "free_camera": ("realtime", True),
    "free_no_camera": ("realtime", False),
    "lockstep_camera": ("lockstep", True),
    "lockstep_no_camera": ("lockstep", False),
}


def measure(mode: str, camera: bool, warmup_s: float, window_s: float, domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    graph = launch_graph(
        mode,
        ["sim_bridge:scenario:=idle", f"sim_bridge:camera_enabled:={str(camera).lower()}"],
        env=env,
    )
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node("rtf_probe", context=context)
    samples: list[tuple[float, float]] = []  # (wall, sim)

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith(names.SIM_BRIDGE_NODE):
                values = {kv.key: kv.value for kv in status.values}
                samples.append((time.monotonic(), float(values["sim_time"])))

    node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, on_diag, 10)
    executor = make_executor(context)
    executor.add_node(node)
    try:
        start = time.monotonic()
        deadline = start + 120.0
        # warm-up: until the sim runs and warmup_s have passed
        while time.monotonic() < deadline and not (
            samples and samples[-1][1] > 0.5 and time.monotonic() - start > warmup_s
        ):
            executor.spin_once(timeout_sec=0.1)
        if not samples:
            raise RuntimeError("no /diagnostics from sim_bridge: the graph did not start")
        first = samples[-1]
        end = time.monotonic() + window_s
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        last = samples[-1]
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
        stop_graph(graph)
    rtf = (last[1] - first[1]) / max(last[0] - first[0], 1e-9)
    return {"rtf": rtf, "sim_s": last[1] - first[1], "wall_s": last[0] - first[0]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_options(parser, json=Path("results/sim_rtf.json"))
    parser.add_argument("--warmup", type=float, default=5.0, help="wall seconds before measuring")
    parser.add_argument("--window", type=float, default=15.0, help="wall seconds measured")
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated subset")
    args = parse_args(parser, argv)
    result: dict = {"rtf": {}, "details": {}}
    for i, case in enumerate(c for c in args.cases.split(",") if c):
        if case not in CASES:
            parser.error(f"unknown case '{case}' (one of {', '.join(CASES)})")
        mode, camera = CASES[case]
        m = measure(
            mode, camera, args.warmup, args.window, domain=91 + i
        )  # 91..99: outside the tests' domains
        result["rtf"][case] = round(m["rtf"], 3)
        result["details"][case] = m
        print(f"{case:20s} rtf {m['rtf']:.3f}  ({m['sim_s']:.1f} s sim in {m['wall_s']:.1f} s)")
    result["camera"] = {"rate_hz": 15.0, "width": 640, "height": 480}
    write_results(result, args.json, show=None, summary_line=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
