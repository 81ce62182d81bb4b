"""jtp_node: the Joint Trajectory Planner (paper section 3.3, Algorithm 1) on ROS topics.

Wiring only: `jtp_planner.planner.JointTrajectoryPlanner` decides everything. Subscribes
/gdc/grasp_pose (G_r in arm_base_link) and /joint_states; every ``1 / update_rate_hz`` of
joint-state time (their stamps: sim time in simulation) advances the plan; publishes the arm and
leg trajectories, the
gripper command, /jtp/visibility (eq. 16 angle, rad) and /jtp/phase (on change; transient local
so late subscribers get the current phase).
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from jtp_planner import planner as core
from jtp_planner.planner import JtpNodeConfig, TickClock
from quadruped_grasp import names
from quadruped_grasp.diagnostics import diagnostic_array
from quadruped_grasp.params import declare_config
from quadruped_grasp.qos import LATCHED, RELIABLE
from quadruped_grasp.robot_model import gripper_travel_for_opening
from quadruped_grasp.ros_entry import spin_node
from quadruped_grasp.ros_time import duration_msg, stamp_seconds, time_msg
from quadruped_grasp.wire import PlannerEvent, RejectionKind


def trajectory_msg(traj: core.JointTrajectory) -> JointTrajectory:
    """trajectory_msgs/JointTrajectory with header.stamp = the plan's start time."""
    msg = JointTrajectory()
    msg.header.stamp = time_msg(traj.start_time)
    msg.joint_names = list(traj.joint_names)
    for t, q in zip(traj.times_from_start, traj.positions, strict=True):
        msg.points.append(
            JointTrajectoryPoint(
                positions=[float(v) for v in q], time_from_start=duration_msg(float(t))
            )
        )
    return msg


class JtpNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__(names.JTP_NODE, **kwargs)
        node_config = declare_config(self, JtpNodeConfig)
        config = node_config.planner
        self.planner = core.JointTrajectoryPlanner(config)
        rate = node_config.update_rate_hz

        self.arm_pub = self.create_publisher(JointTrajectory, names.ARM_TRAJECTORY, RELIABLE)
        self.leg_pub = self.create_publisher(JointTrajectory, names.LEG_TRAJECTORY, RELIABLE)
        # The jaw as a stamped gripper trajectory (not /gripper/command): it takes effect at the
        # state after the one it answers, however fast it reaches the arm controller.
        self.gripper_pub = self.create_publisher(
            JointTrajectory, names.GRIPPER_TRAJECTORY, RELIABLE
        )
        self.visibility_pub = self.create_publisher(Float64, names.JTP_VISIBILITY, RELIABLE)
        self.phase_pub = self.create_publisher(String, names.JTP_PHASE, LATCHED)
        self.phase_event_pub = self.create_publisher(Header, names.JTP_PHASE_EVENT, LATCHED)
        self._handling = time_msg(0.0)  # the stamp of the message being handled
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, RELIABLE)
        self._state_sub = self.create_subscription(
            JointState, names.JOINT_STATES, self._on_joint_state, RELIABLE
        )
        self._pose_sub = self.create_subscription(
            PoseStamped, names.GDC_GRASP_POSE, self._on_grasp_pose, RELIABLE
        )
        self._connected = False
        # Algorithm 1's ticks follow the joint-state stamps (sim time in simulation, the
        # robot's clock on hardware): no timer, so the plan depends on the states it saw, not on
        # when a timer happened to fire.
        self.ticks = TickClock(1.0 / rate)
        self.ack_pub = (
            self.create_publisher(Header, names.LOCKSTEP_ACK, RELIABLE)
            if node_config.lockstep_ack
            else None
        )
        self.create_timer(
            1.0, self._publish_diagnostics, clock=RosClock(clock_type=ClockType.STEADY_TIME)
        )
        self._last_phase: str | None = None
        self._last_event: PlannerEvent | None = None
        self._last_failure: PlannerEvent | RejectionKind | None = None
        self.last_rejection = ""  # the reason of the last rejected grasp pose (also logged)
        self._publish_phase(self.planner.phase)
        self.get_logger().info(
            f"jtp up: FOV {config.plan.visibility.resolved_fov_deg:.1f} deg "
            f"({config.plan.visibility.fov_kind.value}), d_min {config.plan.d_min:.2f} m, "
            f"{config.plan.policy.alpha} waypoints, replan every "
            f"{config.plan.policy.waypoints_before_replan}"
        )

    # --- callbacks -----------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        self._handle_state(msg)
        if self.ack_pub is not None and self._wired():  # after all this state led to is out
            self.ack_pub.publish(Header(stamp=msg.header.stamp, frame_id=self.get_name()))

    def _wired(self) -> bool:
        """In lockstep time starts with jtp's first ack: not before gdc's poses reach it and its
        trajectories reach both controllers (a plan sent before would be lost)."""
        if not self._connected:
            self._connected = (
                self._pose_sub.get_publisher_count() > 0
                and self.arm_pub.get_subscription_count() > 0
                and self.leg_pub.get_subscription_count() > 0
                and self.gripper_pub.get_subscription_count() > 0
            )
        return self._connected

    def _handle_state(self, msg: JointState) -> None:
        self._handling = msg.header.stamp
        stamp = stamp_seconds(msg.header.stamp)
        out = self.planner.on_joint_state(msg.name, msg.position, stamp, msg.velocity)
        if out is not None:
            self._emit(out)
            if out.event is PlannerEvent.STATE_REJECTED:
                return
            if out.event is PlannerEvent.RESET:
                self.ticks = TickClock(self.ticks.period)
        if self.ticks.due(stamp):
            self._emit(self.planner.update(stamp))

    def _on_grasp_pose(self, msg: PoseStamped) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        self._handling = msg.header.stamp
        stamp = stamp_seconds(msg.header.stamp) or self._now()
        out = self.planner.on_grasp_pose(
            (p.x, p.y, p.z), (o.x, o.y, o.z, o.w), stamp, msg.header.frame_id
        )
        self._emit(out)
        if self.ack_pub is not None:  # the plan it led to is out
            self.ack_pub.publish(
                Header(stamp=msg.header.stamp, frame_id=self.get_name() + names.POSE_ACK_SUFFIX)
            )

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # --- outputs -------------------------------------------------------------------------
    def _emit(self, out: core.PlannerOutput) -> None:
        if out.arm_trajectory is not None:
            self.arm_pub.publish(trajectory_msg(out.arm_trajectory))
        if out.leg_trajectory is not None:
            self.leg_pub.publish(trajectory_msg(out.leg_trajectory))
        if out.gripper_command is not None:
            self.gripper_pub.publish(self._gripper_msg(float(out.gripper_command)))
        if out.visibility is not None and np.isfinite(out.visibility):
            self.visibility_pub.publish(Float64(data=float(out.visibility)))
        if out.reason:
            self._log(out)
        self._publish_phase(out.phase)

    def _gripper_msg(self, opening: float) -> JointTrajectory:
        """The jaw opening (m) as a one-point trajectory of gripper_joint (one finger's
        travel, half the opening), stamped with the newest joint state's time."""
        msg = JointTrajectory(joint_names=[names.GRIPPER_JOINT])
        stamp = self.planner.joints.stamp
        msg.header.stamp = time_msg(stamp if np.isfinite(stamp) else 0.0)
        msg.points.append(
            JointTrajectoryPoint(
                positions=[gripper_travel_for_opening(opening)], time_from_start=duration_msg(0.0)
            )
        )
        return msg

    def _log(self, out: core.PlannerOutput) -> None:
        """One line per new kind of event, repeats throttled (one call site per filter setting:
        rclpy refuses to change them); the kind comes from the event, never from the prose."""
        log = self.get_logger()
        kind = out.rejection or out.event
        if out.event in (PlannerEvent.FAILED, PlannerEvent.POSE_REJECTED):
            repeated = kind == self._last_failure
            self.last_rejection, self._last_failure = out.reason, kind
            if out.event is PlannerEvent.FAILED:
                if repeated:
                    log.error(f"grasp failed: {out.reason}", throttle_duration_sec=2.0)
                else:
                    log.error(f"grasp failed: {out.reason}")
            elif repeated:
                log.warning(
                    f"grasp pose rejected ({self.planner.stats.rejected_poses} so far): "
                    f"{out.reason}",
                    throttle_duration_sec=2.0,
                )
            else:
                log.warning(f"grasp pose rejected: {out.reason}")
        elif out.event is PlannerEvent.STATE_REJECTED:
            stats = self.planner.stats
            log.warning(
                f"{out.reason} ({stats.rejected_joint_states} rejected, "
                f"{stats.old_joint_states} old so far)",
                throttle_duration_sec=2.0,
            )
        elif out.event is PlannerEvent.RESET:
            self._last_event = out.event
            log.warning(out.reason)
        elif out.event != self._last_event:  # a new kind of event: always
            self._last_event = out.event
            log.info(out.reason)
        else:  # the same again (pose updates, replans): throttled
            log.info(out.reason, throttle_duration_sec=2.0)

    def _publish_phase(self, phase: core.Phase) -> None:
        if phase.value != self._last_phase:
            self._last_phase = phase.value
            self.phase_pub.publish(String(data=phase.value))
            self.phase_event_pub.publish(Header(stamp=self._handling, frame_id=phase.value))

    def _publish_diagnostics(self) -> None:
        stats = self.planner.stats
        values = {
            "phase": self.planner.phase.value,
            "plans": str(stats.plans),
            "rejected_poses": str(stats.rejected_poses),
            "ignored_poses": str(stats.ignored_poses),
            "outlier_poses": str(stats.outlier_poses),
            "failures": str(stats.failures),
            "rejected_joint_states": str(stats.rejected_joint_states),
            "old_joint_states": str(stats.old_joint_states),
            "time_resets": str(stats.time_resets),
            "last_rejection": self.last_rejection,
        }
        values.update({f"visibility_{k}": str(v) for k, v in vars(stats.visibility).items()})
        self.diagnostics_pub.publish(
            diagnostic_array(
                names.JTP_DIAGNOSTIC_STATUS,
                self.planner.phase.value,
                values,
                self.get_clock().now().to_msg(),
            )
        )


def main(args: list[str] | None = None) -> None:
    spin_node(JtpNode, args)


if __name__ == "__main__":
    main()
