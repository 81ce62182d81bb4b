"""``clearing_bench``: what the clearing task (issue 33) adds per call, timed on this machine.

    python -m grasp_eval.clearing_bench --squeeze --json results/clearing_timing.json

- **The drop box fit** (gdc, every frame while a bag is placed: ``des_lgcnn_grasp.runtime.
  drop_box``) on a MuJoCo frame of the clear world's box in front of the standing robot: the
  depth points and the fit, against the baseline in the same run, gdc's depth-only work of a
  frame that the fit adds to (the points' back-projection alone), and the fit's error.
- **The collision monitor** (jtp, every walking command: ``jtp_planner.obstacles``) with 3 and
  8 obstacles, a command it sends as it is and one it steers, each call a new check (jtp
  reuses an answer for ``RECHECK_S``, 10 ticks), against the baseline in the same run, the
  walk law's own command (``walk_to.walk_command``), and as a share of jtp's 20 ms tick.

Medians and 90th percentiles over ``--runs`` calls each (a tenth of them for the fit); with
``--squeeze`` the same again in a child pinned to one core beside a busy process
(``grasp_eval.squeeze``: a slow machine), so one JSON holds both; the record gives its machine.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from quadruped_grasp.cli_common import add_options, parse_args
from quadruped_grasp.results import write_results

TICK_MS = 20.0  # jtp's Algorithm-1 tick at its default 50 Hz


def render_box_in_front(truth_world=(1.3, 0.05), yaw=0.3):
    """The clear world's drop box moved in front of the standing robot and rendered by the
    wrist camera: the frame, the joint state, the box's centre and the floor in arm_base_link
    and the arm_base_link pose of the optical frame."""
    import mujoco

    from quadruped_grasp import names
    from quadruped_grasp.camera_frames import ImageFrames
    from quadruped_grasp.robot_model import RobotModel
    from quadruped_grasp.world_model import DROP_BOX_BODY
    from sim_bridge.scenarios import make_scenario
    from sim_bridge.simulation import SimConfig, Simulation

    scenario = make_scenario("clear", 0)
    sim = Simulation(SimConfig(), scenario.world)
    try:
        sim.reset(scenario.layout)
        box = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, DROP_BOX_BODY)
        sim.model.body_pos[box] = (*truth_world, 0.0)
        sim.model.body_quat[box] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        mujoco.mj_forward(sim.model, sim.data)
        frame = sim.render_camera()
        state = sim.joint_state()
        (bx, by, bz), _ = sim.base_pose()
    finally:
        sim.close()
    joints = dict(zip(state.names, state.position, strict=True))
    robot = RobotModel()
    mount = ImageFrames.for_robot(robot).mount(names.CAMERA_OPTICAL_FRAME)
    q = robot.q_from_joints(joints)
    arm_T_opt = robot.relative_pose(q, names.ARM_BASE_FRAME, mount.parent) * mount.parent_T_frame
    base_T_arm = np.asarray(robot.relative_pose(q, "base_link", names.ARM_BASE_FRAME).translation)
    # the robot stands at the layout's start facing +x: the box and the floor in arm_base_link
    truth = np.asarray(truth_world) - np.array([bx, by]) - base_T_arm[:2]
    return frame, state, truth, -bz - base_T_arm[2], arm_T_opt


def timed(fn, runs: int) -> tuple[list[float], object]:
    """``fn()`` ``runs`` times: the wall times (ms) and the last result."""
    out, result = [], None
    for _ in range(runs):
        t = time.perf_counter()
        result = fn()
        out.append(1e3 * (time.perf_counter() - t))
    return out, result


def summary(ms: list[float]) -> dict:
    return {
        "ms_median": round(float(np.median(ms)), 4),
        "ms_p90": round(float(np.percentile(ms, 90)), 4),
    }


def fit_timing(runs: int) -> dict:
    from des_lgcnn_grasp.runtime.drop_box import DropBoxFitConfig, depth_points, fit_drop_box

    frame, _, truth, floor, arm_T_opt = render_box_in_front()
    stride = DropBoxFitConfig().stride
    hint = np.array([truth[0] - 0.12, truth[1] + 0.07, floor])  # a drifted odometry's

    def points():
        return depth_points(frame.depth_m, frame.intrinsics, arm_T_opt, stride)

    def fit():
        return fit_drop_box(points(), hint, 0.3)

    base_ms, _ = timed(points, runs)
    fit_ms, result = timed(fit, runs)
    error = float(np.linalg.norm(result.centre[:2] - truth)) if hasattr(result, "centre") else None
    return {
        "drop_box_fit": summary(fit_ms),
        "baseline_depth_points": summary(base_ms),
        "fit_over_points": round(float(np.median(fit_ms) / np.median(base_ms)), 2),
        "fit_error_m": None if error is None else round(error, 4),
        "image": [int(frame.intrinsics.width), int(frame.intrinsics.height)],
        "stride": stride,
    }


def monitor_timing(runs: int) -> dict:
    from jtp_planner.obstacles import Obstacle, ObstacleAvoidance
    from jtp_planner.targets import RobotPose
    from jtp_planner.walk_to import WalkToConfig, walk_command

    rng = np.random.default_rng(0)
    robot = RobotPose(-0.56, 0.565, 1.6)  # clear seed 7, turning after the first place
    toolbox = Obstacle(0, np.array([-1.261, 0.002]), 0.2)
    far = [Obstacle(k + 1, rng.uniform(1.5, 3.0, 2), 0.15) for k in range(8)]
    goal = robot.to_base((1.517, 0.345))
    walk = WalkToConfig()
    base_ms, (cmd, _) = timed(lambda: walk_command(walk, goal), runs)
    out = {"baseline_walk_law": summary(base_ms)}
    for count in (3, 8):
        obstacles = [toolbox, *far[: count - 1]]
        for case, obs in (("clear", far[:count]), ("steered", obstacles)):
            monitor = ObstacleAvoidance()
            clock = itertools.count(0.0, 1.0)  # each call a new check (no RECHECK_S reuse)
            ms, _ = timed(lambda m=monitor, o=obs, c=clock: m.command(cmd, robot, o, next(c)), runs)
            key = f"monitor_{case}_{count}_obstacles"
            out[key] = {
                **summary(ms),
                "steered": monitor.steered > 0,
                "share_of_tick": round(float(np.median(ms)) / TICK_MS, 4),
                "over_walk_law": round(float(np.median(ms) / np.median(base_ms)), 1),
            }
    return out


def measure(runs: int) -> dict:
    return {"runs": runs, **fit_timing(max(runs // 10, 5)), **monitor_timing(runs)}


def _squeezed(runs: int) -> dict:
    """:func:`measure` in a child pinned to one core beside a busy process."""
    from grasp_eval.squeeze import Squeeze

    with tempfile.TemporaryDirectory() as tmp, Squeeze() as sq:
        out = os.path.join(tmp, "squeezed.json")
        cmd = [*sq.prefix(), sys.executable, "-m", "grasp_eval.clearing_bench"]
        subprocess.run([*cmd, "--runs", str(runs), "--part", out], check=True)
        result = json.loads(open(out).read())
        result["squeeze"] = sq.record()
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="clearing_bench", description=__doc__.splitlines()[0])
    add_options(parser, json=None, seed=0)
    parser.add_argument("--runs", type=int, default=200, help="calls timed per case")
    parser.add_argument("--squeeze", action="store_true", help="also on one squeezed core")
    parser.add_argument("--part", default=None, help=argparse.SUPPRESS)  # the squeezed child's
    args = parse_args(parser, argv)
    if args.part:
        with open(args.part, "w") as f:
            json.dump(measure(args.runs), f)
        return 0
    result = {"idle": measure(args.runs)}
    if args.squeeze:
        result["squeezed"] = _squeezed(args.runs)
    write_results(result, args.json, summary_line=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
