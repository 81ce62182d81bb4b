"""grasp_launch: output prefixes, duration, a dying child, signal forwarding, clear errors.

The children are small ``python -c`` scripts (print, sleep, exit 3, ignore SIGINT ...) or fake
executables on PATH, so these tests exercise process management without any ROS node.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import queue
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from grasp_launch import launch
from grasp_launch.launch import ChildSpec, Launcher, LaunchError, ParamOverride
from quadruped_grasp.nodes import NODES, console_scripts, node_spec

REPO = Path(__file__).resolve().parents[1]

# A well-behaved node stand-in: says it is ready, exits 0 on SIGINT (as rclpy nodes do).
POLITE = textwrap.dedent(
    """
    import os, signal, sys, time
    def stop(signum, frame):
        print("got", signal.Signals(signum).name, flush=True)
        sys.exit(0)
    signal.signal(signal.SIGINT, stop)
    print("ready", os.getpid(), flush=True)
    time.sleep(60)
    """
)


def py(code: str) -> tuple[str, ...]:
    return (sys.executable, "-c", code)


def run_launcher(children, duration_s=None, **kwargs):
    out, err = io.StringIO(), io.StringIO()
    launcher = Launcher(children, stdout=out, stderr=err, **kwargs)
    result = launcher.run(duration_s)
    return result, out.getvalue(), err.getvalue()


def assert_gone(pid: int) -> None:
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


# --- Launcher, in process ---------------------------------------------------------------------


def test_output_is_prefixed_line_by_line_and_duration_exits_0():
    talker = "import sys\nprint('hello\\nworld', flush=True)\nprint('oops', file=sys.stderr, flush=True)\n"
    children = [
        ChildSpec("alpha", py(talker + POLITE)),
        ChildSpec("beta", py(POLITE)),
    ]
    result, out, err = run_launcher(children, duration_s=3.0, grace_s=5.0)
    assert result.exit_code == 0
    assert "duration" in result.reason
    lines = out.splitlines()
    assert "[alpha] hello" in lines and "[alpha] world" in lines
    assert "[alpha] oops" in err.splitlines()  # stderr stays on stderr
    assert any(line.startswith("[beta] ready ") for line in lines)
    for name in ("alpha", "beta"):
        child = result.children[name]
        assert f"[{name}] got SIGINT" in lines
        assert child.stopped_with == "SIGINT" and child.returncode == 0
        assert_gone(child.pid)
    assert "[grasp_launch] shutting down: duration" in err


def test_log_dir_gets_each_childs_output(tmp_path):
    children = [ChildSpec("alpha", py("print('to the log', flush=True)\n" + POLITE))]
    result, _, _ = run_launcher(children, duration_s=3.0, log_dir=tmp_path / "logs")
    assert result.exit_code == 0
    log = (tmp_path / "logs" / "alpha.log").read_text()
    assert "to the log\n" in log and "got SIGINT" in log


def test_a_dying_child_stops_the_others_and_sets_the_exit_code():
    children = [
        ChildSpec("steady", py(POLITE)),
        ChildSpec("crasher", py("import sys, time\ntime.sleep(2.0)\nsys.exit(3)")),
    ]
    result, _, err = run_launcher(children, duration_s=30.0)
    assert result.exit_code == 3
    assert "crasher exited on its own with code 3" in result.reason
    assert result.children["crasher"].stopped_with is None
    steady = result.children["steady"]
    assert steady.stopped_with == "SIGINT" and steady.returncode == 0
    assert_gone(steady.pid)
    assert "crasher ended with code 3 (on its own)" in err


@pytest.mark.parametrize(
    ("code", "expected"),
    [
        ("import sys; sys.exit(0)", 1),
        ("import os, signal; os.kill(os.getpid(), signal.SIGKILL)", 137),
    ],
)
def test_a_child_ending_without_an_error_code_still_fails_the_launch(code, expected):
    result, _, _ = run_launcher(
        [ChildSpec("steady", py(POLITE)), ChildSpec("quitter", py(code))], duration_s=30.0
    )
    assert result.exit_code == expected


def test_a_respawning_child_comes_back_with_backoff_and_its_status_says_so():
    """respawn: started again after its delay, doubled after each quick exit; status() gives
    each child's exits, respawns and last code; the steady child is never touched."""
    children = [
        ChildSpec("steady", py(POLITE)),
        ChildSpec(
            "flaky",
            py("import sys, time\ntime.sleep(0.3)\nsys.exit(5)"),
            respawn=True,
            respawn_delay_s=0.2,
        ),
    ]
    out, err = io.StringIO(), io.StringIO()
    launcher = Launcher(children, stdout=out, stderr=err)
    seen = []
    watcher = threading.Thread(
        target=lambda: [seen.append(launcher.status()) or time.sleep(0.1) for _ in range(40)]
    )
    watcher.start()
    result = launcher.run(4.0)
    watcher.join()
    assert result.exit_code == 0 and "duration" in result.reason
    flaky = result.children["flaky"]
    assert flaky.exits >= 3 and flaky.respawns >= 2 and set(flaky.exit_codes) == {5}
    text = err.getvalue()
    assert "respawning in 0.2 s" in text and "respawning in 0.4 s" in text  # backed off
    assert result.children["steady"].respawns == 0
    assert result.children["steady"].stopped_with == "SIGINT"
    down = [c for snap in seen for c in snap if c.name == "flaky" and not c.running]
    assert down and all(c.respawn_in_s is not None and c.last_exit_code == 5 for c in down)


