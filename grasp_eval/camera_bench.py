"""What the D435 depth model costs the simulated wrist camera (`make bench`).

Renders the wrist camera of a static scenario (640 x 480 by default) ``--frames`` times and
times, per frame in one thread, the MuJoCo render alone and the render plus
``Simulation.frame`` with ``depth_noise`` off and d435 (alternating, so load changes hit both
alike). Reports medians, the ratio d435 / off and the share of one core the model takes at the
camera rate. Writes results/camera_depth_model.json.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from quadruped_grasp.cli_common import add_options, parse_args
from quadruped_grasp.results import write_results


def measure(frames: int, width: int, height: int, rate_hz: float) -> dict:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from sim_bridge.scenarios import make_scenario
    from sim_bridge.simulation import SimConfig, Simulation

    sims = {
        noise: Simulation(
            SimConfig(camera_width=width, camera_height=height, depth_noise=noise), seed=0
        )
        for noise in ("off", "d435")
    }
    times: dict[str, list[float]] = {"render": [], "off": [], "d435": []}
    try:
        for sim in sims.values():
            sim.reset(make_scenario("static", 0).layout)
        camera = sims["off"].make_camera()
        try:
            for i in range(frames + 3):
                t0 = time.perf_counter()
                rgb, depth = camera.render(sims["off"].data)
                t1 = time.perf_counter()
                sims["off"].frame(i * 0.05, rgb.copy(), depth.copy())
                t2 = time.perf_counter()
                sims["d435"].frame(i * 0.05, rgb, depth)
                t3 = time.perf_counter()
                if i >= 3:  # warm-up
                    times["render"].append(t1 - t0)
                    times["off"].append(t1 - t0 + t2 - t1)
                    times["d435"].append(t1 - t0 + t3 - t2)
        finally:
            camera.close()
    finally:
        for sim in sims.values():
            sim.close()
    ms = {k: 1e3 * float(np.median(v)) for k, v in times.items()}
    model_ms = ms["d435"] - ms["off"]
    return {
        "image": f"{width}x{height}",
        "frames": frames,
        "median_ms": ms,
        "ratio_d435_over_off": ms["d435"] / ms["off"],
        "depth_model_ms": model_ms,
        "depth_model_core_share_at_rate": model_ms * 1e-3 * rate_hz,
        "camera_rate_hz": rate_hz,
        "clock": "wall (time.perf_counter), one thread",
        "load_average_1min_at_end": os.getloadavg()[0],
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--rate", type=float, default=15.0, help="camera Hz, for the core share")
    add_options(parser, json=Path("results/camera_depth_model.json"))
    args = parse_args(parser, argv)
    if args.frames < 1:
        parser.error("--frames must be >= 1")
    out = measure(args.frames, args.width, args.height, args.rate)
    write_results(out, args.json, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
