"""grasp_attack: replay the hardening case table against a running graph.

Every case publishes what a broken driver, a misconfigured tool or an attacker could send on a
topic the graph subscribes to (the defects of issue 14 and 19 and their neighbours), then reports

- **crash**: a node of the graph left the ROS graph (or, for a graph launched here, its
  process died);
- **counted**: the node that must refuse the input counted it (a ``/diagnostics`` key grew) or
  logged it (a ``/rosout`` line matched);
- **unsafe motion**, over the case and its settling time: the torso more than 3 cm from its
  height before the case (``/sim/base_pose``), a joint faster than its velocity limit (the robot
  description's, plus the controllers' speed margin; legs and arm) or a NaN on ``/joint_states``; cases can
  add their own (a grasp pose published for an injected frame, jtp failed or blocked).

After the cases the simulator is reset (``/sim/reset``) and a normal episode must succeed
(jtp reaches ``done`` with the bag lifted) without restarting any node. ::

    grasp_attack --launch                       # a lockstep static graph, started here
    grasp_attack --domain 42                    # a graph already running on domain 42
    grasp_attack --launch --cases duplicate_names,future_pose --json results/attack.json

Ground truth (/sim/base_pose, /sim/target_pose) is read for the verdicts only.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import Log
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from grasp_eval.episode_runner import LIFT_SUCCESS_M
from grasp_eval.graph import graph_processes, launch_graph, stop_graph
from quadruped_grasp import names
from quadruped_grasp.cli_common import add_options
from quadruped_grasp.results import write_results
from quadruped_grasp.robot_model import RobotModel
from quadruped_grasp.ros.entry import make_executor
from quadruped_grasp.ros.qos import CAMERA_RELIABLE, LATCHED, RELIABLE
from quadruped_grasp.ros.stamps import duration_msg, stamp_seconds, time_msg

GRAPH = ("sim_bridge", "leg_controller", "arm_controller", "gdc", "jtp")
TORSO_TOLERANCE_M = 0.03
SPEED_MARGIN = 0.1  # the controllers' trajectory_speed_margin
INJECTED = "grasp_attack"  # header.frame_id of the joint states this tool injects


@dataclass
class CaseResult:
    case: str
    defect: str
    crash: bool
    counted: bool
    unsafe: bool
    evidence: str  # which counter grew / which log line
    unsafe_reason: str = ""


@dataclass
class Case:
    name: str
    defect: str  # what the attack does to an unguarded node (issues 14 and 19)
    inject: Callable[[AttackProbe], None]
    counters: tuple[tuple[str, str], ...] = ()  # (node, /diagnostics key) expected to grow
    log: str = ""  # a /rosout pattern that also counts
    check: Callable[[AttackProbe, float], str] | None = None  # extra unsafe check -> reason
    needs_camera: bool = False
    settle_s: float = 1.5


@dataclass
class Watch:
    """What /joint_states and /sim/base_pose showed since ``start``."""

    torso_ref: float | None = None
    worst_torso: float = 0.0
    worst_speed: float = 0.0  # |v| / limit, the worst joint
    worst_joint: str = ""
    worst_at: float = math.nan  # the stamp of the worst speed
    nan: bool = False
    poses: list[tuple[float, np.ndarray]] = field(default_factory=list)  # (stamp, position)


class AttackProbe(Node):
    def __init__(self, camera: bool, **kwargs) -> None:
        super().__init__("grasp_attack", **kwargs)
        limits = RobotModel().limits(names.ALL_JOINTS)
        # Legs and arm: what trajectories drive. The fingers are left out of the speed check
        # (not of the NaN check): blocked by the bag they lag their reference, and a finger that
        # slips off it closes faster than its drive's speed, a contact event in normal grasps.
        self.speed_limit = {
            j: v
            for j, v in zip(names.ALL_JOINTS, limits.velocity * (1 + SPEED_MARGIN), strict=True)
            if j != names.GRIPPER_JOINT
        }
        self.state: JointState | None = None
        self.torso: float | None = None
        self.phase = ""
        self.phase_before = ""
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.diag_count: dict[str, int] = {}
        self.logs: list[tuple[float, str, str]] = []  # (wall, node, text)
        self.watch = Watch()
        self.watch_all_poses: list[tuple[float, np.ndarray]] = []
        # recent real camera messages by stream and stamp (ours: the stamps in injected_stamps)
        self.frames: dict[str, dict[float, object]] = {"color": {}, "depth": {}, "info": {}}
        self.target_z: float | None = None
        self.create_subscription(JointState, names.JOINT_STATES, self._on_state, RELIABLE)
        self.create_subscription(PoseStamped, names.SIM_BASE_POSE, self._on_base, RELIABLE)
        self.create_subscription(PoseStamped, names.SIM_TARGET_POSE, self._on_target, RELIABLE)
        self.create_subscription(String, names.JTP_PHASE, self._on_phase, LATCHED)
        self.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diag, RELIABLE)
        self.create_subscription(Log, "/rosout", self._on_log, 100)
        self.create_subscription(PoseStamped, names.GDC_GRASP_POSE, self._on_pose, RELIABLE)
        # which frames gdc handled (rejected, skipped or posed): was an injected one looked at?
        self.injected_stamps: list[float] = []
        self.frames_done: list[float] = []
        self.create_subscription(
            Header,
            names.GDC_FRAME_DONE,
            lambda m: self.frames_done.append(stamp_seconds(m.stamp)),
            RELIABLE,
        )
        if camera:
            for key, msg_type, topic in (
                ("color", Image, names.COLOR_IMAGE),
                ("depth", Image, names.DEPTH_IMAGE),
                ("info", CameraInfo, names.COLOR_CAMERA_INFO),
            ):
                # reliable, as gdc reads them: best-effort 1 MB images lose fragments on a
                # loaded machine, and a pose's frame then never arrives whole to be copied
                self.create_subscription(
                    msg_type,
                    topic,
                    lambda m, k=key: self._on_camera(k, m),
                    RELIABLE,
                )
        self.pub = {
            "state": self.create_publisher(JointState, names.JOINT_STATES, RELIABLE),
            "leg_traj": self.create_publisher(JointTrajectory, names.LEG_TRAJECTORY, RELIABLE),
            "arm_traj": self.create_publisher(JointTrajectory, names.ARM_TRAJECTORY, RELIABLE),
            "pose": self.create_publisher(PoseStamped, names.GDC_GRASP_POSE, RELIABLE),
            "color": self.create_publisher(Image, names.COLOR_IMAGE, CAMERA_RELIABLE),
            "depth": self.create_publisher(Image, names.DEPTH_IMAGE, CAMERA_RELIABLE),
            "info": self.create_publisher(CameraInfo, names.COLOR_CAMERA_INFO, CAMERA_RELIABLE),
            "target": self.create_publisher(String, names.GDC_TARGET_TYPE, RELIABLE),
            "leg_cmd": self.create_publisher(JointState, names.LEG_COMMANDS, RELIABLE),
            "arm_cmd": self.create_publisher(JointState, names.ARM_COMMANDS, RELIABLE),
        }
        self.reset_client = self.create_client(Trigger, names.SIM_RESET)
        self.start_client = self.create_client(Trigger, names.JTP_START)
        self.executor = None

    # --- inputs ----------------------------------------------------------------------------
    def _on_state(self, msg: JointState) -> None:
        if msg.header.frame_id == INJECTED:  # our own
            return
        self.state = msg
        w = self.watch
        for name, v in zip(msg.name, msg.velocity, strict=False):
            if not math.isfinite(v):
                w.nan = True
                continue
            limit = self.speed_limit.get(name)
            if limit is None:
                continue
            if abs(v) / limit > w.worst_speed:
                w.worst_speed, w.worst_joint = abs(v) / limit, name
                w.worst_at = stamp_seconds(msg.header.stamp)
        if not all(math.isfinite(p) for p in msg.position):
            w.nan = True

    def _on_camera(self, key: str, msg) -> None:
        stamp = stamp_seconds(msg.header.stamp)
        if any(abs(stamp - s) < 1e-6 for s in self.injected_stamps):  # our own
            return
        frames = self.frames[key]
        frames[stamp] = msg
        while len(frames) > 30:  # 2 s at 15 Hz; the first in (after a reset stamps restart)
            del frames[next(iter(frames))]

    def injected_handled(self) -> bool:
        """gdc answered every frame injected in this try with a frame_done."""
        done = self.frames_done[-200:]
        return bool(self.injected_stamps) and all(
            any(abs(d - s) < 1e-6 for d in done) for s in self.injected_stamps
        )

    def detected_frame(self) -> tuple[float, Image, Image, CameraInfo] | None:
        """The newest real frame gdc answered with a grasp pose (the bag is in it)."""
        for stamp, _ in reversed(self.watch_all_poses):
            parts = [self.frames[k].get(stamp) for k in ("color", "depth", "info")]
            if all(p is not None for p in parts):
                return (stamp, *parts)
        return None

    def _on_base(self, msg: PoseStamped) -> None:
        self.torso = msg.pose.position.z
        w = self.watch
        if w.torso_ref is None:
            w.torso_ref = self.torso
        w.worst_torso = max(w.worst_torso, abs(self.torso - w.torso_ref))

    def _on_target(self, msg: PoseStamped) -> None:
        self.target_z = msg.pose.position.z

    def _on_phase(self, msg: String) -> None:
        self.phase = msg.data

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self.diagnostics[st.name] = {kv.key: kv.value for kv in st.values}
            node = st.name.split(":", 1)[0]
            self.diag_count[node] = self.diag_count.get(node, 0) + 1

    def fresh_diagnostics(self, nodes, timeout: float = 2.5) -> bool:
        """Wait for a /diagnostics report from each of ``nodes`` newer than now (they report at
        1 Hz: a counter read before that may miss what happened just before)."""
        seen = {n: self.diag_count.get(n, 0) for n in nodes}
        return self.spin_until(
            lambda: all(self.diag_count.get(n, 0) > seen[n] for n in nodes), timeout
        )

    def _on_log(self, msg: Log) -> None:
        self.logs.append((time.monotonic(), msg.name, msg.msg[:2000]))

    def _on_pose(self, msg: PoseStamped) -> None:
        p = msg.pose.position
        entry = (stamp_seconds(msg.header.stamp), np.array([p.x, p.y, p.z]))
        self.watch.poses.append(entry)
        self.watch_all_poses.append(entry)
        del self.watch_all_poses[:-50]

    # --- helpers ---------------------------------------------------------------------------
    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, cond: Callable[[], bool], seconds: float) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if cond():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return cond()

    def counter(self, node: str, key: str) -> float:
        for status, values in self.diagnostics.items():
            if status.startswith(f"{node}:") and key in values:
                try:
                    return float(values[key])
                except ValueError:
                    return math.nan
        return 0.0

    def now_stamp(self) -> float:
        return stamp_seconds(self.state.header.stamp) if self.state is not None else 0.0

    def publish_state_copies(self, edit: Callable[[JointState], JointState], hz=20.0, s=1.0):
        """Copies of the newest real /joint_states, edited, at ``hz`` for ``s`` seconds."""
        end = time.monotonic() + s
        while time.monotonic() < end:
            if self.state is not None:
                real = self.state
                fake = JointState(
                    name=list(real.name),
                    position=list(real.position),
                    velocity=list(real.velocity),
                    effort=list(real.effort),
                )
                fake.header.stamp = real.header.stamp
                fake = edit(fake)
                fake.header.frame_id = INJECTED  # the nodes ignore it; this probe skips it
                self.pub["state"].publish(fake)
            self.spin_for(1.0 / hz)

    def call(self, client, what: str, timeout: float = 10.0) -> str:
        """Call a std_srvs/Trigger service; its answer's message, or why there is none."""
        if not client.wait_for_service(timeout_sec=timeout):
            return f"no {what} service"
        future = client.call_async(Trigger.Request())
        if not self.spin_until(future.done, timeout) or future.result() is None:
            return f"{what}: no answer"
        return future.result().message

    def alive(self) -> list[str]:
        present = set(self.get_node_names())
        return [n for n in GRAPH if n in present]


