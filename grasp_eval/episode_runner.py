"""One grasp episode of the paper's scenarios in MuJoCo: launch the graph, record, score.

``run_episode`` starts the whole graph through grasp_launch (sim_bridge, gdc, jtp, both
controllers), asks GDC for the supply bag, records the episode with the ``EpisodeRecorder``
until the bag is lifted and held, jtp fails, the robot falls or time runs out, injects the
episode's faults on the way, shuts everything down and scores what was recorded
(``episode_result.score_episode``). Ground truth is read here for evaluation only; no control
node sees it. ``run_share`` runs the other share of a graph split over two hosts.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rclpy
from rclpy.context import Context
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from grasp_eval.episode_graph import (
    ALL_NODES,
    Faults,
    check_nodes,
    default_domain,
    episode_params,
    graph_env,
    ground_truth_period,
)
from grasp_eval.episode_recorder import RELIABLE, EpisodeRecorder, GraspRequest
from grasp_eval.episode_result import EpisodeResult, score_episode
from grasp_eval.graph import graph_processes, launch_graph, stop_graph
from grasp_eval.squeeze import Squeeze
from grasp_launch.monitor import STATUS_NAME as LAUNCH_STATUS
from quadruped_grasp import names
from quadruped_grasp.camera import camera_fovy_deg
from quadruped_grasp.machine import machine_info
from quadruped_grasp.ros.entry import make_executor
from quadruped_grasp.ros.stamps import stamp_seconds
from quadruped_grasp.wire import EpisodeOutcome, Phase
from sim_bridge.scenarios import SCENARIOS, clear_bodies, make_scenario

LIFT_SUCCESS_M = 0.10
HOLD_S = 2.0
# jtp's `failed` is not final: it rejected a pose and holds, and a valid pose starts over
# (docs/jtp.md). The episode fails when jtp stays `failed` this long (sim s).
FAILED_FOR_S = 3.0
CLEAR_SETTLE_S = 1.0  # sim s after clearing stopped before a clear episode is scored
CLEAR_WALL_PER_SIM_S = 3.0  # a clear episode's wall timeout per sim s of its timeout (at least)


def stayed_in(
    phases: list[tuple[float, Phase | str]], phase: Phase, now: float, for_s: float
) -> bool:
    """Whether jtp's newest phase is ``phase`` and ``now`` is ``for_s`` past the stamp it was
    entered at: ``phases`` are (stamp, phase) in arrival order."""
    return bool(phases) and phases[-1][1] == phase and now >= phases[-1][0] + for_s


def jtp_failed(
    phases: list[tuple[float, Phase | str]], now: float, diagnostics: dict[str, dict[str, str]]
) -> str | None:
    """The episode's outcome when jtp has stayed ``failed`` for FAILED_FOR_S (with its last
    rejection reason from /diagnostics), else None: a failed jtp that gets a valid pose again
    starts over."""
    if not stayed_in(phases, Phase.FAILED, now, FAILED_FOR_S):
        return None
    why = diagnostics.get(names.JTP_DIAGNOSTIC_STATUS, {}).get("last_rejection")
    return EpisodeOutcome.FAILED.text("jtp phase failed" + (f" ({why})" if why else ""))


def hold_judged(
    phases: list[tuple[float, Phase | str]], now: float, target_z: list[float], z0: float | None
) -> str | None:
    """LIFTED or DROPPED once jtp has been ``done`` for HOLD_S (the target above the lift
    threshold over that time: 50 ground-truth samples a second), else None. Timed from the
    stamp jtp entered done at (lockstep: its phase event), never from the state the recorder
    held when the event came: two topics, which DDS does not order."""
    if not stayed_in(phases, Phase.DONE, now, HOLD_S):
        return None
    held = np.asarray(target_z[-int(HOLD_S * 50) :]) - (z0 or 0.0)
    lifted = held.size and held.min() >= LIFT_SUCCESS_M
    return (EpisodeOutcome.LIFTED if lifted else EpisodeOutcome.DROPPED).text()


def clearing_ended(rec: EpisodeRecorder) -> str | None:
    """A clear episode's outcome once clearing stopped choosing after a start (no bag left,
    its time limit) ``CLEAR_SETTLE_S`` ago (the last bag comes to rest in the box)."""
    ended = rec.clearing.ended_at
    if ended is None or rec.now < ended + CLEAR_SETTLE_S:
        return None
    return EpisodeOutcome.CLEARED.text(rec.clearing.status.get("state", ""))


def distractors(params: list[str]) -> int:
    """The distractor count a graph's parameters give sim_bridge (0: the scenario's own)."""
    key = "sim_bridge:distractors:="
    return next((int(p.removeprefix(key)) for p in params if p.startswith(key)), 0)


class ClearRequest:
    """A clear episode: jtp/clear/start asked every ``RETRY_S`` sim s once the recorder is
    wired, until jtp accepts (it refuses until it has odometry and a joint state).

    In lockstep the request is tied to a state: the recorder holds that state's ack until jtp
    has answered, so the bridge publishes no later state meanwhile. It is sent only once jtp
    has acknowledged that very state on /lockstep/ack (jtp has handled it), and the first one
    is due ``FIRST_AFTER_S`` sim after the first state, when the odometry of earlier states
    has long reached jtp. So jtp handles it between the same two states, with the same inputs,
    in every run (a request sent at the first state the recorder saw was refused in some runs,
    "no joint state yet", and accepted in others: two runs of one seed differed)."""

    RETRY_S = 1.0  # sim
    FIRST_AFTER_S = 0.2  # sim: 40 states after the first

    def __init__(self, rec: EpisodeRecorder):
        self.rec = rec
        self.client = rec.create_client(Trigger, names.JTP_CLEAR_START)
        self.future = None
        self.accepted = False
        self.last_try = -math.inf
        self.held: float | None = None  # lockstep: the state whose ack waits for the answer
        self.first_state: float | None = None  # lockstep: the first state the gate saw
        self.jtp_handled = -math.inf  # lockstep: the newest state jtp acknowledged
        if rec.ack_pub is not None:
            rec.ack_gate = self._gate
            rec.create_subscription(Header, names.LOCKSTEP_ACK, self._on_ack, RELIABLE)

    def _on_ack(self, msg: Header) -> None:
        if msg.frame_id == names.JTP_NODE:  # its joint-state acks, not its suffixed ones
            self.jtp_handled = max(self.jtp_handled, stamp_seconds(msg.stamp))

    def _gate(self, stamp: float) -> bool:
        """Lockstep: whether the state at ``stamp`` may be acknowledged now. A request due at
        it holds it until the answer."""
        if self.held is not None:
            return False
        if self.first_state is None:
            self.first_state = stamp
        if self.accepted or stamp < self.first_state + self.FIRST_AFTER_S - 1e-9:
            return True
        if stamp - self.last_try < self.RETRY_S:
            return True
        self.held = self.last_try = stamp
        return False

    def poll(self) -> None:
        rec = self.rec
        if self.accepted:
            return
        if self.future is not None:
            if not self.future.done():
                return
            response, self.future = self.future.result(), None
            if response is not None and response.success:
                self.accepted = True
                rec.get_logger().info(f"clearing started at {rec.now:.2f} s: {response.message}")
            if self.held is not None:
                self.held = None
                rec.release_ack()
            return
        if rec.ack_pub is not None:  # lockstep: sent at the state the gate held, once jtp
            if (  # has handled that state (and its service is there)
                self.held is not None
                and self.jtp_handled >= self.held - 1e-9
                and self.client.service_is_ready()
            ):
                self.future = self.client.call_async(Trigger.Request())
            return
        if rec.now - self.last_try < self.RETRY_S or not rec.wired():
            return
        if self.client.service_is_ready():
            self.last_try = rec.now
            self.future = self.client.call_async(Trigger.Request())


def kill_node(launcher_pid: int, node: str, now: float) -> str:
    """SIGKILL ``node`` of the graph that launcher started; what happened, for the fault log."""
    pid = graph_processes(launcher_pid).get(node)
    if pid is None:
        return f"{node} not found to kill at {now:.2f} s"
    os.kill(pid, signal.SIGKILL)
    return f"{node} killed at {now:.2f} s"


def launcher_respawns(diagnostics: dict[str, dict[str, str]]) -> dict[str, int]:
    """Respawns per node from the launchers' last /diagnostics statuses (grasp_launch.monitor)."""
    out: dict[str, int] = {}
    for name, values in diagnostics.items():
        if name.startswith(LAUNCH_STATUS):
            for key, value in values.items():
                if key.endswith("_respawns") and value.isdigit():
                    node = key.removesuffix("_respawns")
                    out[node] = out.get(node, 0) + int(value)
    return out


