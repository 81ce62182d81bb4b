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
from quadruped_grasp.robot_model import NOMINAL_TORSO_HEIGHT
from quadruped_grasp.ros.entry import make_executor
from quadruped_grasp.ros.qos import RELIABLE

# real time against the wall clock: make test runs these alone, after the rest
pytestmark = [pytest.mark.ros, pytest.mark.serial]

STAND_PARAMS = ["sim_bridge:scenario:=idle"]  # the camera on at 15 Hz, as in an episode


class Stand:
    """A real-time stand and a probe recording the torso height and the drives' diagnostics."""

    def __init__(self, context, env, prefix: tuple[str, ...] = ()):
        self.graph = launch_graph("realtime", STAND_PARAMS, env=env, prefix=prefix)
        self.node = Node("stand_probe", context=context)
        self.z: list[tuple[float, float]] = []
        self.bridge: dict[str, str] = {}
        self.bridge_level: bytes | None = None
        self.sim_time = 0.0  # the newest ground truth's stamp (sim time)
        self.controllers: dict[str, dict[str, str]] = {}
        self.node.create_subscription(PoseStamped, names.SIM_BASE_POSE, self._on_base, RELIABLE)
        self.node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diag, 10)
        self.executor = make_executor(context)
        self.executor.add_node(self.node)
        self.busy: list[subprocess.Popen] = []

    def _on_base(self, msg: PoseStamped) -> None:
        self.z.append((time.monotonic(), msg.pose.position.z))
        self.sim_time = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name.startswith(names.SIM_BRIDGE_NODE):
                self.bridge = values
                self.bridge_level, self.bridge_message = status.level, status.message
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
    """SIGSTOP the leg controller for 0.5 s, of wall and of sim time (squeezed, the sim runs
    slower than real time, and the drives judge a stall by sim time): the drives fall back to
    their hold (counted), the robot sinks at most a few centimetres and is never thrown up; it
    stands on after SIGCONT."""
    pid = graph_processes(stand.graph.pid)["leg_controller"]
    t0 = time.monotonic()
    stand.spin(1.0)
    os.kill(pid, signal.SIGSTOP)
    try:
        stopped_at = stand.sim_time
        stand.spin(0.5)
        stand.spin(10.0, lambda: stand.sim_time >= stopped_at + 0.5)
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


# --- the stand on a slow machine ------------------------------------------------------------


def _stand_up(s: Stand) -> None:
    assert s.spin(90.0, lambda: len(s.z) > 50 and len(s.controllers) == 2), "no stand"


@pytest.mark.parametrize(
    "seconds", [10.0, pytest.param(60.0, marks=pytest.mark.slow)], ids=["10s", "60s"]
)
def test_the_stand_holds_with_a_busy_process_started_before_the_launch(
    rclpy_context, child_env, seconds
):
    """The busy process is there while the graph starts (not only after the robot stood): the
    torso stays within 3 cm, for 10 s and (slow) for 60 s."""
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        s = Stand(rclpy_context, child_env)
        try:
            _stand_up(s)
            t0 = time.monotonic()
            s.spin(seconds)
            z = s.heights(t0)
            print(f"busy before the launch, {seconds:.0f} s: torso {z.min():.4f}..{z.max():.4f} m")
            assert len(z) > 20 * seconds and np.abs(z - NOMINAL_TORSO_HEIGHT).max() < 0.03
        finally:
            s.close()
    finally:
        busy.kill()
        busy.wait()


class Throttle:
    """The simulator process starved: stopped (SIGSTOP) ``off_s`` of every ``off_s + on_s``
    (a machine too slow for it; CPU hogs cannot do this on Linux: the scheduler favours the
    bridge, which sleeps between its steps)."""

    def __init__(self, pid: int, on_s: float = 0.02, off_s: float = 0.04):
        import threading

        self.pid, self.on_s, self.off_s = pid, on_s, off_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            os.kill(self.pid, signal.SIGSTOP)
            time.sleep(self.off_s)
            os.kill(self.pid, signal.SIGCONT)
            time.sleep(self.on_s)

    def __enter__(self) -> Throttle:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        os.kill(self.pid, signal.SIGCONT)


def test_a_starved_graph_slows_down_safely_and_says_so(stand):
    """The simulator gets a third of the time it needs (Throttle): it runs slower than real
    time instead of bursting (no catch-up: the backlog is dropped), the robot stands on, and the
    bridge's /diagnostics says so: ERROR, the real-time factor below 0.5; a 0.5 s SIGSTOP of the
    leg controller meanwhile does not drop it either."""
    s = stand
    pids = graph_processes(s.graph.pid)
    t0 = time.monotonic()
    with Throttle(pids["sim_bridge"]):
        said = s.spin(
            15.0, lambda: s.bridge_level == b"\x02" and "real-time factor" in s.bridge_message
        )
        assert said, (s.bridge_level, getattr(s, "bridge_message", ""))
        assert float(s.bridge["real_time_factor"]) < 0.5
        os.kill(pids["leg_controller"], signal.SIGSTOP)
        try:
            s.spin(0.5)
        finally:
            os.kill(pids["leg_controller"], signal.SIGCONT)
        s.spin(3.0)
    s.spin(3.0)
    z = s.heights(t0)
    print(f"starved: torso {z.min():.4f}..{z.max():.4f} m, {s.bridge_message}")
    assert len(z) > 20 and np.abs(z - NOMINAL_TORSO_HEIGHT).max() < 0.03
    assert s.bridge.get("fell") == "none" and int(s.bridge["dropped_periods"]) > 100