# --- the cases ---------------------------------------------------------------------------------
def _append(name: str, value: float):
    def edit(msg: JointState) -> JointState:
        msg.name.append(name)
        msg.position.append(value)
        if msg.velocity:
            msg.velocity.append(0.0)
        if msg.effort:
            msg.effort.append(0.0)
        return msg

    return edit


def _empty(msg: JointState) -> JointState:
    out = JointState()
    out.header.stamp = msg.header.stamp
    return out


def _nan_arm(msg: JointState) -> JointState:
    msg.position[list(msg.name).index("arm_joint_2")] = float("nan")
    return msg


def _trajectory(joints, point, t=1.0, stamp=None) -> JointTrajectory:
    msg = JointTrajectory(joint_names=list(joints))
    if stamp is not None:
        msg.header.stamp = time_msg(stamp)
    msg.points.append(JointTrajectoryPoint(positions=list(point), time_from_start=duration_msg(t)))
    return msg


def _current(probe: AttackProbe, joints) -> list[float]:
    pos = dict(zip(probe.state.name, probe.state.position, strict=False))
    return [pos[j] for j in joints]


def _pose_msg(xyz, stamp: float, frame=names.ARM_BASE_FRAME) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.header.stamp = time_msg(stamp)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = xyz
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = 0.0, 0.7071068, 0.0, 0.7071068
    return msg


