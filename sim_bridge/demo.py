"""`make demo` (until the full grasp scenario lands): the robot stands in MuJoCo under both PID
controllers, squats and rises, moves the arm through a 5-waypoint trajectory, closes and opens
the gripper, and prints the tracking figures.

The same `GraphProbe` drives the lockstep integration tests (test/test_graph_lockstep.py).
Ground truth (/sim/base_pose) is read here for evaluation only, never by a controller.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from quadruped_grasp import names
from quadruped_grasp.nodes import NODES_BY_NAME
from quadruped_grasp.qos import RELIABLE
from quadruped_grasp.robot_model import (
    ARM_HOME,
    NOMINAL_TORSO_HEIGHT,
    RobotModel,
    leg_joints_for_hip_height,
)
from quadruped_grasp.ros_time import duration_msg, stamp_seconds, time_msg

REPO = Path(__file__).resolve().parents[1]


@dataclass
class Recording:
    """Joint states and torso heights over sim time."""

    t: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    base_t: list[float] = field(default_factory=list)
    base_z: list[float] = field(default_factory=list)

    def joint_array(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.t), np.asarray(self.q)

    def base_array(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.base_t), np.asarray(self.base_z)


class GraphProbe(Node):
    """Sends references to the controllers and records what the simulated robot does."""

    def __init__(self, **kwargs) -> None:
        super().__init__("graph_probe", **kwargs)
        self.rec = Recording()
        self.joint_index = {n: i for i, n in enumerate(names.ALL_JOINTS)}
        self.create_subscription(JointState, names.JOINT_STATES, self._on_state, RELIABLE)
        self.create_subscription(PoseStamped, names.SIM_BASE_POSE, self._on_base, RELIABLE)
        self.leg_pub = self.create_publisher(JointTrajectory, names.LEG_TRAJECTORY, RELIABLE)
        self.arm_pub = self.create_publisher(JointTrajectory, names.ARM_TRAJECTORY, RELIABLE)
        self.gripper_pub = self.create_publisher(Float64, names.GRIPPER_COMMAND, RELIABLE)

    def _on_state(self, msg: JointState) -> None:
        if tuple(msg.name) != names.ALL_JOINTS:
            return
        self.rec.t.append(stamp_seconds(msg.header.stamp))
        self.rec.q.append(np.asarray(msg.position))

    def _on_base(self, msg: PoseStamped) -> None:
        self.rec.base_t.append(stamp_seconds(msg.header.stamp))
        self.rec.base_z.append(msg.pose.position.z)

    @property
    def now(self) -> float:
        return self.rec.t[-1] if self.rec.t else -1.0

    def position(self, joint: str) -> float:
        return float(self.rec.q[-1][self.joint_index[joint]])

    def send(self, pub, joints, times, positions, start: float) -> None:
        """A trajectory starting at sim time ``start`` (explicit stamp, no receipt-time race)."""
        msg = JointTrajectory()
        msg.header.stamp = time_msg(start)
        msg.joint_names = list(joints)
        for t, q in zip(times, positions, strict=True):
            msg.points.append(
                JointTrajectoryPoint(
                    positions=[float(v) for v in q], time_from_start=duration_msg(t)
                )
            )
        pub.publish(msg)


def spin_until_sim_time(probe: GraphProbe, executor, t_end: float, wall_timeout: float) -> None:
    deadline = time.monotonic() + wall_timeout
    while probe.now < t_end:
        if time.monotonic() > deadline:
            raise TimeoutError(f"sim time stuck at {probe.now:.3f} s (waiting for {t_end:.3f} s)")
        executor.spin_once(timeout_sec=0.05)


def wait_for_subscribers(probe: GraphProbe, executor, wall_timeout: float = 60.0) -> None:
    deadline = time.monotonic() + wall_timeout
    pubs = (probe.leg_pub, probe.arm_pub, probe.gripper_pub)
    while not (probe.rec.t and all(p.get_subscription_count() > 0 for p in pubs)):
        if time.monotonic() > deadline:
            raise TimeoutError("the controllers did not come up (no subscribers / no states)")
        executor.spin_once(timeout_sec=0.05)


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

    # 2. squat: lower the torso 15 cm over 2 s, hold 1.5 s (eq. 24-25 style leg IK)
    target_h = NOMINAL_TORSO_HEIGHT - 0.15
    hfe, kfe = leg_joints_for_hip_height(target_h)
    start = probe.now + 0.5
    current = [probe.position(j) for j in names.LEG_JOINTS]
    low = [
        0.0 if j.endswith("haa") else hfe if j.endswith("hfe") else kfe for j in names.LEG_JOINTS
    ]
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


GRAPH_NODES = ("sim_bridge", "leg_controller", "arm_controller")


def launch_graph(
    mode: str | None,
    extra_params: list[str] = (),
    log_dir: Path | None = None,
    env: dict | None = None,
    nodes: tuple[str, ...] = GRAPH_NODES,
) -> subprocess.Popen:
    """Start ``nodes`` (default sim_bridge + both controllers) through grasp_launch. ``mode``
    is sim_bridge's (None when sim_bridge is not among ``nodes``); ``extra_params`` for nodes
    that are not started are left out."""
    cmd = [sys.executable, "-m", "quadruped_grasp.launch", "--nodes", ",".join(nodes)]
    if mode is not None:
        cmd += ["--param", f"sim_bridge:mode:={mode}"]
    for p in extra_params:
        node = p.split(":", 1)[0]
        if node in nodes or node not in NODES_BY_NAME:  # unknown names: grasp_launch says so
            cmd += ["--param", p]
    if log_dir is not None:
        cmd += ["--log-dir", str(log_dir)]
    return subprocess.Popen(cmd, cwd=REPO, env=env, start_new_session=True)


def stop_graph(proc: subprocess.Popen, timeout: float = 30.0) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument("--json", type=Path, help="write the figures as JSON")
    args = parser.parse_args(argv)
    graph = launch_graph(args.mode, ["sim_bridge:scenario:=idle"])
    rclpy.init()
    probe = GraphProbe()
    executor = SingleThreadedExecutor()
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
    if args.json:
        args.json.write_text(json.dumps(asdict(figures), indent=2))
    return 0 if code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
