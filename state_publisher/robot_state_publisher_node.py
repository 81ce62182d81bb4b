"""robot_state_publisher node: the URDF's frames on tf, as ROS's robot_state_publisher
publishes them (``state_publisher.robot_state``, ``quadruped_grasp.urdf_tree``).

- ``tf_static`` (transient local): one TFMessage with every fixed joint's transform, at start;
- ``tf``: the moving joints' transforms from ``joint_states``, stamped with the state's stamp,
  at ``publish_frequency`` Hz of the states' stamps;
- with ``publish_ground_truth`` (simulation only, off by default): ``world -> odom`` from the
  simulator's ground truth (``sim/base_pose``) and the legs' odometry (``odom``).

``odom -> base_link`` is leg_controller's (the odometry's estimator broadcasts it, as a legged
robot's state estimator and diff_drive_controller do). Not in the lockstep barrier: nothing
waits for this node.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage

from quadruped_grasp import names
from quadruped_grasp.frames import matrix_from_quaternion_xyzw
from quadruped_grasp.robot_model import robot_urdf_path
from quadruped_grasp.ros.entry import spin_node
from quadruped_grasp.ros.guarded_node import GuardedNode
from quadruped_grasp.ros.params import declare_config
from quadruped_grasp.ros.qos import LATEST, RELIABLE, STREAM, TF_QOS, TF_STATIC_QOS
from quadruped_grasp.ros.stamps import stamp_seconds, time_msg
from quadruped_grasp.ros.tf import tf_message
from quadruped_grasp.urdf_tree import UrdfTree
from state_publisher.params import StatePublisherConfig
from state_publisher.robot_state import GroundTruthOdom, JointStateFrames


def pose_of(position, orientation) -> pin.SE3 | None:
    """A geometry_msgs Pose's position and orientation as an SE3; None when not a pose."""
    try:
        o = orientation
        rotation = matrix_from_quaternion_xyzw((o.x, o.y, o.z, o.w))
    except ValueError:
        return None
    translation = np.array([position.x, position.y, position.z], dtype=float)
    return pin.SE3(rotation, translation) if np.all(np.isfinite(translation)) else None


class RobotStatePublisherNode(GuardedNode):
    def __init__(self, **node_kwargs):
        super().__init__(names.ROBOT_STATE_PUBLISHER_NODE, **node_kwargs)
        self.config = declare_config(self, StatePublisherConfig)
        description = self.config.robot_description or robot_urdf_path().read_text()
        self.tree = UrdfTree.from_urdf(description)
        rate = self.config.publish_frequency
        self.frames = JointStateFrames(self.tree, 1.0 / rate if rate > 0 else 0.0)
        self.last_rejection = ""
        self.tf_pub = self.create_publisher(TFMessage, names.TF, TF_QOS)
        self.static_pub = self.create_publisher(TFMessage, names.TF_STATIC, TF_STATIC_QOS)
        now = self.get_clock().now().to_msg()
        self.static_pub.publish(tf_message(self.tree.static_transforms(), now))
        self.create_subscription(JointState, names.JOINT_STATES, self._on_joint_state, LATEST)
        self.ground_truth = None
        self.rejected_poses = 0
        if self.config.publish_ground_truth:
            self.ground_truth = GroundTruthOdom()
            base_pose = names.SIM_BASE_POSE
            self.create_subscription(PoseStamped, base_pose, self._on_base_pose, RELIABLE)
            self.create_subscription(Odometry, names.ODOM, self._on_odom, STREAM)
        self.create_timer(
            1.0, self._publish_diagnostics, clock=RosClock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(
            f"{len(self.tree.fixed)} fixed and {len(self.tree.moving)} moving joints under "
            f"{self.tree.root}; tf at {rate:g} Hz of state time"
            + ("; world -> odom from the ground truth" if self.ground_truth else "")
        )

    def _on_joint_state(self, msg: JointState) -> None:
        out = self.frames.update(
            stamp_seconds(msg.header.stamp), msg.name, msg.position, msg.velocity
        )
        if isinstance(out, str):
            self.last_rejection = out
            self.get_logger().warning(
                f"joint state rejected ({self.frames.counters.rejected} so far): {out}",
                throttle_duration_sec=2.0,
            )
        elif out:
            self.publish_if_ok(self.tf_pub, tf_message(out, msg.header.stamp))

    def _on_base_pose(self, msg: PoseStamped) -> None:
        pose = pose_of(msg.pose.position, msg.pose.orientation)
        if pose is None:
            self.rejected_poses += 1
            return
        self._publish_ground_truth(
            self.ground_truth.ground_truth(stamp_seconds(msg.header.stamp), pose)
        )

    def _on_odom(self, msg: Odometry) -> None:
        pose = pose_of(msg.pose.pose.position, msg.pose.pose.orientation)
        if pose is None:
            self.rejected_poses += 1
            return
        self._publish_ground_truth(
            self.ground_truth.odometry(stamp_seconds(msg.header.stamp), pose)
        )

    def _publish_ground_truth(self, done) -> None:
        for t, transform in done:
            self.publish_if_ok(self.tf_pub, tf_message([transform], time_msg(t)))

    def _publish_diagnostics(self) -> None:
        c = self.frames.counters
        values = {
            "published": c.published,
            "rejected_joint_states": c.rejected,
            "late_joint_states": c.late,
            "last_rejection": self.last_rejection,
            "fixed_joints": len(self.tree.fixed),
            "moving_joints": len(self.tree.moving),
        }
        if self.ground_truth is not None:
            values["ground_truth_unpaired"] = self.ground_truth.pairs.dropped
            values["rejected_poses"] = self.rejected_poses
        self.report(
            f"{names.ROBOT_STATE_PUBLISHER_NODE}: frames",
            "publishing" if c.published else "no joint state yet",
            values,
            self.get_clock().now().to_msg(),
        )


def main(args: list[str] | None = None) -> None:
    spin_node(RobotStatePublisherNode, args)


if __name__ == "__main__":
    main()
