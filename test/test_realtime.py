"""The real-time stand (sim_bridge paced to the wall clock, both controllers): under a known
competing load, and with the leg controller stalled (SIGSTOP) while the drives hold.

Load is added on purpose: one busy process (``while True: pass``) on this 2-core machine.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from grasp_eval.graph import graph_processes, launch_graph, stop_graph
from quadruped_grasp import names
from quadruped_grasp.qos import RELIABLE
from quadruped_grasp.robot_model import NOMINAL_TORSO_HEIGHT
from quadruped_grasp.ros_entry import make_executor

pytestmark = pytest.mark.ros

STAND_PARAMS = ["sim_bridge:scenario:=idle"]  # the camera on at 15 Hz, as in an episode


class Stand:
    """A real-time stand and a probe recording the torso height and the drives' diagnostics."""

    def __init__(self, context, env):
        self.graph = launch_graph("realtime", STAND_PARAMS, env=env)
        self.node = Node("stand_probe", context=context)
        self.z: list[tuple[float, float]] = []
        self.bridge: dict[str, str] = {}
        self.controllers: dict[str, dict[str, str]] = {}
        self.node.create_subscription(PoseStamped, names.SIM_BASE_POSE, self._on_base, RELIABLE)
        self.node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diag, 10)
        self.executor = make_executor(context)
        self.executor.add_node(self.node)
        self.busy: list[subprocess.Popen] = []

    def _on_base(self, msg: PoseStamped) -> None:
        self.z.append((time.monotonic(), msg.pose.position.z))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name.startswith(names.SIM_BRIDGE_NODE):
                self.bridge = values
            elif status.name.endswith(": joint controller"):
                self.controllers[status.name.split(":")[0]] = values

    def spin(self, seconds: float, until=None) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if until is not None and until():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return until is None or until()

    def start_busy(self, n: int = 1) -> None:
        self.busy += [
            subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)
        ]

    def heights(self, since: float) -> np.ndarray:
        return np.array([z for t, z in self.z if t >= since])

    def close(self) -> None:
        for b in self.busy:
            b.kill()
            b.wait()
        self.executor.shutdown()
        self.node.destroy_node()
        assert stop_graph(self.graph) == 0


@pytest.fixture
def stand(rclpy_context, child_env):
    s = Stand(rclpy_context, child_env)
    try:
        # up and standing: heights arrive and both controllers report
        assert s.spin(60.0, lambda: len(s.z) > 50 and len(s.controllers) == 2), "no stand"
        yield s
    finally:
        s.close()


def _hold(stand: Stand, seconds: float) -> np.ndarray:
    t0 = time.monotonic()
    stand.start_busy(1)
    stand.spin(seconds)
    z = stand.heights(t0)
    assert len(z) > 20 * seconds, "ground truth stopped"  # 50 Hz
    print(f"real time, one busy process, {seconds:.0f} s: torso {z.min():.4f}..{z.max():.4f} m")
    return z


def test_the_realtime_stand_holds_with_a_busy_process(stand):
    """The fast smoke test: a few seconds of real time with a competing busy process."""
    z = _hold(stand, 5.0)
    assert np.abs(z - NOMINAL_TORSO_HEIGHT).max() < 0.03
    # the deadline accounting is on /diagnostics
    assert stand.spin(3.0, lambda: "leg_controller_latency_p99_ms" in stand.bridge)
    for values in stand.controllers.values():
        assert {"missed_periods", "state_lag_p99_ms", "delay_estimate_ms"} <= set(values)


@pytest.mark.slow
def test_the_realtime_stand_holds_60_s_with_a_busy_process(stand):
    z = _hold(stand, 60.0)
    assert np.abs(z - NOMINAL_TORSO_HEIGHT).max() < 0.03


def test_a_stalled_leg_controller_leaves_the_robot_held_not_dropped_or_thrown(stand):
    """SIGSTOP the leg controller for 0.5 s: the drives fall back to their hold (counted), the
    robot sinks at most a few centimetres and is never thrown up; it stands on after SIGCONT."""
    pid = graph_processes(stand.graph.pid)["leg_controller"]
    t0 = time.monotonic()
    stand.spin(1.0)
    os.kill(pid, signal.SIGSTOP)
    try:
        stand.spin(0.5)
    finally:
        os.kill(pid, signal.SIGCONT)
    stand.spin(3.0)
    z = stand.heights(t0)
    print(f"leg controller stopped 0.5 s: torso {z.min():.4f}..{z.max():.4f} m")
    assert z.min() > NOMINAL_TORSO_HEIGHT - 0.05
    assert z.max() < NOMINAL_TORSO_HEIGHT + 0.03
    assert abs(z[-1] - NOMINAL_TORSO_HEIGHT) < 0.01
    assert stand.spin(
        3.0, lambda: int(stand.bridge.get("leg_controller_command_fallbacks", 0)) >= 1
    )
