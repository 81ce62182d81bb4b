"""What graph an episode launches: its nodes, their parameters, the faults injected, the ROS
domain and the environment (the Fast DDS profile, the discovery range) it runs in."""

from __future__ import annotations

import os
from dataclasses import dataclass

from grasp_eval.episode_recorder import GROUND_TRUTH_PERIOD, RECORDER_NODE
from grasp_launch.launch import ParamOverride, with_dds_profile
from quadruped_grasp.nodes import SHARED_PARAMETERS
from sim_bridge.bridge_config import SimBridgeConfig
from sim_bridge.scenarios import FAR_SCENARIOS

ALL_NODES = ("sim_bridge", "leg_controller", "arm_controller", "gdc", "jtp")
DEFAULT_TIMEOUT_S = 45.0
FAR_TIMEOUT_S = 180.0  # 3 m at the crawl's 0.055 m/s, turning, stopping, looking, grasping
CLEAR_TIMEOUT_S = 1200.0  # 3-5 bags, each walked to, picked, carried and placed: ~155 s each


@dataclass(frozen=True)
class Faults:
    """Faults injected into an episode (section 5 of the scenario issue).

    ``gdc_stop_at``: sim seconds after jtp's first plan (phase ``approach``) at which gdc is
    stopped (SIGINT, its process ends, mid-approach); it is started again ``gdc_down_s`` sim
    seconds later. Counting from the first plan, not the first grasp pose, keeps the fault inside
    the approach on a slow machine, where gdc can publish before jtp has a joint state.
    ``camera_drop_rate``: share of camera frames the simulator never publishes.
    ``hide_target``: [start, end] sim seconds during which the target is not rendered (out of
    the camera's sight).
    ``kill``: (node, T): SIGKILL that node of the graph T sim seconds after jtp's first plan
    (its launcher respawns it: every node but sim_bridge does).
    """

    gdc_stop_at: float | None = None
    gdc_down_s: float = 2.0
    camera_drop_rate: float = 0.0
    hide_target: tuple[float, float] | None = None
    kill: tuple[str, float] | None = None

    def sim_params(self) -> list[str]:
        """The simulator's parameters that inject these faults (gdc's stop and the kill are
        the runner's)."""
        out = []
        if self.camera_drop_rate > 0.0:
            out.append(f"sim_bridge:camera_drop_rate:={self.camera_drop_rate}")
        if self.hide_target is not None:
            t0, t1 = self.hide_target
            out.append(f"sim_bridge:hide_target_interval:=[{float(t0)},{float(t1)}]")
        return out


def with_shared_parameters(params: tuple[str, ...] | list[str]) -> list[str]:
    """``params`` with a shared parameter given to one of its nodes (``jtp:d_min:=0.3``)
    given to all of them (``*:d_min:=0.3``: grasp_launch refuses a
    shared parameter for one node; quadruped_grasp.approach). Two different values for one
    shared parameter are an error."""
    out, shared = [], {}
    for text in params:
        p = ParamOverride.parse(text)
        if p.name in SHARED_PARAMETERS and (p.node == "*" or p.node in SHARED_PARAMETERS[p.name]):
            if shared.setdefault(p.name, p.value) != p.value:
                users = " and ".join(SHARED_PARAMETERS[p.name])
                raise ValueError(
                    f"{p.name} given two values ({shared[p.name]}, {p.value}): it is shared by "
                    + users
                )
        else:
            out.append(text)
    return out + [f"*:{name}:={value}" for name, value in shared.items()]


def episode_timeout(scenario: str, timeout: float | None) -> float:
    """``timeout`` (sim s) when given, else the scenario's default (a far one walks first)."""
    if timeout is not None:
        return timeout
    if scenario == "clear":
        return CLEAR_TIMEOUT_S
    return FAR_TIMEOUT_S if scenario in FAR_SCENARIOS else DEFAULT_TIMEOUT_S


