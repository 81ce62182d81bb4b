"""`grasp_scenario`: one grasp episode (or a batch) of the paper's scenarios in MuJoCo.

``grasp_scenario run --scenario dts --seed 3`` starts the whole graph through grasp_launch
(sim_bridge, gdc, jtp, both controllers), asks GDC for the supply bag and records the episode
from the simulator's ground truth: success (the bag lifted >= 10 cm and held for 2 s), time to
grasp, the visibility ratio theta = t_in / t (eq. 26, real camera pose from FK of the measured
joints and the true base pose), replans, the final grasp error, the EE reference vs actual and
the hip heights over time. ``batch`` runs N seeds and writes the statistics as JSON.
Ground truth is read here for evaluation only; no control node sees it.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from grasp_eval.distributed import episode_command, run_on_ray
from grasp_eval.episode_record import FrameSink, write_episode
from grasp_eval.graph import graph_processes, launch_graph, stop_graph
from grasp_eval.ground_truth import GroundTruthGrasp, pose_se3
from grasp_eval.squeeze import Squeeze
from grasp_eval.stats import bootstrap_interval, wilson_interval
from grasp_launch.launch import LaunchError, ParamOverride, parse_node_list, with_dds_profile
from grasp_launch.monitor import STATUS_NAME as LAUNCH_STATUS
from jtp_planner.kinematics import ArmKinematics
from jtp_planner.visibility import view_angle
from quadruped_grasp import names
from quadruped_grasp.camera import camera_fovy_deg
from quadruped_grasp.joint_states import JointStateSelector
from quadruped_grasp.leg_kinematics import rpy_from_rotation
from quadruped_grasp.machine import machine_info, machine_line
from quadruped_grasp.nodes import NODES_BY_NAME, SHARED_PARAMETERS
from quadruped_grasp.results import write_results
from quadruped_grasp.robot_model import ARM_HOME, FALL_HEIGHT_M, FALL_TILT_RAD, RobotModel
from quadruped_grasp.ros.entry import make_executor
from quadruped_grasp.ros.image_conversion import color_to_rgb
from quadruped_grasp.ros.qos import LATCHED, STREAM
from quadruped_grasp.ros.stamps import stamp_seconds
from quadruped_grasp.wire import EpisodeOutcome, Phase
from sim_bridge.bridge_config import SimBridgeConfig
from sim_bridge.scenarios import FAR_SCENARIOS, MAX_DISTRACTORS, SCENARIOS
from sim_bridge.simulation import SimConfig

RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)  # the recorder lags
ALL_NODES = ("sim_bridge", "leg_controller", "arm_controller", "gdc", "jtp")
LIFT_SUCCESS_M = 0.10
HOLD_S = 2.0
BENCH_DISTRACTORS = 2  # issue 16: the bench grasps among objects of the other classes
# jtp's `failed` is not final: it rejected a pose and holds, and a valid pose starts over
# (docs/jtp.md). The episode fails when jtp stays `failed` this long (sim s).
FAILED_FOR_S = 3.0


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
        out = []
        if self.camera_drop_rate > 0.0:
            out.append(f"sim_bridge:camera_drop_rate:={self.camera_drop_rate}")
        if self.hide_target is not None:
            t0, t1 = self.hide_target
            out.append(f"sim_bridge:hide_target_interval:=[{float(t0)},{float(t1)}]")
        return out


def jtp_failed(
    phases: list[tuple[float, Phase | str]], now: float, diagnostics: dict[str, dict[str, str]]
) -> str | None:
    """The episode's outcome when jtp has stayed ``failed`` for FAILED_FOR_S (with its last
    rejection reason from /diagnostics), else None: a failed jtp that gets a valid pose again
    starts over."""
    if not phases or phases[-1][1] != Phase.FAILED or now < phases[-1][0] + FAILED_FOR_S:
        return None
    why = diagnostics.get(names.JTP_DIAGNOSTIC_STATUS, {}).get("last_rejection")
    return EpisodeOutcome.FAILED.text("jtp phase failed" + (f" ({why})" if why else ""))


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


def with_shared_parameters(params: tuple[str, ...] | list[str]) -> list[str]:
    """``params`` with a shared parameter given to one of its nodes (``jtp:d_min:=0.3``, the
    way earlier runs wrote it) given to all of them (``*:d_min:=0.3``: grasp_launch refuses a
    shared parameter for one node; quadruped_grasp.approach). Two different values for one
    shared parameter are an error."""
    out, shared = [], {}
    for text in params:
        p = ParamOverride.parse(text)
        if p.name in SHARED_PARAMETERS and (p.node == "*" or p.node in SHARED_PARAMETERS[p.name]):
            if shared.setdefault(p.name, p.value) != p.value:
                raise ValueError(f"{p.name} given two values ({shared[p.name]}, {p.value}): "
                                 "it is shared by " + " and ".join(SHARED_PARAMETERS[p.name]))  # fmt: skip
        else:
            out.append(text)
    return out + [f"*:{name}:={value}" for name, value in shared.items()]


def _in_view_ratio(t: np.ndarray, in_view: list[bool], start, end) -> float:
    """Eq. 26 over [start, end]: the share of recorded samples with the target in view."""
    if start is None or end is None or not t.size or end <= start:
        return math.nan
    window = (t >= start) & (t <= end)
    return float(np.mean(np.asarray(in_view)[window])) if window.any() else math.nan


def _pose(msg: PoseStamped):
    p, o = msg.pose.position, msg.pose.orientation
    return pose_se3((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))


@dataclass
class EpisodeResult:
    scenario: str
    seed: int
    success: bool
    outcome: str  # lifted | failed: <phase/reason> | timeout
    time_to_grasp_s: float  # first detection -> jaw closing (the last one, after retries)
    visibility: float  # eq. 26 over [first detection, closing]
    visibility_tracking: float  # eq. 26 over [first detection, d_min] (before the blind part)
    replans: int
    attempts: int  # jaw closings (a grasp found empty is retried)
    grasp_poses: int
    final_grasp_error_m: float  # TCP to the bag's true grasp point when the jaw closed
    # the same in the bag's frame, absolute: along its long axis, across it (the jaw), height
    final_grasp_offset_m: tuple[float, float, float]
    detection_error_median_m: float  # GDC's G_r to the true grasp point, over the episode
    lift_m: float
    sim_time_s: float
    wall_time_s: float
    # wall s from the first joint state the recorder saw (at sim time first_state_s) to the end:
    # real_time_factor (lockstep: how fast the graph runs; real time: 1 when it keeps up)
    wall_running_s: float = math.nan
    first_state_s: float = 0.0
    # eq. 26 while walking (the first walk -> the approach after it), with the gaze and, the
    # simple baseline, with the arm held at home as the base moved (no aiming of the camera)
    visibility_walking: float = math.nan
    visibility_walking_home_arm: float = math.nan
    # walking (issue 18): the base's horizontal path (ground truth), whether the torso fell
    # (below FALL_HEIGHT_M or tilted past FALL_TILT_RAD), the leg odometry's end error
    base_path_m: float = math.nan
    fell: bool = False
    odometry_error_m: float = math.nan
    respawns: dict[str, int] = field(default_factory=dict)  # node -> its launcher's restarts
    machine: dict = field(default_factory=dict)  # quadruped_grasp.machine: where it ran
    squeeze: dict | None = None  # the graph on one core beside a busy process (grasp_eval.squeeze)
    phases: list[str] = field(default_factory=list)
    faults: list[str] = field(default_factory=list)  # what was injected, when (sim s)
    diagnostics: dict = field(default_factory=dict)  # each node's last /diagnostics values
    trace: dict = field(default_factory=dict)  # t, ee actual, ee reference, hip heights

    @property
    def real_time_factor(self) -> float:
        """Sim time over wall time from the first state to the end, measured the way the
        bridge measures its own (sim_bridge's real_time_factor_total)."""
        running = self.sim_time_s - self.first_state_s
        return running / self.wall_running_s if self.wall_running_s > 0 else math.nan


RECORDER_NODE = "scenario_recorder"
ODOMETRY_MARGIN_S = 0.5
DEFAULT_TIMEOUT_S = 45.0
FAR_TIMEOUT_S = 180.0  # 3 m at the crawl's 0.055 m/s, turning, stopping, looking, grasping


def base_fell(base: np.ndarray) -> bool:
    """Any of the base samples (rows x, y, z, roll, pitch, yaw) below FALL_HEIGHT_M or tilted
    beyond FALL_TILT_RAD."""
    base = np.asarray(base, dtype=float).reshape(-1, 6)
    return bool((base[:, 2] < FALL_HEIGHT_M).any() or (np.abs(base[:, 3:5]) > FALL_TILT_RAD).any())


def base_path_length(xy: np.ndarray, rate_hz: float, window_s: float = 6.0) -> float:
    """The base's horizontal path (m) with the crawl's sway averaged out: positions smoothed
    over one gait cycle (``window_s``), then summed (the sway alone adds ~0.15 m a cycle)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(xy) < 2:
        return 0.0 if len(xy) else math.nan
    n = max(1, min(len(xy), int(round(window_s * rate_hz))))
    kernel = np.ones(n) / n
    pad = np.pad(xy, ((n // 2, n - 1 - n // 2), (0, 0)), mode="edge")
    smooth = np.stack([np.convolve(pad[:, i], kernel, mode="valid") for i in range(2)], axis=1)
    return float(np.linalg.norm(np.diff(smooth, axis=0), axis=1).sum())


# What one real-time graph uses on the development machine (README "Real time": 1.2-1.9 cores)
REALTIME_CORES_PER_EPISODE = 2


def realtime_workers_crowd(workers: int, cpus: int | None = None) -> bool:
    """Would ``workers`` real-time episodes at once share cores (and so slow each other)?"""
    cpus = os.cpu_count() if cpus is None else cpus
    return workers * REALTIME_CORES_PER_EPISODE > (cpus or 1)


def episode_timeout(scenario: str, timeout: float | None) -> float:
    if timeout is not None:
        return timeout
    return FAR_TIMEOUT_S if scenario in FAR_SCENARIOS else DEFAULT_TIMEOUT_S


WIRED_SETTLE_S = 0.5
# topic -> (publishing nodes, subscribing nodes) of the closed loop, all present before time runs
LOOP_ENDPOINTS = {
    names.JOINT_STATES: ({"sim_bridge"}, {"leg_controller", "arm_controller", "gdc", "jtp"}),
    names.GDC_GRASP_POSE: ({"gdc"}, {"jtp", RECORDER_NODE}),
    names.ARM_TRAJECTORY: ({"jtp"}, {"arm_controller", RECORDER_NODE}),
    names.LEG_TRAJECTORY: ({"jtp"}, {"leg_controller"}),
    names.GRIPPER_TRAJECTORY: ({"jtp"}, {"arm_controller"}),
    names.JTP_PHASE: ({"jtp"}, {RECORDER_NODE}),
    names.JTP_PHASE_EVENT: ({"jtp"}, {RECORDER_NODE}),
    names.GDC_TARGET_POINT: ({"gdc"}, {"jtp"}),
    names.CMD_VEL: ({"jtp"}, {"leg_controller"}),
}
# Each controller's commands reach the bridge on one of its two interfaces (sim_bridge.drives).
COMMAND_ENDPOINTS = {
    c: (names.drive_command(c), {names.LEG_CONTROLLER_NODE: names.LEG_COMMANDS,
                                 names.ARM_CONTROLLER_NODE: names.ARM_COMMANDS}[c])
    for c in names.CONTROLLERS
}  # fmt: skip
CONTROL_DT = SimConfig().control_dt  # s, sim_bridge's control period (states are stamped on it)
GROUND_TRUTH_PERIOD = 1.0 / SimBridgeConfig().ground_truth_rate_hz  # s, of /sim/*_pose


class EpisodeRecorder(Node):
    """Subscribes to what the graph does and to the simulator's ground truth."""

    def __init__(
        self,
        fov_deg: float,
        record_dir: Path | None = None,
        lockstep_ack: bool = False,
        ground_truth_period: float = GROUND_TRUTH_PERIOD,
        **kwargs,
    ) -> None:
        super().__init__(RECORDER_NODE, **kwargs)
        self._gt_period = float(ground_truth_period)
        self.first_state_wall: float | None = None
        self.first_state_sim = 0.0  # the sim time of that state (real time: the bridge ran before)
        self._anchor_states = 0
        self.robot = RobotModel()
        self.kin = ArmKinematics(self.robot)
        self._frames = (names.EE_FRAME, *(f"{leg}_hip" for leg in names.LEGS))
        self.truth = GroundTruthGrasp(self.robot)
        self.half_fov = math.radians(fov_deg) / 2.0
        self.phases: list[tuple[float, Phase]] = []
        self.first_detection: float | None = None
        # real time: the grasp is requested (/jtp/start) once the recorder is wired; poses gdc
        # sent before that are counted but do not start the episode's clock (None: no request)
        self.requested_at: float | None = None
        self.request_needed = False
        self.grasp_poses = 0
        self.pose_errors: list[tuple[float, float]] = []  # (t, |GDC G_r - true grasp point|)
        self.pose_log: list[list[float]] = []  # (t received, frame stamp, x, y, z) per G_r
        self.arm_trajectories = 0
        self.t: list[float] = []
        self.ee: list[np.ndarray] = []
        self.hips: list[np.ndarray] = []
        self.in_view: list[bool] = []
        # the no-gaze baseline: would the target be in view with the arm at home (same base)?
        self.in_view_home: list[bool] = []
        self._home = np.array([ARM_HOME[j] for j in names.ARM_JOINTS])
        self.target_z: list[float] = []
        self.grasp_offset: list[np.ndarray] = []  # TCP - true grasp point, in the bag's frame
        self.ref_t: list[float] = []
        self.ref_ee: list[np.ndarray] = []
        self.plans: list[dict] = []  # each arm trajectory: waypoint times and EE positions
        self.target_arm: list[np.ndarray] = []  # the true grasp point in arm_base_link
        self.base: list[np.ndarray] = []  # ground truth: x, y, z, roll, pitch, yaw (world)
        self.target_world: list[np.ndarray] = []  # ground truth: the bag's centre (world)
        self.odometry: list[tuple[float, float, float]] = []  # /odom (stamp, x, y), 50 Hz
        self.sinks: dict[str, FrameSink] = {}
        if record_dir is not None:
            record_dir.mkdir(parents=True, exist_ok=True)
            for topic, stem in (
                (names.COLOR_IMAGE, "wrist_camera"),
                (names.GDC_DEBUG_IMAGE, "gdc_debug"),
            ):
                sink = self.sinks[stem] = FrameSink(record_dir / f"{stem}.mp4", fps=15.0)
                self.create_subscription(
                    Image, topic, lambda msg, sink=sink: self._on_image(sink, msg),
                    qos_profile_sensor_data,
                )  # fmt: skip
        self.now = 0.0
        # Messages the recorder could not use (malformed, injected), by topic: counted and
        # logged, never fatal (a recorder that crashes ends the episode it records).
        self.malformed: dict[str, int] = {}
        self._select = JointStateSelector(names.ARM_JOINTS, names.ALL_JOINTS)
        self._state_every = 4  # record every 4th control period (50 Hz)
        self._last_stamp: float | None = None
        # In lockstep the bridge waits for this ack too: the recorder sees every state
        self.ack_pub = (
            self.create_publisher(Header, names.LOCKSTEP_ACK, RELIABLE) if lockstep_ack else None
        )
        self._wired_since: float | None = None
        self._ack_owed: Header | None = None  # the state acknowledged once its ground truth is in
        self._gt: list = []  # (stamp, base, target), oldest first
        self._gt_pending: dict[float, dict] = {}
        self._pending_samples: list = []  # (stamp, episode time, joints) awaiting ground truth
        self._pending_poses: list = []  # (stamp, episode time, position)
        self._loop_subs = [
            self.create_subscription(JointState, names.JOINT_STATES, self._on_state, RELIABLE),
            self.create_subscription(PoseStamped, names.SIM_BASE_POSE, self._on_base, RELIABLE),
            self.create_subscription(PoseStamped, names.SIM_TARGET_POSE, self._on_target, RELIABLE),
            self.create_subscription(PoseStamped, names.GDC_GRASP_POSE, self._on_grasp, RELIABLE),
            self.create_subscription(
                JointTrajectory, names.ARM_TRAJECTORY, self._on_traj, RELIABLE
            ),
            self.create_subscription(String, names.JTP_PHASE, self._on_phase, LATCHED),
        ]
        self.create_subscription(Header, names.JTP_PHASE_EVENT, self._on_phase_event, LATCHED)
        self.create_subscription(Odometry, names.ODOM, self._on_odometry, STREAM)
        self.diagnostics: dict[str, dict[str, str]] = {}  # last /diagnostics values per status
        self.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diagnostics, RELIABLE)
        self.target_pub = self.create_publisher(String, names.GDC_TARGET_TYPE, LATCHED)

    def _time(self, stamp) -> float:
        """Episode time of a stamp: the simulator's time (its stamps, in both modes)."""
        return stamp_seconds(stamp)

    @property
    def phase(self) -> Phase:
        return self.phases[-1][1] if self.phases else Phase.IDLE

    def entered(self, phase: Phase) -> float | None:
        """Sim time at which jtp first reported ``phase`` (None: not yet)."""
        return next((ts for ts, p in self.phases if p == phase), None)

    # Ground truth comes at 50 Hz, on its own topics: a joint state or a grasp pose is scored
    # with the ground truth of its own stamp (the newest at or before it), once that is in,
    # never with whatever arrived last. Each topic has one writer, so its stamps come in order.
    def _on_base(self, msg: PoseStamped) -> None:
        self._gt_pending.setdefault(stamp_seconds(msg.header.stamp), {})["base"] = _pose(msg)
        self._gt_complete()

    def _on_target(self, msg: PoseStamped) -> None:
        self._gt_pending.setdefault(stamp_seconds(msg.header.stamp), {})["target"] = _pose(msg)
        self.target_z.append(msg.pose.position.z)
        self._gt_complete()

    def _gt_complete(self) -> None:
        for stamp in sorted(self._gt_pending):
            both = self._gt_pending[stamp]
            if "base" not in both or "target" not in both:
                continue
            del self._gt_pending[stamp]
            if self._gt and stamp < self._gt[-1][0]:  # time went back: a reset
                self._gt.clear()
            self._gt.append((stamp, both["base"], both["target"]))
        del self._gt[:-400]
        self._flush()
        self._try_ack()

    def _gt_at(self, stamp: float):
        """(base, target) at the newest ground truth at or before ``stamp``; None if none."""
        for s, base, target in reversed(self._gt):
            if s <= stamp + 1e-9:
                return base, target
        return None

    def _flush(self) -> None:
        if not self._gt:
            return
        newest = self._gt[-1][0]
        while self._pending_samples and self._pending_samples[0][0] <= newest + 1e-9:
            stamp, now, joints = self._pending_samples.pop(0)
            gt = self._gt_at(stamp)
            if gt is not None:
                self._sample(now, joints, *gt)
        while self._pending_poses and self._pending_poses[0][0] <= newest + 1e-9:
            stamp, t, p = self._pending_poses.pop(0)
            gt = self._gt_at(stamp)
            if gt is not None:
                g = self.truth.grasp(*gt)
                self.pose_errors.append((t, float(np.linalg.norm(p - g.position))))

    def _on_odometry(self, msg: Odometry) -> None:
        p, t = msg.pose.pose.position, self._time(msg.header.stamp)
        if not all(math.isfinite(v) for v in (p.x, p.y)):
            return
        if self.odometry and t < self.odometry[-1][0]:  # a reset
            self.odometry.clear()
        # every sample (50 Hz), so the one odometry_error reads does not depend on when this
        # subscription matched the publisher (a 10 Hz thinning kept a different phase)
        self.odometry.append((t, float(p.x), float(p.y)))

    def odometry_error(self) -> float:
        """|leg odometry - ground truth| of the base's displacement since the start, at the
        newest odometry sample at least ODOMETRY_MARGIN_S old (one that has surely arrived,
        so the figure does not depend on delivery times)."""
        t = np.asarray(self.t)
        odo = [o for o in self.odometry if o[0] <= self.now - ODOMETRY_MARGIN_S]
        if not odo or not len(t):
            return math.nan
        stamp, x, y = odo[-1]
        k = int(np.searchsorted(t, stamp + 1e-9, side="right")) - 1
        if k < 0:
            return math.nan
        moved = self.base[k][:2] - self.base[0][:2]
        return float(np.hypot(x - moved[0], y - moved[1]))

    def fallen(self) -> bool:
        """The newest base sample is a fall."""
        return bool(self.base) and base_fell(np.asarray(self.base[-1:]))

    def _malformed(self, topic: str, why: str) -> None:
        self.malformed[topic] = self.malformed.get(topic, 0) + 1
        self.get_logger().warning(
            f"recorder: a message on {topic} ignored ({self.malformed[topic]} so far): {why}",
            throttle_duration_sec=2.0,
        )

    def _on_grasp(self, msg: PoseStamped) -> None:
        p = msg.pose.position
        if not all(math.isfinite(v) for v in (p.x, p.y, p.z)):
            self._malformed(names.GDC_GRASP_POSE, "non-finite position")
            return
        self.grasp_poses += 1
        t = self._time(msg.header.stamp)  # the frame's time: the same however late it came
        requested = not self.request_needed or (
            self.requested_at is not None and t >= self.requested_at
        )
        if self.first_detection is None and requested:
            self.first_detection = t
        # receive time: in lockstep the bridge waits for the pose, so it is the frame's time
        received = t if self.ack_pub is not None else self.now
        self.pose_log.append([received, t, p.x, p.y, p.z])
        self._pending_poses.append((stamp_seconds(msg.header.stamp), t, np.array([p.x, p.y, p.z])))
        self._flush()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    def _on_image(self, sink: FrameSink, msg: Image) -> None:
        try:
            sink.add(color_to_rgb(msg))
        except ValueError as exc:  # a frame the recorder cannot read is skipped, not fatal
            self.get_logger().warning(
                f"recording: skipped a frame: {exc}", throttle_duration_sec=5.0
            )

    def _on_traj(self, msg: JointTrajectory) -> None:
        if self.phase in (Phase.IDLE, Phase.APPROACH):  # the approach's plans (not lift, hold)
            self.arm_trajectories += 1
        if tuple(msg.joint_names) != names.ARM_JOINTS or not msg.points:
            return
        n = len(names.ARM_JOINTS)
        bad = next(
            (
                k
                for k, point in enumerate(msg.points)
                if len(point.positions) != n or not all(map(math.isfinite, point.positions))
            ),
            None,
        )
        if bad is not None:
            self._malformed(
                names.ARM_TRAJECTORY,
                f"point {bad} has {len(msg.points[bad].positions)} positions for {n} joints "
                "or a non-finite one",
            )
            return
        t0 = self._time(msg.header.stamp)
        path = []
        for point in msg.points:
            q = self.robot.q_from_joints(dict(zip(names.ARM_JOINTS, point.positions, strict=True)))
            path.append(
                self.robot.relative_pose(q, names.ARM_BASE_FRAME, names.EE_FRAME).translation
            )
        times = [t0 + stamp_seconds(p.time_from_start) for p in msg.points]
        self.plans.append({"t": times, "ee": np.asarray(path).tolist()})
        self.ref_t.append(t0)
        self.ref_ee.append(path[-1])

    def _on_phase(self, msg: String) -> None:
        if self.ack_pub is not None:
            return  # lockstep: the stamped /jtp/phase_event says when
        try:
            phase = Phase(msg.data)
        except ValueError:
            self.get_logger().warning(f"unknown phase {msg.data!r} on {names.JTP_PHASE} ignored")
            return
        self.phases.append((self.now, phase))

    def _on_phase_event(self, msg: Header) -> None:
        """Lockstep: a phase change at the time of the state or pose jtp was handling."""
        if self.ack_pub is None:
            return
        try:
            phase = Phase(msg.frame_id)
        except ValueError:
            self._malformed(names.JTP_PHASE_EVENT, f"unknown phase {msg.frame_id[:64]!r}")
            return
        t = self._time(msg.stamp)
        if self.phases and self.phases[-1][1] == phase:
            return
        self.phases.append((t, phase))

    def _on_state(self, msg: JointState) -> None:
        self._record_state(msg)
        if self.ack_pub is not None and self.wired():
            self._ack_owed = Header(stamp=msg.header.stamp, frame_id=RECORDER_NODE)
            self._try_ack()

    def _try_ack(self) -> None:
        """Lockstep: a state is acknowledged once the recorder holds everything published with
        it, the ground truth of its time included (the newest is at most one ground-truth
        period older). Time then cannot run on while a ground-truth sample is still in flight
        or being repaired by DDS; a sample lost for good would give a state the ground truth of
        the one before (in 1 of 5 loaded suite runs the traces differed so)."""
        owed = self._ack_owed
        if owed is None:
            return
        stamp = stamp_seconds(owed.stamp)
        due = stamp - self._gt_period + CONTROL_DT / 2  # no ground truth is due before 0
        newest = self._gt[-1][0] if self._gt else -math.inf
        if due > 0.0 and newest < due and not (self._gt and newest > stamp):
            return  # its ground truth is still to come (newest > stamp: time was reset)
        self._ack_owed = None
        self.ack_pub.publish(owed)

    def wired(self) -> bool:
        """Every endpoint of the graph's loop is seen and has been for WIRED_SETTLE_S
        (discovery matches endpoint pairs one by one; a grasp pose or plan sent to a reader not
        yet matched is lost). Lockstep time starts with the recorder's first ack after it; in
        real time the grasp is requested after it."""
        if self._wired_since is not None and time.monotonic() - self._wired_since >= WIRED_SETTLE_S:
            return True

        def matched(topic, pubs, subs) -> bool:
            return pubs <= {i.node_name for i in self.get_publishers_info_by_topic(topic)} and (
                subs <= {i.node_name for i in self.get_subscriptions_info_by_topic(topic)}
            )

        seen = (
            all(matched(topic, *ends) for topic, ends in LOOP_ENDPOINTS.items())
            and all(
                any(matched(topic, {c}, {names.SIM_BRIDGE_NODE}) for topic in topics)
                for c, topics in COMMAND_ENDPOINTS.items()
            )
            and all(s.get_publisher_count() > 0 for s in self._loop_subs)
        )
        if not seen:
            self._wired_since = None
        elif self._wired_since is None:
            self._wired_since = time.monotonic()
        return False

    def _record_state(self, msg: JointState) -> None:
        state = self._select(msg.name, msg.position, msg.velocity)
        if isinstance(state, str):
            self._malformed(names.JOINT_STATES, state)
            return
        stamp = stamp_seconds(msg.header.stamp)
        if stamp == self._last_stamp:  # the same state again (a resend, the start probe)
            return
        self._last_stamp = stamp
        self.now = self._time(msg.header.stamp)
        if self._anchor_states < 2:
            # the real-time factor's start: the second distinct state, the bridge's first step
            # (the state before it may wait out the graph's start-up, as lockstep's t = 0 does)
            self._anchor_states += 1
            self.first_state_wall = time.monotonic()
            self.first_state_sim = self.now
        # every 4th control period by the stamp, not by count: the same samples however late
        # the recorder joined
        period = round(self.now / CONTROL_DT)
        if period % self._state_every:
            return
        self._pending_samples.append((stamp, self.now, state.all_positions))
        self._flush()

    def _sample(self, now: float, joints: dict, base, target) -> None:
        q = self.robot.q_from_joints(joints)
        world_T_arm = base * self.truth.base_T_arm
        arm_T_ee, *arm_T_hips = self.robot.relative_poses(q, names.ARM_BASE_FRAME, self._frames)
        arm_T_tgt = world_T_arm.actInv(target)
        # eq. 16 with the real camera (the planner's own function): camera -Z vs the target
        theta = np.array([joints[j] for j in names.ARM_JOINTS])
        self.in_view.append(
            float(view_angle(self.kin, theta, arm_T_tgt.translation)) <= self.half_fov
        )
        self.in_view_home.append(
            float(view_angle(self.kin, self._home, arm_T_tgt.translation)) <= self.half_fov
        )
        self.t.append(now)
        self.ee.append(arm_T_ee.translation)
        g = self.truth.grasp(base, target)
        self.target_arm.append(np.asarray(g.position))
        self.grasp_offset.append(arm_T_tgt.rotation.T @ (arm_T_ee.translation - g.position))
        # hip heights in the world: base * (base <- arm base) * (arm base <- hip)
        self.hips.append(np.array([(world_T_arm * h).translation[2] for h in arm_T_hips]))
        self.target_world.append(np.asarray(target.translation, dtype=float).copy())
        self.base.append(np.array([*base.translation, *rpy_from_rotation(base.rotation)]))