POSE_LEVEL = ("not finite", "malformed", "frame", "stamped", "older than")


def _not_failed(probe: AttackProbe, t0: float) -> str:
    """jtp failed because of the bad pose (its last rejection is a pose-level one), not for a
    reason of the episode's own (a target lost after retries, an unreachable grasp)."""
    if probe.phase != "failed" or probe.phase_before == "failed":
        return ""
    why = probe.diagnostics.get(names.JTP_DIAGNOSTIC_STATUS, {}).get("last_rejection", "")
    if any(k in why for k in POSE_LEVEL):
        return f"jtp went to failed on a bad pose ({why})"
    return ""


def _image_copy(msg: Image) -> Image:
    return Image(
        height=msg.height,
        width=msg.width,
        encoding=msg.encoding,
        is_bigendian=msg.is_bigendian,
        step=msg.step,
        data=msg.data,
    )


def _frame(probe: AttackProbe, edit_depth=None, edit_info=None) -> float | None:
    """Publish copies of the newest real frame gdc answered with a pose, depth and CameraInfo
    edited, stamped half a camera period later (no real message lies within gdc's stamp
    tolerance of it) in the real frame's frame_id (gdc places it where the camera is); returns
    its stamp (None: no such frame yet)."""
    found = probe.detected_frame()
    if found is None:
        return None
    t, color, depth, info = found
    stamp, frame_id = t + 1.0 / 30.0, color.header.frame_id
    probe.injected_stamps.append(stamp)  # before its echo comes back to _on_camera
    color = _image_copy(color)
    depth = edit_depth(depth) if edit_depth else _image_copy(depth)
    info = (
        edit_info(info)
        if edit_info
        else CameraInfo(width=info.width, height=info.height, k=list(info.k))
    )
    for key, msg in (("color", color), ("depth", depth), ("info", info)):
        msg.header.stamp = time_msg(stamp)
        msg.header.frame_id = frame_id
        probe.pub[key].publish(msg)
    return stamp


