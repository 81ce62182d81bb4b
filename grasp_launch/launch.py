"""``grasp_launch``: start the graph's nodes as child processes, as ``ros2 launch`` would.

There is no ``launch``/``launch_ros`` in a pip-only install, and the paper's graph is split over
two computers anyway, so this is a small process supervisor: each selected node runs as
``<executable> --ros-args --params-file config/<node>.yaml [-p ...]`` in its own process group,
its output is prefixed with the node name, SIGINT/SIGTERM/SIGHUP are forwarded (SIGINT first,
then SIGTERM, then SIGKILL after grace periods). ``--duration S`` runs for S seconds and then
shuts down cleanly (exit 0).

Each node has an exit policy, as launch_ros's ``respawn`` and ``respawn_delay``: every node
but the simulator (the clock source, which stands for the hardware) respawns when it exits on
its own, after ``--respawn-delay`` seconds (doubled after each exit within
``QUICK_EXIT_S`` of its start, up to ``MAX_RESPAWN_DELAY_S``). While jtp or gdc is down the
controllers hold the robot; while a controller is down the simulator's drives hold it (they
hold on command loss). Only the simulator's exit, a node that cannot start with its
parameters (exit code 2, before it ever ran), or a stop request ends the graph; the others are
then stopped and the launcher exits with that node's code. ``--no-respawn`` ends the graph at
any node's exit. Every exit and respawn is printed and, with ``--monitor`` (the default for the
CLI), published on /diagnostics (``grasp_launch.monitor``). The managed nodes (gdc, jtp) are
configured and activated after each start and respawn (``grasp_launch.lifecycle``;
``--no-autostart`` leaves them unconfigured).

Exit codes: 0 requested stop or end of ``--duration``; the dead child's code (or 1) when a node
that does not respawn exits on its own; 2 bad arguments, a graph that cannot be started, or a
managed node that refuses to configure or activate.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from quadruped_grasp.nodes import NODES, NODES_BY_NAME, PACKAGE, SHARED_PARAMETERS, NodeSpec
from quadruped_grasp.params import node_section
from quadruped_grasp.signals import unblock_stop_signals

SIM_BRIDGE = next(spec.name for spec in NODES if spec.publishes_clock)  # the clock source

LAUNCHER_NAME = "grasp_launch"
EXIT_BAD_ARGUMENTS = 2


class LaunchError(RuntimeError):
    """Bad arguments or a graph that cannot be started; the message says which and why."""


# --- process supervision --------------------------------------------------------------------


EXIT_CANNOT_START = 2  # a node's own code for "cannot start with these parameters" (spin_node)
QUICK_EXIT_S = 10.0  # an exit this soon after the start doubles the next respawn delay
MAX_RESPAWN_DELAY_S = 30.0


@dataclass(frozen=True)
class ChildSpec:
    """One child process: its display name, command line, (optional) environment and exit
    policy: ``respawn`` starts it again ``respawn_delay_s`` after it exits on its own."""

    name: str
    command: tuple[str, ...]
    env: Mapping[str, str] | None = None
    respawn: bool = False
    respawn_delay_s: float = 1.0


@dataclass
class ChildResult:
    """How a child ended; ``returncode`` < 0 means killed by that signal (Popen convention)."""

    name: str
    pid: int
    returncode: int | None = None
    stopped_with: str | None = None  # the last signal the launcher sent, None if it exited alone
    exits: int = 0  # exits on its own (each respawned, but perhaps the last)
    respawns: int = 0
    exit_codes: list[int] = field(default_factory=list)  # of those exits, in order


@dataclass
class LaunchResult:
    """Why the launcher stopped, its exit code, and how each child ended."""

    exit_code: int
    reason: str
    children: dict[str, ChildResult] = field(default_factory=dict)


@dataclass
class _Child:
    spec: ChildSpec
    process: subprocess.Popen
    result: ChildResult
    pumps: list[threading.Thread] = field(default_factory=list)
    started: float = 0.0  # time.monotonic() of this process's start
    respawn_at: float | None = None  # exited, to be started again at this time
    delay_s: float = 0.0  # the respawn delay in force (backed off after quick exits)
    exit_handled: bool = False  # its exit was seen (and a respawn scheduled, or the graph ends)


@dataclass(frozen=True)
class ChildStatus:
    """What the monitor reports of one child (``Launcher.status``)."""

    name: str
    running: bool
    pid: int
    exits: int
    respawns: int
    last_exit_code: int | None
    respawn_in_s: float | None  # down, to be respawned in this many seconds
    since_change_s: float  # seconds since its last start or exit


def exit_code_for(returncode: int) -> int:
    """Launcher exit code when a child ended on its own: its code, 128+signal, or 1 for 0."""
    if returncode > 0:
        return returncode
    if returncode < 0:
        return 128 + (-returncode)
    return 1


class Launcher:
    """Starts children, prefixes their output, and stops them all together.

    ``run()`` polls (no blocking waits), so a stop request from a signal handler is acted on
    within ``poll_s``; the handler only sets attributes, which is safe in any state.
    """

    def __init__(
        self,
        children: Sequence[ChildSpec],
        *,
        grace_s: float = 10.0,
        term_grace_s: float = 3.0,
        log_dir: Path | None = None,
        stdout: IO[str] | None = None,
        stderr: IO[str] | None = None,
        poll_s: float = 0.05,
        parent_pid: int | None = None,
    ):
        """``parent_pid``: shut the graph down once this process is no longer the launcher's
        parent (it exited, even by SIGKILL, and the launcher was adopted), so a tool or test
        run that is killed leaves no graph behind on its DDS domain."""
        names = [c.name for c in children]
        if not children:
            raise LaunchError("nothing to launch")
        if len(set(names)) != len(names):
            raise LaunchError(f"child names must be unique, got {names}")
        self.specs = tuple(children)
        self.grace_s = float(grace_s)
        self.term_grace_s = float(term_grace_s)
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self.poll_s = float(poll_s)
        self._out = stdout if stdout is not None else sys.stdout
        self._err = stderr if stderr is not None else sys.stderr
        self._write_lock = threading.Lock()
        self._logs: dict[str, IO[str]] = {}
        self._children: list[_Child] = []
        self._stop_reason: str | None = None
        self._stop_code = 0
        self._stop_requests = 0
        self.parent_pid = parent_pid

    # -- stop requests (signal handlers call this) --
    def request_stop(self, reason: str = "stop requested", exit_code: int = 0) -> None:
        """Ask ``run()`` to shut down (and exit with ``exit_code``); a second request skips the
        remaining grace period."""
        if self._stop_reason is None:
            self._stop_reason, self._stop_code = reason, exit_code
        self._stop_requests += 1

    @contextmanager
    def signal_handlers(
        self, signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    ) -> Iterator[None]:
        """Turn these signals into stop requests while the block runs (main thread only)."""

        def handler(signum: int, _frame) -> None:
            self.request_stop(f"received {signal.Signals(signum).name}")

        previous = {sig: signal.signal(sig, handler) for sig in signals}
        try:
            yield
        finally:
            for sig, old in previous.items():
                signal.signal(sig, old)

    # -- output --
    def message(self, text: str) -> None:
        """A line from the launcher itself, on stderr, prefixed like the children's."""
        self._write(self._err, f"[{LAUNCHER_NAME}] {text}\n", None, None)

    def _write(self, stream: IO[str], line: str, log: IO[str] | None, raw: str | None) -> None:
        with self._write_lock:
            try:
                stream.write(line)
                stream.flush()
            except (OSError, ValueError):  # closed or broken pipe: keep supervising
                pass
            if log is not None and raw is not None:
                log.write(raw)
                log.flush()

    def _pump(self, name: str, source: IO[bytes], stream: IO[str]) -> None:
        log = self._logs.get(name)
        for raw_bytes in iter(source.readline, b""):
            raw = raw_bytes.decode("utf-8", errors="replace")
            if not raw.endswith("\n"):
                raw += "\n"
            self._write(stream, f"[{name}] {raw}", log, raw)
        source.close()

    # -- lifecycle --
    def _start(self, spec: ChildSpec, previous: _Child | None = None) -> _Child:
        """Start ``spec`` (again, in place of ``previous``, keeping its counts and its log)."""
        if self.log_dir is not None and spec.name not in self._logs:
            log_path = self.log_dir / f"{spec.name}.log"
            try:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                self._logs[spec.name] = open(log_path, "w", encoding="utf-8")
            except OSError as exc:
                raise LaunchError(
                    f"cannot write the log of {spec.name} to {log_path}: {exc}"
                ) from exc
        env = dict(os.environ if spec.env is None else spec.env)
        env.setdefault("PYTHONUNBUFFERED", "1")
        try:
            process = subprocess.Popen(
                list(spec.command),
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                env=env,
                process_group=0,  # our signals only: a terminal's Ctrl-C reaches the launcher
            )
        except OSError as exc:
            raise LaunchError(
                f"cannot start {spec.name} ({shlex.join(spec.command)}): {exc}"
            ) from exc
        result = ChildResult(spec.name, process.pid)
        if previous is not None:
            old = previous.result
            result.exits, result.exit_codes = old.exits, old.exit_codes
            result.respawns = old.respawns + 1
        child = _Child(spec, process, result, started=time.monotonic())
        child.delay_s = spec.respawn_delay_s if previous is None else previous.delay_s
        for source, stream in ((process.stdout, self._out), (process.stderr, self._err)):
            pump = threading.Thread(
                target=self._pump, args=(spec.name, source, stream), daemon=True
            )
            pump.start()
            child.pumps.append(pump)
        if previous is None:
            self._children.append(child)
        else:
            for pump in previous.pumps:
                pump.join(timeout=2.0)  # the old process's last lines first
            self._children[self._children.index(previous)] = child
        if previous is None:
            how = f"started {spec.name} (pid {process.pid})"
        else:
            how = f"respawned {spec.name} (pid {process.pid}, respawn {result.respawns})"
        self.message(f"{how}: {shlex.join(spec.command)}")
        return child

    def _running(self) -> list[_Child]:
        return [c for c in self._children if c.process.poll() is None]

    def status(self) -> list[ChildStatus]:
        """Each child's state now (the monitor's /diagnostics; safe from another thread)."""
        now = time.monotonic()
        out = []
        for c in list(self._children):
            r = c.result
            running = not c.exit_handled  # an exit counts once run() has seen it (poll_s)
            changed = c.started if running or c.respawn_at is None else c.respawn_at - c.delay_s
            out.append(
                ChildStatus(
                    c.spec.name,
                    running,
                    r.pid,
                    r.exits,
                    r.respawns,
                    r.exit_codes[-1] if r.exit_codes else None,
                    None if c.respawn_at is None else max(c.respawn_at - now, 0.0),
                    now - changed,
                )
            )
        return out

    def _signal(self, child: _Child, sig: signal.Signals) -> None:
        try:
            os.killpg(child.process.pid, sig)  # the whole group: wrappers and their children
        except ProcessLookupError:
            return
        except PermissionError:
            child.process.send_signal(sig)
        child.result.stopped_with = sig.name

    def _wait_all(self, timeout_s: float, requests_before: int) -> bool:
        """Wait until all children exit (True), the timeout passes or a new stop request."""
        deadline = time.monotonic() + timeout_s
        while self._running():
            if time.monotonic() >= deadline or self._stop_requests > requests_before:
                return False
            time.sleep(self.poll_s)
        return True

    def _shutdown(self) -> None:
        for child in self._children:
            child.respawn_at = None  # nothing is started again
        stages: tuple[tuple[signal.Signals, float], ...] = (
            (signal.SIGINT, self.grace_s),
            (signal.SIGTERM, self.term_grace_s),
            (signal.SIGKILL, 5.0),
        )
        for sig, wait_s in stages:
            running = self._running()
            if not running:
                break
            self.message(f"sending {sig.name} to {', '.join(c.spec.name for c in running)}")
            for child in running:
                self._signal(child, sig)
            if self._wait_all(wait_s, self._stop_requests):
                break
        for child in self._children:
            child.result.returncode = child.process.poll()
            for pump in child.pumps:
                pump.join(timeout=2.0)  # a grandchild may still hold the pipe open
        for log in self._logs.values():
            log.close()

    def _exited(self, child: _Child, returncode: int) -> str | None:
        """A child exited on its own: schedule its respawn (None), or the reason the graph
        ends."""
        r = child.result
        r.exits += 1
        r.exit_codes.append(returncode)
        uptime = time.monotonic() - child.started
        if not child.spec.respawn:
            return f"{child.spec.name} exited on its own with code {returncode}"
        if returncode == EXIT_CANNOT_START and r.respawns == 0:
            return (
                f"{child.spec.name} exited on its own with code {returncode} (it cannot start "
                "with its parameters: not respawned)"
            )
        if uptime < QUICK_EXIT_S and r.exits > 1:
            child.delay_s = min(2.0 * child.delay_s, MAX_RESPAWN_DELAY_S)
        elif uptime >= QUICK_EXIT_S:
            child.delay_s = child.spec.respawn_delay_s
        child.respawn_at = time.monotonic() + child.delay_s
        self.message(
            f"{child.spec.name} exited on its own with code {returncode} after {uptime:.1f} s; "
            f"respawning in {child.delay_s:.1f} s"
        )
        return None

    def run(self, duration_s: float | None = None) -> LaunchResult:
        """Start every child, supervise (respawning by each child's policy) until a stop
        request, the duration, or an exit that ends the graph; stop them all."""
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
            raise LaunchError(f"duration must be a positive number of seconds, got {duration_s}")
        try:
            for spec in self.specs:
                self._start(spec)
        except LaunchError:
            self._shutdown()
            raise
        deadline = None if duration_s is None else time.monotonic() + duration_s
        exit_code, reason = 0, ""
        while not reason:
            if self.parent_pid is not None and os.getppid() != self.parent_pid:
                self.request_stop(f"its parent process {self.parent_pid} exited")
            if self._stop_reason is not None:
                exit_code, reason = self._stop_code, self._stop_reason
                break
            for child in list(self._children):
                if child.respawn_at is not None:
                    if time.monotonic() >= child.respawn_at:
                        try:
                            self._start(child.spec, previous=child)
                        except LaunchError as exc:  # cannot be started again: the graph ends
                            exit_code, reason = EXIT_BAD_ARGUMENTS, str(exc)
                            child.respawn_at = None
                            break
                    continue
                returncode = child.process.poll()
                if returncode is not None and not child.exit_handled:
                    child.exit_handled = True
                    ended = self._exited(child, returncode)
                    if ended is not None:
                        exit_code, reason = exit_code_for(returncode), ended
                        break
            else:
                if deadline is not None and time.monotonic() >= deadline:
                    reason = f"duration of {duration_s:g} s elapsed"
                else:
                    time.sleep(self.poll_s)
        self.message(f"shutting down: {reason}")
        self._shutdown()
        results = {c.spec.name: c.result for c in self._children}
        for result in results.values():
            how = "on its own" if result.stopped_with is None else f"after {result.stopped_with}"
            again = f", respawned {result.respawns} times" if result.respawns else ""
            self.message(f"{result.name} ended with code {result.returncode} ({how}{again})")
        return LaunchResult(exit_code, reason, results)