class GraspRequest:
    """Real time: ask jtp for the grasp (/jtp/start, jtp runs with ``auto_start: false``)
    once the recorder is wired and has a state, again until jtp accepts; the recorder's
    ``requested_at`` is the sim time of the first acceptance. A jtp that comes back idle in
    the middle of the grasp (respawned: the request died with it) is asked again, as an
    action client resends a goal its server lost."""

    RETRY_S = 0.5  # wall

    def __init__(self, rec: EpisodeRecorder):
        self.rec = rec
        self.client = rec.create_client(Trigger, names.JTP_START)
        self.future = None
        self.last_try = -math.inf
        rec.request_needed = True
        self.accepted_at: float | None = None  # sim time of the request in force

    def _lost(self) -> bool:
        """jtp left idle for the request in force and is idle again: it was restarted."""
        rec = self.rec
        since = [p for t, p in rec.phases if t >= self.accepted_at]
        return rec.phase is Phase.IDLE and any(p is not Phase.IDLE for p in since)

    def poll(self) -> None:
        rec = self.rec
        if self.future is not None:
            if not self.future.done():
                return
            response = self.future.result()
            self.future = None
            if response is not None and response.success:
                self.accepted_at = rec.now
                if rec.requested_at is None:
                    rec.requested_at = rec.now
                rec.get_logger().info(f"grasp requested at {rec.now:.2f} s: {response.message}")
                return
        if self.accepted_at is not None and not self._lost():
            return
        if rec.first_state_wall is None or time.monotonic() - self.last_try < self.RETRY_S:
            return
        if rec.wired() and self.client.service_is_ready():
            self.last_try = time.monotonic()
            self.future = self.client.call_async(Trigger.Request())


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
        # loses itself with one fragment; squeezed, most frames came unmatched)
        "gdc:image_reliability:=reliable",
        # lockstep: jtp and the recorder acknowledge each state; the bridge waits for them; the
        # legs' odometry reads the IMU reliably (a sample lost under load changed the record)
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


