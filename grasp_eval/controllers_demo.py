"""`make demo-controllers`: the robot stands in MuJoCo under both PID controllers, squats and
rises, moves the arm through a 5-waypoint trajectory, closes and opens the gripper, and prints the
tracking figures. The same ``exercise`` drives test/test_graph_lockstep.py.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict, dataclass

import numpy as np
import rclpy
from std_msgs.msg import Float64

from grasp_eval.graph import (
    GraphProbe,
    launch_graph,
    spin_until_sim_time,
    stop_graph,
    wait_for_subscribers,
)
from quadruped_grasp import names
from quadruped_grasp.cli_common import add_options
from quadruped_grasp.results import write_results
from quadruped_grasp.robot_model import ARM_HOME, NOMINAL_TORSO_HEIGHT, RobotModel
from quadruped_grasp.ros.entry import make_executor
from quadruped_grasp.standing import standing_joint_positions


def reference(times: np.ndarray, points_t: np.ndarray, points_q: np.ndarray) -> np.ndarray:
    """Linear interpolation of the sent points (the oracle the tracking is scored against)."""
    return np.stack(
        [np.interp(times, points_t, points_q[:, j]) for j in range(points_q.shape[1])], axis=1
    )


@dataclass
class DemoFigures:
    stand_duration_s: float
    stand_max_height_error_m: float
    joint_limit_violations: int
    squat_target_height_m: float
    squat_final_height_error_m: float
    arm_rms_error_rad: float
    arm_max_error_rad: float
    arm_rms_error_per_joint_rad: list[float]
    gripper_closed_opening_m: float
    gripper_open_opening_m: float


def exercise(
    probe: GraphProbe, executor, stand_s: float = 10.0, wall_timeout: float = 300.0
) -> DemoFigures:
    """Stand, squat 15 cm and back, arm 5-waypoint trajectory over 3 s, gripper close/open."""
    wait_for_subscribers(probe, executor)
    model = RobotModel()
    limits = model.limits(names.ALL_JOINTS)
    # 1. stand: the controllers hold the initial pose
    t0 = probe.now
    spin_until_sim_time(probe, executor, t0 + stand_s, wall_timeout)
    bt, bz = probe.rec.base_array()
    stand_err = float(np.max(np.abs(bz[bt >= t0] - NOMINAL_TORSO_HEIGHT)))

    # 2. squat: lower the torso 15 cm over 2 s, hold 1.5 s (the leg IK of eq. 24-25)
    target_h = NOMINAL_TORSO_HEIGHT - 0.15
    legs = standing_joint_positions(target_h)
    start = probe.now + 0.5
    current = [probe.position(j) for j in names.LEG_JOINTS]
    low = [legs[j] for j in names.LEG_JOINTS]
    probe.send(probe.leg_pub, names.LEG_JOINTS, [0.0, 2.0], [current, low], start)
    spin_until_sim_time(probe, executor, start + 3.5, wall_timeout)
    bt, bz = probe.rec.base_array()
    squat_err = float(abs(np.mean(bz[bt >= start + 3.3]) - target_h))
    # and back up
    start_up = probe.now + 0.2
    probe.send(probe.leg_pub, names.LEG_JOINTS, [0.0, 2.0], [low, current], start_up)

    # 3. arm: 5 waypoints over 3 s while the body rises
    home = np.array([ARM_HOME[j] for j in names.ARM_JOINTS])
    offsets = np.array(
        [
            [0, 0, 0, 0, 0],
            [0.4, -0.2, 0.2, 0.2, 0.6],
            [0.0, -0.4, 0.4, 0.3, 0.0],
            [-0.4, -0.2, 0.2, 0.1, -0.6],
            [0, 0, 0, 0, 0],
        ]
    )
    arm_t = np.array([0.0, 0.75, 1.5, 2.25, 3.0])
    arm_q = home + offsets
    arm_q[0] = [probe.position(j) for j in names.ARM_JOINTS]
    arm_start = probe.now + 0.5
    probe.send(probe.arm_pub, names.ARM_JOINTS, arm_t, arm_q, arm_start)
    spin_until_sim_time(probe, executor, arm_start + 3.5, wall_timeout)
    t, q = probe.rec.joint_array()
    arm_cols = [probe.joint_index[j] for j in names.ARM_JOINTS]
    mask = (t >= arm_start + 0.5) & (t <= arm_start + 3.0)
    err = q[mask][:, arm_cols] - reference(t[mask] - arm_start, arm_t, arm_q)
    per_joint = np.sqrt(np.mean(err**2, axis=0))

    # 4. gripper: close, then open
    probe.gripper_pub.publish(Float64(data=0.0))
    spin_until_sim_time(probe, executor, probe.now + 1.5, wall_timeout)
    closed = 2.0 * probe.position(names.GRIPPER_JOINT)
    probe.gripper_pub.publish(Float64(data=names.GRIPPER_MAX_OPENING_M))
    spin_until_sim_time(probe, executor, probe.now + 1.5, wall_timeout)
    opened = 2.0 * probe.position(names.GRIPPER_JOINT)

    t, q = probe.rec.joint_array()
    tol = 1e-3
    violations = int(np.sum((q < limits.lower - tol) | (q > limits.upper + tol)))
    return DemoFigures(
        stand_duration_s=stand_s,
        stand_max_height_error_m=stand_err,
        joint_limit_violations=violations,
        squat_target_height_m=target_h,
        squat_final_height_error_m=squat_err,
        arm_rms_error_rad=float(np.sqrt(np.mean(err**2))),
        arm_max_error_rad=float(np.max(np.abs(err))),
        arm_rms_error_per_joint_rad=[float(v) for v in per_joint],
        gripper_closed_opening_m=closed,
        gripper_open_opening_m=opened,
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_options(parser, mode="lockstep", json=None, help={"json": "write the figures as JSON"})
    args = parser.parse_args(argv)
    graph = launch_graph(args.mode, ["sim_bridge:scenario:=idle"])
    rclpy.init()
    probe = GraphProbe()
    executor = make_executor()
    executor.add_node(probe)
    try:
        figures = exercise(probe, executor)
    finally:
        executor.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown()
        code = stop_graph(graph)
    print("\n=== quadruped_grasp demo: PID tracking in MuJoCo ===")
    print(
        f"stand {figures.stand_duration_s:.0f} s: max torso height error "
        f"{100 * figures.stand_max_height_error_m:.2f} cm (limit 3 cm)"
    )
    print(
        f"squat to {figures.squat_target_height_m:.2f} m: final error "
        f"{100 * figures.squat_final_height_error_m:.2f} cm (limit 2 cm)"
    )
    print(
        f"arm 5 waypoints / 3 s: RMS {figures.arm_rms_error_rad:.4f} rad, max "
        f"{figures.arm_max_error_rad:.4f} rad (RMS limit 0.05 rad after 0.5 s)"
    )
    print(
        f"gripper: closed {1000 * figures.gripper_closed_opening_m:.1f} mm, open "
        f"{1000 * figures.gripper_open_opening_m:.1f} mm"
    )
    print(f"joint limit violations: {figures.joint_limit_violations}")
    write_results(asdict(figures), args.json, show=None, summary_line=True)
    return 0 if code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