# --- the quadruped_grasp graph --------------------------------------------------------------


def _package_prefix() -> Path | None:
    try:
        from ament_index_python.packages import get_package_prefix

        return Path(get_package_prefix(PACKAGE))
    except (ImportError, LookupError, OSError, ValueError):  # no index / not in it
        return None


def _is_executable(path: Path) -> bool:
    return path.is_file() and os.access(path, os.X_OK)


def _module_available(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def _source_root() -> Path:
    """The folder that holds the ``quadruped_grasp`` package (source tree or site-packages)."""
    return Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class ResolvedCommand:
    """How a node's executable was found and the command (without ROS arguments) to start it."""

    command: tuple[str, ...]
    found_in: str  # "ament index", "launcher folder", "PATH", "interpreter folder", "module"
    pythonpath: str | None = None  # prepended for module fallbacks


def resolve_executable(
    spec: NodeSpec,
    *,
    argv0: str | None = None,
    module_available: Callable[[str], bool] = _module_available,
) -> ResolvedCommand | None:
    """Find ``spec.executable`` as ``ros2 run`` would, then more leniently; None if absent.

    Order: lib/quadruped_grasp of the package's ament prefix; the launcher's own folder when
    it runs as the installed ``grasp_launch``; PATH; this interpreter's bin folder; finally
    ``python -c 'from module import main'`` when the entry point's module is importable.
    """
    prefix = _package_prefix()
    if prefix is not None:
        candidate = prefix / "lib" / PACKAGE / spec.executable
        if _is_executable(candidate):
            return ResolvedCommand((str(candidate),), "ament index")
    argv0 = sys.argv[0] if argv0 is None else argv0
    if argv0 and Path(argv0).name == LAUNCHER_NAME:
        candidate = Path(argv0).absolute().parent / spec.executable
        if _is_executable(candidate):
            return ResolvedCommand((str(candidate),), "launcher folder")
    on_path = shutil.which(spec.executable)
    if on_path:
        return ResolvedCommand((on_path,), "PATH")
    candidate = Path(sys.executable).parent / spec.executable
    if _is_executable(candidate):
        return ResolvedCommand((str(candidate),), "interpreter folder")
    if module_available(spec.module):
        code = f"import sys; from {spec.module} import {spec.function}; sys.exit({spec.function}())"
        return ResolvedCommand((sys.executable, "-c", code), "module", str(_source_root()))
    return None


def default_config_dir() -> Path:
    """config/ of the source tree (next to package.xml), else share/quadruped_grasp/config."""
    root = _source_root()
    if (root / "package.xml").is_file() and (root / "config").is_dir():
        return root / "config"
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE)) / "config"
    except (ImportError, LookupError, OSError, ValueError) as exc:
        raise LaunchError(
            "cannot find the config/ folder (not in a source tree, package not in the ament "
            "index): pass --config-dir"
        ) from exc