class FaultInjector:
    """The faults the runner injects as the episode's sim time passes (the simulator injects
    the others, ``Faults.sim_params``): gdc stopped ``gdc_stop_at`` after jtp's first plan and
    started again ``gdc_down_s`` later (in a launcher of its own, ``start_gdc``), a node of
    ``graph`` killed; ``log``: what was injected, when."""

    def __init__(self, faults: Faults, graph, start_gdc: Callable[[str], object]) -> None:
        self.faults = faults
        self.graph = graph
        self._start_gdc = start_gdc
        self.gdc_graph = start_gdc("gdc_first") if faults.gdc_stop_at is not None else None
        self._gdc_stopped_at: float | None = None
        self._gdc_restarted = False
        self._killed = faults.kill is None
        self.log: list[str] = []

    def poll(self, rec: EpisodeRecorder) -> None:
        faults = self.faults
        if (
            faults.gdc_stop_at is not None
            and self._gdc_stopped_at is None
            and (approach_t := rec.entered(Phase.APPROACH)) is not None
            and rec.now >= approach_t + faults.gdc_stop_at
        ):
            stop_graph(self.gdc_graph)
            self._gdc_stopped_at = rec.now
            self.log.append(f"gdc stopped at {rec.now:.2f} s")
        elif (
            self._gdc_stopped_at is not None
            and not self._gdc_restarted
            and rec.now >= self._gdc_stopped_at + faults.gdc_down_s
        ):
            self.gdc_graph = self._start_gdc("gdc_restarted")
            self._gdc_restarted = True
            self.log.append(f"gdc restarted at {rec.now:.2f} s")
        if (
            not self._killed
            and (approach_t := rec.entered(Phase.APPROACH)) is not None
            and rec.now >= approach_t + faults.kill[1]
        ):
            self._killed = True
            self.log.append(kill_node(self.graph.pid, faults.kill[0], rec.now))

    def stop(self) -> None:
        """Stop the gdc of the restart fault, when it still runs."""
        if self.gdc_graph is not None and self.gdc_graph.poll() is None:
            stop_graph(self.gdc_graph)

    def finish(self, respawns: dict[str, int]) -> list[str]:
        """The whole fault log: what was injected on the way, then the simulator's faults
        and the killed node's respawns (``respawns``: the launchers')."""
        faults = self.faults
        if faults.camera_drop_rate > 0.0:
            self.log.append(f"camera frames dropped at rate {faults.camera_drop_rate}")
        if faults.hide_target is not None:
            t0, t1 = faults.hide_target
            self.log.append(f"target hidden from the camera {t0:.1f}-{t1:.1f} s")
        if faults.kill is not None:
            node = faults.kill[0]
            self.log.append(f"{node} respawned {respawns.get(node, 0)} times")
        return self.log