def test_launch_health_is_error_while_a_node_is_down_and_warn_after_a_respawn():
    from grasp_launch.launch import ChildStatus
    from grasp_launch.monitor import launch_health

    up = ChildStatus("gdc", True, 11, 0, 0, None, None, 30.0)
    level, message, values = launch_health([up])
    assert level == b"\x00" and values["gdc"] == "running (pid 11)"
    down = ChildStatus("jtp", False, 12, 1, 0, -9, 0.7, 0.3)
    level, message, values = launch_health([up, down])
    assert level == b"\x02" and message == "down: jtp"
    assert values["jtp"] == "down: exited with code -9, respawn in 0.7 s"
    assert values["jtp_exits"] == "1" and values["jtp_last_exit_code"] == "-9"
    back = ChildStatus("jtp", True, 13, 1, 1, -9, None, 2.0)
    level, message, values = launch_health([up, back])
    assert level == b"\x01" and message == "respawned: jtp" and values["jtp_respawns"] == "1"
    settled = dataclasses.replace(back, since_change_s=60.0)
    assert launch_health([up, settled])[0] == b"\x00"


def test_sigint_ignored_escalates_to_sigterm_then_sigkill():
    ignores_int = "import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n" + POLITE.replace(
        "signal.signal(signal.SIGINT, stop)", ""
    )
    ignores_all = (
        "import signal\nfor s in (signal.SIGINT, signal.SIGTERM):\n"
        "    signal.signal(s, signal.SIG_IGN)\nprint('ready', flush=True)\n"
        "import time\ntime.sleep(60)\n"
    )
    result, _, err = run_launcher(
        [ChildSpec("stubborn", py(ignores_int)), ChildSpec("deaf", py(ignores_all))],
        duration_s=3.0,
        grace_s=0.5,
        term_grace_s=0.5,
    )
    assert result.exit_code == 0  # a requested stop, even if it needed force
    assert result.children["stubborn"].returncode == -signal.SIGTERM
    assert result.children["deaf"].returncode == -signal.SIGKILL
    assert result.children["deaf"].stopped_with == "SIGKILL"
    assert "sending SIGKILL to deaf" in err


def test_stop_request_from_another_thread():
    out, err = io.StringIO(), io.StringIO()
    launcher = Launcher([ChildSpec("alpha", py(POLITE))], stdout=out, stderr=err)
    threading.Timer(1.0, launcher.request_stop, args=("test says stop",)).start()
    result = launcher.run()
    assert result.exit_code == 0 and result.reason == "test says stop"
    assert result.children["alpha"].returncode == 0