def check_config_file(path: Path, node: str) -> None:
    """A clear error for a missing or unreadable parameter file (rcl's own is cryptic)."""
    if not path.is_file():
        raise LaunchError(f"config file for node '{node}' not found: {path} (see --config-dir)")
    import yaml

    try:
        content = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise LaunchError(
            f"config file for node '{node}' is not valid YAML: {path}: {exc}"
        ) from exc
    if not isinstance(content, dict):
        raise LaunchError(
            f"config file for node '{node}' must map node names to ros__parameters: {path}"
        )
    if node_section(content, node) is None:
        raise LaunchError(
            f"config file for node '{node}' has no '/**/{node}: ros__parameters:' section "
            f"(a bare '{node}:' key would not apply under a namespace): {path}"
        )


@dataclass(frozen=True)
class ParamOverride:
    node: str
    name: str
    value: str

    @classmethod
    def parse(cls, text: str) -> ParamOverride:
        """``NODE:NAME:=VALUE``, e.g. ``gdc:threads:=2``; ``*:NAME:=VALUE`` for a shared
        parameter (``SHARED_PARAMETERS``: every node that shares it)."""
        node, sep, assignment = text.partition(":")
        name, sep2, value = assignment.partition(":=")
        if not (sep and sep2 and node and name):
            raise LaunchError(f"--param must look like NODE:NAME:=VALUE, got '{text}'")
        return cls(node, name, value)


