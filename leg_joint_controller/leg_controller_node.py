"""Leg Joint Controller node: PID + stance feed-forward for the 12 leg joints, and the legs'
odometry on ``odom`` (nav_msgs/Odometry, odom -> base_link) from the joint states and the IMU
(``quadruped_grasp.leg_odometry``: never ground truth), as a legged robot's state estimator
publishes it. All four feet are taken as in stance until a gait says otherwise (issue 18)."""

from __future__ import annotations

import numpy as np
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState

from joint_control.controller import joint_type_group
from joint_control.node import JointControllerNode
from leg_joint_controller.feedforward import StanceFeedForward
from quadruped_grasp import names
from quadruped_grasp.frames import matrix_from_quaternion_xyzw
from quadruped_grasp.joint_states import JointStateSelector
from quadruped_grasp.leg_kinematics import default_leg_geometry
from quadruped_grasp.leg_odometry import LegOdometry
from quadruped_grasp.qos import LATEST, RELIABLE
from quadruped_grasp.ros_entry import spin_node
from quadruped_grasp.ros_time import stamp_seconds
from quadruped_grasp.timeline import TickClock


class LegControllerNode(JointControllerNode):
    def __init__(self, **node_kwargs):
        super().__init__(
            names.LEG_CONTROLLER_NODE,
            names.LEG_JOINTS,
            joint_type_group,
            names.LEG_COMMANDS,
            names.LEG_TRAJECTORY,
            StanceFeedForward,
            **node_kwargs,
        )
        rate = self.declare_parameter(
            "odom_rate_hz",
            50.0,
            ParameterDescriptor(
                description="Hz (joint-state stamps) of the leg odometry on odom; 0 = off",
                read_only=True,
            ),
        ).value
        if not (isinstance(rate, int | float) and rate >= 0.0):
            raise ValueError(f"parameter 'odom_rate_hz' must be >= 0, got {rate!r}")
        self.odom_ticks = TickClock(1.0 / rate) if rate > 0 else None
        self.odometry = LegOdometry(default_leg_geometry())
        self._imu_orientation = None
        self._odom_select = JointStateSelector(names.LEG_JOINTS, names.ALL_JOINTS)
        if self.odom_ticks is not None:
            self.odom_pub = self.create_publisher(Odometry, names.ODOM, RELIABLE)
            self.create_subscription(Imu, names.IMU, self._on_imu, qos_profile_sensor_data)
            self.create_subscription(JointState, names.JOINT_STATES, self._on_odom_state, LATEST)

    def _on_imu(self, msg: Imu) -> None:
        o = msg.orientation
        q = (o.x, o.y, o.z, o.w)
        if all(np.isfinite(q)) and sum(v * v for v in q) > 0.5:  # finite, unit-ish
            self._imu_orientation = q

    def _on_odom_state(self, msg: JointState) -> None:
        if self._imu_orientation is None:
            return  # no orientation yet: the odometry needs the IMU
        t = stamp_seconds(msg.header.stamp)
        if not self.odom_ticks.due(t):
            return  # 3 states of 4 at 50 Hz: nothing to parse
        state = self._odom_select(msg.name, msg.position, msg.velocity)
        if isinstance(state, str):
            return  # the controller's own subscription counts and logs it
        s = self.odometry.update(t, state.all_positions, self._imu_orientation)
        out = Odometry()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = names.ODOM_FRAME
        out.child_frame_id = names.BASE_FRAME
        p = out.pose.pose.position
        p.x, p.y, p.z = (float(v) for v in s.position)
        o = out.pose.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in self._imu_orientation)
        v = out.twist.twist.linear  # REP-105: the twist in the child frame, base_link
        body = matrix_from_quaternion_xyzw(self._imu_orientation).T @ np.asarray(s.velocity)
        v.x, v.y, v.z = (float(c) for c in body)
        self.odom_pub.publish(out)


def main(args: list[str] | None = None) -> None:
    spin_node(LegControllerNode, args)


if __name__ == "__main__":
    main()