def run_episode(
    scenario: str,
    seed: int,
    timeout_sim_s: float = 45.0,
    wall_timeout_s: float = 600.0,
    mode: str = "lockstep",
    fov_deg: float | None = None,
    log_dir: Path | None = None,
    domain: int | None = None,
    extra_params: tuple[str, ...] = (),
    record_dir: Path | None = None,
    faults: Faults | None = None,
    namespace: str | None = None,
    nodes: tuple[str, ...] = ALL_NODES,
    discovery: str = "localhost",
    squeeze: bool = False,
) -> EpisodeResult:
    """One episode: launch, record until success, failure or timeout, shut down. With
    ``record_dir``: the wrist-camera video and the trajectory plot go there too; with
    ``namespace``: the graph and the recorder in that namespace (-r __ns:=). ``nodes``: the
    share of the graph this process starts; the others run elsewhere (``grasp_scenario share``
    on another host, ``discovery="subnet"``) and the recorder waits for them, judging the
    episode from the simulator's ground truth as always. ``squeeze``: the graph pinned to one
    core beside a busy process (grasp_eval.squeeze: about a machine 3x slower per core)."""
    machine = machine_info()  # this machine, before a squeeze pins this process elsewhere
    with contextlib.ExitStack() as stack:
        pinned = stack.enter_context(Squeeze()) if squeeze else None
        result = _run_episode(
            scenario,
            seed,
            timeout_sim_s=timeout_sim_s,
            wall_timeout_s=wall_timeout_s,
            mode=mode,
            fov_deg=fov_deg,
            log_dir=log_dir,
            domain=domain,
            extra_params=extra_params,
            record_dir=record_dir,
            faults=faults or Faults(),
            namespace=namespace,
            nodes=nodes,
            discovery=discovery,
            prefix=tuple(pinned.prefix()) if pinned is not None else (),
        )
        result.machine = machine
        if pinned is not None:
            result.squeeze = pinned.record()
        return result