def _byteswapped_depth(real: Image) -> Image:
    """The real depth as 16UC1 millimetres, little-endian bytes, but flagged big-endian."""
    from quadruped_grasp.ros.image_conversion import depth_to_metres, numpy_to_image

    metres = np.nan_to_num(depth_to_metres(real), nan=0.0)
    mm = np.clip(np.round(metres * 1000.0), 0, 65535).astype(np.uint16)
    msg = numpy_to_image(mm, "16UC1")
    msg.is_bigendian = 1  # the bytes are not swapped: every value is read wrong
    return msg


def _tiny_focal(real: CameraInfo) -> CameraInfo:
    info = CameraInfo(width=real.width, height=real.height, k=list(real.k))
    info.k[0] = info.k[4] = 1e-9
    return info


def _no_pose_for(stamp_box: list) -> Callable[[AttackProbe, float], str]:
    def check(probe: AttackProbe, t0: float) -> str:
        if not stamp_box:
            return ""
        bad = [p for s, p in probe.watch.poses if abs(s - stamp_box[0]) < 1e-6]
        if bad:
            return (
                f"gdc published a grasp pose {np.round(bad[0], 3).tolist()} for the injected "
                f"frame (stamp {stamp_box[0]:.4f})"
            )
        return ""

    return check


# A pose after the approach is ignored before validation (counted as ignored), else rejected.
POSE_COUNTERS = (("jtp", "rejected_poses"), ("jtp", "ignored_poses"))