def test_unstartable_child_is_a_clear_error_and_stops_the_started_ones():
    launcher = Launcher(
        [ChildSpec("alpha", py(POLITE)), ChildSpec("ghost", ("/nonexistent/ghost_node",))],
        stdout=io.StringIO(),
        stderr=io.StringIO(),
    )
    with pytest.raises(LaunchError, match="cannot start ghost"):
        launcher.run(5.0)
    assert launcher._children[0].process.poll() is not None


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_duration_is_rejected(bad):
    with pytest.raises(LaunchError, match="duration"):
        Launcher([ChildSpec("alpha", py(POLITE))]).run(bad)


def test_children_need_unique_names():
    with pytest.raises(LaunchError, match="unique"):
        Launcher([ChildSpec("a", py(POLITE)), ChildSpec("a", py(POLITE))])


# --- signals sent to a launcher process ---------------------------------------------------------


class LineReader:
    """Collects a process's output lines in a thread so the test can wait for one with a timeout."""

    def __init__(self, stream):
        self.lines: list[str] = []
        self._queue: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream):
        for line in stream:
            self._queue.put(line.rstrip("\n"))

    def wait_for(self, predicate, timeout_s: float = 20.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self._queue.get(timeout=0.1)
            except queue.Empty:
                continue
            self.lines.append(line)
            if predicate(line):
                return line
        raise AssertionError(f"no matching line within {timeout_s} s; got {self.lines}")

    def drain(self) -> list[str]:
        while True:
            try:
                self.lines.append(self._queue.get(timeout=0.5))
            except queue.Empty:
                return self.lines


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_to_the_launcher_is_forwarded_as_sigint_and_exits_0(sig):
    script = textwrap.dedent(
        f"""
        import sys
        from grasp_launch.launch import ChildSpec, Launcher
        code = {POLITE!r}
        launcher = Launcher([ChildSpec(n, (sys.executable, "-c", code)) for n in ("a", "b")])
        with launcher.signal_handlers():
            sys.exit(launcher.run().exit_code)
        """
    )
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    try:
        reader = LineReader(proc.stdout)
        pids = {}
        for _ in range(2):
            line = reader.wait_for(lambda s: " ready " in s)
            name, _, pid = line.partition(" ready ")
            pids[name] = int(pid)
        assert set(pids) == {"[a]", "[b]"}
        proc.send_signal(sig)
        assert proc.wait(timeout=20) == 0
        lines = reader.drain()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "[a] got SIGINT" in lines and "[b] got SIGINT" in lines
    assert f"[grasp_launch] shutting down: received {sig.name}" in lines
    for pid in pids.values():
        assert_gone(pid)


# --- the grasp_launch command line ------------------------------------------------------------

FAKE_NODE = textwrap.dedent(
    """\
    #!{python}
    import json, os, signal, sys, time
    signal.signal(signal.SIGINT, lambda *a: sys.exit(0))
    print("ARGV " + json.dumps(sys.argv[1:]), flush=True)
    exit_after = os.environ.get("FAKE_EXIT_" + os.path.basename(sys.argv[0]))
    if exit_after:
        time.sleep(float(exit_after.split(":")[0]))
        sys.exit(int(exit_after.split(":")[1]))
    time.sleep(60)
    """
)


@pytest.fixture
def fake_install(tmp_path):
    """A PATH folder with a fake executable per node, and a config folder with one YAML each."""
    bin_dir, config_dir = tmp_path / "bin", tmp_path / "config"
    bin_dir.mkdir()
    config_dir.mkdir()
    for spec in NODES:
        exe = bin_dir / spec.executable
        exe.write_text(FAKE_NODE.format(python=sys.executable))
        exe.chmod(0o755)
        (config_dir / spec.config_file).write_text(f"{spec.name}:\n  ros__parameters: {{}}\n")
    env = dict(os.environ)
    env.update(
        PATH=f"{bin_dir}{os.pathsep}{env.get('PATH', '')}",
        PYTHONPATH=str(REPO),
        PYTHONUNBUFFERED="1",
        AMENT_PREFIX_PATH="",  # no installed quadruped_grasp may shadow the fakes
    )
    return bin_dir, config_dir, env


def grasp_launch(args, env, timeout=60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "grasp_launch.launch", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
    )


def argv_of(node: str, stdout: str) -> list[str]:
    for line in stdout.splitlines():
        if line.startswith(f"[{node}] ARGV "):
            return json.loads(line.split(" ARGV ", 1)[1])
    raise AssertionError(f"{node} printed no ARGV line:\n{stdout}")


def test_cli_starts_selected_nodes_with_config_and_overrides(fake_install, tmp_path):
    _, config_dir, env = fake_install
    proc = grasp_launch(
        [
            "--nodes", "gdc,sim_bridge",
            "--config-dir", str(config_dir),
            "--sim-time",
            "--param", "gdc:device:=cpu",
            "--duration", "3",
            "--log-dir", str(tmp_path / "logs"),
        ],
        env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    sim = argv_of("sim_bridge", proc.stdout)
    assert sim == ["--ros-args", "--params-file", str(config_dir / "sim_bridge.yaml")]
    gdc = argv_of("gdc", proc.stdout)
    assert gdc == [
        "--ros-args",
        "--params-file", str(config_dir / "gdc.yaml"),
        "-p", "use_sim_time:=true",
        "-p", "device:=cpu",
    ]  # fmt: skip
    assert "[jtp]" not in proc.stdout
    # Start order is the registry's (the simulator first), not the command line's.
    assert proc.stderr.index("started sim_bridge") < proc.stderr.index("started gdc")
    assert (tmp_path / "logs" / "gdc.log").read_text().startswith("ARGV ")


def test_cli_exit_with_parent_stops_the_graph_when_its_starter_is_killed(fake_install):
    """A test or tool that starts a graph and is killed (SIGKILL: no cleanup runs) must not
    leave the graph running on its DDS domain, where the next run would meet it."""
    _, config_dir, env = fake_install
    starter = textwrap.dedent(
        f"""
        import subprocess, sys, time
        subprocess.Popen([sys.executable, "-m", "grasp_launch.launch", "--nodes", "gdc,jtp",
                          "--config-dir", {str(config_dir)!r}, "--no-monitor",
                          "--exit-with-parent"], stderr=subprocess.STDOUT)
        time.sleep(60)
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", starter], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        reader = LineReader(proc.stdout)
        up = ("[gdc] ARGV ", "[jtp] ARGV ")  # both up, so the SIGINT does not land in a start
        reader.wait_for(lambda _: all(any(s.startswith(u) for s in reader.lines) for u in up))
        pids = [
            int(s.split("(pid ", 1)[1].split(")", 1)[0])
            for s in reader.lines
            if s.startswith("[grasp_launch] started ")
        ]
        assert len(pids) == 2, reader.lines
        proc.kill()  # the starter dies without a word to the launcher
        reader.wait_for(lambda s: f"its parent process {proc.pid} exited" in s)
        reader.wait_for(lambda s: "jtp ended with code 0 (after SIGINT)" in s)
    finally:
        if proc.poll() is None:
            proc.kill()
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and any(os.path.exists(f"/proc/{p}") for p in pids):
        time.sleep(0.1)
    for pid in pids:
        assert_gone(pid)


def test_cli_default_starts_every_node_found(fake_install):
    _, config_dir, env = fake_install
    proc = grasp_launch(["--config-dir", str(config_dir), "--duration", "3", "--no-monitor"], env)
    assert proc.returncode == 0, proc.stderr
    for spec in NODES:
        assert argv_of(spec.name, proc.stdout)[:2] == ["--ros-args", "--params-file"]


def test_cli_child_death_gives_its_exit_code_without_respawn(fake_install):
    _, config_dir, env = fake_install
    env["FAKE_EXIT_jtp_node"] = "2.0:3"
    proc = grasp_launch(
        ["--nodes", "jtp,gdc", "--config-dir", str(config_dir), "--no-respawn", "--no-monitor"],
        env,
    )
    assert proc.returncode == 3
    assert "jtp exited on its own with code 3" in proc.stderr
    assert "gdc ended with code 0 (after SIGINT)" in proc.stderr


def test_cli_a_node_that_exits_respawns_and_only_the_simulator_ends_the_graph(fake_install):
    """The exit policy (issue 27): jtp exits (code 3) and comes back, twice; the simulator's
    exit (code 4) ends the graph with its code, and the others are stopped."""
    _, config_dir, env = fake_install
    env["FAKE_EXIT_jtp_node"] = "1.0:3"
    env["FAKE_EXIT_sim_bridge_node"] = "5.0:4"
    graph = ["--nodes", "sim_bridge,jtp,gdc", "--config-dir", str(config_dir)]
    proc = grasp_launch([*graph, "--respawn-delay", "0.5", "--no-monitor"], env)
    assert proc.returncode == 4, proc.stderr
    assert "jtp exited on its own with code 3 after" in proc.stderr
    assert "respawning in 0.5 s" in proc.stderr
    assert "respawned jtp (pid" in proc.stderr and ", respawn 2)" in proc.stderr
    assert "shutting down: sim_bridge exited on its own with code 4" in proc.stderr
    assert "gdc ended with code 0 (after SIGINT)" in proc.stderr
    assert proc.stdout.count("[jtp] ARGV ") >= 3  # started three times, same command line
    assert len({line for line in proc.stdout.splitlines() if line.startswith("[jtp] ARGV")}) == 1


def test_cli_a_node_that_cannot_start_is_not_respawned(fake_install):
    """Exit code 2 before a node ever ran (a bad parameter): restarting it cannot help, the
    graph ends with it."""
    _, config_dir, env = fake_install
    env["FAKE_EXIT_gdc_node"] = "0.2:2"
    proc = grasp_launch(
        ["--nodes", "gdc,jtp", "--config-dir", str(config_dir), "--no-monitor"], env
    )
    assert proc.returncode == 2
    assert "gdc exited on its own with code 2 (it cannot start with its parameters" in proc.stderr
    assert "respawned gdc" not in proc.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--nodes", "sim_bridge,gpd"], "unknown node(s) gpd (known nodes: sim_bridge,"),
        (["--nodes", "gdc,gdc"], "listed twice"),
        (["--nodes", ","], "at least one node"),
        (["--nodes", "gdc", "--param", "gdc:device=cpu"], "NODE:NAME:=VALUE"),
        (["--nodes", "gdc", "--param", "jtp:rate:=5"], "'jtp', which is not being started"),
        (["--nodes", "gdc", "--param", "gpd:rate:=5"], "--param for unknown node 'gpd'"),
    ],
)
def test_cli_bad_arguments_are_clear_errors(fake_install, args, message):
    _, config_dir, env = fake_install
    proc = grasp_launch([*args, "--config-dir", str(config_dir), "--duration", "1"], env)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert "ARGV" not in proc.stdout  # nothing was started


def test_cli_missing_or_broken_config_is_a_clear_error(fake_install, tmp_path):
    _, config_dir, env = fake_install
    (config_dir / "gdc.yaml").unlink()
    proc = grasp_launch(["--nodes", "gdc", "--config-dir", str(config_dir)], env)
    assert proc.returncode == 2
    assert f"config file for node 'gdc' not found: {config_dir / 'gdc.yaml'}" in proc.stderr
    (config_dir / "jtp.yaml").write_text("jtp: [unclosed\n")
    proc = grasp_launch(["--nodes", "jtp", "--config-dir", str(config_dir)], env)
    assert proc.returncode == 2 and "is not valid YAML" in proc.stderr
    missing = tmp_path / "nowhere"
    proc = grasp_launch(["--nodes", "jtp", "--config-dir", str(missing)], env)
    assert proc.returncode == 2 and f"config directory not found: {missing}" in proc.stderr


@pytest.mark.parametrize("bad", ["0", "-2", "soon", "nan"])
def test_cli_bad_duration(fake_install, bad):
    _, config_dir, env = fake_install
    proc = grasp_launch(["--duration", bad, "--config-dir", str(config_dir)], env)
    assert proc.returncode == 2 and "--duration" in proc.stderr


# --- planning and resolution (no processes) ---------------------------------------------------


def write_configs(folder: Path) -> Path:
    folder.mkdir(exist_ok=True)
    for spec in NODES:
        (folder / spec.config_file).write_text(f"{spec.name}:\n  ros__parameters: {{}}\n")
    return folder


def test_default_selection_skips_nodes_that_are_not_installed(tmp_path):
    config_dir = write_configs(tmp_path / "config")
    present = {"sim_bridge", "jtp"}
    skipped = []

    def resolve(spec):
        if spec.name in present:
            return launch.ResolvedCommand((f"/opt/{spec.executable}",), "PATH")
        return None

    children = launch.plan_children(
        None, config_dir=config_dir, resolve=resolve, report=skipped.append
    )
    assert [c.name for c in children] == ["sim_bridge", "jtp"]
    assert children[1].command[0] == "/opt/jtp_node"
    assert len(skipped) == len(NODES) - len(present)
    assert all("is not installed" in s for s in skipped)
    with pytest.raises(LaunchError, match="executable gdc_node not found"):
        launch.plan_children(["gdc"], config_dir=config_dir, resolve=resolve)
    with pytest.raises(LaunchError, match="no node executable found"):
        launch.plan_children(None, config_dir=config_dir, resolve=lambda spec: None)


def test_no_sim_time_and_module_fallback_environment(tmp_path, monkeypatch):
    config_dir = write_configs(tmp_path / "config")
    monkeypatch.setenv("PYTHONPATH", "/somewhere")

    def resolve(spec):
        return launch.ResolvedCommand((sys.executable, "-c", "pass"), "module", "/src")

    children = launch.plan_children(
        ["sim_bridge", "leg_controller"], config_dir=config_dir, sim_time=False, resolve=resolve
    )
    assert "use_sim_time:=false" not in children[0].command  # the clock source keeps its own
    assert children[1].command[-2:] == ("-p", "use_sim_time:=false")
    assert children[1].env["PYTHONPATH"] == f"/src{os.pathsep}/somewhere"


def test_the_nodes_run_on_the_simulators_clock_whenever_it_is_started(tmp_path):
    """With sim_bridge, every other node gets use_sim_time true, in lockstep and in real time
    (the simulator publishes /clock in both, as under Gazebo); without it the config files
    decide (the robot's system clock); --sim-time / --no-sim-time override."""
    config_dir = write_configs(tmp_path / "config")

    def resolve(spec):
        return launch.ResolvedCommand((f"/opt/{spec.executable}",), "PATH")

    def sim_time_arg(nodes, params=(), sim_time=None):
        children = launch.plan_children(
            nodes, config_dir=config_dir, params=params, resolve=resolve, sim_time=sim_time
        )
        command = children[-1].command
        return next((a for a in command if a.startswith("use_sim_time")), None)

    both = ["sim_bridge", "leg_controller"]
    assert sim_time_arg(both) == "use_sim_time:=true"  # default mode realtime
    for mode in ("lockstep", "realtime"):
        override = launch.ParamOverride.parse(f"sim_bridge:mode:={mode}")
        assert sim_time_arg(both, [override]) == "use_sim_time:=true"
    assert sim_time_arg(["leg_controller"]) is None  # no simulator: the config files decide
    assert sim_time_arg(both, sim_time=False) == "use_sim_time:=false"
    bridge = launch.plan_children(["sim_bridge"], config_dir=config_dir, resolve=resolve)[0]
    assert not any(a.startswith("use_sim_time") for a in bridge.command)  # the clock itself


def make_exe(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("#!/bin/sh\n")
    path.chmod(0o755)
    return path


def test_resolution_order_ament_index_then_launcher_folder_then_path(tmp_path, monkeypatch):
    # gdc's entry point under an executable name installed nowhere (not in the venv's bin)
    spec = dataclasses.replace(node_spec("gdc"), executable="qg_test_only_node")
    prefix = tmp_path / "install"
    (prefix / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (prefix / "share/ament_index/resource_index/packages/quadruped_grasp").write_text("")
    in_prefix = make_exe(prefix / "lib/quadruped_grasp/qg_test_only_node")
    beside = make_exe(tmp_path / "other/lib/quadruped_grasp/qg_test_only_node")
    on_path = make_exe(tmp_path / "bin/qg_test_only_node")
    monkeypatch.setenv("PATH", str(on_path.parent))
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    argv0 = str(beside.parent / "grasp_launch")
    never = lambda module: False  # noqa: E731

    found = launch.resolve_executable(spec, argv0=argv0, module_available=never)
    assert found == launch.ResolvedCommand((str(in_prefix),), "ament index")
    in_prefix.unlink()
    found = launch.resolve_executable(spec, argv0=argv0, module_available=never)
    assert found == launch.ResolvedCommand((str(beside),), "launcher folder")
    found = launch.resolve_executable(spec, argv0="/x/launch.py", module_available=never)
    assert found == launch.ResolvedCommand((str(on_path),), "PATH")
    on_path.chmod(0o644)  # not executable: not a candidate
    monkeypatch.setenv("AMENT_PREFIX_PATH", "")
    assert launch.resolve_executable(spec, argv0="", module_available=never) is None
    found = launch.resolve_executable(spec, argv0="", module_available=lambda m: True)
    assert found.found_in == "module" and found.command[:2] == (sys.executable, "-c")
    assert "from des_lgcnn_grasp.gdc_node import main" in found.command[2]


def test_module_fallback_command_runs_the_entry_point(tmp_path):
    """The ``python -c`` fallback really calls main() and passes ROS arguments through."""
    (tmp_path / "fake_pkg").mkdir()
    (tmp_path / "fake_pkg/__init__.py").write_text("")
    (tmp_path / "fake_pkg/node.py").write_text(
        "import sys\ndef main():\n    print('main', sys.argv[1:])\n    return 4\n"
    )
    spec = launch.NodeSpec("fake", "fake_node", "fake_pkg.node:main")
    found = launch.resolve_executable(spec, argv0="", module_available=lambda m: True)
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    proc = subprocess.run([*found.command, "--ros-args"], capture_output=True, text=True, env=env)
    assert proc.returncode == 4 and "main ['--ros-args']" in proc.stdout


def test_param_override_parsing():
    assert ParamOverride.parse("gdc:model_path:=/a:b.onnx") == ParamOverride(
        "gdc", "model_path", "/a:b.onnx"
    )
    assert ParamOverride.parse("jtp:name:=") == ParamOverride("jtp", "name", "")
    for bad in ("gdc", "gdc:x", ":x:=1", "gdc::=1", "gdc:x=1"):
        with pytest.raises(LaunchError):
            ParamOverride.parse(bad)


def setup_py_console_scripts() -> dict[str, str]:
    """setup.py's console_scripts as {executable: "module:function"}, by running setup.py."""
    import runpy

    import setuptools

    captured = {}
    original = setuptools.setup
    setuptools.setup = lambda **kwargs: captured.update(kwargs)
    try:
        runpy.run_path(str(REPO / "setup.py"), run_name="__main__")
    finally:
        setuptools.setup = original
    scripts = captured["entry_points"]["console_scripts"]
    return dict((part.strip() for part in line.split("=", 1)) for line in scripts)


def test_registry_matches_setup_py_console_scripts():
    """setup.py installs exactly the registry's executables, with the same entry points."""
    registry = dict((part.strip() for part in line.split("=", 1)) for line in console_scripts())
    assert setup_py_console_scripts() == registry


@pytest.mark.ros
def test_a_launcher_started_with_sigint_blocked_still_stops_its_nodes(child_env):
    """A Ray worker runs tasks with SIGINT blocked and children inherit the mask: the nodes
    of a --ray batch never saw the SIGINT and outlived their episode. grasp_launch and every
    node unblock the stop signals."""
    env = dict(child_env, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "grasp_launch.launch", "--nodes", "arm_controller", "--no-sim-time"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        cwd=REPO,
        preexec_fn=lambda: signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}),
    )
    try:
        reader = LineReader(proc.stdout)
        line = reader.wait_for(lambda s: "started arm_controller (pid" in s)
        pid = int(line.split("(pid ")[1].split(")")[0])
        reader.wait_for(lambda s: "6 joints" in s)  # the node is up
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0, reader.drain()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert_gone(pid)


# --- the managed nodes (grasp_launch.lifecycle) ------------------------------------------------


def _lifecycle_states(context, nodes, namespace=""):
    """A probe that asks each node for its lifecycle state (None: no answer yet)."""
    from lifecycle_msgs.srv import GetState
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    probe = Node("lifecycle_probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    clients = {n: probe.create_client(GetState, f"{namespace}/{n}/get_state") for n in nodes}

    def states() -> dict[str, str | None]:
        out = {}
        for name, client in clients.items():
            out[name] = None
            if client.service_is_ready():
                future = client.call_async(GetState.Request())
                deadline = time.monotonic() + 2.0
                while not future.done() and time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.05)
                if future.done() and future.result() is not None:
                    out[name] = future.result().current_state.label
                else:
                    client.remove_pending_request(future)
            executor.spin_once(timeout_sec=0.05)
        return out

    return probe, executor, states


def _wait(condition, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
    return condition()


@pytest.mark.ros
@pytest.mark.slow  # a respawn's bring-up (~10 s); the bring-up itself: the no-autostart test
def test_the_launcher_configures_and_activates_the_managed_nodes_again_after_a_respawn(
    rclpy_context, child_env, tmp_path
):
    """gdc and jtp start unconfigured; grasp_launch brings both to active through their
    change_state services, and jtp, killed, respawns and is brought up again; /robot1 too."""
    from grasp_eval.graph import graph_processes

    cmd = [sys.executable, "-m", "grasp_launch.launch", "--nodes", "gdc,jtp", "--no-monitor"]
    cmd += ["--respawn-delay", "0.5", "--namespace", "/robot1"]
    log = open(tmp_path / "launch.log", "w")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(cmd, env=child_env, stdout=log, stderr=subprocess.STDOUT, cwd=REPO)
    probe, executor, states = _lifecycle_states(rclpy_context, ("gdc", "jtp"), "/robot1")
    try:
        up = {"gdc": "active", "jtp": "active"}
        assert _wait(lambda: states() == up, 90), (tmp_path / "launch.log").read_text()
        first = graph_processes(proc.pid)["jtp"]
        os.kill(first, signal.SIGKILL)
        assert _wait(
            lambda: graph_processes(proc.pid).get("jtp", first) != first and states() == up, 90
        ), (tmp_path / "launch.log").read_text()
    finally:
        executor.shutdown()
        probe.destroy_node()
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
        log.close()
    text = (tmp_path / "launch.log").read_text()
    assert text.count("configured and active") == 3 and "respawned jtp" in text, text
    assert proc.returncode == 0, text


@pytest.mark.ros
def test_without_autostart_the_managed_nodes_wait_unconfigured(rclpy_context, child_env):
    cmd = [sys.executable, "-m", "grasp_launch.launch", "--nodes", "jtp", "--no-monitor"]
    proc = subprocess.Popen(
        [*cmd, "--no-autostart"], env=child_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    probe, executor, states = _lifecycle_states(rclpy_context, ("jtp",))
    try:
        assert _wait(lambda: states()["jtp"] is not None, 60)
        time.sleep(2.0)
        assert states() == {"jtp": "unconfigured"}
    finally:
        executor.shutdown()
        probe.destroy_node()
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=30)[0].decode()
    assert "configured and active" not in out and proc.returncode == 0, out


@pytest.mark.ros
def test_a_managed_node_that_cannot_configure_ends_the_graph_with_code_2(child_env):
    """gdc cannot read its grasp net: configure fails, and the graph ends as for a node that
    cannot start with its parameters."""
    args = ["--nodes", "gdc", "--no-monitor", "--param", "gdc:grasp_model:=/nonexistent.onnx"]
    proc = grasp_launch([*args, "--duration", "60"], child_env, timeout=120)
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "gdc refused to configure" in proc.stderr
    assert "cannot load the models" in proc.stderr + proc.stdout
