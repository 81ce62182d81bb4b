"""Helpers for tests that talk DDS: start nodes as processes, wait for messages with timeouts."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from quadruped_grasp.ros.stamps import stamp_seconds  # noqa: E402,F401  (re-exported for tests)

REPO = Path(__file__).resolve().parents[1]

# ROS_DOMAIN_IDs for tests: 1..90, ten per pytest process, so parallel runs do not cross-talk
# (ROS_DOMAIN_ID must stay <= 101 on Linux; the benchmarks use 91..99). A pytest-xdist worker
# (PYTEST_XDIST_WORKER=gwN) takes its block by N from its run's controller process (its parent),
# so the workers of one run never share a block; a plain run takes it by its pid.


def _domain_block() -> int:
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    if worker.startswith("gw") and worker[2:].isdigit():
        return (os.getppid() + int(worker[2:])) % 9
    return os.getpid() % 9


_DOMAIN_BASE = 1 + _domain_block() * 10
_domain_counter = iter(range(1_000_000))


def next_domain_id() -> int:
    return _DOMAIN_BASE + next(_domain_counter) % 10


def _die_with_the_test_run() -> None:
    """In the child before exec: SIGTERM when the process that started it dies (Linux's
    PR_SET_PDEATHSIG), so a killed test run leaves no node on its DDS domain."""
    import ctypes

    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # 1: PR_SET_PDEATHSIG


class NodeProcess:
    """A node started as ``python -m module --ros-args ...`` with its output captured to a file
    (ended with the test run if that is killed)."""

    def __init__(self, module: str, ros_args: list[str], env: dict[str, str], log: Path):
        self.log_path = log
        self._log = open(log, "w")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", module, "--ros-args", *ros_args],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=env,
            cwd=REPO,
            preexec_fn=_die_with_the_test_run if sys.platform == "linux" else None,
        )

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def stop(self, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


def spin_until(node, executor, condition: Callable[[], bool], timeout: float) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout`` wall seconds pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.02)
    return condition()


def params_file(tmp_path: Path, node: str, params: dict) -> Path:
    """Write a ROS 2 parameter YAML for ``node``."""
    import yaml

    path = tmp_path / f"{node}.yaml"
    path.write_text(yaml.safe_dump({node: {"ros__parameters": params}}))
    return path


def lockstep_graph_on_own_domain(params: list[str], log_dir: Path, **launch):
    """A lockstep graph (``grasp_eval.graph.launch_graph``: ``params``, ``launch``'s options)
    on a fresh ROS domain with localhost-only discovery, and an rclpy Context initialised on
    that domain: (the graph's process, the context)."""
    import rclpy
    from rclpy.context import Context

    from grasp_eval.graph import launch_graph

    domain = next_domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    graph = launch_graph("lockstep", params, log_dir=log_dir, env=env, **launch)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    return graph, context


def ros_env(base: dict[str, str]) -> dict[str, str]:
    env = dict(base)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def active(node):
    """A managed node (gdc, jtp) configured and activated, as its launcher brings it up."""
    from rclpy.lifecycle import TransitionCallbackReturn

    assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS, node.lifecycle_state
    assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS, node.lifecycle_state
    return node


def realtime_bridge_without_camera(context):
    """sim_bridge in this process (its callbacks called directly): real time, no camera."""
    from rclpy.parameter import Parameter

    from sim_bridge.sim_bridge_node import SimBridgeNode

    overrides = [Parameter("mode", value="realtime"), Parameter("camera_enabled", value=False)]
    return SimBridgeNode(context=context, parameter_overrides=overrides)
