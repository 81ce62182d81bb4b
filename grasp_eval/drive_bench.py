"""The drive interface against the effort interface in a delayed loop (issue 29), without ROS:
results/drive_interface.json.

The simulator's drives and both controllers in one process (``grasp_eval.closed_loop``), each
command applied after a jittered loop delay, seeded: none (lockstep), 5-50 ms (what a fast
machine measured in real time) and 50-250 ms (what a machine 3x slower per core measured). For
each command interface and delay: the stand's worst torso error over 10 s, a 15 cm squat's final
error, the arm's RMS error over five waypoints, and walking 1 m straight and turning 90 degrees
(the gait slowed by the loop's delay): how far it went, the worst roll and whether it fell
(quadruped_grasp.robot_model.has_fallen). The effort interface (the PID across the loop, with
its delay-scheduled gains) is the baseline: what the graph ran before the drive interface.

    python -m grasp_eval.drive_bench --json results/drive_interface.json
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from grasp_eval.closed_loop import ClosedLoop, Delays, WalkLoop, arm_rms, squat_error, stand_error
from quadruped_grasp.cli_common import add_options, command_line, parse_args
from quadruped_grasp.results import write_results
from quadruped_grasp.robot_model import FALL_HEIGHT_M, FALL_TILT_RAD

DELAYS = {"lockstep": None, "5-50ms": (0.005, 0.05), "50-250ms": (0.05, 0.25)}
INTERFACES = ("drive", "effort")


def _loop(interface: str, delay) -> ClosedLoop:
    return ClosedLoop(delays=None if delay is None else Delays(*delay, seed=1), interface=interface)


def _walk(interface: str, delay, cmd, goal: float) -> dict:
    w = WalkLoop(delays=None if delay is None else Delays(*delay, seed=1), interface=interface)
    slowed = delay is not None and not w.walker.config.drives_close_loop  # effort: halved
    speed = max(cmd) * (w.walker.config.slow_scale if slowed else 1.0)
    rec = w.run([(goal / speed, cmd)])
    fell = rec.min_height < FALL_HEIGHT_M or max(rec.worst_roll, rec.worst_pitch) > FALL_TILT_RAD
    return {
        "moved_m": round(float(rec.moved[0]), 3),
        "yaw_deg": round(math.degrees(rec.yaw), 1),
        "worst_roll_deg": round(math.degrees(rec.worst_roll), 1),
        "min_torso_m": round(rec.min_height, 3),
        "fell": bool(fell),
    }


def measure(interface: str, delay) -> dict:
    t0 = time.perf_counter()
    out = {
        "stand_max_error_m": round(stand_error(_loop(interface, delay)), 4),
        "squat_final_error_m": round(squat_error(_loop(interface, delay)), 4),
        "arm_rms_rad": round(arm_rms(_loop(interface, delay)), 4),
        "walk_1m": _walk(interface, delay, (0.055, 0.0, 0.0), 1.0),
        "turn_90deg": _walk(interface, delay, (0.0, 0.0, 0.045), math.pi / 2),
    }
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_options(parser, json=Path("results/drive_interface.json"))
    args = parse_args(parser, argv)
    cases = {}
    for interface in INTERFACES:
        for name, delay in DELAYS.items():
            r = cases[f"{interface}_{name}"] = measure(interface, delay)
            print(
                f"{interface:7s} {name:9s} stand {1e3 * r['stand_max_error_m']:6.1f} mm  squat "
                f"{1e3 * r['squat_final_error_m']:6.2f} mm  arm {r['arm_rms_rad']:.4f} rad  "
                f"walk {r['walk_1m']['moved_m']} m (fell {r['walk_1m']['fell']})  turn "
                f"{r['turn_90deg']['yaw_deg']} deg (fell {r['turn_90deg']['fell']})",
                flush=True,
            )
    write_results(
        {
            "command": command_line("python -m grasp_eval.drive_bench", argv),
            "delays_s": {k: v for k, v in DELAYS.items()},
            "cases": cases,
        },
        args.json,
        show=None,
        summary_line=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
