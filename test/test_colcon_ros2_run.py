"""The package builds with colcon and every executable starts as ``ros2 run`` would start it.

colcon (colcon-core + colcon-ros from PyPI) builds a copy of the package into a temporary
workspace; each console script of setup.py is then resolved exactly as ``ros2 run`` does
(``get_package_prefix`` + ``lib/quadruped_grasp/<exe>``) in an environment that sees only the
install (not the source tree), and started: a node must join the graph under its registered
name, stay up, and exit 0 on SIGINT. An executable whose module is missing fails here.
"""

from __future__ import annotations

import os
import runpy
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import pytest

from quadruped_grasp.nodes import NODES, PACKAGE, TOOLS

REPO = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).parent / "colcon"
PACKAGE_FILES = ("package.xml", "setup.py", "setup.cfg", "resource", "config", "models", "launch")
NODE_BY_EXECUTABLE = {spec.executable: spec for spec in NODES}


def setup_py_console_scripts() -> dict[str, str]:
    """setup.py's console_scripts as {executable: "module:function"}, by running setup.py."""
    import setuptools

    captured: dict = {}
    original = setuptools.setup
    setuptools.setup = lambda **kwargs: captured.update(kwargs)
    cwd = os.getcwd()
    try:
        os.chdir(REPO)
        runpy.run_path(str(REPO / "setup.py"), run_name="__main__")
    finally:
        setuptools.setup = original
        os.chdir(cwd)
    lines = captured["entry_points"]["console_scripts"]
    return dict((part.strip() for part in line.split("=", 1)) for line in lines)


CONSOLE_SCRIPTS = setup_py_console_scripts()


def copy_package_sources(destination: Path) -> None:
    """What setup.py builds from (its files, data folders, Python packages), nothing else."""
    from setuptools import find_packages

    destination.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in PACKAGE_FILES:
        source = REPO / name
        if source.is_dir():
            shutil.copytree(source, destination / name, ignore=ignore)
        else:
            shutil.copy2(source, destination / name)
    for package in find_packages(str(REPO), exclude=["test", "test.*"]):
        if "." not in package:
            shutil.copytree(REPO / package, destination / package, ignore=ignore)


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Path:
    """colcon-build a copy of the package; return the package's install prefix."""
    if not COLCON.is_file():
        pytest.fail(f"colcon not found at {COLCON}: install colcon-core and colcon-ros")
    ws = tmp_path_factory.mktemp("colcon_ws")
    copy_package_sources(ws / "src" / PACKAGE)
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    env["PATH"] = f"{COLCON.parent}{os.pathsep}{env.get('PATH', '')}"  # colcon runs `python3`
    proc = subprocess.run(
        [
            str(COLCON), "--log-base", str(ws / "log"), "build",
            "--base-paths", str(ws / "src"),
            "--build-base", str(ws / "build"),
            "--install-base", str(ws / "install"),
            "--event-handlers", "console_direct-",
        ],
        cwd=ws, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, f"colcon build failed:\n{proc.stdout}\n{proc.stderr}"
    prefix = ws / "install" / PACKAGE
    assert prefix.is_dir(), f"no isolated install prefix at {prefix}"
    return prefix


def site_packages(prefix: Path) -> Path:
    rel = Path(sysconfig.get_path("purelib")).relative_to(sysconfig.get_path("data"))
    path = prefix / rel
    assert (path / PACKAGE / "__init__.py").is_file(), f"package not installed under {path}"
    return path


@pytest.fixture
def installed_env(install, ros_domain, monkeypatch) -> dict[str, str]:
    """What sourcing install/setup.sh would set (on the test's own ROS domain), no source tree."""
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(install))
    monkeypatch.setenv("PYTHONPATH", str(site_packages(install)))
    monkeypatch.delenv("QUADRUPED_GRASP_MODELS", raising=False)
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def ros2_run_path(executable: str) -> Path:
    """``ros2 run quadruped_grasp <executable>``'s lookup, verbatim."""
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE / executable


def run_in_install(env, code: str) -> str:
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd="/", capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


