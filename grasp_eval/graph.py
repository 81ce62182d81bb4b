"""The graph as the harness sees it: started and stopped through grasp_launch, probed over DDS.

``launch_graph`` / ``stop_graph`` run a subset of the nodes as one grasp_launch process group;
``GraphProbe`` sends references to the controllers and records what the simulated robot does
(the controllers demo and the lockstep integration tests use it). Ground truth
(/sim/base_pose) is read here for evaluation only, never by a controller.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from quadruped_grasp import names
from quadruped_grasp.nodes import NODES_BY_NAME
from quadruped_grasp.ros.qos import RELIABLE
from quadruped_grasp.ros.stamps import duration_msg, stamp_seconds, time_msg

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


GRAPH_NODES = ("sim_bridge", "leg_controller", "arm_controller")


def launch_graph(
    mode: str | None,
    extra_params: list[str] = (),
    log_dir: Path | None = None,
    env: dict | None = None,
    nodes: tuple[str, ...] = GRAPH_NODES,
    sim_time: bool | None = None,
    namespace: str | None = None,
    prefix: tuple[str, ...] = (),
) -> subprocess.Popen:
    """Start ``nodes`` (default sim_bridge + both controllers) through grasp_launch. ``mode``
    is sim_bridge's (None when sim_bridge is not among ``nodes``); the nodes run on the
    simulator's /clock in both modes (``sim_time`` overrides,
    e.g. for nodes started beside a running graph); ``extra_params`` for nodes that are not
    started are left out; ``namespace``: every node in it; ``prefix``: a command the launcher
    runs under (``taskset -c 0``: the squeeze; the nodes inherit it)."""
    cmd = [*prefix, sys.executable, "-m", "grasp_launch.launch", "--nodes", ",".join(nodes)]
    cmd.append("--exit-with-parent")  # a killed caller leaves no graph on its DDS domain
    # (a prefix that execs, as taskset does, keeps the caller the launcher's parent)
    if mode is not None:
        cmd += ["--param", f"sim_bridge:mode:={mode}"]
    if sim_time is None and mode is not None:
        sim_time = True  # the simulator's /clock, in both modes
    if sim_time is not None:
        cmd += ["--sim-time" if sim_time else "--no-sim-time"]
    for p in extra_params:
        node = p.split(":", 1)[0]
        if node in nodes or node not in NODES_BY_NAME:  # unknown names: grasp_launch says so
            cmd += ["--param", p]
    if log_dir is not None:
        cmd += ["--log-dir", str(log_dir)]
    if namespace:
        cmd += ["--namespace", namespace]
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


def _node_of(pid: int) -> str | None:
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    text = " ".join(c.decode(errors="replace") for c in cmd)
    for node in NODES_BY_NAME:
        if f"{node}_node" in text or f"/{node}_node" in text:
            return node
    return None


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if ppid == pid:
            out.append(int(entry.name))
    return out


CAMERA_PROCESS = "sim_camera"  # sim_bridge's camera child (sim_bridge.camera_process)


def graph_processes(launcher_pid: int, camera: bool = False) -> dict[str, int]:
    """The node processes the grasp_launch process started (its children, by node); with
    ``camera``, sim_bridge's camera process too, as ``sim_camera``."""
    out = {}
    for pid in _children(launcher_pid):
        node = _node_of(pid)
        if node is not None:
            out[node] = pid
    if camera and "sim_bridge" in out:
        for pid in _children(out["sim_bridge"]):
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
            except OSError:
                continue
            if b"sim_bridge.camera_process" in cmd:
                out[CAMERA_PROCESS] = pid
    return out