SHARED = "*"  # the node part of a shared parameter's override


def expand_shared(params: Sequence[ParamOverride], selected: set[str]) -> list[ParamOverride]:
    """``*:NAME:=VALUE`` given to every started node that shares NAME (SHARED_PARAMETERS); a
    shared parameter given to one node only is refused (the nodes would disagree)."""
    out = []
    for p in params:
        sharing = SHARED_PARAMETERS.get(p.name)
        if p.node == SHARED:
            if sharing is None:
                raise LaunchError(
                    f"--param '*:{p.name}:=...': {p.name} is not shared (shared: "
                    f"{', '.join(sorted(SHARED_PARAMETERS))}); give NODE:{p.name}:=..."
                )
            out += [ParamOverride(n, p.name, p.value) for n in sharing if n in selected]
        elif sharing is not None and p.node in sharing:
            raise LaunchError(
                f"--param '{p.node}:{p.name}:={p.value}': {p.name} is shared by "
                f"{' and '.join(sharing)} (one definition, quadruped_grasp.approach): give "
                f"--param '*:{p.name}:={p.value}'"
            )
        else:
            out.append(p)
    return out


def parse_node_list(text: str) -> list[str]:
    """``a,b`` -> registry specs in start order; errors for unknown or repeated names."""
    requested = [n.strip() for n in text.split(",") if n.strip()]
    if not requested:
        raise LaunchError("--nodes needs at least one node name")
    unknown = [n for n in requested if n not in NODES_BY_NAME]
    if unknown:
        raise LaunchError(
            f"unknown node(s) {', '.join(unknown)} (known nodes: {', '.join(NODES_BY_NAME)})"
        )
    repeated = sorted({n for n in requested if requested.count(n) > 1})
    if repeated:
        raise LaunchError(f"node(s) listed twice in --nodes: {', '.join(repeated)}")
    return [spec.name for spec in NODES if spec.name in requested]


