"""A graph split over two hosts, on one machine: two network namespaces joined by a veth pair.

``python -m grasp_eval.two_hosts --episodes 3 --json results/two_hosts.json`` (root) runs
lockstep episodes with sim_bridge and both controllers in namespace A ("the robot") and gdc and
jtp in namespace B ("the perception computer"), ``grasp_scenario run --nodes ...`` on one side,
``grasp_scenario share`` on the other, for each DDS transport setting:

- ``profile``: the project's default, config/fastdds.xml (4 MB socket buffers, 50 ms
  heartbeats, 1 ms NACK responses), UDP across the veth;
- ``default``: Fast DDS's own defaults (an empty profile);
- ``large_data``: ``FASTDDS_BUILTIN_TRANSPORTS=LARGE_DATA`` (TCP for data) with the profile.

It reports per setting the outcomes, wall time, bytes over the veth and the UDP receive-buffer
errors of both namespaces. Addresses: 10.231.0.1 and .2, inside the namespaces only.
test/test_two_hosts.py runs one episode of the project's default.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from quadruped_grasp.cli_common import add_options, command_line
from quadruped_grasp.results import write_results

REPO = Path(__file__).resolve().parents[1]
ADDRESSES = ("10.231.0.1", "10.231.0.2")
ROBOT_NODES = "sim_bridge,leg_controller,arm_controller"
PERCEPTION_NODES = "gdc,jtp"
SCENARIO_CLI = (sys.executable, "-m", "grasp_eval.scenario_runner")  # grasp_scenario, this Python
# what each episode's row keeps of its result
ROW_KEYS = (
    "seed",
    "success",
    "outcome",
    "wall_s",
    "veth_bytes",
    "udp_receive_errors",
    "sim_time_s",
)
EMPTY_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"/>
"""
TRANSPORTS = ("profile", "default", "large_data")


class NamespacesUnavailable(RuntimeError):
    pass


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


@dataclass(frozen=True)
class TwoHosts:
    namespaces: tuple[str, str]
    devices: tuple[str, str]

    def exec_prefix(self, side: int) -> list[str]:
        return ["ip", "netns", "exec", self.namespaces[side]]

    def veth_bytes(self) -> int:
        """rx + tx bytes of namespace A's end of the veth."""
        stats = Path("/sys/class/net") / self.devices[0] / "statistics"
        out = subprocess.run(
            [*self.exec_prefix(0), "cat", str(stats / "rx_bytes"), str(stats / "tx_bytes")],
            capture_output=True,
            text=True,
            check=True,
        )
        return sum(int(v) for v in out.stdout.split())

    def kill_all(self) -> None:
        """SIGKILL every process in both namespaces (a stalled episode's graph)."""
        for n in self.namespaces:
            pids = _ip("netns", "pids", n, check=False).stdout.split()
            for pid in pids:
                with contextlib.suppress(ProcessLookupError, ValueError):
                    os.kill(int(pid), 9)

    def udp_receive_errors(self) -> int:
        """RcvbufErrors of both namespaces' UDP stacks (/proc/net/snmp)."""
        total = 0
        for side in (0, 1):
            out = subprocess.run(
                [*self.exec_prefix(side), "cat", "/proc/net/snmp"],
                capture_output=True,
                text=True,
                check=True,
            ).stdout.splitlines()
            rows = [line.split() for line in out if line.startswith("Udp:")]
            if len(rows) >= 2 and "RcvbufErrors" in rows[0]:
                total += int(rows[1][rows[0].index("RcvbufErrors")])
        return total


@contextlib.contextmanager
def two_hosts() -> Iterator[TwoHosts]:
    """Two fresh network namespaces joined by a veth pair (removed afterwards)."""
    if shutil.which("ip") is None or os.geteuid() != 0:
        raise NamespacesUnavailable("needs root and iproute2 (ip netns)")
    tag = uuid.uuid4().hex[:6]
    ns = (f"qg_a_{tag}", f"qg_b_{tag}")
    dev = (f"qga{tag}", f"qgb{tag}")
    made = []
    try:
        for n in ns:
            if _ip("netns", "add", n, check=False).returncode != 0:
                raise NamespacesUnavailable("cannot create network namespaces here")
            made.append(n)
        _ip("link", "add", dev[0], "type", "veth", "peer", "name", dev[1])
        for n, d, addr in zip(ns, dev, ADDRESSES, strict=True):
            _ip("link", "set", d, "netns", n)
            _ip("-n", n, "addr", "add", f"{addr}/24", "dev", d)
            _ip("-n", n, "link", "set", d, "up", "multicast", "on")
            _ip("-n", n, "link", "set", "lo", "up")
            _ip("-n", n, "route", "add", "224.0.0.0/4", "dev", d)  # DDS discovery multicast
        yield TwoHosts(ns, dev)
    finally:
        if len(made) == 2:
            TwoHosts(ns, dev).kill_all()  # nothing outlives its namespace
        for n in made:
            _ip("netns", "del", n, check=False)