def _ground_truth_period(extra_params) -> float:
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
    return 91 + os.getpid() % 9  # tools: 91..99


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
            scenario, seed, timeout_sim_s, wall_timeout_s, mode, fov_deg, log_dir, domain,
            extra_params, record_dir, faults, namespace, nodes, discovery,
            prefix=tuple(pinned.prefix()) if pinned is not None else (),
        )  # fmt: skip
        result.machine = machine
        if pinned is not None:
            result.squeeze = pinned.record()
        return result


def _run_episode(
    scenario, seed, timeout_sim_s, wall_timeout_s, mode, fov_deg, log_dir, domain, extra_params,
    record_dir, faults, namespace, nodes, discovery, prefix: tuple[str, ...] = (),
) -> EpisodeResult:  # fmt: skip
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario '{scenario}' (one of {', '.join(SCENARIOS)})")
    domain = domain if domain is not None else default_domain()
    env = graph_env(domain, discovery)
    faults = faults or Faults()
    params = episode_params(scenario, seed, mode, fov_deg, extra_params, faults)
    _check_nodes(nodes)
    restart_gdc = faults.gdc_stop_at is not None
    if restart_gdc and "gdc" not in nodes:
        raise ValueError("the gdc restart fault needs gdc started here")
    if "sim_bridge" not in nodes:
        raise ValueError("the recorder runs beside sim_bridge: start it here (--nodes)")
    nodes = tuple(n for n in ALL_NODES if n in nodes and not (restart_gdc and n == "gdc"))

    def start_gdc(tag: str):  # gdc in a launcher of its own, so it can stop alone
        sub = None if log_dir is None else Path(log_dir) / tag
        return launch_graph(
            None, params, log_dir=sub, env=env, nodes=("gdc",), sim_time=True,
            namespace=namespace, prefix=prefix,
        )  # fmt: skip

    wall0 = time.monotonic()
    graph = launch_graph(
        mode, params, log_dir=log_dir, env=env, nodes=nodes, namespace=namespace, prefix=prefix
    )
    gdc_graph = start_gdc("gdc_first") if restart_gdc else None
    gdc_stopped_at: float | None = None
    gdc_restarted = False
    killed = faults.kill is None
    fault_log: list[str] = []
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    rec = EpisodeRecorder(
        fov_deg or camera_fovy_deg(),
        record_dir=record_dir,
        lockstep_ack=mode == "lockstep",
        ground_truth_period=_ground_truth_period(extra_params),
        context=context,
        namespace=namespace or "",
    )
    executor = make_executor(context)
    executor.add_node(rec)
    rec.target_pub.publish(String(data="supply_bag"))
    request = GraspRequest(rec) if mode == "realtime" else None
    outcome = EpisodeOutcome.TIMEOUT.text()
    z0 = done_t = None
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
            if (failed := jtp_failed(rec.phases, rec.now, rec.diagnostics)) is not None:
                outcome = failed
                break
            if rec.fallen():
                outcome = EpisodeOutcome.FAILED.text("the robot fell")
                break
            if rec.phase is Phase.DONE and done_t is None:
                done_t = rec.now
            if done_t is not None and rec.now >= done_t + HOLD_S:
                held = np.asarray(rec.target_z[-int(HOLD_S * 50) :]) - (z0 or 0.0)
                lifted = held.size and held.min() >= LIFT_SUCCESS_M
                outcome = (EpisodeOutcome.LIFTED if lifted else EpisodeOutcome.DROPPED).text()
                break
            if rec.now > timeout_sim_s:
                break
            if (
                restart_gdc
                and gdc_stopped_at is None
                and (approach_t := rec.entered(Phase.APPROACH)) is not None
                and rec.now >= approach_t + faults.gdc_stop_at
            ):
                stop_graph(gdc_graph)
                gdc_stopped_at = rec.now
                fault_log.append(f"gdc stopped at {rec.now:.2f} s")
            elif (
                gdc_stopped_at is not None
                and not gdc_restarted
                and rec.now >= gdc_stopped_at + faults.gdc_down_s
            ):
                gdc_graph = start_gdc("gdc_restarted")
                gdc_restarted = True
                fault_log.append(f"gdc restarted at {rec.now:.2f} s")
            if (
                not killed
                and (approach_t := rec.entered(Phase.APPROACH)) is not None
                and rec.now >= approach_t + faults.kill[1]
            ):
                killed = True
                fault_log.append(kill_node(graph.pid, faults.kill[0], rec.now))
    finally:
        end_wall = time.monotonic()
        for sink in rec.sinks.values():
            sink.close()
        executor.shutdown()
        rec.destroy_node()
        context.try_shutdown()
        stop_graph(graph)
        if gdc_graph is not None and gdc_graph.poll() is None:
            stop_graph(gdc_graph)
    if faults.camera_drop_rate > 0.0:
        fault_log.append(f"camera frames dropped at rate {faults.camera_drop_rate}")
    if faults.hide_target is not None:
        t0, t1 = faults.hide_target
        fault_log.append(f"target hidden from the camera {t0:.1f}-{t1:.1f} s")
    t = np.asarray(rec.t)
    # A grasp the jtp found empty is retried: the episode's grasp is the last closing.
    closings = [ts for ts, p in rec.phases if p is Phase.CLOSING]
    closing_t = closings[-1] if closings else None
    start = rec.first_detection
    end = closing_t if closing_t is not None else (t[-1] if t.size else 0.0)
    visibility = _in_view_ratio(t, rec.in_view, start, end)
    blind_t = rec.entered(Phase.BLIND_APPROACH)
    visibility_tracking = _in_view_ratio(t, rec.in_view, start, blind_t)
    grasp_err, grasp_offset = math.nan, (math.nan,) * 3
    if closing_t is not None and t.size:
        k = int(np.argmin(abs(t - closing_t)))
        grasp_err = float(np.linalg.norm(rec.grasp_offset[k]))  # a rotation keeps the norm
        grasp_offset = tuple(float(v) for v in np.abs(rec.grasp_offset[k]))
    lift = float(max(rec.target_z) - z0) if z0 is not None and rec.target_z else math.nan
    replans = max(0, rec.arm_trajectories - 1)  # the first plan is not a replan
    base = np.asarray(rec.base) if rec.base else np.zeros((0, 6))
    walk_start = rec.entered(Phase.WALK)  # walking: from the first walk to the approach after it
    walk_end = next(
        (ts for ts, p in rec.phases if p is Phase.APPROACH and walk_start is not None
         and ts > walk_start), None,
    )  # fmt: skip
    path = base_path_length(base[:, :2], 1.0 / (CONTROL_DT * rec._state_every))
    odometry_error = rec.odometry_error()
    respawns = launcher_respawns(rec.diagnostics)
    if faults.kill is not None:
        fault_log.append(f"{faults.kill[0]} respawned {respawns.get(faults.kill[0], 0)} times")
    return EpisodeResult(
        scenario=scenario,
        seed=seed,
        success=outcome == EpisodeOutcome.LIFTED.text(),
        outcome=outcome,
        time_to_grasp_s=(closing_t - start)
        if closing_t is not None and start is not None
        else math.nan,
        visibility=visibility,
        visibility_tracking=visibility_tracking,
        replans=replans,
        attempts=len(closings),
        grasp_poses=rec.grasp_poses,
        final_grasp_error_m=grasp_err,
        final_grasp_offset_m=grasp_offset,
        detection_error_median_m=(
            float(np.median([e for _, e in rec.pose_errors])) if rec.pose_errors else math.nan
        ),
        lift_m=lift,
        sim_time_s=rec.now,
        wall_time_s=time.monotonic() - wall0,
        wall_running_s=(
            end_wall - rec.first_state_wall if rec.first_state_wall is not None else math.nan
        ),
        first_state_s=rec.first_state_sim,
        visibility_walking=_in_view_ratio(t, rec.in_view, walk_start, walk_end),
        visibility_walking_home_arm=_in_view_ratio(t, rec.in_view_home, walk_start, walk_end),
        base_path_m=path,
        fell=base_fell(base),
        odometry_error_m=odometry_error,
        respawns=respawns,
        machine=machine_info(),
        phases=[p for _, p in rec.phases],
        faults=fault_log,
        diagnostics=rec.diagnostics,
        trace={
            "t": t.tolist(),
            "ee": np.asarray(rec.ee).tolist(),
            "hip_z": np.asarray(rec.hips).tolist(),
            "target": np.asarray(rec.target_arm).tolist(),
            "in_view": [bool(v) for v in rec.in_view],
            "grasp_error": [float(np.linalg.norm(o)) for o in rec.grasp_offset],
            "phase_times": [[p, ts] for ts, p in rec.phases],
            "plans": rec.plans,
            "ref_t": rec.ref_t,
            "ref_ee": np.asarray(rec.ref_ee).tolist(),
            "detection_errors": rec.pose_errors,
            "grasp_poses": rec.pose_log,
            "base": base[:, [0, 1, 5]].round(4).tolist(),
            "target_world": np.round(rec.target_world, 4).tolist(),
        },
    )