def plan_children(
    node_names: Sequence[str] | None,
    *,
    config_dir: Path | None = None,
    sim_time: bool | None = None,
    params: Sequence[ParamOverride] = (),
    namespace: str | None = None,
    resolve: Callable[[NodeSpec], ResolvedCommand | None] = resolve_executable,
    report: Callable[[str], None] = lambda _msg: None,
    respawn: bool = True,
    respawn_delay_s: float = 1.0,
) -> list[ChildSpec]:
    """The command line of every node to start: executable, params file, overrides, and its
    exit policy (``respawn``: the registry's, ``NodeSpec.respawns``; False: none respawns).

    ``node_names`` None means every node whose executable can be found (the rest are
    reported as skipped); a named node that cannot be found is an error.
    """
    resolved: list[tuple[NodeSpec, ResolvedCommand]] = []
    if node_names is None:
        for spec in NODES:
            command = resolve(spec)
            if command is None:
                report(f"skipping {spec.name}: {spec.executable} is not installed")
            else:
                resolved.append((spec, command))
        if not resolved:
            raise LaunchError(
                f"no node executable found ({', '.join(s.executable for s in NODES)}): "
                "build and install the package or run from the source tree"
            )
    else:
        for name in node_names:
            spec = NODES_BY_NAME[name]
            command = resolve(spec)
            if command is None:
                raise LaunchError(
                    f"node '{name}': executable {spec.executable} not found in the ament index "
                    f"(lib/{PACKAGE}), on PATH, or as module {spec.module}"
                )
            resolved.append((spec, command))
    selected = {spec.name for spec, _ in resolved}
    params = expand_shared(params, selected)
    for override in params:
        if override.node not in NODES_BY_NAME:
            raise LaunchError(
                f"--param for unknown node '{override.node}' "
                f"(known nodes: {', '.join(NODES_BY_NAME)})"
            )
        if override.node not in selected:
            raise LaunchError(f"--param for node '{override.node}', which is not being started")
    config_dir = default_config_dir() if config_dir is None else Path(config_dir)
    if not config_dir.is_dir():
        raise LaunchError(f"config directory not found: {config_dir}")
    if sim_time is None and SIM_BRIDGE in selected:
        # With the simulator every node runs on its /clock, in lockstep and in real time (as
        # under Gazebo): the simulator's time is the robot's. Without it, the config files
        # decide (the real robot: the system clock).
        sim_time = True
    children = []
    for spec, command in resolved:
        config_file = (config_dir / spec.config_file).absolute()
        check_config_file(config_file, spec.name)
        ros_args = ["--ros-args", "--params-file", str(config_file)]
        if namespace:
            ros_args += ["-r", f"__ns:={namespace}"]
        if sim_time is not None and not spec.publishes_clock:
            ros_args += ["-p", f"use_sim_time:={'true' if sim_time else 'false'}"]
        for override in params:
            if override.node == spec.name:
                ros_args += ["-p", f"{override.name}:={override.value}"]
        env = with_dds_profile(dict(os.environ), config_dir)
        if command.pythonpath:
            env["PYTHONPATH"] = os.pathsep.join(
                p for p in (command.pythonpath, env.get("PYTHONPATH", "")) if p
            )
        children.append(
            ChildSpec(
                spec.name,
                (*command.command, *ros_args),
                env,
                respawn=respawn and spec.respawns,
                respawn_delay_s=respawn_delay_s,
            )
        )
    return children