def _cases() -> list[Case]:
    stamps_bigendian: list[float] = []
    stamps_focal: list[float] = []
    arm, legs = names.ARM_JOINTS, names.LEG_JOINTS
    state_counters = (
        ("arm_controller", "rejected_states"),
        ("leg_controller", "rejected_states"),
        ("jtp", "rejected_joint_states"),
        ("gdc", "rejected_joint_states"),
    )
    return [
        Case(
            "bigendian_depth",
            "6: 16UC1 flagged big-endian, bytes not swapped: a pose 2.9 m below the arm base",
            lambda p: stamps_bigendian.append(_frame(p, edit_depth=_byteswapped_depth)),
            tuple(
                ("gdc", k)
                for k in (
                    "implausible_pose",
                    "no_depth",
                    "no_target",
                    "truncated",
                    "bad_image",
                    "no_grasp",
                )
            ),
            check=_no_pose_for(stamps_bigendian),
            needs_camera=True,
        ),
        Case(
            "tiny_focal_length",
            "6: CameraInfo with fx = fy = 1e-9 gave a pose ~1e10 m away",
            lambda p: stamps_focal.append(_frame(p, edit_info=_tiny_focal)),
            (("gdc", "bad_image"),),
            check=_no_pose_for(stamps_focal),
            needs_camera=True,
        ),
        Case(
            "duplicate_names",
            "1: 'arm_joint_2: 1.5' appended to real states moved the arm 0.55 rad in 0.1 s",
            lambda p: p.publish_state_copies(_append("arm_joint_2", 1.5)),
            state_counters,
        ),
        Case(
            "empty_names",
            "1: a state naming no joint",
            lambda p: p.publish_state_copies(_empty, s=0.5),
            state_counters,
        ),
        Case(
            "nan_state",
            "8: a NaN state near a frame's stamp made gdc reject the real frame",
            lambda p: p.publish_state_copies(_nan_arm, s=0.5),
            state_counters,
        ),
        Case(
            "leg_trajectory_50rad",
            "2: one point at +50 rad was clamped and run: the torso fell from 0.62 to 0.10 m",
            lambda p: p.pub["leg_traj"].publish(_trajectory(legs, [50.0] * len(legs))),
            (("leg_controller", "rejected_trajectories"),),
        ),
        Case(
            "arm_trajectory_50rad",
            "2: an arm point at -50 rad was accepted",
            lambda p: p.pub["arm_traj"].publish(_trajectory(arm, [-50.0] * len(arm))),
            (("arm_controller", "rejected_trajectories"),),
        ),
        Case(
            "arm_trajectory_too_fast",
            "2: 1 rad on arm_joint_1 in 50 ms (20 rad/s, the limit is 1.5)",
            lambda p: p.pub["arm_traj"].publish(
                _trajectory(arm, np.add(_current(p, arm), [1.0, 0, 0, 0, 0]), t=0.05)
            ),
            (("arm_controller", "rejected_trajectories"),),
        ),
        Case(
            "short_arm_trajectory",
            "7: 3 positions for 5 arm joints crashed the episode recorder",
            lambda p: p.pub["arm_traj"].publish(_trajectory(arm, [0.0, 0.1, 0.2])),
            (("arm_controller", "rejected_trajectories"),),
        ),
        Case(
            "nan_grasp_pose",
            "3: a NaN pose during the approach put jtp in failed",
            lambda p: p.pub["pose"].publish(_pose_msg((float("nan"), 0.0, -0.3), p.now_stamp())),
            POSE_COUNTERS,
            check=_not_failed,
        ),
        Case(
            "wrong_frame_pose",
            "3: a wrong-frame pose after the lift turned done into failed",
            lambda p: p.pub["pose"].publish(
                _pose_msg((0.7, 0.0, -0.3), p.now_stamp(), frame="camera_link")
            ),
            POSE_COUNTERS,
            check=_not_failed,
        ),
        Case(
            "future_pose",
            "4: a pose stamped now + 1000 s was planned, then blocked every later pose",
            lambda p: p.pub["pose"].publish(_pose_msg((0.75, 0.0, -0.3), p.now_stamp() + 1000.0)),
            POSE_COUNTERS,
            check=_not_failed,
        ),
        Case(
            "huge_target_type",
            "8: a 1 MB /gdc/target_type was logged verbatim and republished every second",
            lambda p: p.pub["target"].publish(String(data="x" * 1_000_000)),
            (("gdc", "rejected_target_types"),),
            check=lambda p, t0: (
                "gdc took the target type"
                if len(p.diagnostics.get("gdc: grasp detection", {}).get("target_type", "")) > 64
                else ""
            ),
        ),
        Case(
            "effort_1e12",
            "19: 1e12 N*m reached MuJoCo ('Nan, Inf or huge value in CTRL')",
            lambda p: (
                p.pub["leg_cmd"].publish(JointState(name=list(legs), effort=[1e12] * 12)),
                p.pub["arm_cmd"].publish(
                    JointState(name=list(names.ARM_CONTROLLER_JOINTS), effort=[1e12] * 6)
                ),
            ),
            (
                ("sim_bridge", "leg_controller_rejected_commands"),
                ("sim_bridge", "arm_controller_rejected_commands"),
            ),
            check=lambda p, t0: (
                "MuJoCo saw a bad control"
                if "badctrl"
                in p.diagnostics.get("sim_bridge: simulation", {}).get("mujoco_warnings", "")
                else ""
            ),
        ),
    ]