def episode_params(
    scenario: str,
    seed: int,
    mode: str = "lockstep",
    fov_deg: float | None = None,
    extra_params: tuple[str, ...] = (),
    faults: Faults | None = None,
    recorder_ack: bool = True,
) -> list[str]:
    """The node parameters of an episode's graph (``NODE:NAME:=VALUE``); ``recorder_ack``:
    in lockstep the bridge also waits for the episode recorder's acks (run_episode's)."""
    acks = ["jtp", *([RECORDER_NODE] if recorder_ack else [])]
    return [
        f"sim_bridge:scenario:={scenario}",
        f"sim_bridge:seed:={seed}",
        # far targets may start out of view: jtp looks for one after 2 s of seeing none
        *(["jtp:scan_after:=2.0"] if scenario in FAR_SCENARIOS else []),
        *([] if fov_deg is None else [f"sim_bridge:camera_fov_deg:={fov_deg}"]),
        # lockstep: perception in the loop, so results do not depend on the machine's load
        f"sim_bridge:lockstep_perception:={'true' if mode == 'lockstep' else 'false'}",
        # reliable in both modes: the simulator's frames arrive whole (a best-effort 1 MB image
        # is lost with any one of its fragments, and under load most frames would go unmatched)
        "gdc:image_reliability:=reliable",
        # cmd_vel stamped with the state it answers: the gait starts at the state after it in
        # both modes (and in lockstep the bridge waits until the leg controller has it)
        "jtp:cmd_vel_stamped:=true",
        "leg_controller:cmd_vel_stamped:=true",
        # lockstep: jtp and the recorder acknowledge each state; the bridge waits for them; the
        # legs' odometry reads the IMU reliably (a sample lost under load would change the record)
        *(
            [
                f"sim_bridge:lockstep_acks:={acks!r}".replace(" ", ""),
                "jtp:lockstep_ack:=true",
                "leg_controller:imu_reliability:=reliable",
            ]
            if mode == "lockstep"
            else []
        ),
        # real time runs before the recorder has joined: the grasp is a request
        # (/jtp/start) made once the recorder sees the whole loop, so it records all of it
        *(["jtp:auto_start:=false"] if mode == "realtime" else []),
        *(
            # the lockstep simulator pauses while gdc works on a frame (up to the bridge's
            # perception_timeout of wall time): the steady-clock watchdogs must allow for it
            [f"{c}:state_timeout:=5.0" for c in ("leg_controller", "arm_controller")]
            if mode == "lockstep"
            else []
        ),
        *with_shared_parameters(extra_params),
        *(faults or Faults()).sim_params(),
    ]


def ground_truth_period(extra_params) -> float:
    """1 / sim_bridge's ground_truth_rate_hz, an override in ``extra_params`` included."""
    rate = SimBridgeConfig().ground_truth_rate_hz
    for item in extra_params:
        o = ParamOverride.parse(item)
        if (o.node, o.name) == ("sim_bridge", "ground_truth_rate_hz"):
            try:
                rate = float(o.value)
            except ValueError:
                pass  # sim_bridge refuses it and the episode fails with its exit
    return 1.0 / rate if rate > 0 else GROUND_TRUTH_PERIOD


def default_domain() -> int:
    """The ROS domain of a tool's graph when none is given: one of 91..99 by the process id."""
    return 91 + os.getpid() % 9


DISCOVERY_RANGES = ("localhost", "subnet")


def graph_env(domain: int, discovery: str = "localhost") -> dict:
    """The environment of a graph on ``domain``: localhost only, or the subnet for a graph
    split over hosts (``--nodes``); this process joins it with the same Fast DDS profile and
    discovery range."""
    if discovery not in DISCOVERY_RANGES:
        raise ValueError(f"discovery must be one of {DISCOVERY_RANGES}, got {discovery!r}")
    with_dds_profile(os.environ)  # the recorder (this process) too
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery.upper()
    return dict(os.environ, ROS_DOMAIN_ID=str(domain))


def check_nodes(nodes) -> None:
    """Refuse an empty share of the graph or a node that is not one of ALL_NODES."""
    unknown = sorted(set(nodes) - set(ALL_NODES))
    if unknown or not nodes:
        raise ValueError(f"nodes {unknown or '(none)'}: choose from {ALL_NODES}")