def _run_args(scenario: str, seed: int, args: argparse.Namespace) -> list[str]:
    """``grasp_scenario run`` arguments of one episode of a batch (domain and output aside)."""
    cmd = ["--scenario", scenario, "--seed", str(seed), "--mode", args.mode,
           "--timeout", str(episode_timeout(scenario, args.timeout)),
           "--distractors", str(args.distractors)]  # fmt: skip
    if args.gdc_restart is not None:
        cmd += ["--gdc-restart", str(args.gdc_restart)]
    if getattr(args, "kill", None):
        cmd += ["--kill", args.kill]
    if getattr(args, "squeeze", False):
        cmd += ["--squeeze"]
    if args.drop_frames:
        cmd += ["--drop-frames", str(args.drop_frames)]
    if args.hide_target:
        cmd += ["--hide-target", *(str(v) for v in args.hide_target)]
    for p in args.param:
        cmd += ["--param", p]
    return cmd


def _check_nodes(nodes) -> None:
    unknown = sorted(set(nodes) - set(ALL_NODES))
    if unknown or not nodes:
        raise ValueError(f"nodes {unknown or '(none)'}: choose from {ALL_NODES}")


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
    _check_nodes(nodes)
    env = graph_env(domain, discovery)
    # scenario and seed are sim_bridge's; the share's nodes get only the mode's parameters
    params = episode_params("static", 0, mode, None, extra_params, Faults())
    sim_time = True  # the simulator's /clock, in both modes
    graph = launch_graph(
        mode if "sim_bridge" in nodes else None, params, log_dir=log_dir, env=env, nodes=nodes,
        sim_time=sim_time, namespace=namespace,
    )  # fmt: skip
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


