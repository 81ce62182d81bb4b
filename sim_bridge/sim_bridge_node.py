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

import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray, Header
from std_srvs.srv import Trigger

from quadruped_grasp import names
from quadruped_grasp.diagnostics import diagnostic_array
from quadruped_grasp.image_conversion import numpy_to_image
from quadruped_grasp.params import declare_config
from quadruped_grasp.qos import CAMERA_RELIABLE, RELIABLE
from quadruped_grasp.ros_entry import spin_node
from quadruped_grasp.ros_time import stamp_seconds, time_msg
from sim_bridge.bridge_config import SimBridgeConfig
from sim_bridge.lockstep import LockstepBarrier, RealtimePacer
from sim_bridge.scenarios import make_scenario
from sim_bridge.simulation import COMMAND_GROUPS, CommandRejected, Simulation

COMMAND_TOPICS = {
    names.LEG_CONTROLLER_NODE: names.LEG_COMMANDS,
    names.ARM_CONTROLLER_NODE: names.ARM_COMMANDS,
}


class SimBridgeNode(Node):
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
        self.scenario = make_scenario(cfg.scenario, cfg.seed)
        self._drop_rng = np.random.default_rng((cfg.seed, 17))

        self.sim = Simulation(config)
        self.sim.reset(self.scenario.layout)
        self.rejected_commands = dict.fromkeys(COMMAND_GROUPS, 0)
        self.steps = 0
        self.barrier = LockstepBarrier(
            cfg.lockstep_controllers,
            perception=self.lockstep_perception,
            perception_timeout=cfg.perception_timeout,
            resend_after=cfg.lockstep_timeout,
        )
        self._next_camera = 0.0
        self._next_ground_truth = 0.0

        self.clock_pub = self.create_publisher(Clock, names.CLOCK, RELIABLE)
        self.joint_pub = self.create_publisher(JointState, names.JOINT_STATES, RELIABLE)
        # Camera: best effort like a camera driver; reliable when perception is in the loop
        # (a lost frame would stall lockstep). A reliable publisher serves best-effort
        # subscribers too.
        camera_qos = CAMERA_RELIABLE if self.lockstep_perception else qos_profile_sensor_data
        self.color_pub = self.create_publisher(Image, names.COLOR_IMAGE, camera_qos)
        self.depth_pub = self.create_publisher(Image, names.DEPTH_IMAGE, camera_qos)
        self.color_info_pub = self.create_publisher(CameraInfo, names.COLOR_CAMERA_INFO, camera_qos)
        self.depth_info_pub = self.create_publisher(CameraInfo, names.DEPTH_CAMERA_INFO, camera_qos)
        self.target_pub = self.create_publisher(PoseStamped, names.SIM_TARGET_POSE, RELIABLE)
        self.base_pub = self.create_publisher(PoseStamped, names.SIM_BASE_POSE, RELIABLE)
        for group, topic in COMMAND_TOPICS.items():
            self.create_subscription(
                Float64MultiArray, topic, lambda msg, g=group: self._on_command(g, msg), RELIABLE
            )
        self.create_service(Trigger, names.SIM_RESET, self._on_reset)
        if self.lockstep_perception:
            self.create_subscription(Header, names.GDC_FRAME_DONE, self._on_frame_done, RELIABLE)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, RELIABLE)
        self.create_timer(1.0, self.publish_diagnostics)
        self._diag_wall = time.monotonic()
        self._diag_sim = 0.0
        self.get_logger().info(
            f"sim_bridge up: mode={self.mode}, scenario={cfg.scenario}, "
            f"physics {1 / config.physics_dt:.0f} Hz, control {1 / config.control_dt:.0f} Hz, "
            f"camera {'%.1f Hz' % (1 / self.camera_period) if self.camera_enabled else 'off'}"
        )

    @property
    def perception_timeouts(self) -> int:
        return self.barrier.perception_timeouts

    def destroy_node(self) -> None:
        self.sim.close()
        super().destroy_node()

    # --- callbacks -----------------------------------------------------------------------
    def _on_command(self, group: str, msg: Float64MultiArray) -> None:
        try:
            self.sim.set_command(group, msg.data)
        except CommandRejected as exc:
            self.rejected_commands[group] += 1
            self.get_logger().warning(
                f"rejected command ({self.rejected_commands[group]} so far): {exc}",
                throttle_duration_sec=1.0,
            )
            return
        self.barrier.answered(group)

    def _on_frame_done(self, msg: Header) -> None:
        if self.barrier.frame_done(stamp_seconds(msg.stamp)):
            self.get_logger().info("lockstep: perception answers again; waiting for it per frame")

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        self.sim.reset()
        self._next_camera = self._next_ground_truth = 0.0
        self.publish_state()
        response.success = True
        response.message = f"reset to scenario '{self.scenario.name}' (seed {self.scenario.seed})"
        self.get_logger().info(response.message)
        return response

    # --- stepping and publishing ---------------------------------------------------------
    def advance(self) -> None:
        """One control period of physics, then publish what is due."""
        self.scenario.apply(self.sim)
        self.sim.step_control()
        self.steps += 1
        self.publish_state()

    def publish_state(self) -> None:
        t = self.sim.time
        stamp = time_msg(t)
        self.clock_pub.publish(Clock(clock=stamp))
        js = self.sim.joint_state()
        msg = JointState()
        msg.header.stamp = stamp
        msg.name = list(js.names)
        msg.position = js.position.tolist()
        msg.velocity = js.velocity.tolist()
        msg.effort = js.effort.tolist()
        self.barrier.state_published()
        self.joint_pub.publish(msg)
        if self.camera_enabled and t + 1e-9 >= self._next_camera:
            self._next_camera = t + self.camera_period
            self.publish_camera(stamp)
        if t + 1e-9 >= self._next_ground_truth:
            self._next_ground_truth = t + self.ground_truth_period
            self.target_pub.publish(_pose_msg(stamp, *self.sim.target_pose()))
            self.base_pub.publish(_pose_msg(stamp, *self.sim.base_pose()))

    def publish_camera(self, stamp: TimeMsg) -> None:
        if self.camera_drop_rate > 0.0 and self._drop_rng.random() < self.camera_drop_rate:
            self.dropped_frames += 1  # fault injection: this frame never leaves the camera
            return
        t0, t1 = self.hide_target_interval
        frame = self.sim.render_camera(hide_target=t0 <= self.sim.time <= t1)
        self.barrier.frame_published(stamp_seconds(stamp))
        optical = names.CAMERA_OPTICAL_FRAME
        self.color_pub.publish(numpy_to_image(frame.rgb, "rgb8", frame_id=optical, stamp=stamp))
        self.depth_pub.publish(
            numpy_to_image(frame.depth_mm(), "16UC1", frame_id=optical, stamp=stamp)
        )
        info = frame.intrinsics.to_camera_info()
        info.header.stamp = stamp
        info.header.frame_id = optical
        self.color_info_pub.publish(info)
        self.depth_info_pub.publish(info)

    def publish_diagnostics(self) -> None:
        """Counters and the real-time factor since the last report, on /diagnostics."""
        now = time.monotonic()
        rtf = (self.sim.time - self._diag_sim) / max(now - self._diag_wall, 1e-9)
        self._diag_wall, self._diag_sim = now, self.sim.time
        values = {
            "sim_time": f"{self.sim.time:.3f}",
            "steps": str(self.steps),
            "real_time_factor": f"{rtf:.3f}",
            "mode": self.mode,
        }
        for group in COMMAND_GROUPS:
            values[f"{group}_rejected_commands"] = str(self.rejected_commands[group])
            values[f"{group}_stale_zeroed"] = str(self.sim.stale_zeroed[group])
        if self.lockstep_perception:
            values["perception_timeouts"] = str(self.perception_timeouts)
        if self.camera_drop_rate > 0.0:
            values["dropped_frames"] = str(self.dropped_frames)
        level = (
            DiagnosticStatus.WARN if any(self.rejected_commands.values()) else DiagnosticStatus.OK
        )
        self.diagnostics_pub.publish(
            diagnostic_array(
                f"{names.SIM_BRIDGE_NODE}: simulation",
                f"t={self.sim.time:.2f}s rtf={rtf:.2f}",
                values,
                time_msg(self.sim.time),
                level=level,
                hardware_id="mujoco",
            )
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
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        try:
            self.publish_state()
            if self.mode == "lockstep":
                self._run_lockstep(executor)
            else:
                self._run_realtime(executor)
        finally:
            executor.shutdown()

    def _run_lockstep(self, executor: SingleThreadedExecutor) -> None:
        while rclpy.ok(context=self.context):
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

    def _run_realtime(self, executor: SingleThreadedExecutor) -> None:
        pacer = RealtimePacer(self.sim.config.control_dt, start=time.monotonic())
        while rclpy.ok(context=self.context):
            now = time.monotonic()
            wait = pacer.wait_time(now)
            if wait > 0.0:
                executor.spin_once(timeout_sec=wait)
                continue
            self.advance()
            pacer.stepped(now)


def _pose_msg(stamp: TimeMsg, position, quat_xyzw) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = names.WORLD_FRAME
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quat_xyzw)
    return msg


def main(args: list[str] | None = None) -> None:
    spin_node(SimBridgeNode, args, run=SimBridgeNode.run)


if __name__ == "__main__":
    main()
