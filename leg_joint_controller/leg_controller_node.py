"""Leg Joint Controller node: PID + stance feed-forward for the 12 leg joints; walking from
``cmd_vel`` (geometry_msgs/Twist, or TwistStamped with ``cmd_vel_stamped``: the crawl,
``leg_joint_controller.walking``; a command older than ``cmd_vel_timeout`` of joint-state time
stops it; a stamped one takes effect at the first state after its stamp, see
``leg_joint_controller.stamped_command``); and the legs' odometry on ``odom``
(nav_msgs/Odometry, odom -> base_link) from the joint states, the IMU and the gait's stance
set (``quadruped_grasp.leg_odometry``: never ground truth), as a legged robot's state
estimator publishes it: with the IMU's angular velocity, covariances from ``OdometryNoise``, and
(``enable_odom_tf``) the same pose as ``odom -> base_link`` on ``tf``.

While the gait walks, leg trajectories (jtp's squat) are rejected with that reason; while a
trajectory runs, under e-stop or a hold, velocity commands are rejected (counted, logged)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage

from joint_control.node import JointControllerNode
from joint_control.params import joint_type_group
from leg_joint_controller.feedforward import StanceFeedForward
from leg_joint_controller.params import LegControllerParams
from leg_joint_controller.stamped_command import StampedCommands
from leg_joint_controller.walking import WalkConfig, Walker, drive
from quadruped_grasp import names
from quadruped_grasp.frames import matrix_from_quaternion_xyzw, unit_quaternion_xyzw
from quadruped_grasp.leg_kinematics import default_leg_geometry
from quadruped_grasp.leg_odometry import LegOdometry, OdometryNoise
from quadruped_grasp.ros.entry import spin_node
from quadruped_grasp.ros.qos import IMU_RELIABLE, RELIABLE, STREAM, TF_QOS
from quadruped_grasp.ros.stamps import stamp_seconds
from quadruped_grasp.ros.tf import transform_stamped
from quadruped_grasp.standing import standing_com_xy
from quadruped_grasp.timeline import StampPairs, TickClock


class LegControllerNode(JointControllerNode):
    def __init__(self, **node_kwargs):
        super().__init__(
            names.LEG_CONTROLLER_NODE,
            names.LEG_JOINTS,
            joint_type_group,
            names.LEG_COMMANDS,
            names.LEG_TRAJECTORY,
            StanceFeedForward,
            LegControllerParams,
            **node_kwargs,
        )
        rate = self.params.odom_rate_hz
        self.odom_ticks = TickClock(1.0 / rate) if rate > 0 else None
        self.walker = Walker(
            default_leg_geometry(),
            standing_com_xy(self.robot),
            WalkConfig(
                cmd_timeout=self.params.cmd_vel_timeout, drives_close_loop=self.drive_interface
            ),
        )
        self._last_state_time: float | None = None
        self.stamped = None
        if self.params.cmd_vel_stamped:
            self.stamped = StampedCommands(horizon=self.params.cmd_vel_timeout)
            self.ack_pub = self.create_publisher(Header, names.LOCKSTEP_ACK, RELIABLE)
            self.create_subscription(
                TwistStamped, names.CMD_VEL, self._on_cmd_vel_stamped, RELIABLE
            )
        else:
            self.create_subscription(Twist, names.CMD_VEL, self._on_cmd_vel, RELIABLE)
        self.odometry = LegOdometry(
            default_leg_geometry(), height_from_feet=self.params.odom_height_from_feet
        )
        self.odometry_noise = OdometryNoise()
        self.rejected_imu = 0
        # Each odometry state (50 Hz of stamps, from the controller's own subscription: none is
        # lost) with the IMU sample of its stamp, whichever arrives first: the estimate does not
        # depend on how the two topics' deliveries interleave (lockstep stays deterministic).
        self._odom_pairs = StampPairs()
        if self.odom_ticks is not None:
            self.odom_pub = self.create_publisher(Odometry, names.ODOM, STREAM)
            self.tf_pub = None
            if self.params.enable_odom_tf:
                self.tf_pub = self.create_publisher(TFMessage, names.TF, TF_QOS)
            reliable = self.params.imu_reliability == "reliable"
            imu_qos = IMU_RELIABLE if reliable else qos_profile_sensor_data
            self.create_subscription(Imu, names.IMU, self._on_imu, imu_qos)

    # --- walking ----------------------------------------------------------------------------
    def _on_cmd_vel(self, msg: Twist) -> None:
        self._command((msg.linear.x, msg.linear.y, msg.angular.z), self._last_state_time)

    def _on_cmd_vel_stamped(self, msg: TwistStamped) -> None:
        # Every one received is acknowledged (a refused one too: the bridge counts arrivals).
        self.ack_pub.publish(Header(stamp=msg.header.stamp, frame_id=names.CMD_VEL_RECEIVED))
        t = msg.twist
        values = (t.linear.x, t.linear.y, t.angular.z)
        reason = self.stamped.receive(
            stamp_seconds(msg.header.stamp), values, self._last_state_time
        )
        if reason is not None:
            self.walker.counters.rejected_commands += 1
            self.get_logger().warning(reason, throttle_duration_sec=1.0)

    def _command(self, values: tuple[float, float, float], now: float | None) -> None:
        ctl = self.controller
        reason = None
        if ctl.estop_engaged:
            reason = "e-stop engaged"
        elif self.stale:
            reason = "holding: no usable /joint_states"
        elif not ctl.has_state:
            reason = "no joint state received yet"
        elif ctl.trajectory_active and not self.walker.walking and any(values):
            reason = "a leg trajectory is running"
        if reason is not None:
            self.walker.counters.rejected_commands += 1
        else:
            reason = self.walker.command(*values, now=now)
        if reason is not None:
            self.get_logger().warning(
                f"cmd_vel rejected ({self.walker.counters.rejected_commands} so far): {reason}",
                throttle_duration_sec=1.0,
            )

    def before_update(self, t: float, state) -> None:
        if self.stamped is not None:
            if self._last_state_time is not None and t < self._last_state_time:
                self.stamped.clear()  # time went back (a reset): held commands are void
            for stamp, values in self.stamped.due(t):
                self._command(values, stamp)
        self._last_state_time = t
        step = drive(self.walker, self.controller, t)
        log = self.get_logger()
        if step.started:
            log.info(f"walking: cmd_vel {self.walker.cmd.round(3).tolist()}")
        if step.ended == "aborted":
            log.warning(f"walking aborted ({step.reason or 'a hold'}): holding")
        elif step.ended == "refused":
            log.error(f"walking stopped: the gait's reference was refused: {step.reason}")
        elif step.ended == "done":
            log.info("walking done: standing")

    def apply_trajectory(self, msg):
        if self.walker.walking:
            self.counters.rejected_trajectories += 1
            reason = "walking: the gait drives the legs (send a zero cmd_vel and wait)"
            self.get_logger().warning(
                f"trajectory rejected ({self.counters.rejected_trajectories} so far): {reason}"
            )
            return reason
        return super().apply_trajectory(msg)

    def on_hold(self, why: str) -> None:
        if self.walker.walking:
            self.walker.abort()
            self.get_logger().warning(f"walking aborted ({why})")
        if self.controller.feedforward is not None:
            self.controller.feedforward.stance = names.LEGS

    def extra_diagnostics(self) -> dict:
        w = self.walker
        c = w.counters
        return {
            "walking": w.walking,
            "cmd_vel": " ".join(f"{v:.3f}" for v in w.cmd),
            "cmd_vel_commands": c.commands,
            "cmd_vel_rejected": c.rejected_commands,
            "cmd_vel_timeouts": c.command_timeouts,
            "walks": c.walks,
            "steps": c.steps,
            "walks_aborted": c.aborted,
            "walk_speed_scale": f"{w.speed_scale:.2f}",
            "walk_slowed_periods": c.slowed,
            "stance": ",".join(sorted(w.stance)),
            "rejected_imu": self.rejected_imu,
            # odometry states with no IMU sample of their stamp (an update skipped)
            "odometry_unpaired": self._odom_pairs.dropped,
        }

    def _on_imu(self, msg: Imu) -> None:
        o = msg.orientation
        q = unit_quaternion_xyzw((o.x, o.y, o.z, o.w))
        if q is None:
            self.rejected_imu += 1
            self.get_logger().warning(
                f"IMU orientation rejected ({self.rejected_imu} so far): "
                f"({o.x}, {o.y}, {o.z}, {o.w}) is not a unit quaternion",
                throttle_duration_sec=2.0,
            )
            return
        w = msg.angular_velocity
        imu = (q, (w.x, w.y, w.z))
        for pair in self._odom_pairs.add(1, stamp_seconds(msg.header.stamp), imu):
            self._publish_odometry(*pair)

    def after_command(self, t, state, stamp) -> None:
        if self.odom_ticks is None or not self.odom_ticks.due(t):
            return  # 3 states of 4 at 50 Hz
        waiting = (stamp, dict(state.all_positions), frozenset(self.walker.stance))
        for pair in self._odom_pairs.add(0, t, waiting):
            self._publish_odometry(*pair)

    def _publish_odometry(self, t: float, waiting, imu) -> None:
        stamp, positions, stance = waiting
        orientation, gyro = imu
        s = self.odometry.update(t, positions, orientation, stance, gyro)
        out = Odometry()
        out.header.stamp = stamp
        out.header.frame_id = names.ODOM_FRAME
        out.child_frame_id = names.BASE_FRAME
        p = out.pose.pose.position
        p.x, p.y, p.z = (float(v) for v in s.position)
        o = out.pose.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in orientation)
        v = out.twist.twist.linear  # REP-105: the twist in the child frame, base_link
        body = matrix_from_quaternion_xyzw(orientation).T @ np.asarray(s.velocity)
        v.x, v.y, v.z = (float(c) for c in body)
        w = out.twist.twist.angular
        w.x, w.y, w.z = (float(c) for c in s.angular_velocity)
        out.pose.covariance = self.odometry_noise.pose_covariance(s).ravel().tolist()
        out.twist.covariance = self.odometry_noise.twist_covariance(s).ravel().tolist()
        self.odom_pub.publish(out)
        if self.tf_pub is not None:
            pose = pin.SE3(matrix_from_quaternion_xyzw(orientation), np.asarray(s.position))
            tf = transform_stamped(names.ODOM_FRAME, names.BASE_FRAME, pose, stamp)
            self.tf_pub.publish(TFMessage(transforms=[tf]))


def main(args: list[str] | None = None) -> None:
    spin_node(LegControllerNode, args)


if __name__ == "__main__":
    main()