def _worker_command(
    scenario: str, seed: int, args: argparse.Namespace, domain: int, out: Path
) -> list[str]:
    return episode_command(_run_args(scenario, seed, args), domain, out)


def keep_failed(results: list[EpisodeResult], out_dir: Path) -> list[Path]:
    """Each failed episode's record under ``out_dir/<scenario>_<seed>/``: ``episode.json`` (its
    trace, phases and every node's last diagnostics) and ``trajectory.png``. A real-time
    failure cannot be replayed (the same seed runs differently), so a bench keeps its evidence."""
    written: list[Path] = []
    for r in results:
        if not r.success:
            written += write_episode(r, Path(out_dir) / f"{r.scenario}_{r.seed}")
    return written


def _result_from_dict(data: dict) -> EpisodeResult:
    data = dict(data, final_grasp_offset_m=tuple(data["final_grasp_offset_m"]))
    return EpisodeResult(**data)


def _failed_result(scenario: str, seed: int, why: str) -> EpisodeResult:
    nan = math.nan
    return EpisodeResult(
        scenario, seed, False, EpisodeOutcome.FAILED.text(why), nan, nan, nan, 0, 0, 0, nan,
        (nan, nan, nan), nan, nan, nan, nan,
    )  # fmt: skip


def run_parallel(
    episodes: list[tuple[str, int]], args: argparse.Namespace, workers: int
) -> list[EpisodeResult]:
    """Episodes in ``workers`` local processes, each graph on a ROS domain of its own (Fast DDS
    gives every domain its own port range); results in the order of ``episodes``. A worker that
    dies or writes no result is reported as that episode's failure, never dropped."""
    import subprocess
    import tempfile

    base = args.domain if args.domain is not None else 100
    results: dict[int, EpisodeResult] = {}
    with tempfile.TemporaryDirectory(prefix="grasp_scenario_") as tmp:
        pending = list(enumerate(episodes))
        running: dict[int, tuple[subprocess.Popen, int, Path]] = {}  # slot -> (proc, index, out)
        while pending or running:
            for slot in range(workers):
                if slot not in running and pending:
                    index, (scenario, seed) = pending.pop(0)
                    out = Path(tmp) / f"{index}.json"
                    cmd = _worker_command(scenario, seed, args, (base + slot) % 233, out)
                    running[slot] = (subprocess.Popen(cmd, stdout=subprocess.DEVNULL), index, out)
            time.sleep(0.2)
            for slot, (proc, index, out) in list(running.items()):
                if proc.poll() is None:
                    continue
                del running[slot]
                scenario, seed = episodes[index]
                try:
                    results[index] = _result_from_dict(json.loads(out.read_text()))
                except (OSError, ValueError, TypeError) as exc:
                    why = f"worker exited with code {proc.returncode} without a result ({exc})"
                    results[index] = _failed_result(scenario, seed, why)
                _print(results[index])
    return [results[i] for i in range(len(episodes))]