def _run_episode(
    scenario: str,
    seed: int,
    *,
    timeout_sim_s: float,
    wall_timeout_s: float,
    mode: str,
    fov_deg: float | None,
    log_dir: Path | None,
    domain: int | None,
    extra_params: tuple[str, ...],
    record_dir: Path | None,
    faults: Faults,
    namespace: str | None,
    nodes: tuple[str, ...],
    discovery: str,
    prefix: tuple[str, ...],
) -> EpisodeResult:
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario '{scenario}' (one of {', '.join(SCENARIOS)})")
    domain = domain if domain is not None else default_domain()
    env = graph_env(domain, discovery)
    params = episode_params(scenario, seed, mode, fov_deg, extra_params, faults)
    check_nodes(nodes)
    restart_gdc = faults.gdc_stop_at is not None
    if restart_gdc and "gdc" not in nodes:
        raise ValueError("the gdc restart fault needs gdc started here")
    if "sim_bridge" not in nodes:
        raise ValueError("the recorder runs beside sim_bridge: start it here (--nodes)")
    nodes = tuple(n for n in ALL_NODES if n in nodes and not (restart_gdc and n == "gdc"))

    def start_gdc(tag: str):  # gdc in a launcher of its own, so it can stop alone
        sub = None if log_dir is None else Path(log_dir) / tag
        return launch_graph(
            None,
            params,
            log_dir=sub,
            env=env,
            nodes=("gdc",),
            sim_time=True,
            namespace=namespace,
            prefix=prefix,
        )

    clear = scenario == "clear"
    if clear:  # the runner starts clearing (jtp/clear/start): no grasp before it
        params = [*params, "jtp:auto_start:=false"]
        wall_timeout_s = max(wall_timeout_s, CLEAR_WALL_PER_SIM_S * timeout_sim_s)
    wall0 = time.monotonic()
    graph = launch_graph(
        mode, params, log_dir=log_dir, env=env, nodes=nodes, namespace=namespace, prefix=prefix
    )
    injector = FaultInjector(faults, graph, start_gdc)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    rec = EpisodeRecorder(
        fov_deg or camera_fovy_deg(),
        record_dir=record_dir,
        lockstep_ack=mode == "lockstep",
        ground_truth_period=ground_truth_period(extra_params),
        context=context,
        namespace=namespace or "",
        clear_bodies=clear_bodies(make_scenario(scenario, seed, distractors(params)).layout)
        if clear
        else (),
    )
    executor = make_executor(context)
    executor.add_node(rec)
    rec.target_pub.publish(String(data="supply_bag"))
    request = ClearRequest(rec) if clear else GraspRequest(rec) if mode == "realtime" else None
    outcome = EpisodeOutcome.TIMEOUT.text()
    z0 = None
    try:
        while time.monotonic() - wall0 < wall_timeout_s:
            executor.spin_once(timeout_sec=0.05)
            if request is not None:
                request.poll()
            if graph.poll() is not None:  # a node died and grasp_launch stopped the graph
                outcome = EpisodeOutcome.FAILED.text(f"graph exited with code {graph.returncode}")
                break
            if z0 is None and rec.target_z:
                z0 = rec.target_z[0]
            if rec.fallen():
                outcome = EpisodeOutcome.FAILED.text("the robot fell")
                break
            if clear:  # failed picks are part of clearing: it ends when it stops choosing
                if (cleared := clearing_ended(rec)) is not None:
                    outcome = cleared
                    break
            elif (failed := jtp_failed(rec.phases, rec.now, rec.diagnostics)) is not None:
                outcome = failed
                break
            elif (held := hold_judged(rec.phases, rec.now, rec.target_z, z0)) is not None:
                outcome = held
                break
            if rec.now > timeout_sim_s:
                break
            injector.poll(rec)
    finally:
        end_wall = time.monotonic()
        for sink in rec.sinks.values():
            sink.close()
        executor.shutdown()
        rec.destroy_node()
        context.try_shutdown()
        stop_graph(graph)
        injector.stop()
    respawns = launcher_respawns(rec.diagnostics)
    return score_episode(
        rec,
        scenario,
        seed,
        outcome,
        lift_from=z0,
        wall_time_s=time.monotonic() - wall0,
        end_wall=end_wall,
        respawns=respawns,
        faults=injector.finish(respawns),
    )


def run_share(
    nodes: tuple[str, ...],
    mode: str,
    domain: int,
    discovery: str,
    extra_params: tuple[str, ...] = (),
    namespace: str | None = None,
    duration_s: float | None = None,
    log_dir: Path | None = None,
) -> int:
    """The other share of a graph split over hosts (``grasp_scenario share --nodes gdc,jtp``):
    those nodes with the episode's parameters for ``mode``, until SIGINT/SIGTERM or
    ``duration_s``; the host with sim_bridge runs ``grasp_scenario run --nodes ...``."""
    check_nodes(nodes)
    env = graph_env(domain, discovery)
    # scenario and seed are sim_bridge's; the share's nodes get only the mode's parameters
    params = episode_params("static", 0, mode, None, extra_params, Faults())
    graph = launch_graph(
        mode if "sim_bridge" in nodes else None,
        params,
        log_dir=log_dir,
        env=env,
        nodes=nodes,
        sim_time=True,  # the simulator's /clock, in both modes
        namespace=namespace,
    )
    wall0 = time.monotonic()
    try:
        while graph.poll() is None:
            if duration_s is not None and time.monotonic() - wall0 >= duration_s:
                break
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        code = stop_graph(graph)
    return code