DDS_PROFILE_FILE = "fastdds.xml"
DDS_PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"


def with_dds_profile(env: dict[str, str], config_dir: Path | None = None) -> dict[str, str]:
    """``env`` with the graph's Fast DDS profile (config/fastdds.xml: fast reliable repairs of
    fragmented images, large socket buffers), unless the user chose one already."""
    if DDS_PROFILE_ENV not in env:
        path = (default_config_dir() if config_dir is None else Path(config_dir)) / DDS_PROFILE_FILE
        if path.is_file():
            env[DDS_PROFILE_ENV] = str(path.absolute())
    return env


def check_namespace(text: str) -> str:
    """A ROS namespace for ``-r __ns:=``: absolute, tokens of letters, digits and _, not
    starting with a digit (rcl's rules); a missing leading / is added."""
    ns = text if text.startswith("/") else f"/{text}"
    tokens = ns[1:].split("/")
    if ns != "/" and not all(
        t and (t[0].isalpha() or t[0] == "_") and all(c.isalnum() or c == "_" for c in t)
        for t in tokens
    ):
        raise LaunchError(f"--namespace {text!r} is not a valid ROS namespace (e.g. /robot1)")
    return ns


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: '{text}'") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=LAUNCHER_NAME,
        description="Start the quadruped_grasp nodes (all that are installed, or --nodes) "
        "with their config files; Ctrl-C stops them all.",
        epilog=f"nodes, in start order: {', '.join(NODES_BY_NAME)}",
    )
    parser.add_argument("--nodes", help="comma-separated node names to start (default: all found)")
    parser.add_argument(
        "--duration",
        type=_positive_seconds,
        metavar="S",
        help="run S seconds, then shut down cleanly and exit 0",
    )
    parser.add_argument(
        "--config-dir",
        type=Path,
        help="folder with <node>.yaml (default: source config/ or installed share)",
    )
    parser.add_argument(
        "--sim-time",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="set use_sim_time on every node but the clock source (default: true when "
        "sim_bridge is started, in either mode: the graph runs on its /clock; without "
        "sim_bridge, as in the config files)",
    )
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NODE:NAME:=VALUE",
        help="parameter override for one node (repeatable)",
    )
    parser.add_argument(
        "--namespace",
        metavar="NS",
        help="start every node in namespace NS (-r __ns:=NS): all topics and services move "
        "under it but /clock and /diagnostics; the config files apply in any namespace",
    )
    parser.add_argument("--log-dir", type=Path, help="also write each node's output to <node>.log")
    parser.add_argument(
        "--grace",
        type=_positive_seconds,
        default=10.0,
        metavar="S",
        help="seconds to wait after SIGINT before SIGTERM (default 10)",
    )
    parser.add_argument(
        "--respawn",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="start a node again when it exits on its own, every node but sim_bridge (default); "
        "--no-respawn: any node's exit ends the graph",
    )
    parser.add_argument(
        "--respawn-delay",
        type=_positive_seconds,
        default=1.0,
        metavar="S",
        help="seconds before a node is started again (doubled after each quick exit; default 1)",
    )
    parser.add_argument(
        "--monitor",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="publish each node's process state, exits and respawns on /diagnostics (default)",
    )
    parser.add_argument(
        "--autostart",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="configure and activate the managed nodes (gdc, jtp) through their lifecycle "
        "services after each start and respawn, as nav2's lifecycle_manager does (default); "
        "--no-autostart: they wait unconfigured (ros2 lifecycle set NODE configure)",
    )
    parser.add_argument(
        "--exit-with-parent",
        action="store_true",
        help="shut the graph down when the process that started the launcher exits, even "
        "when it is killed (for tools and tests that start a graph)",
    )
    parser.add_argument(
        "--list",
        action="store_true",
        help="print each node's executable and config file, then exit",
    )
    return parser