def transport_env(transport: str, work: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH", "")) if p)
    env.pop("FASTDDS_BUILTIN_TRANSPORTS", None)
    if transport == "default":
        empty = work / "fastdds_empty.xml"
        empty.write_text(EMPTY_PROFILE)
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(empty)  # grasp_launch keeps a chosen one
    elif transport == "large_data":
        env["FASTDDS_BUILTIN_TRANSPORTS"] = "LARGE_DATA"
    elif transport != "profile":
        raise ValueError(f"transport must be one of {TRANSPORTS}")
    return env


def split_episode(
    hosts: TwoHosts,
    seed: int,
    transport: str = "profile",
    scenario: str = "static",
    domain: int = 57,
    timeout_sim_s: float = 25.0,
    log_dir: Path | None = None,
    wall_timeout_s: float = 300.0,
) -> dict:
    """One lockstep episode across the two namespaces; the episode's result dict plus
    ``veth_bytes``, ``udp_receive_errors`` (during it) and ``wall_s``."""
    with tempfile.TemporaryDirectory(prefix="two_hosts_") as tmp:
        work = Path(tmp)
        logs = log_dir or work
        env = transport_env(transport, work)
        bytes0, errors0, wall0 = hosts.veth_bytes(), hosts.udp_receive_errors(), time.monotonic()
        with open(logs / f"share_{seed}.log", "w") as share_log:
            share_cmd = [*hosts.exec_prefix(1), *SCENARIO_CLI, "share", "--nodes", PERCEPTION_NODES]
            share_cmd += ["--mode", "lockstep", "--domain", str(domain), "--duration", "600"]
            share = subprocess.Popen(
                share_cmd,
                cwd=REPO,
                env=dict(env, ROS_STATIC_PEERS=ADDRESSES[0]),
                stdout=share_log,
                stderr=subprocess.STDOUT,
            )
            out = work / "episode.json"
            stalled = None
            try:
                run_cmd = [*hosts.exec_prefix(0), *SCENARIO_CLI, "run", "--scenario", scenario]
                run_cmd += ["--seed", str(seed), "--timeout", str(timeout_sim_s)]
                run_cmd += ["--nodes", ROBOT_NODES, "--domain", str(domain), "--json", str(out)]
                run = subprocess.run(
                    run_cmd,
                    cwd=REPO,
                    env=dict(env, ROS_STATIC_PEERS=ADDRESSES[1]),
                    capture_output=True,
                    text=True,
                    timeout=wall_timeout_s,
                )
            except subprocess.TimeoutExpired as exc:
                stalled = f"failed: stalled, no result after {wall_timeout_s:.0f} s wall"
                run = subprocess.CompletedProcess(exc.cmd, -9, _text(exc.stdout), _text(exc.stderr))
                hosts.kill_all()
            finally:
                share.terminate()
                try:
                    share.wait(60)
                except subprocess.TimeoutExpired:
                    share.kill()
                    share.wait()
        (logs / f"run_{seed}.log").write_text(run.stdout + run.stderr)
        try:
            result = json.loads(out.read_text())
        except (OSError, ValueError):
            why = stalled or f"failed: no result (exit {run.returncode})"
            result = {"seed": seed, "success": False, "outcome": why}
        result.update(
            veth_bytes=hosts.veth_bytes() - bytes0,
            udp_receive_errors=hosts.udp_receive_errors() - errors0,
            wall_s=time.monotonic() - wall0,
        )
        return result


def _text(data) -> str:
    if data is None:
        return ""
    return data.decode(errors="replace") if isinstance(data, bytes) else data


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="two_hosts", description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=3, help="per transport setting")
    parser.add_argument("--scenario", default="static")
    parser.add_argument("--transports", default=",".join(TRANSPORTS))
    add_options(
        parser,
        seed=3,
        json=None,
        log_dir=Path("/tmp/two_hosts_logs"),
        help={"log_dir": "each episode's output (default /tmp/two_hosts_logs)"},
    )
    args = parser.parse_args(argv)
    out = {
        "command": command_line("python -m grasp_eval.two_hosts", argv),
        "mode": "lockstep",
        "scenario": args.scenario,
        "transports": {},
    }
    try:
        with two_hosts() as hosts:
            for transport in args.transports.split(","):
                rows = []
                for i in range(args.episodes):
                    logs = args.log_dir / transport
                    logs.mkdir(parents=True, exist_ok=True)
                    r = split_episode(hosts, args.seed + i, transport, args.scenario, log_dir=logs)
                    print(
                        f"{transport} seed {args.seed + i}: {r['outcome']}, {r['wall_s']:.0f} s "
                        f"wall, {r['veth_bytes'] / 1e6:.0f} MB over the veth, "
                        f"{r['udp_receive_errors']} UDP receive errors",
                        flush=True,
                    )
                    rows.append({k: r.get(k) for k in ROW_KEYS})
                out["transports"][transport] = {
                    "episodes": rows,
                    "lifted": sum(bool(r["success"]) for r in rows),
                    "wall_s_mean": sum(r["wall_s"] for r in rows) / len(rows),
                    "udp_receive_errors": sum(r["udp_receive_errors"] for r in rows),
                }
    except NamespacesUnavailable as exc:
        print(f"two_hosts: {exc}", file=sys.stderr)
        return 2
    write_results(out, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