def run_ray(episodes: list[tuple[str, int]], args: argparse.Namespace) -> list[EpisodeResult]:
    """Episodes as Ray tasks (``--ray ADDRESS``), results in the order of ``episodes``; an
    episode whose task fails or whose worker is lost is reported as its failure."""

    def result(k: int, data: dict | None, why: str | None) -> EpisodeResult:
        scenario, seed = episodes[k]
        try:
            return (
                _result_from_dict(data)
                if data is not None
                else _failed_result(scenario, seed, why or "no result")
            )
        except (TypeError, KeyError) as exc:
            return _failed_result(scenario, seed, f"unreadable result ({exc})")

    outcomes = run_on_ray(
        [_run_args(scenario, seed, args) for scenario, seed in episodes],
        args.ray,
        cpus_per_episode=args.ray_cpus,
        base_domain=args.domain if args.domain is not None else 100,
        on_result=lambda k, data, why: _print(result(k, data, why)),
    )
    return [result(k, data, why) for k, (data, why) in enumerate(outcomes)]


def _walking_visibility(results: list[EpisodeResult]) -> dict:
    """Mean eq. 26 while walking with the gaze and with the arm at home (the baseline), over
    the episodes that walked, with bootstrap intervals."""
    pairs = [(r.visibility_walking, r.visibility_walking_home_arm) for r in results
             if math.isfinite(r.visibility_walking) and math.isfinite(r.visibility_walking_home_arm)]  # fmt: skip
    if not pairs:
        return {}
    gaze, home = (list(v) for v in zip(*pairs, strict=True))
    return {
        "walked": len(pairs),
        "visibility_walking_mean": float(np.mean(gaze)),
        "visibility_walking_mean_ci95": _rounded(bootstrap_interval(gaze)),
        "visibility_walking_home_arm_mean": float(np.mean(home)),
        "visibility_walking_home_arm_mean_ci95": _rounded(bootstrap_interval(home)),
    }


def _leans(r: EpisodeResult) -> int:
    """jtp's count of approaches that leaned the torso, from its last diagnostics."""
    for values in r.diagnostics.values():
        if "leans" in values:
            try:
                return int(values["leans"])
            except ValueError:
                return 0
    return 0


def summarise(results: list[EpisodeResult]) -> dict:
    ok = [r for r in results if r.success]
    vis = [r.visibility for r in results if math.isfinite(r.visibility)]
    vis_tr = [r.visibility_tracking for r in results if math.isfinite(r.visibility_tracking)]
    ttg = [r.time_to_grasp_s for r in ok if math.isfinite(r.time_to_grasp_s)]
    rtfs = [r.real_time_factor for r in results if math.isfinite(r.real_time_factor)]
    offsets = [
        r.final_grasp_offset_m for r in results if all(map(math.isfinite, r.final_grasp_offset_m))
    ]
    return {
        "scenario": results[0].scenario if results else None,
        "episodes": len(results),
        "success_rate": len(ok) / max(len(results), 1),
        "success_rate_ci95": _rounded(wilson_interval(len(ok), len(results))),
        "visibility_mean": float(np.mean(vis)) if vis else math.nan,
        "visibility_mean_ci95": _rounded(bootstrap_interval(vis)),
        "visibility_tracking_mean": float(np.mean(vis_tr)) if vis_tr else math.nan,
        "time_to_grasp_median_s": float(np.median(ttg)) if ttg else math.nan,
        "time_to_grasp_median_ci95_s": _rounded(bootstrap_interval(ttg, np.median)),
        "retried": sum(r.attempts > 1 for r in results),  # episodes with a second grasp
        # median |TCP - grasp point| at the closing: along the bag, across it (the jaw), height
        "final_grasp_offset_median_m": np.median(offsets, axis=0).round(4).tolist()
        if offsets
        else None,
        **_walking_visibility(results),
        "leaned": sum(_leans(r) > 0 for r in results),  # episodes whose grasp leaned the torso
        "falls": sum(r.fell for r in results),
        "real_time_factor_median": _finite(float(np.median(rtfs))) if rtfs else None,
        "real_time_factor_min": _finite(float(np.min(rtfs))) if rtfs else None,
        "base_path_median_m": _finite(float(np.median([r.base_path_m for r in results])))
        if results
        else None,
        "odometry_error_median_m": _finite(
            float(np.nanmedian([r.odometry_error_m for r in results]))
        )
        if any(math.isfinite(r.odometry_error_m) for r in results)
        else None,
        "squeezed": any(r.squeeze for r in results),
        "squeeze_speed_index_median": _finite(float(np.median(indices)))
        if (
            indices := [
                r.squeeze["calibration"]["speed_index"]
                for r in results
                if r.squeeze and r.squeeze.get("calibration")
            ]
        )  # fmt: skip
        else None,
        "outcomes": [r.outcome for r in results],
        # one row per episode, to tell a drop from a miss (grasp error) or a slow detector
        "per_episode": [
            {
                "seed": r.seed,
                "outcome": r.outcome,
                "time_to_grasp_s": _finite(r.time_to_grasp_s),
                "visibility": _finite(r.visibility),
                "attempts": r.attempts,
                "final_grasp_error_m": _finite(r.final_grasp_error_m),
                "final_grasp_offset_m": [_finite(v) for v in r.final_grasp_offset_m],
                "detection_error_median_m": _finite(r.detection_error_median_m),
                "lift_m": _finite(r.lift_m),
                "visibility_walking": _finite(r.visibility_walking),
                "visibility_walking_home_arm": _finite(r.visibility_walking_home_arm),
                "base_path_m": _finite(r.base_path_m),
                "fell": r.fell,
                "odometry_error_m": _finite(r.odometry_error_m),
                "leans": _leans(r),
                "real_time_factor": _finite(r.real_time_factor),
            }
            for r in results
        ],
    }


