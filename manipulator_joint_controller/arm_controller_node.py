"""Manipulator Joint Controller node: PID + gravity feed-forward for the arm, and the gripper.

The gripper's interface is ``arm_controller/gripper_cmd`` (control_msgs/GripperCommand,
``manipulator_joint_controller.gripper_action``). Two topics are aliases of it, through the
same ``Gripper.command``: ``/gripper/command`` (std_msgs/Float64, the opening in metres, 0
(closed) to names.GRIPPER_MAX_OPENING_M, clamped; gripper_joint, one finger's travel, tracks
half of it) and ``/gripper/joint_trajectory`` (a trajectory of gripper_joint whose last point
is the travel, stamped: jtp's, so that it takes effect at a state its stamp fixes). NaN is
refused, and so are arm trajectories (the topic's, FollowJointTrajectory's) naming gripper_joint.
``gripper_max_effort`` caps the finger force: closing on an object squeezes it with at
most that force (a goal's ``max_effort`` may ask for less).
"""

from __future__ import annotations

from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from joint_control.actions import control_msgs_available
from joint_control.node import JointControllerNode
from joint_control.params import own_group
from manipulator_joint_controller.feedforward import ArmGravityFeedForward
from manipulator_joint_controller.gripper import (
    Gripper,
    GripperGoal,
    gripper_travel_for_opening,
    with_gripper_effort,
)
from manipulator_joint_controller.params import ArmControllerParams
from quadruped_grasp import names
from quadruped_grasp.joint_states import MeasuredState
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
        self.gripper = Gripper(self.controller, self.params.gripper_max_effort)
        self.reserved_joints[names.GRIPPER_JOINT] = (
            f"{names.ARM_CONTROLLER_NODE}/gripper_cmd (GripperCommand) or its aliases "
            f"/{names.GRIPPER_COMMAND}, /{names.GRIPPER_TRAJECTORY}"
        )
        self.gripper_goal: GripperGoal | None = None  # the newest GripperCommand goal
        self.create_subscription(Float64, names.GRIPPER_COMMAND, self._on_gripper, RELIABLE)
        self.create_subscription(
            JointTrajectory, names.GRIPPER_TRAJECTORY, self._on_gripper_trajectory, RELIABLE
        )
        if control_msgs_available():
            from manipulator_joint_controller.gripper_action import gripper_command_server

            self.action_servers.append(gripper_command_server(self))

    def effort_limits(self, limits: JointLimits) -> JointLimits:
        return with_gripper_effort(limits, self.params.gripper_max_effort)

    def after_command(self, t: float, state: MeasuredState, stamp) -> None:
        goal = self.gripper_goal
        if goal is not None and goal.update(t, *self.gripper.state(), self.gripper.serial):
            self.gripper_goal = None

    def command_gripper(
        self, travel: float, max_effort: float = 0.0, start_time: float | None = None
    ) -> str | None:
        """Every gripper command (the action's and the topics'): the refusal, logged, or None."""
        reason, force_changed = self.gripper.command(travel, max_effort, start_time)
        if force_changed and self.drive_interface:
            self.publish_drive_gains()
        if reason is not None:
            self.get_logger().warning(
                f"gripper command {travel} m rejected "
                f"({self.counters.rejected_gripper_commands} so far): {reason}"
            )
        return reason

    def _on_gripper_trajectory(self, msg: JointTrajectory) -> None:
        """A gripper trajectory (gripper_joint only): its last point is the travel, reached at
        the finger's speed limit from the first state after header.stamp (zero: the next)."""
        reason = None
        if list(msg.joint_names) != [names.GRIPPER_JOINT]:
            reason = f"names {list(msg.joint_names)}, expected ['{names.GRIPPER_JOINT}']"
        elif not msg.points or len(msg.points[-1].positions) != 1:
            reason = "needs a last point with one position"
        if reason is not None:
            self.counters.rejected_gripper_commands += 1
            self.get_logger().warning(
                f"gripper trajectory rejected ({self.counters.rejected_gripper_commands} so "
                f"far): {reason}"
            )
            return
        # the travel, clamped to the finger's range (NaN stays NaN: refused)
        travel = gripper_travel_for_opening(2.0 * float(msg.points[-1].positions[0]))
        # from the first state after its stamp (zero: the next state)
        self.command_gripper(travel, start_time=stamp_seconds(msg.header.stamp))

    def _on_gripper(self, msg: Float64) -> None:
        # NaN stays NaN through the clamp and is rejected (and counted) by the controller.
        self.command_gripper(gripper_travel_for_opening(msg.data))


def main(args: list[str] | None = None) -> None:
    spin_node(ArmControllerNode, args)


if __name__ == "__main__":
    main()
