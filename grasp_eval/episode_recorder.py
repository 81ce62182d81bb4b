"""The episode recorder: the ROS node that records what the graph does in an episode.

It listens to the graph's topics and to the simulator's ground truth (``/sim/target_pose``,
``/sim/base_pose``, read by no control node): joint states scored with the ground truth of their
own stamp (the camera's view of the target by eq. 16, the TCP and the hips by FK), GDC's grasp
poses and their errors, jtp's plans and phases, the leg odometry and every node's last
/diagnostics. In lockstep it acknowledges each state, so the simulator waits for it; in real
time ``GraspRequest`` asks jtp for the grasp once the recorder sees the whole loop.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from grasp_eval.clearing_record import ClearingLog
from grasp_eval.episode_record import FrameSink
from grasp_eval.episode_result import base_fell
from grasp_eval.ground_truth import GroundTruthGrasp, pose_se3
from jtp_planner.kinematics import ArmKinematics
from jtp_planner.visibility import view_angle
from quadruped_grasp import names
from quadruped_grasp.joint_states import JointStateSelector
from quadruped_grasp.leg_kinematics import rpy_from_rotation
from quadruped_grasp.robot_model import ARM_HOME, RobotModel
from quadruped_grasp.ros.image_conversion import color_to_rgb
from quadruped_grasp.ros.qos import LATCHED, STREAM
from quadruped_grasp.ros.stamps import stamp_seconds
from quadruped_grasp.wire import Phase
from sim_bridge.bridge_config import SimBridgeConfig
from sim_bridge.simulation import SimConfig

RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)  # the recorder lags
RECORDER_NODE = "scenario_recorder"
ODOMETRY_MARGIN_S = 0.5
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
_EFFORT_TOPICS = {
    names.LEG_CONTROLLER_NODE: names.LEG_COMMANDS,
    names.ARM_CONTROLLER_NODE: names.ARM_COMMANDS,
}
COMMAND_ENDPOINTS = {c: (names.drive_command(c), _EFFORT_TOPICS[c]) for c in names.CONTROLLERS}
CONTROL_DT = SimConfig().control_dt  # s, sim_bridge's control period (states are stamped on it)
GROUND_TRUTH_PERIOD = 1.0 / SimBridgeConfig().ground_truth_rate_hz  # s, of /sim/*_pose


def _pose(msg: PoseStamped):
    p, o = msg.pose.position, msg.pose.orientation
    return pose_se3((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))


class EpisodeRecorder(Node):
    """Subscribes to what the graph does and to the simulator's ground truth."""

    def __init__(
        self,
        fov_deg: float,
        record_dir: Path | None = None,
        lockstep_ack: bool = False,
        ground_truth_period: float = GROUND_TRUTH_PERIOD,
        clear_bodies: tuple[tuple[str, str], ...] = (),
        **kwargs,
    ) -> None:
        """``clear_bodies``: the clear world's (body, kind), sim/object_poses' order (a clear
        episode: its clearing figures are logged)."""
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
        self.odometry: list[tuple[float, float, float, float]] = []  # /odom (stamp, x, y, z), 50 Hz
        self.sinks: dict[str, FrameSink] = {}
        if record_dir is not None:
            record_dir.mkdir(parents=True, exist_ok=True)
            for topic, stem in (
                (names.COLOR_IMAGE, "wrist_camera"),
                (names.GDC_DEBUG_IMAGE, "gdc_debug"),
            ):
                sink = self.sinks[stem] = FrameSink(record_dir / f"{stem}.mp4", fps=15.0)
                self.create_subscription(
                    Image,
                    topic,
                    lambda msg, sink=sink: self._on_image(sink, msg),
                    qos_profile_sensor_data,
                )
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
        # Lockstep: a state's ack may wait for the runner (ack_gate(stamp) False: held, until
        # release_ack): a service call the runner makes there is then handled at that state
        self.ack_gate: Callable[[float], bool] | None = None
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
        self.clearing = ClearingLog(tuple(clear_bodies)) if clear_bodies else None
        if self.clearing is not None:
            self.create_subscription(PoseArray, names.SIM_OBJECT_POSES, self._on_objects, RELIABLE)
            self.create_subscription(
                DiagnosticStatus, names.JTP_CLEAR_STATUS, self._on_clear_status, LATCHED
            )

    def _time(self, stamp) -> float:
        """Episode time of a stamp: the simulator's time (its stamps, in both modes)."""
        return stamp_seconds(stamp)

    @property
    def phase(self) -> Phase:
        return self.phases[-1][1] if self.phases else Phase.IDLE

    def entered(self, phase: Phase) -> float | None:
        """Sim time at which jtp first reported ``phase`` (None: not yet)."""
        return next((ts for ts, p in self.phases if p == phase), None)

    @property
    def sample_rate_hz(self) -> float:
        """The rate of the recorded samples (``t``, ``base``, ...): every ``_state_every``-th
        control period."""
        return 1.0 / (CONTROL_DT * self._state_every)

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
        if not all(math.isfinite(v) for v in (p.x, p.y, p.z)):
            return
        if self.odometry and t < self.odometry[-1][0]:  # a reset
            self.odometry.clear()
        # every sample (50 Hz), so the one odometry_error reads does not depend on when this
        # subscription matched the publisher (a thinning would keep the phase of the first)
        self.odometry.append((t, float(p.x), float(p.y), float(p.z)))

    def _odometry_and_truth(self) -> tuple[tuple[float, ...], np.ndarray] | None:
        """The newest odometry sample at least ODOMETRY_MARGIN_S old (one that has surely
        arrived, so the figures do not depend on delivery times) and the ground truth's base
        displacement (x, y, z) since the start at its stamp."""
        t = np.asarray(self.t)
        odo = [o for o in self.odometry if o[0] <= self.now - ODOMETRY_MARGIN_S]
        if not odo or not len(t):
            return None
        k = int(np.searchsorted(t, odo[-1][0] + 1e-9, side="right")) - 1
        if k < 0:
            return None
        return odo[-1], self.base[k][:3] - self.base[0][:3]

    def odometry_error(self) -> float:
        """|leg odometry - ground truth| of the base's horizontal displacement since the start
        (``_odometry_and_truth``)."""
        pair = self._odometry_and_truth()
        if pair is None:
            return math.nan
        (_, x, y, _), moved = pair
        return float(np.hypot(x - moved[0], y - moved[1]))

    def odometry_height_error(self) -> float:
        """|leg odometry - ground truth| of the base's height change since the start (the
        odometry starts at 0)."""
        pair = self._odometry_and_truth()
        if pair is None:
            return math.nan
        (_, _, _, z), moved = pair
        return float(abs(z - moved[2]))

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

    # --- a clear episode -----------------------------------------------------------------
    def _on_objects(self, msg: PoseArray) -> None:
        self.clearing.add_objects(
            [(p.position.x, p.position.y, p.position.z) for p in msg.poses],
            [
                (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)
                for p in msg.poses
            ],
        )

    def _on_clear_status(self, msg: DiagnosticStatus) -> None:
        self.clearing.add_status({kv.key: kv.value for kv in msg.values})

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
        the one before, and the trace would depend on the machine's load."""
        owed = self._ack_owed
        if owed is None:
            return
        stamp = stamp_seconds(owed.stamp)
        if self.ack_gate is not None and not self.ack_gate(stamp):
            return  # held for the runner (release_ack)
        due = stamp - self._gt_period + CONTROL_DT / 2  # no ground truth is due before 0
        newest = self._gt[-1][0] if self._gt else -math.inf
        if due > 0.0 and newest < due and not (self._gt and newest > stamp):
            return  # its ground truth is still to come (newest > stamp: time was reset)
        self._ack_owed = None
        self.ack_pub.publish(owed)

    def release_ack(self) -> None:
        """The runner is done with the state it held (``ack_gate``): acknowledge it now."""
        self._try_ack()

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