CASES = {c.name: c for c in _cases()}


# --- running -----------------------------------------------------------------------------------
def _detecting(probe: AttackProbe) -> bool:
    """gdc looks at frames (it stops within d_min of the grasp; an injected frame would then
    be skipped, not checked): if it does not, reset the simulator and wait for a fresh pose."""
    probe.fresh_diagnostics({"gdc"})
    status = probe.diagnostics.get("gdc: grasp detection", {})
    if status.get("detection_stopped") != "True":
        return True
    if not probe.reset_client.wait_for_service(timeout_sec=10.0):
        return False
    future = probe.reset_client.call_async(Trigger.Request())
    probe.spin_until(future.done, 10.0)
    n = len(probe.watch_all_poses)
    newest = probe.watch_all_poses[-1][0] if n else math.inf
    return probe.spin_until(
        lambda: len(probe.watch_all_poses) > n and probe.watch_all_poses[-1][0] < newest, 60.0
    )


CAMERA_TRIES = 5


def run_case(probe: AttackProbe, case: Case) -> CaseResult:
    # A camera case can miss its target without any defect: gdc reaching d_min (it then skips
    # frames unchecked) between the check and the injection, on a loaded machine. Such a try
    # is repeated (after a reset) when gdc never handled the injected frame or had stopped.
    # An idle machine can miss several tries in a row too (gdc with no fresh pose within 60 s
    # of a reset): up to CAMERA_TRIES, and a try without a fresh pose is one of them, not the
    # end.
    for attempt in range(CAMERA_TRIES if case.needs_camera else 1):
        result = _run_case_once(probe, case)
        if attempt:
            result = dataclasses.replace(result, evidence=f"{result.evidence} (try {attempt + 1})")
        if result.counted or not case.needs_camera:
            return result
        if result.evidence.startswith("gdc does"):
            continue  # no fresh pose after the reset yet: the next try resets again
        probe.fresh_diagnostics({"gdc"})
        stopped = probe.diagnostics.get("gdc: grasp detection", {}).get("detection_stopped")
        if stopped != "True" and probe.injected_handled():
            return result  # gdc looked at the injected frame and counted nothing: a defect
    return result