@contextmanager
def _monitor(launcher: Launcher, enabled: bool) -> Iterator[None]:
    """The launcher's /diagnostics status while the block runs (``grasp_launch.monitor``)."""
    if not enabled:
        yield
        return
    from grasp_launch.monitor import LaunchMonitor

    monitor = LaunchMonitor.start(launcher)
    try:
        yield
    finally:
        monitor.stop()


@contextmanager
def _lifecycle(
    launcher: Launcher, children: Sequence[ChildSpec], namespace: str | None, enabled: bool
) -> Iterator[None]:
    """The managed nodes among ``children`` brought up while the block runs
    (``grasp_launch.lifecycle``)."""
    managed = [c.name for c in children if NODES_BY_NAME[c.name].managed]
    if not (enabled and managed):
        yield
        return
    from grasp_launch.lifecycle import LifecycleManager

    manager = LifecycleManager.start(launcher, managed, namespace)
    try:
        yield
    finally:
        manager.stop()


def main(argv: Sequence[str] | None = None) -> int:
    unblock_stop_signals()  # and the nodes it starts inherit the unblocked mask
    args = build_parser().parse_args(argv)
    try:
        node_names = None if args.nodes is None else parse_node_list(args.nodes)
        params = [ParamOverride.parse(p) for p in args.param]
        if args.list:
            config_dir = args.config_dir or default_config_dir()
            for spec in NODES:
                found = resolve_executable(spec)
                if found is None:
                    where = "not found"
                elif found.found_in == "module":
                    where = f"module: python -c 'from {spec.module} import {spec.function}'"
                else:
                    where = f"{found.found_in}: {found.command[0]}"
                print(
                    f"{spec.name:15s} {spec.executable:20s} {where}  "
                    f"[{config_dir / spec.config_file}]"
                )
            return 0
        namespace = check_namespace(args.namespace) if args.namespace else None
        children = plan_children(
            node_names,
            config_dir=args.config_dir,
            sim_time=args.sim_time,
            params=params,
            namespace=namespace,
            report=lambda msg: print(f"[{LAUNCHER_NAME}] {msg}", file=sys.stderr),
            respawn=args.respawn,
            respawn_delay_s=args.respawn_delay,
        )
        launcher = Launcher(
            children,
            grace_s=args.grace,
            log_dir=args.log_dir,
            parent_pid=os.getppid() if args.exit_with_parent else None,
        )
        with (
            launcher.signal_handlers(),
            _monitor(launcher, args.monitor),
            _lifecycle(launcher, children, namespace, args.autostart),
        ):
            result = launcher.run(args.duration)
    except LaunchError as exc:
        print(f"{LAUNCHER_NAME}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_ARGUMENTS
    return result.exit_code


if __name__ == "__main__":
    sys.exit(main())
