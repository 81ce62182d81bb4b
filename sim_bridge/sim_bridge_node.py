"""sim_bridge_node: the MuJoCo stand-in for the SDU-150 hardware.

Wiring only; the physics, rendering and command checks live in `sim_bridge.simulation`.
Publishes /clock, /joint_states (every control period), the wrist camera (colour, aligned
16UC1 depth in mm, CameraInfo) at ``camera_rate_hz`` and ground-truth poses; applies the
controllers' effort commands. Modes:

- ``lockstep``: after publishing the state of step k the bridge waits until every controller in
  ``lockstep_controllers`` has answered with one command, then advances one control period.
  Deterministic for tests and benchmarks. A controller that does not answer within
  ``lockstep_timeout`` (wall seconds) gets the state again and a throttled warning. With
  ``lockstep_perception`` the bridge also waits after each camera frame until gdc has processed
  it (/gdc/frame_done), so perception runs at the camera rate in sim time on any machine;
  a gdc that stays silent for ``perception_timeout`` is not waited for until it answers again.
- ``realtime``: free running, paced to wall-clock time (falls behind if the machine is slow;
  `make bench` measures the real-time factor).
"""

from __future__ import annotations

import math
import time

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, Imu, JointState
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from quadruped_grasp import names
from quadruped_grasp.frames import matrix_from_quaternion_xyzw
from quadruped_grasp.leg_kinematics import rpy_from_rotation
from quadruped_grasp.robot_model import has_fallen
from quadruped_grasp.ros.camera_info import camera_info_msg
from quadruped_grasp.ros.entry import make_executor, running, spin_node
from quadruped_grasp.ros.guarded_node import GuardedNode
from quadruped_grasp.ros.image_conversion import numpy_to_image
from quadruped_grasp.ros.params import declare_config
from quadruped_grasp.ros.qos import CAMERA_RELIABLE, IMU_RELIABLE, LATCHED, MARKERS, RELIABLE
from quadruped_grasp.ros.stamps import stamp_seconds, time_msg
from sim_bridge.accounting import DriveAccounting
from sim_bridge.bridge_config import SimBridgeConfig
from sim_bridge.camera_process import CameraProcess, CameraSpec
from sim_bridge.health import ERROR, OK, WARN, Fall, HealthInputs, health
from sim_bridge.lockstep import LockstepBarrier, RealtimePacer, acks_owed
from sim_bridge.markers import SceneMarkers, marker_array
from sim_bridge.rgbd_camera import RenderJob
from sim_bridge.scenarios import clear_bodies, make_scenario
from sim_bridge.simulation import COMMAND_GROUPS, CommandRejected, Simulation
from sim_bridge.urdf_export import DEFAULT_URDF

COMMAND_TOPICS = {
    names.LEG_CONTROLLER_NODE: names.LEG_COMMANDS,
    names.ARM_CONTROLLER_NODE: names.ARM_COMMANDS,
}


