"""Manipulator Joint Controller node: PID + gravity feed-forward for the arm, and the gripper.

``/gripper/command`` (std_msgs/Float64) is the target opening in metres, 0 (closed) to
names.GRIPPER_MAX_OPENING_M; it is clamped, NaN is rejected, and gripper_joint (one finger's
travel) tracks half of it. ``gripper_max_effort`` caps the finger force: closing on an object
squeezes it with at most that force.
"""

from __future__ import annotations

from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from joint_control.node import JointControllerNode
from joint_control.params import own_group
from manipulator_joint_controller.feedforward import ArmGravityFeedForward
from manipulator_joint_controller.gripper import gripper_travel_for_opening, with_gripper_effort
from manipulator_joint_controller.params import ArmControllerParams
from quadruped_grasp import names
from quadruped_grasp.robot_model import JointLimits
from quadruped_grasp.ros.entry import spin_node
from quadruped_grasp.ros.qos import RELIABLE
from quadruped_grasp.ros.stamps import stamp_seconds


class ArmControllerNode(JointControllerNode):
    def __init__(self, **node_kwargs):
        super().__init__(
            names.ARM_CONTROLLER_NODE,
            names.ARM_CONTROLLER_JOINTS,
            own_group,
            names.ARM_COMMANDS,
            names.ARM_TRAJECTORY,
            ArmGravityFeedForward,
            ArmControllerParams,
            **node_kwargs,
        )
        self.create_subscription(Float64, names.GRIPPER_COMMAND, self._on_gripper, RELIABLE)
        self.create_subscription(
            JointTrajectory, names.GRIPPER_TRAJECTORY, self._on_gripper_trajectory, RELIABLE
        )

    def effort_limits(self, limits: JointLimits) -> JointLimits:
        return with_gripper_effort(limits, self.params.gripper_max_effort)

    def _on_gripper_trajectory(self, msg: JointTrajectory) -> None:
        """A gripper trajectory (gripper_joint only): its last point is the travel, reached at
        the finger's speed limit from the first state after header.stamp (zero: the next)."""
        reason = None
        if list(msg.joint_names) != [names.GRIPPER_JOINT]:
            reason = f"names {list(msg.joint_names)}, expected ['{names.GRIPPER_JOINT}']"
        elif not msg.points or len(msg.points[-1].positions) != 1:
            reason = "needs a last point with one position"
        if reason is None:
            # the travel, clamped to the finger's range (NaN stays NaN: refused below)
            travel = gripper_travel_for_opening(2.0 * float(msg.points[-1].positions[0]))
            start = stamp_seconds(msg.header.stamp)
            reason = self.controller.set_joint_reference_at(
                names.GRIPPER_JOINT, travel, start if start > 0.0 else None
            )
        else:
            self.counters.rejected_gripper_commands += 1
        if reason is not None:
            self.get_logger().warning(
                f"gripper trajectory rejected ({self.counters.rejected_gripper_commands} so "
                f"far): {reason}"
            )

    def _on_gripper(self, msg: Float64) -> None:
        # NaN stays NaN through the clamp and is rejected (and counted) by the controller.
        reason = self.controller.set_joint_reference(
            names.GRIPPER_JOINT, gripper_travel_for_opening(msg.data)
        )
        if reason is not None:
            self.get_logger().warning(
                f"gripper command {msg.data} rejected "
                f"({self.counters.rejected_gripper_commands} so far): {reason}"
            )


def main(args: list[str] | None = None) -> None:
    spin_node(ArmControllerNode, args)


if __name__ == "__main__":
    main()