def compare_batches(method: dict, baseline: dict) -> dict:
    """Paired differences over the seeds both batches ran: success (method - baseline, a
    bootstrap CI over the seeds) and time to grasp (over the seeds both lifted)."""
    a = {e["seed"]: e for e in method["per_episode"]}
    b = {e["seed"]: e for e in baseline["per_episode"]}
    seeds = sorted(set(a) & set(b))
    lifted = [s for s in seeds if a[s]["outcome"] == "lifted" and b[s]["outcome"] == "lifted"]
    ok = [float(a[s]["outcome"] == "lifted") - float(b[s]["outcome"] == "lifted") for s in seeds]
    dt = [a[s]["time_to_grasp_s"] - b[s]["time_to_grasp_s"] for s in lifted
          if a[s]["time_to_grasp_s"] is not None and b[s]["time_to_grasp_s"] is not None]  # fmt: skip
    return {
        "seeds": len(seeds),
        "success_diff": float(np.mean(ok)) if ok else math.nan,
        "success_diff_ci95": _rounded(bootstrap_interval(ok)),
        "both_lifted": len(dt),
        "time_to_grasp_diff_median_s": float(np.median(dt)) if dt else math.nan,
        "time_to_grasp_diff_median_ci95_s": _rounded(bootstrap_interval(dt, np.median)),
    }


def _rounded(interval: tuple[float, float]) -> list[float | None]:
    return [None if not math.isfinite(v) else round(v, 4) for v in interval]


def _finite(x: float) -> float | None:
    """JSON has no NaN: a missing figure is null."""
    return round(float(x), 4) if math.isfinite(x) else None


def _print(r: EpisodeResult) -> None:
    print(
        f"{r.scenario} seed {r.seed}: {'SUCCESS' if r.success else 'FAILURE'} ({r.outcome}); "
        f"time to grasp {r.time_to_grasp_s:.2f} s, visibility {r.visibility:.3f} "
        f"({r.visibility_tracking:.3f} before d_min), "
        f"replans {r.replans}, attempts {r.attempts}, grasp poses {r.grasp_poses} (median error "
        f"{100 * r.detection_error_median_m:.1f} cm), grasp error "
        f"{100 * r.final_grasp_error_m:.1f} cm ({100 * r.final_grasp_offset_m[1]:.1f} across the "
        f"bag), lift {100 * r.lift_m:.1f} cm, "
        f"sim {r.sim_time_s:.1f} s in {r.wall_time_s:.0f} s wall "
        f"(real-time factor {r.real_time_factor:.2f}: sim time over wall time from the first "
        "state, as the bridge's real_time_factor_total)"
        + (
            f"; walked {r.base_path_m:.2f} m, odometry off by {100 * r.odometry_error_m:.1f} cm, "
            f"visibility while walking {r.visibility_walking:.3f} (arm held at home: "
            f"{r.visibility_walking_home_arm:.3f})"
            if r.base_path_m > 0.05
            else ""
        )
        + ("; FELL" if r.fell else "")
        + (f"; faults: {', '.join(r.faults)}" if r.faults else "")
        + (f"; {machine_line(r.machine, short=True)}" if r.machine else "")
        + (
            f"; squeezed: the graph on core {r.squeeze['core']} beside "
            f"{r.squeeze['busy_processes']} busy process, speed index there "
            f"{r.squeeze['calibration']['speed_index']:.2f}"
            if r.squeeze and r.squeeze.get("calibration")
            else ""
        )
    )


def _stop_on_sigterm() -> None:
    """SIGTERM (a timeout, a CI runner) stops like Ctrl-C: the episode's graph is shut down in
    run_episode's ``finally`` instead of outliving this process."""

    def handler(signum, _frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, handler)


