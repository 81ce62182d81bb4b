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
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray, Header
from std_srvs.srv import Trigger

from quadruped_grasp import names
from quadruped_grasp.diagnostics import diagnostic_array
from quadruped_grasp.image_conversion import numpy_to_image
from quadruped_grasp.qos import CAMERA_RELIABLE, RELIABLE
from quadruped_grasp.ros_time import stamp_seconds, time_msg
from sim_bridge.scenarios import SCENARIOS, make_scenario
from sim_bridge.simulation import COMMAND_GROUPS, CommandRejected, SimConfig, Simulation

COMMAND_TOPICS = {
    names.LEG_CONTROLLER_NODE: names.LEG_COMMANDS,
    names.ARM_CONTROLLER_NODE: names.ARM_COMMANDS,
}


class SimBridgeNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__(names.SIM_BRIDGE_NODE, **kwargs)
        p = self.declare_parameter
        self.mode = p("mode", "realtime").value
        if self.mode not in ("realtime", "lockstep"):
            raise ValueError(f"mode must be 'realtime' or 'lockstep', got '{self.mode}'")
        config = SimConfig(
            physics_dt=p("physics_dt", 0.001).value,
            control_dt=p("control_dt", 0.005).value,
            camera_width=p("camera_width", 640).value,
            camera_height=p("camera_height", 480).value,
            camera_fov_deg=p("camera_fov_deg", 67.0).value,
            shadows=p("shadows", False).value,
            antialias=p("antialias", False).value,
            command_timeout=p("command_timeout", 0.05).value,
        )
        self.camera_enabled = p("camera_enabled", True).value
        self.camera_period = 1.0 / p("camera_rate_hz", 15.0).value
        # Fault injection: drop this share of camera frames (seeded), and hide the target from
        # the camera during [start, end] sim seconds (end <= start: never).
        self.camera_drop_rate = float(p("camera_drop_rate", 0.0).value)
        if not 0.0 <= self.camera_drop_rate < 1.0:
            raise ValueError(f"camera_drop_rate must be in [0, 1), got {self.camera_drop_rate}")
        hide = list(p("hide_target_interval", [0.0, 0.0]).value)
        if len(hide) != 2:
            raise ValueError(f"hide_target_interval must be [start, end], got {hide}")
        self.hide_target_interval = (float(hide[0]), float(hide[1]))
        self.dropped_frames = 0
        self.ground_truth_period = 1.0 / p("ground_truth_rate_hz", 50.0).value
        # [''] (a ROS string array cannot be empty on the command line) means "none"
        self.lockstep_controllers = [
            c
            for c in p(
                "lockstep_controllers", [names.LEG_CONTROLLER_NODE, names.ARM_CONTROLLER_NODE]
            ).value
            if c
        ]
        unknown = set(self.lockstep_controllers) - set(COMMAND_GROUPS)
        if unknown:
            raise ValueError(f"lockstep_controllers names unknown controllers: {sorted(unknown)}")
        self.lockstep_timeout = p("lockstep_timeout", 2.0).value
        # Perception in the loop (lockstep only): after a camera frame, wait until gdc reports
        # it processed that frame (/gdc/frame_done), so the closed loop sees every frame at the
        # camera rate in sim time whatever the machine's load. A perception node that does not
        # answer within perception_timeout (wall s) is waited for no more until it answers again.
        # 3 s: on a loaded 2-core machine gdc has missed 1 s a few times an episode (the
        # simulation then ran on without perception for ~0.5 s of sim time and the next poses
        # arrived in a burst, up to 0.9 s old).
        self.lockstep_perception = (
            bool(p("lockstep_perception", False).value) and self.mode == "lockstep"
        )
        self.perception_timeout = p("perception_timeout", 3.0).value
        scenario_name = p("scenario", "static").value
        if scenario_name not in SCENARIOS:
            raise ValueError(f"scenario must be one of {SCENARIOS}, got '{scenario_name}'")
        seed = int(p("seed", 0).value)
        self.scenario = make_scenario(scenario_name, seed)
        self._drop_rng = np.random.default_rng((seed, 17))

        self.sim = Simulation(config)
        self.sim.reset(self.scenario.layout)
        self.rejected_commands = dict.fromkeys(COMMAND_GROUPS, 0)
        self.steps = 0
        self._answered: set[str] = set()
        self._next_camera = 0.0
        self._next_ground_truth = 0.0
        self._awaiting_frame: float | None = None  # stamp of the frame perception still owes
        self._awaiting_since = 0.0
        self._perception_present = True
        self.perception_timeouts = 0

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
            f"sim_bridge up: mode={self.mode}, scenario={scenario_name}, "
            f"physics {1 / config.physics_dt:.0f} Hz, control {1 / config.control_dt:.0f} Hz, "
            f"camera {'%.1f Hz' % (1 / self.camera_period) if self.camera_enabled else 'off'}"
        )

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
        self._answered.add(group)

    def _on_frame_done(self, msg: Header) -> None:
        if not self._perception_present:
            self._perception_present = True
            self.get_logger().info("lockstep: perception answers again; waiting for it per frame")
        if (
            self._awaiting_frame is not None
            and abs(stamp_seconds(msg.stamp) - self._awaiting_frame) < 1e-6
        ):
            self._awaiting_frame = None

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        self.sim.reset()
        self._answered.clear()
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
        self._answered.clear()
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
        if self.lockstep_perception and self._perception_present:
            self._awaiting_frame = stamp_seconds(stamp)
            self._awaiting_since = time.monotonic()
        optical = names.CAMERA_OPTICAL_FRAME
        self.color_pub.publish(numpy_to_image(frame.rgb, "rgb8", frame_id=optical, stamp=stamp))
        self.depth_pub.publish(
            numpy_to_image(frame.depth_mm(), "16UC1", frame_id=optical, stamp=stamp)
        )
        info = camera_info(
            frame.fx,
            frame.fy,
            frame.cx,
            frame.cy,
            self.sim.config.camera_width,
            self.sim.config.camera_height,
        )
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
        if self._awaiting_frame is not None:
            if time.monotonic() - self._awaiting_since <= self.perception_timeout:
                return False
            self.perception_timeouts += 1
            self._perception_present = False
            self._awaiting_frame = None
            self.get_logger().warning(
                f"lockstep: no /gdc/frame_done within {self.perception_timeout:.1f} s; "
                "not waiting for perception until it answers again",
                throttle_duration_sec=5.0,
            )
        return all(c in self._answered for c in self.lockstep_controllers)

    def run(self, executor: SingleThreadedExecutor) -> None:
        """Main loop: lockstep or real-time pacing; callbacks are served in between."""
        dt = self.sim.config.control_dt
        self.publish_state()
        waiting_since = time.monotonic()
        next_wall = time.monotonic() + dt
        while rclpy.ok(context=self.context):
            if self.mode == "lockstep":
                if self.lockstep_ready():
                    self.advance()
                    waiting_since = time.monotonic()
                    executor.spin_once(timeout_sec=0.0)  # serve requests between steps
                    continue
                executor.spin_once(timeout_sec=0.05)
                if self.lockstep_ready():
                    continue
                missing = sorted(set(self.lockstep_controllers) - self._answered)
                if missing and time.monotonic() - waiting_since > self.lockstep_timeout:
                    self.get_logger().warning(
                        f"lockstep: no answer from {missing}; publishing the state again",
                        throttle_duration_sec=5.0,
                    )
                    self.publish_state()
                    waiting_since = time.monotonic()
            else:
                now = time.monotonic()
                if now < next_wall:
                    executor.spin_once(timeout_sec=next_wall - now)
                    continue
                self.advance()
                next_wall += dt
                if now - next_wall > 0.25:  # far behind: don't try to catch up in a burst
                    next_wall = now + dt


def camera_info(fx: float, fy: float, cx: float, cy: float, width: int, height: int) -> CameraInfo:
    """CameraInfo of an undistorted pinhole camera (eq. 11's intrinsics)."""
    info = CameraInfo()
    info.width, info.height = int(width), int(height)
    info.distortion_model = "plumb_bob"
    info.d = [0.0] * 5
    info.k = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
    info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    info.p = [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return info


def _pose_msg(stamp: TimeMsg, position, quat_xyzw) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = names.WORLD_FRAME
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quat_xyzw)
    return msg


def main(args=None) -> None:
    rclpy.init(args=args)
    node = None
    try:
        node = SimBridgeNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        node.run(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # SIGINT shuts the context down between the loop's rclpy.ok() check and a publish: that
        # is a normal stop. Anything else is a real error.
        if rclpy.ok():
            raise
    except ValueError as exc:  # bad parameters: say which, exit non-zero, no traceback
        rclpy.logging.get_logger(names.SIM_BRIDGE_NODE).fatal(str(exc))
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.sim.close()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
