"""Shared test fixtures: an isolated DDS domain per test, the robot model, subprocess helpers."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings
from ros_helpers import next_domain_id

REPO = Path(__file__).resolve().parents[1]

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
# The machine calibration every results file carries (quadruped_grasp.machine): short here.
os.environ.setdefault("QUADRUPED_GRASP_CALIBRATION_S", "0.05")
# The graph's Fast DDS profile (fast repairs of fragmented images), as grasp_launch sets it.
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(REPO / "config" / "fastdds.xml"))


# Hypothesis (issue 27): `make test` runs the derandomised "ci" profile (the same examples every
# run, seconds); `make fuzz` the long random "fuzz" one (HYPOTHESIS_PROFILE=fuzz,
# FUZZ_EXAMPLES=N per input).
_PROFILE = dict(
    database=None, deadline=None, print_blob=True, suppress_health_check=list(HealthCheck)
)
settings.register_profile(
    "ci", max_examples=int(os.environ.get("FUZZ_EXAMPLES", "12")), derandomize=True, **_PROFILE
)
settings.register_profile(
    "fuzz", max_examples=int(os.environ.get("FUZZ_EXAMPLES", "300")), **_PROFILE
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def pytest_terminal_summary(terminalreporter):
    """The examples each fuzzed input got (test/fuzz_harness.py), when any ran."""
    from fuzz_harness import COUNTS

    if not COUNTS:
        return
    terminalreporter.section("fuzzed inputs: examples run")
    for (node, endpoint), n in sorted(COUNTS.items()):
        terminalreporter.write_line(f"{n:7d}  {node:15s} {endpoint}")
    terminalreporter.write_line(f"{sum(COUNTS.values()):7d}  in all, {len(COUNTS)} inputs")


@pytest.fixture
def ros_domain(monkeypatch) -> int:
    """A fresh ROS_DOMAIN_ID with localhost-only discovery, for this test and its children."""
    domain = next_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    return domain


@pytest.fixture
def rclpy_context(ros_domain):
    """An initialised rclpy Context on the test's own domain; shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    yield context
    context.try_shutdown()


def python_module_cmd(module: str, *args: str) -> list[str]:
    """Command line that runs ``python -m module args`` with this interpreter."""
    return [sys.executable, "-m", module, *args]


@pytest.fixture
def child_env(ros_domain) -> dict[str, str]:
    """Environment for child processes: same domain, repo on PYTHONPATH."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def run_quiet(cmd: list[str], **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, **kwargs)


@pytest.fixture(scope="module")
def static_scene_frame():
    """A rendered wrist-camera frame of the static scenario (seed 7: the bag in view) and the
    joint state it was taken at."""
    from sim_bridge.scenarios import make_scenario
    from sim_bridge.simulation import SimConfig, Simulation

    sim = Simulation(SimConfig())
    sim.reset(make_scenario("static", 7).layout)
    frame = sim.render_camera()
    yield frame, sim.joint_state()
    sim.close()