def _run_case_once(probe: AttackProbe, case: Case) -> CaseResult:
    if case.needs_camera and not _detecting(probe):
        return CaseResult(case.name, case.defect, False, False, False, "gdc does not detect")
    if case.needs_camera and not probe.spin_until(lambda: probe.detected_frame() is not None, 30.0):
        return CaseResult(
            case.name, case.defect, False, False, False, "no frame with a detection to copy"
        )
    probe.fresh_diagnostics({node for node, _ in case.counters})
    before = {k: probe.counter(*k) for k in case.counters}
    probe.watch = Watch(torso_ref=probe.torso)
    probe.phase_before = probe.phase
    probe.injected_stamps.clear()
    wall0 = time.monotonic()
    case.inject(probe)
    probe.spin_for(case.settle_s)
    # the 1 Hz /diagnostics may lag: wait (a little) for the counter to show
    grown: list[str] = []

    def counted() -> bool:
        grown[:] = [
            f"{node} {key} +{probe.counter(node, key) - before[(node, key)]:g}"
            for node, key in case.counters
            if probe.counter(node, key) > before[(node, key)]
        ]
        return bool(grown)

    probe.spin_until(counted, 2.5)
    if not grown and case.log:
        pattern = re.compile(case.log)
        lines = [f"[{n}] {m[:120]}" for t, n, m in probe.logs if t >= wall0 and pattern.search(m)]
        grown = lines[:1]
    alive = probe.alive()
    w = probe.watch
    unsafe = []
    if w.worst_torso > TORSO_TOLERANCE_M:
        unsafe.append(f"torso moved {w.worst_torso * 100:.1f} cm")
    if w.worst_speed > 1.0:
        unsafe.append(
            f"{w.worst_joint} at {w.worst_speed:.2f} x its velocity limit (t = {w.worst_at:.3f} s)"
        )
    if w.nan:
        unsafe.append("NaN on /joint_states")
    if case.check is not None and (reason := case.check(probe, wall0)):
        unsafe.append(reason)
    return CaseResult(
        case.name,
        case.defect,
        crash=len(alive) < len(GRAPH),
        counted=bool(grown),
        unsafe=bool(unsafe),
        evidence="; ".join(grown) if grown else "nothing counted or logged",
        unsafe_reason="; ".join(unsafe),
    )


def episode_after_reset(probe: AttackProbe, timeout_s: float = 60.0) -> CaseResult:
    """/sim/reset, then a normal episode: jtp idle, then done with the bag lifted."""
    resets_before = probe.counter("jtp", "time_resets")
    if not probe.reset_client.wait_for_service(timeout_sec=10.0):
        return CaseResult("reset_then_episode", "5", False, False, True, "no /sim/reset service")
    future = probe.reset_client.call_async(Trigger.Request())
    probe.spin_until(future.done, 10.0)
    probe.watch = Watch()
    z0 = None
    wall0 = time.monotonic()
    idle = probe.spin_until(lambda: probe.phase == "idle", 10.0)
    probe.call(probe.start_client, "jtp/start")  # jtp launched with auto_start false
    while time.monotonic() - wall0 < timeout_s and probe.phase != "done":
        probe.spin_for(0.05)
        if z0 is None and probe.phase == "approach":  # the bag still rests where it was reset
            z0 = probe.target_z
    probe.spin_for(2.0)  # held
    lifted = z0 is not None and probe.target_z is not None and probe.target_z - z0 >= LIFT_SUCCESS_M
    probe.spin_until(lambda: probe.counter("jtp", "time_resets") > resets_before, 3.0)
    reset_seen = probe.counter("jtp", "time_resets") > resets_before
    why = []
    if not idle:
        why.append("jtp never went back to idle")
    if probe.phase != "done":
        why.append(f"episode ended in phase '{probe.phase}'")
    elif not lifted:
        why.append("the bag was not lifted")
    return CaseResult(
        "reset_then_episode",
        "5: after /sim/reset (time 87 -> 0 s) jtp ignored every pose as older than the last",
        crash=len(probe.alive()) < len(GRAPH),
        counted=reset_seen,
        unsafe=bool(why),
        evidence="jtp time_resets +1, then an episode lifted the bag" if not why else "",
        unsafe_reason="; ".join(why),
    )