def test_install_has_the_ament_index_marker_config_and_models(install, installed_env):
    share = install / "share" / PACKAGE
    assert (install / "share/ament_index/resource_index/packages" / PACKAGE).is_file()
    assert (share / "package.xml").is_file()
    for folder in ("config", "models"):
        source = sorted(
            p.relative_to(REPO)
            for p in (REPO / folder).rglob("*")
            if p.is_file() and "__pycache__" not in p.parts
        )
        installed = sorted(p.relative_to(share) for p in (share / folder).rglob("*") if p.is_file())
        assert installed == source, f"share/{PACKAGE}/{folder} differs from {folder}/"
    # Run from the install, the code finds its data in share/, not in the source tree.
    out = run_in_install(
        installed_env,
        "import quadruped_grasp, quadruped_grasp.robot_model as m, grasp_launch.launch as l\n"
        "print(quadruped_grasp.__file__); print(m.models_dir()); print(l.default_config_dir())",
    )
    module_file, models, config = out.splitlines()
    assert Path(module_file).is_relative_to(install), module_file
    assert Path(models) == share / "models"
    assert Path(config) == share / "config"


def test_every_console_script_is_known(install):
    """setup.py installs nodes of the registry (quadruped_grasp/nodes.py) and its tools only."""
    unknown = set(CONSOLE_SCRIPTS) - set(NODE_BY_EXECUTABLE) - set(TOOLS)
    assert not unknown, f"console scripts missing from quadruped_grasp/nodes.py: {unknown}"
    for exe in CONSOLE_SCRIPTS:
        assert (install / "lib" / PACKAGE / exe).is_file(), f"{exe} not in lib/{PACKAGE}"


def test_grasp_launch_runs_from_the_install_and_finds_the_nodes_there(installed_env):
    launcher = ros2_run_path("grasp_launch")
    proc = subprocess.run(
        [str(launcher), "--help"], env=installed_env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0 and "usage: grasp_launch" in proc.stdout, proc.stderr
    proc = subprocess.run(
        [str(launcher), "--list"], env=installed_env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    for spec in NODES:
        if spec.executable in CONSOLE_SCRIPTS:
            line = next(s for s in proc.stdout.splitlines() if s.startswith(spec.name + " "))
            assert f"ament index: {ros2_run_path(spec.executable)}" in line, line


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_every_tool_runs_from_the_install(tool, installed_env):
    """Each non-node executable resolves as `ros2 run` would and answers --help."""
    proc = subprocess.run(
        [str(ros2_run_path(tool)), "--help"],
        env=installed_env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "usage:" in proc.stdout


def wait_for_node(probe, name: str, process: subprocess.Popen, timeout_s: float) -> bool:
    """True once ``name`` is on the graph; False on timeout or when the process ended."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and process.poll() is None:
        if any(n == name for n, _ in probe.get_node_names_and_namespaces()):
            return True
        time.sleep(0.2)
    return False


@pytest.mark.ros
@pytest.mark.parametrize(
    "executable", [exe for exe in CONSOLE_SCRIPTS if exe not in TOOLS] or ["<none>"]
)
def test_node_executable_starts_joins_the_graph_and_stops_on_sigint(
    executable, installed_env, install, rclpy_context
):
    import rclpy

    spec = NODE_BY_EXECUTABLE.get(executable)
    assert spec is not None, f"{executable} is not in the node registry (quadruped_grasp/nodes.py)"
    path = ros2_run_path(executable)
    config = install / "share" / PACKAGE / "config" / spec.config_file
    assert config.is_file(), f"no installed config for {spec.name}: {config}"
    process = subprocess.Popen(
        [str(path), "--ros-args", "--params-file", str(config)],
        env=installed_env,
        cwd="/",
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    probe = rclpy.create_node("colcon_test_probe", context=rclpy_context)
    try:
        joined = wait_for_node(probe, spec.name, process, timeout_s=30.0)
        if joined:
            time.sleep(2.0)  # and it stays up
        alive = process.poll() is None
        if alive:
            process.send_signal(signal.SIGINT)
        try:
            output, _ = process.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            output, _ = process.communicate()
            pytest.fail(f"{executable} did not stop within 20 s of SIGINT:\n{output}")
    finally:
        probe.destroy_node()
        if process.poll() is None:
            process.kill()
            process.wait()
    assert alive, f"{executable} exited with {process.returncode} on its own:\n{output}"
    assert joined, f"{executable} never showed up as node '{spec.name}' within 30 s:\n{output}"
    assert process.returncode == 0, f"{executable} exited {process.returncode} on SIGINT:\n{output}"