class SimBridgeNode(GuardedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__(names.SIM_BRIDGE_NODE, **kwargs)
        self.params = cfg = declare_config(self, SimBridgeConfig)
        self.mode = cfg.mode
        config = cfg.sim
        self.camera_enabled = cfg.camera_enabled
        self.camera_period = 1.0 / cfg.camera_rate_hz
        # Fault injection: drop this share of camera frames (seeded), and hide the target from
        # the camera during [start, end] sim seconds (end <= start: never).
        self.camera_drop_rate = cfg.camera_drop_rate
        self.hide_target_interval = cfg.hide_target_interval
        self.dropped_frames = 0
        self.ground_truth_period = 1.0 / cfg.ground_truth_rate_hz
        self.lockstep_perception = cfg.perception_in_the_loop
        self.scenario = make_scenario(cfg.scenario, cfg.seed, cfg.distractors)
        self._drop_rng = np.random.default_rng((cfg.seed, 17))

        self.sim = Simulation(config, self.scenario.world, seed=cfg.seed)
        self.sim.reset(self.scenario.layout)
        # the camera renders and runs its depth model in a process of its own: never on the
        # physics' core time or GIL (sim_bridge.camera_process)
        self.camera = (
            CameraProcess(CameraSpec(config, cfg.seed, self.scenario.world), self._deliver_frame)
            if self.camera_enabled
            else None
        )
        self.late_frames = 0  # real time: frames older than frame_max_age when ready (dropped)
        self._intrinsics = self.sim.intrinsics()
        self.steps = 0
        self.barrier = LockstepBarrier(
            cfg.lockstep_controllers,
            perception=self.lockstep_perception,
            perception_timeout=cfg.perception_timeout,
            resend_after=cfg.lockstep_timeout,
            acks=cfg.ack_nodes if self.mode == "lockstep" else (),
        )
        self.lockstep_acks = tuple(cfg.ack_nodes) if self.mode == "lockstep" else ()
        self.accounting = DriveAccounting(COMMAND_GROUPS)
        self._before_gains: dict[str, JointState] = {}  # a drive command waiting for its gains
        self._next_camera = 0.0
        self._next_ground_truth = 0.0
        self.markers_period = 1.0 / cfg.markers_rate_hz if cfg.markers_rate_hz > 0 else None
        self._next_markers = 0.0
        self.scene_markers = SceneMarkers(self.sim.model)

        self.clock_pub = self.create_publisher(Clock, names.CLOCK, RELIABLE)
        self.joint_pub = self.create_publisher(JointState, names.JOINT_STATES, RELIABLE)
        # Camera: reliable and shallow, in both modes (a lost fragment of a best-effort 1 MB
        # image loses the frame; in lockstep it would stall the simulation). A reliable
        # publisher serves best-effort subscribers (a RealSense-style reader) too.
        camera_qos = CAMERA_RELIABLE
        self.color_pub = self.create_publisher(Image, names.COLOR_IMAGE, camera_qos)
        self.depth_pub = self.create_publisher(Image, names.DEPTH_IMAGE, camera_qos)
        self.color_info_pub = self.create_publisher(CameraInfo, names.COLOR_CAMERA_INFO, camera_qos)
        self.depth_info_pub = self.create_publisher(CameraInfo, names.DEPTH_CAMERA_INFO, camera_qos)
        self.target_pub = self.create_publisher(PoseStamped, names.SIM_TARGET_POSE, RELIABLE)
        # the clear world: every bag and distractor, for the recorder's clearing figures
        self.object_bodies = (
            [b for b, _ in clear_bodies(self.scenario.layout)]
            if self.scenario.name == "clear"
            else []
        )
        self.objects_pub = (
            self.create_publisher(PoseArray, names.SIM_OBJECT_POSES, RELIABLE)
            if self.object_bodies
            else None
        )
        self.base_pub = self.create_publisher(PoseStamped, names.SIM_BASE_POSE, RELIABLE)
        self.markers_pub = self.create_publisher(MarkerArray, names.SIM_MARKERS, MARKERS)
        # the IMU a real robot's driver publishes, with every joint state; reliable (a driver's
        # is best effort, which this serves too), so lockstep's leg odometry loses no sample
        self.imu_pub = self.create_publisher(Imu, names.IMU, IMU_RELIABLE)
        # the URDF of the robot simulated, for robot_state_publisher / RViz's RobotModel
        self.description_pub = self.create_publisher(String, names.ROBOT_DESCRIPTION, LATCHED)
        self.description_pub.publish(String(data=DEFAULT_URDF.read_text()))
        for group, topic in COMMAND_TOPICS.items():
            self.create_subscription(
                JointState, topic, lambda msg, g=group: self._on_command(g, msg), RELIABLE
            )
            self.create_subscription(
                JointState,
                names.drive_command(group),
                lambda msg, g=group: self._on_command(g, msg, drive=True),
                RELIABLE,
            )
            self.create_subscription(
                JointState,
                names.drive_gains(group),
                lambda msg, g=group: self._on_drive_gains(g, msg),
                LATCHED,
            )
        self.create_service(Trigger, names.SIM_RESET, self._on_reset)
        if self.lockstep_perception:
            self.create_subscription(Header, names.GDC_FRAME_DONE, self._on_frame_done, RELIABLE)
        if self.lockstep_acks:
            self._acks_seen: set[str] = set()
            self.create_subscription(Header, names.LOCKSTEP_ACK, self._on_ack, RELIABLE)
        self.create_timer(
            1.0, self.publish_diagnostics, clock=RosClock(clock_type=ClockType.STEADY_TIME)
        )
        self._diag_wall = time.monotonic()
        self._diag_sim = 0.0
        self._diag_missed = 0  # late steps + dropped periods at the last report
        self.pacer: RealtimePacer | None = None  # real time: set when stepping starts
        self._run_start: tuple[float, float] | None = None  # (wall, sim) when stepping started
        self.fall: Fall | None = None
        self._diag_camera_errors = 0
        self.get_logger().info(
            f"sim_bridge up: mode={self.mode}, scenario={cfg.scenario}, "
            f"physics {1 / config.physics_dt:.0f} Hz, control {1 / config.control_dt:.0f} Hz, "
            f"camera {'%.1f Hz' % (1 / self.camera_period) if self.camera_enabled else 'off'}"
        )

    @property
    def perception_timeouts(self) -> int:
        return self.barrier.perception_timeouts

    def destroy_node(self) -> None:
        if self.camera is not None:
            self.camera.close()
        self.sim.close()
        super().destroy_node()

    # --- callbacks -----------------------------------------------------------------------
    def _on_command(self, group: str, msg: JointState, drive: bool = False) -> None:
        """An effort command, or (``drive``) the drive interface's set-points."""
        stamp = stamp_seconds(msg.header.stamp) or None  # unstamped: answers the present
        if (
            stamp is not None
            and self.accounting.from_the_future(stamp)
            and group in self.sim.drives
        ):
            # sent before /sim/reset: applied, it would block every newer command as "older"
            self.sim.drives[group].stale_timeline += 1
            return
        if drive and not self.sim.has_drive_gains(group):
            # The gains (a latched topic) and the first set-points travel on two topics, which
            # DDS does not order: the newest command waits for the gains and is applied when
            # they come, so the first step does not depend on which arrived first (lockstep's
            # barrier waits for it as for any answer).
            self._before_gains[group] = msg
            return
        try:
            if drive:
                saturated = self.sim.set_drive_command(
                    group, msg.position, msg.velocity, msg.effort, msg.name, stamp
                )
            else:
                saturated = self.sim.set_command(group, msg.effort, msg.name, stamp)
        except CommandRejected as exc:
            self.get_logger().warning(
                f"rejected command ({self.sim.drives[group].rejected} so far): {exc}",
                throttle_duration_sec=1.0,
            )
            return
        self.accounting.command(group, stamp, saturated, self.sim.time)
        if saturated and self.accounting.saturation_burst_started(group):
            self.get_logger().warning(
                f"{group}: efforts beyond the actuator limits saturated "
                f"({self.sim.drives[group].saturated} commands so far)"
            )
        if stamp is None or self.accounting.answers_latest(stamp):
            self.barrier.answered(group)

    def _on_drive_gains(self, group: str, msg: JointState) -> None:
        try:
            self.sim.set_drive_gains(group, msg.position, msg.velocity, msg.effort, msg.name)
        except CommandRejected as exc:
            self.get_logger().warning(
                f"rejected drive gains ({self.sim.drives[group].rejected} commands rejected so "
                f"far): {exc}",
                throttle_duration_sec=1.0,
            )
            return
        self.get_logger().info(f"{group}: drive gains set")
        waiting = self._before_gains.pop(group, None)
        if waiting is not None:
            self._on_command(group, waiting, drive=True)

    def _on_ack(self, msg: Header) -> None:
        if msg.frame_id == names.CMD_VEL_SENT:
            self.barrier.command_sent(stamp_seconds(msg.stamp))
            return
        if msg.frame_id == names.CMD_VEL_RECEIVED:
            self.barrier.command_received(stamp_seconds(msg.stamp))
            return
        if msg.frame_id.endswith(names.POSE_ACK_SUFFIX):
            self.barrier.pose_acked(
                msg.frame_id.removesuffix(names.POSE_ACK_SUFFIX), stamp_seconds(msg.stamp)
            )
            return
        if msg.frame_id.endswith((names.TARGET_ACK_SUFFIX, names.DETECTIONS_ACK_SUFFIX)):
            self.barrier.pose_acked(msg.frame_id, stamp_seconds(msg.stamp))  # "<node>:<what>"
            return
        self._acks_seen.add(msg.frame_id)
        if msg.frame_id in self.lockstep_acks and self.accounting.answers_latest(
            stamp_seconds(msg.stamp)
        ):
            self.barrier.answered(msg.frame_id)

    def _on_frame_done(self, msg: Header) -> None:
        jtp = names.JTP_NODE if names.JTP_NODE in self.lockstep_acks else None
        pose_acks = acks_owed(msg.frame_id, jtp)  # what gdc sent for the frame: jtp's acks
        if self.barrier.frame_done(stamp_seconds(msg.stamp), pose_acks):
            self.get_logger().info("lockstep: perception answers again; waiting for it per frame")

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        self.sim.reset()
        self.fall = None
        self._next_camera = self._next_ground_truth = self._next_markers = 0.0
        self.publish_state()
        response.success = True
        response.message = f"reset to scenario '{self.scenario.name}' (seed {self.scenario.seed})"
        self.get_logger().info(response.message)
        return response

    # --- stepping and publishing ---------------------------------------------------------
    def advance(self) -> None:
        """One control period of physics, then publish what is due."""
        if self._run_start is None:
            self._run_start = (time.monotonic(), self.sim.time)
        self.scenario.apply(self.sim)
        self.sim.step_control()
        self.steps += 1
        self.publish_state()

    def _stamp(self) -> TimeMsg:
        """Sim time, in both modes, with /clock: the graph runs on the simulator's time, as
        under Gazebo. In real time the simulation is paced to the wall clock but never runs
        ahead of it; behind, it runs slower (RealtimePacer), and the stamps keep the physics'
        time, so a trajectory still takes the time it was planned for."""
        return time_msg(self.sim.time)

    def publish_state(self, probe: bool = False) -> None:
        """The joint state (and /clock), then what is due: camera, ground truth. ``probe``:
        the joint state only (the start, while waiting for the lockstep acks)."""
        t = self.sim.time
        stamp = self._stamp()
        self.clock_pub.publish(Clock(clock=stamp))
        self.accounting.state_published(stamp_seconds(stamp))
        js = self.sim.joint_state()
        msg = JointState()
        msg.header.stamp = stamp
        msg.name = list(js.names)
        msg.position = js.position.tolist()
        msg.velocity = js.velocity.tolist()
        msg.effort = js.effort.tolist()
        self.barrier.state_published()
        self.joint_pub.publish(msg)
        self.imu_pub.publish(imu_msg(self.sim.imu(), stamp))
        if probe:
            return
        if self.camera_enabled and t + 1e-9 >= self._next_camera:
            self._next_camera = t + self.camera_period
            self.publish_camera(stamp)
        if t + 1e-9 >= self._next_ground_truth:
            self._next_ground_truth = t + self.ground_truth_period
            self.target_pub.publish(_pose_msg(stamp, *self.sim.target_pose()))
            if self.objects_pub is not None:
                self.objects_pub.publish(self._object_poses(stamp))
            base = self.sim.base_pose()
            self.base_pub.publish(_pose_msg(stamp, *base))
            self._check_fall(t, base)
        if self.markers_period is not None and t + 1e-9 >= self._next_markers:
            self._next_markers = t + self.markers_period
            if self.markers_pub.get_subscription_count() > 0:  # RViz or a recorder listens
                shapes = self.scene_markers.shapes(self.sim.data)
                self.markers_pub.publish(marker_array(shapes, stamp))

    def _object_poses(self, stamp: TimeMsg) -> PoseArray:
        msg = PoseArray()
        msg.header.stamp, msg.header.frame_id = stamp, names.WORLD_FRAME
        msg.poses = [_pose_msg(stamp, *self.sim.body_pose(b)).pose for b in self.object_bodies]
        return msg

    def _check_fall(self, t: float, base) -> None:
        """The robot has fallen (quadruped_grasp.robot_model.has_fallen): an ERROR on
        /diagnostics from then on, until /sim/reset, and a log line saying when and how."""
        if self.fall is not None:
            return
        roll, pitch, _ = rpy_from_rotation(matrix_from_quaternion_xyzw(base[1]))
        if has_fallen(float(base[0][2]), roll, pitch):
            self.fall = Fall(t, float(base[0][2]), roll, pitch)
            self.get_logger().error(self.fall.text())

    def publish_camera(self, stamp: TimeMsg) -> None:
        """Hand this step's state to the camera thread (it renders and publishes the frame);
        lockstep waits for a busy camera, real time skips the frame (counted)."""
        if self.camera_drop_rate > 0.0 and self._drop_rng.random() < self.camera_drop_rate:
            self.dropped_frames += 1  # fault injection: this frame never leaves the camera
            return
        t0, t1 = self.hide_target_interval
        job = RenderJob(self.sim.camera_state(), self.sim.time, t0 <= self.sim.time <= t1, stamp)
        lockstep = self.mode == "lockstep"
        if not lockstep and not self.camera.wait_idle(0.0):
            self.camera.submit(job, wait=False)  # busy: counted as skipped
            return
        self.barrier.frame_published(stamp_seconds(stamp))
        self.camera.submit(job, wait=lockstep)

    def _deliver_frame(self, job: RenderJob, rgb, depth_mm) -> None:
        """The camera thread: one rendered frame (colour, 16UC1 depth) onto the camera topics,
        stamped with its capture time; in real time a frame that comes more than
        ``frame_max_age`` of sim time after its capture is dropped (counted): a consumer never
        works on an old picture as if it were new."""
        if self.mode == "realtime" and self.sim.time - job.time > self.params.frame_max_age:
            self.late_frames += 1
            return
        stamp = job.payload
        optical = names.CAMERA_OPTICAL_FRAME
        if not self.context.ok():
            return  # shutting down
        self.color_pub.publish(numpy_to_image(rgb, "rgb8", frame_id=optical, stamp=stamp))
        self.depth_pub.publish(numpy_to_image(depth_mm, "16UC1", frame_id=optical, stamp=stamp))
        info = camera_info_msg(self._intrinsics)
        info.header.stamp = stamp
        info.header.frame_id = optical
        self.color_info_pub.publish(info)
        self.depth_info_pub.publish(info)

    def publish_diagnostics(self) -> None:
        """Counters, the real-time factor since the last report and since the start, and a
        level from thresholds (sim_bridge.health), on /diagnostics."""
        now = time.monotonic()
        interval = max(now - self._diag_wall, 1e-9)
        rtf = (self.sim.time - self._diag_sim) / interval
        self._diag_wall, self._diag_sim = now, self.sim.time
        dropped = self.pacer.dropped_periods if self.pacer is not None else 0
        missed = self.accounting.late_steps + dropped
        missed_now, self._diag_missed = missed - self._diag_missed, missed
        total = (
            (self.sim.time - self._run_start[1]) / max(now - self._run_start[0], 1e-9)
            if self._run_start is not None
            else math.nan
        )
        values = {
            "sim_time": f"{self.sim.time:.3f}",
            "steps": str(self.steps),
            "real_time_factor": f"{rtf:.3f}",
            "real_time_factor_total": f"{total:.3f}",
            "dropped_periods": str(dropped),
            "fell": "none" if self.fall is None else self.fall.text(),
            "mode": self.mode,
            "command_loss": self.sim.config.command_loss,
            **self.accounting.values(),
        }
        warnings = self.sim.mujoco_warnings()
        values["mujoco_warnings"] = ", ".join(f"{k} {v}" for k, v in warnings.items()) or "none"
        problems = []
        for group, drive in self.sim.drives.items():
            values[f"{group}_rejected_commands"] = str(drive.rejected)
            values[f"{group}_saturated_commands"] = str(drive.saturated)
            values[f"{group}_out_of_order_commands"] = str(drive.out_of_order)
            values[f"{group}_stale_timeline_commands"] = str(drive.stale_timeline)
            values[f"{group}_command_fallbacks"] = str(drive.fallbacks)
            values[f"{group}_command_interface"] = self.sim.actuation.interface(group)
            values[f"{group}_drive_commands"] = str(drive.drive_commands)
            values[f"{group}_saturated_periods"] = str(drive.saturated_periods)
            values[f"{group}_fallback_periods"] = str(drive.fallback_periods)
            values[f"{group}_holding"] = str(self.sim.holding(group))
            values[f"{group}_stale_zeroed"] = str(drive.stale_zeroed)
            values[f"{group}_startup_hold_periods"] = str(drive.startup_hold_periods)
            if self.sim.holding(group):
                problems.append(
                    f"{group} commands lost: drives holding"
                    if self.sim.commanded(group)
                    else f"{group}: no command yet: drives holding"
                )
        new = self.accounting.new_problems(self.sim.drives)
        problems += new
        if self.lockstep_perception:
            values["perception_timeouts"] = str(self.perception_timeouts)
            values.update(self.barrier.perception_wait.summary_ms("perception_wait"))
        if self.camera_drop_rate > 0.0:
            values["dropped_frames"] = str(self.dropped_frames)
        if self.camera is not None:
            errors = self.camera.errors
            values["camera_skipped_frames"] = str(self.camera.skipped)
            values["camera_late_frames"] = str(self.late_frames)
            values["camera_restarts"] = str(self.camera.restarts)
            values["camera_errors"] = str(len(errors))
            if len(errors) > self._diag_camera_errors:  # new since the last report
                problems.append(f"camera: {errors[-1]}")
            self._diag_camera_errors = len(errors)
        realtime = self.mode == "realtime"
        cfg = self.sim.config
        judged, found = health(
            HealthInputs(
                realtime=realtime and self._run_start is not None,
                rtf=rtf,
                control_dt=cfg.control_dt,
                command_timeout={
                    g: cfg.drive_command_timeout
                    if self.sim.actuation.interface(g) == "drive"
                    else cfg.command_timeout
                    for g in self.sim.drives
                },
                latency_p99={g: s.percentile(99) for g, s in self.accounting.sim_latency.items()},
                periods=int(round(interval / cfg.control_dt)) if realtime else 0,
                missed=missed_now,
                fall=self.fall,
            )
        )
        problems = found + problems
        level = {
            OK: DiagnosticStatus.OK,
            WARN: DiagnosticStatus.WARN,
            ERROR: DiagnosticStatus.ERROR,
        }[judged]
        if judged == OK and problems:
            level = DiagnosticStatus.WARN
        message = "; ".join(problems) or f"t={self.sim.time:.2f}s rtf={rtf:.2f}"
        self.report(
            f"{names.SIM_BRIDGE_NODE}: simulation",
            message,
            values,
            self._stamp(),
            level=level,
            hardware_id=f"{names.ROBOT_HARDWARE_ID} (mujoco)",
        )

    def lockstep_ready(self) -> bool:
        """Every lockstep controller answered and perception (when waited for) is done."""
        ready, lost = self.barrier.ready()
        if lost is not None:
            self.get_logger().warning(
                f"lockstep: no /gdc/frame_done within {lost.timeout:.1f} s; "
                "not waiting for perception until it answers again",
                throttle_duration_sec=5.0,
            )
        return ready

    def run(self) -> None:
        """Main loop: lockstep or real-time pacing; callbacks are served in between."""
        executor = make_executor(self.context)
        executor.add_node(self)
        try:
            if self.camera is not None and not self.camera.wait_ready():
                self.get_logger().error("the camera process did not start: no camera frames")
            if self.lockstep_perception:
                self._wait_for_perception(executor)
            if self.lockstep_acks:
                self._wait_for_acks(executor)
            self.publish_state()
            if self.mode == "lockstep":
                self._run_lockstep(executor)
            else:
                self._run_realtime(executor)
        finally:
            executor.shutdown()

    def _wait_for_perception(self, executor) -> None:
        """Lockstep with perception in the loop starts once a perception node is listening to
        the camera and answers /gdc/frame_done: time does not run while gdc loads its networks
        (it would otherwise run ``perception_timeout`` without perception). After
        ``perception_startup_timeout`` it starts without (warned)."""
        deadline = time.monotonic() + self.params.perception_startup_timeout
        while running(self.context):
            if self.color_pub.get_subscription_count() > 0 and self.count_publishers(
                names.GDC_FRAME_DONE
            ):
                self.get_logger().info("lockstep: perception is up; starting")
                return
            if time.monotonic() > deadline:
                self.get_logger().warning(
                    f"lockstep: no perception node after "
                    f"{self.params.perception_startup_timeout:.0f} s; starting without"
                )
                return
            executor.spin_once(timeout_sec=0.05)

    def _wait_for_acks(self, executor) -> None:
        """Time starts once every ``lockstep_acks`` node listens to /joint_states and has
        acknowledged a state (the bridge publishes the initial state, unstepped, until then),
        so none of them misses the start; after ``perception_startup_timeout`` it starts
        anyway (warned)."""
        deadline = time.monotonic() + self.params.perception_startup_timeout
        next_probe = 0.0
        while running(self.context):
            if set(self.lockstep_acks) <= self._acks_seen:
                self.get_logger().info(f"lockstep: {list(self.lockstep_acks)} up; starting")
                return
            if time.monotonic() > deadline:
                missing = sorted(set(self.lockstep_acks) - self._acks_seen)
                self.get_logger().warning(f"lockstep: no ack from {missing}; starting without")
                return
            if time.monotonic() >= next_probe:  # the t = 0 state, for the nodes to ack
                next_probe = time.monotonic() + 0.2
                self.publish_state(probe=True)
            executor.spin_once(timeout_sec=0.05)

    def _run_lockstep(self, executor) -> None:
        while running(self.context):
            if self.lockstep_ready():
                self.advance()
                executor.spin_once(timeout_sec=0.0)  # serve requests between steps
                continue
            executor.spin_once(timeout_sec=0.05)
            if self.lockstep_ready():
                continue
            if self.barrier.due_for_resend():
                self.get_logger().warning(
                    f"lockstep: no answer from {self.barrier.missing}; publishing the state again",
                    throttle_duration_sec=5.0,
                )
                self.publish_state()

    def _run_realtime(self, executor) -> None:
        dt = self.sim.config.control_dt
        self.pacer = pacer = RealtimePacer(dt, start=time.monotonic())
        while running(self.context):
            now = time.monotonic()
            wait = pacer.wait_time(now)
            if wait > 0.0:
                executor.spin_once(timeout_sec=wait)
                continue
            self.accounting.step_lateness(-wait, dt)
            self.advance()
            pacer.stepped(now)
            executor.spin_once(timeout_sec=0.0)  # commands that came meanwhile, even when behind


def _pose_msg(stamp: TimeMsg, position, quat_xyzw) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = names.WORLD_FRAME
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quat_xyzw)
    return msg


def imu_msg(sample, stamp) -> Imu:
    """sensor_msgs/Imu in base_link; covariances unknown (-1 in element 0 would mean "no
    estimate": here the simulated values are exact, so they are zero)."""
    msg = Imu()
    msg.header.stamp = stamp
    msg.header.frame_id = names.BASE_FRAME
    o = msg.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in sample.orientation)
    w = msg.angular_velocity
    w.x, w.y, w.z = (float(v) for v in sample.angular_velocity)
    a = msg.linear_acceleration
    a.x, a.y, a.z = (float(v) for v in sample.linear_acceleration)
    return msg


def main(args: list[str] | None = None) -> None:
    spin_node(SimBridgeNode, args, run=SimBridgeNode.run)


if __name__ == "__main__":
    main()