def main(argv=None) -> int:
    _stop_on_sigterm()
    parser = argparse.ArgumentParser(prog="grasp_scenario", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="one episode")
    batch = sub.add_parser("batch", help="N episodes, statistics as JSON")
    bench = sub.add_parser("bench", help="batch of each of static, dts, dbs, dtbs (make bench)")
    episodes = tuple(s for s in SCENARIOS if s != "idle")
    for p in (run, batch):
        p.add_argument("--scenario", choices=episodes, default="dts")
    bench.add_argument("--scenarios", default="static,dts,dbs,dtbs",
                       help="comma-separated (the paper's four; far,far-dtbs: walking)")  # fmt: skip
    for p in (batch, bench):
        p.add_argument("--keep-failed", type=Path, metavar="DIR",
                       help="write each failed episode's record (episode.json: trace, phases, "
                       "diagnostics; trajectory.png) to DIR/<scenario>_<seed>/")  # fmt: skip
    for p in (run, batch, bench):
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
        p.add_argument("--timeout", type=float, default=None,
                       help=f"sim seconds per episode (default {DEFAULT_TIMEOUT_S:g}; far "
                            f"scenarios {FAR_TIMEOUT_S:g})")  # fmt: skip
        p.add_argument("--json", type=Path)
        p.add_argument("--workers", type=int, default=1, metavar="N",
                       help="batch/bench: episodes in N local processes, each graph on a ROS "
                       "domain of its own (--domain + slot, default 100 + slot)")  # fmt: skip
        p.add_argument("--ray", metavar="ADDRESS",
                       help="batch/bench: episodes as tasks on a Ray cluster: auto (the one "
                       "`ray start` made here), local (a private one), HOST:PORT or "
                       "ray://HOST:10001")  # fmt: skip
        p.add_argument("--ray-cpus", type=float, default=1.0, metavar="C",
                       help="CPUs Ray reserves per episode (default 1; 2 for real time)")  # fmt: skip
        p.add_argument("--domain", type=int, metavar="ID",
                       help="ROS_DOMAIN_ID of the episode's graph (default: 91 + pid %% 9; give "
                       "distinct ones to runs side by side)")  # fmt: skip
        p.add_argument("--gdc-restart", type=float, metavar="T",
                       help="fault: stop gdc T sim s after jtp's first plan, start it again "
                       "2 s later")  # fmt: skip
        p.add_argument("--squeeze", action="store_true",
                       help="the graph on one core beside a busy process (about a machine 3x "
                       "slower per core; grasp_eval.squeeze)")  # fmt: skip
        p.add_argument("--kill", metavar="NODE:T",
                       help="fault: SIGKILL NODE T sim s after jtp's first plan (its launcher "
                       "respawns it)")  # fmt: skip
        p.add_argument("--drop-frames", type=float, default=0.0, metavar="RATE",
                       help="fault: share of camera frames never published")  # fmt: skip
        p.add_argument("--hide-target", type=float, nargs=2, metavar=("T0", "T1"),
                       help="fault: the target is invisible to the camera from T0 to T1")  # fmt: skip
        p.add_argument("--param", action="append", default=[], metavar="NODE:NAME:=VALUE",
                       help="override a node parameter for the episodes (repeatable), e.g. "
                       "gdc:d_min:=0.25")  # fmt: skip
        p.add_argument("--distractors", type=int, default=None, metavar="N",
                       help="objects of the detector's other classes behind the target, 0-4 "
                       f"(default {BENCH_DISTRACTORS} for bench, 0 otherwise)")  # fmt: skip
    run.add_argument("--log-dir", type=Path)
    share = sub.add_parser(
        "share", help="the other share of a graph split over hosts (run --nodes on the host "
        "with sim_bridge)")  # fmt: skip
    share.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    share.add_argument("--duration", type=float, metavar="S", help="stop after S wall seconds")
    share.add_argument("--log-dir", type=Path)
    for p in (run, share):
        p.add_argument("--namespace", metavar="NS",
                       help="the graph (and the recorder) in namespace NS, e.g. /robot1")  # fmt: skip
        p.add_argument("--discovery", choices=DISCOVERY_RANGES, default=None,
                       help="ROS_AUTOMATIC_DISCOVERY_RANGE (default localhost; subnet with "
                       "--nodes)")  # fmt: skip
    run.add_argument("--nodes", default=",".join(ALL_NODES), metavar="A,B",
                     help="the nodes this host starts (sim_bridge among them); the others run "
                     "elsewhere (grasp_scenario share)")  # fmt: skip
    share.add_argument("--nodes", required=True, metavar="A,B", help="e.g. gdc,jtp")
    share.add_argument("--domain", type=int, metavar="ID", required=True)
    share.add_argument("--param", action="append", default=[], metavar="NODE:NAME:=VALUE")
    run.add_argument(
        "--record", type=Path, metavar="DIR",
        help="write the wrist-camera video (MP4, PNG strip without an encoder), the Fig. 11 "
        "plot of EE reference vs actual and hip heights, and episode.json to DIR",
    )  # fmt: skip
    bench.add_argument("--baseline-param", action="append", default=[],
                       metavar="NODE:NAME:=VALUE",
                       help="run each scenario's seeds again with these overrides too (the "
                       "baseline, repeatable), e.g. jtp:whole_body:=false")  # fmt: skip
    batch.add_argument("--episodes", type=int, default=20)
    bench.add_argument("--episodes", type=int, default=20, help="per scenario")
    args = parser.parse_args(argv)
    machine_info()  # the calibration, measured before the work it is the context of
    try:
        nodes = tuple(parse_node_list(args.nodes)) if args.command in ("run", "share") else ()
    except LaunchError as exc:
        parser.error(f"--nodes: {exc}")
    if args.command == "share":
        try:
            return run_share(
                nodes, args.mode, args.domain, args.discovery or "subnet", tuple(args.param),
                namespace=args.namespace, duration_s=args.duration, log_dir=args.log_dir,
            )  # fmt: skip
        except ValueError as exc:
            parser.error(str(exc))
    kill = None
    if getattr(args, "kill", None):
        node, _, when = args.kill.partition(":")
        try:
            kill = (node, float(when))
        except ValueError:
            parser.error(f"--kill {args.kill}: NODE:T, e.g. jtp:1.0")
        if node not in NODES_BY_NAME or node == names.SIM_BRIDGE_NODE:
            parser.error(
                f"--kill {args.kill}: one of the respawning nodes "
                f"({', '.join(n for n in NODES_BY_NAME if n != names.SIM_BRIDGE_NODE)})"
            )
    faults = Faults(
        kill=kill,
        gdc_stop_at=args.gdc_restart,
        camera_drop_rate=args.drop_frames,
        hide_target=tuple(args.hide_target) if args.hide_target else None,
    )
    if args.command != "share":
        if args.distractors is None:
            args.distractors = BENCH_DISTRACTORS if args.command == "bench" else 0
        if not 0 <= args.distractors <= MAX_DISTRACTORS:
            parser.error(f"--distractors {args.distractors}: 0..{MAX_DISTRACTORS}")
    params = tuple(args.param)
    if args.command != "share" and args.distractors:
        params += (f"sim_bridge:distractors:={args.distractors}",)
    if args.domain is not None and not 0 <= args.domain <= 232:
        parser.error(f"--domain {args.domain}: a ROS domain id is 0..232")
    for item in params + tuple(getattr(args, "baseline_param", ())):
        try:
            node = ParamOverride.parse(item).node
        except LaunchError as exc:
            parser.error(str(exc))
        if node not in ALL_NODES:
            parser.error(f"--param {item!r}: NODE:NAME:=VALUE with NODE one of {ALL_NODES}")
    if args.command == "run":
        split = set(nodes) != set(ALL_NODES)
        try:
            r = run_episode(
                args.scenario, args.seed, episode_timeout(args.scenario, args.timeout),
                mode=args.mode, log_dir=args.log_dir,
                record_dir=args.record, faults=faults, extra_params=params, domain=args.domain,
                namespace=args.namespace, nodes=nodes,
                discovery=args.discovery or ("subnet" if split else "localhost"),
                squeeze=args.squeeze,
            )  # fmt: skip
        except ValueError as exc:
            parser.error(str(exc))
        _print(r)
        if args.record:
            written = write_episode(r, args.record)
            videos = sorted(str(p) for p in args.record.glob("*.mp4")) + sorted(
                str(p) for p in args.record.glob("*_strip.png")
            )
            print("recorded: " + ", ".join([*videos, *(str(p) for p in written)]))
        if args.json:
            write_results(asdict(r), args.json, show=None)
        return 0 if r.success else 1

    if args.workers < 1:
        parser.error("--workers must be >= 1")
    if args.squeeze and (args.workers > 1 or args.ray):
        parser.error("--squeeze runs one graph on one core: one episode at a time (no --workers, "
                     "no --ray)")  # fmt: skip
    if args.mode == "realtime" and args.workers > 1 and realtime_workers_crowd(args.workers):
        parser.error(
            f"--mode realtime --workers {args.workers}: a real-time graph needs about "
            f"{REALTIME_CORES_PER_EPISODE} cores and this machine has {os.cpu_count()}; episodes "
            "side by side would measure each other (run them one at a time, or on Ray with "
            "--ray-cpus 2)"
        )

    if args.ray and args.workers > 1:
        parser.error("--ray and --workers: Ray schedules the episodes (give --ray-cpus)")
    if args.ray_cpus <= 0:
        parser.error("--ray-cpus must be > 0")

    def run_one_batch(scenario: str, extra: tuple[str, ...] = (), label: str = "") -> dict:
        batch_args = argparse.Namespace(**{**vars(args), "param": [*args.param, *extra]})
        seeds = [(scenario, args.seed + i) for i in range(args.episodes)]
        if args.ray:
            results = run_ray(seeds, batch_args)
        elif args.workers > 1:
            results = run_parallel(seeds, batch_args, args.workers)
        else:
            results = []
            for name, seed in seeds:
                r = run_episode(
                    name, seed, episode_timeout(name, args.timeout), mode=args.mode,
                    faults=faults,
                    extra_params=params + tuple(extra), domain=args.domain,
                    squeeze=args.squeeze,
                )  # fmt: skip
                _print(r)
                results.append(r)
        if args.keep_failed is not None:
            for path in keep_failed(
                results, args.keep_failed / label if label else args.keep_failed
            ):
                print(f"kept: {path}")
        return summarise(results)

    def run_batch(scenario: str) -> dict:
        """The batch, and with ``--baseline-param`` the same seeds under the baseline's
        parameters beside it (``baseline``: its summary; the differences with their CIs)."""
        out = run_one_batch(scenario)
        if args.command == "bench" and args.baseline_param:
            base = run_one_batch(scenario, tuple(args.baseline_param), label="baseline")
            out["baseline"] = {"params": list(args.baseline_param), **base}
            out["versus_baseline"] = compare_batches(out, base)
        return out

    if args.command == "batch":
        out = run_batch(args.scenario)
        out["params"] = list(params)
    else:
        bench_scenarios = [n for n in args.scenarios.split(",") if n]
        if not bench_scenarios or set(bench_scenarios) - set(episodes):
            parser.error(f"--scenarios {args.scenarios!r}: a comma-separated list of {episodes}")
        wall0 = time.monotonic()
        out = {
            "command": f"grasp_scenario bench --episodes {args.episodes} --seed {args.seed} "
            f"--mode {args.mode} --scenarios {','.join(bench_scenarios)}"
            + (f" --workers {args.workers}" if args.workers > 1 else "")
            + (f" --ray {args.ray}" if args.ray else "")
            + (" --squeeze" if args.squeeze else "")
            + f" --distractors {args.distractors}"
            + (f" --timeout {args.timeout:g}" if args.timeout is not None else "")
            + "".join(f" --param {p}" for p in args.param)
            + "".join(f" --baseline-param {p}" for p in args.baseline_param),
            "distractors": args.distractors,
            "episodes_per_scenario": args.episodes,
            "seeds": [args.seed, args.seed + args.episodes - 1],
            "scenarios": {name: run_batch(name) for name in bench_scenarios},
        }
        out["wall_time_s"] = time.monotonic() - wall0
    write_results(out, args.json)
    print(machine_line())
    return 0


if __name__ == "__main__":
    sys.exit(main())