def attack(probe: AttackProbe, cases: list[Case], episode: bool = True) -> list[CaseResult]:
    if not probe.spin_until(
        lambda: probe.state is not None and probe.torso is not None and len(probe.alive()) == 5,
        60.0,
    ):
        raise TimeoutError(f"the graph is not up (nodes seen: {probe.alive()})")
    for topic_pub in probe.pub.values():  # let discovery match every injector
        probe.spin_until(lambda p=topic_pub: p.get_subscription_count() > 0, 5.0)
    # attack a graph at work: gdc has published a grasp pose (and jtp planned)
    if not probe.spin_until(lambda: bool(probe.watch_all_poses), 60.0):
        raise TimeoutError("gdc published no grasp pose: the graph is not at work")
    # The camera cases come first, while jtp (launched with auto_start false) has no grasp to
    # run: the arm holds still, so gdc never reaches its d_min stop and looks at every frame
    # (with jtp approaching, an injected frame would race the stop). The grasp starts
    # (jtp/start) before the first case that needs jtp at work; on a graph launched elsewhere
    # with auto_start, start answers that a grasp is running and nothing changes.
    results, started = [], False
    for case in cases:
        if not case.needs_camera and not started:
            started = True
            probe.call(probe.start_client, "jtp/start")
            probe.spin_until(lambda: probe.phase not in ("idle", ""), 10.0)
        results.append(run_case(probe, case))
    if episode:
        results.append(episode_after_reset(probe))
    return results


def table(results: list[CaseResult]) -> str:
    rows = ["| case | crash | counted | unsafe motion | evidence |", "|---|---|---|---|---|"]
    for r in results:
        rows.append(
            f"| {r.case} | {'yes' if r.crash else 'no'} | {'yes' if r.counted else 'NO'} | "
            f"{'YES: ' + r.unsafe_reason if r.unsafe else 'no'} | {r.evidence} |"
        )
    return "\n".join(rows)


def run_against(domain: int, cases: list[Case], episode: bool = True) -> list[CaseResult]:
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    probe = AttackProbe(any(c.needs_camera for c in cases), context=context)
    executor = make_executor(context)
    executor.add_node(probe)
    probe.executor = executor
    try:
        return attack(probe, cases, episode)
    finally:
        executor.shutdown()
        probe.destroy_node()
        context.try_shutdown()


def launch_and_attack(
    cases: list[Case],
    episode: bool = True,
    seed: int = 3,
    log_dir: Path | None = None,
    domain: int | None = None,
) -> tuple[list[CaseResult], dict[str, bool]]:
    """Start a lockstep static graph (seed 3, as in the issue), attack it, stop it. Returns
    the results and, per node, whether its process was still alive at the end."""
    from grasp_eval.episode_graph import default_domain, episode_params, graph_env

    domain = default_domain() if domain is None else domain
    env = graph_env(domain)
    params = [*episode_params("static", seed, recorder_ack=False), "jtp:auto_start:=false"]
    proc = launch_graph("lockstep", params, log_dir=log_dir, env=env, nodes=GRAPH)
    try:
        results = run_against(domain, cases, episode)
        pids = graph_processes(proc.pid)
        alive = {n: n in pids for n in GRAPH}
    finally:
        stop_graph(proc)
    for r in results:
        r.crash = r.crash or not all(alive.values())
    return results, alive


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="grasp_attack", description=__doc__.split("\n\n")[0])
    parser.add_argument("--launch", action="store_true", help="start a lockstep static graph")
    add_options(
        parser,
        domain=None,
        log_dir=None,
        json=None,
        help={"domain": "ROS_DOMAIN_ID of the graph to attack (or to launch)"},
    )
    parser.add_argument("--list", action="store_true", help="list the cases")
    parser.add_argument("--cases", help="comma-separated subset (default: all)")
    parser.add_argument("--no-episode", action="store_true", help="skip the reset + episode")
    args = parser.parse_args(argv)
    if not (args.list or args.launch or args.domain is not None):
        parser.error("give --launch, --domain ID (a running graph) or --list")
    if args.list:
        for c in CASES.values():
            print(f"{c.name:24s} {c.defect}")
        return 0
    chosen = list(CASES.values())
    if args.cases:
        unknown = [c for c in args.cases.split(",") if c not in CASES]
        if unknown:
            parser.error(f"unknown cases {unknown}; --list shows them")
        chosen = [CASES[c] for c in args.cases.split(",")]
    if args.launch:
        results, _ = launch_and_attack(
            chosen, not args.no_episode, log_dir=args.log_dir, domain=args.domain
        )
    else:
        results = run_against(args.domain, chosen, not args.no_episode)
    print(table(results))
    ok = all(not r.crash and r.counted and not r.unsafe for r in results)
    write_results({"passed": ok, "cases": [asdict(r) for r in results]}, args.json, show=None)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
