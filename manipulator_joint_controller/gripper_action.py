"""``arm_controller/gripper_cmd`` (control_msgs/GripperCommand), as ros2_control's
gripper_action_controller serves it: the gripper's one documented interface. Wiring only: the
goal is ``manipulator_joint_controller.gripper.GripperGoal``, the command ``Gripper.command``.

``command.position`` is gripper_joint's position (one finger's travel, m: the joint's unit,
which MoveIt's gripper controller handle sends), clamped to its range; ``command.max_effort``
the grip force in N per finger (0: ``gripper_max_effort``, which also caps it). The goal ends
reached within ``gripper_goal_tolerance``, or stalled (the finger still for
``gripper_stall_timeout`` short of its goal: an object in the jaw; it succeeds with
``gripper_allow_stalling``). Feedback and result: position, effort, stalled, reached_goal. A
cancel holds the finger where it was measured; a newer gripper command (a goal, or either
topic alias) preempts the goal.
"""

from __future__ import annotations

import numpy as np

from joint_control.actions import ActionEndpoint, Session, serve
from manipulator_joint_controller.gripper import GripperGoal, GripperReport


class GripperSession(Session):
    def __init__(self, node, goal: GripperGoal):
        self.node = node
        self.goal = goal
        self._sent = None

    def ending(self) -> str | None:
        return self.goal.check_replaced(self.node.gripper.serial)

    def cancel(self) -> None:
        self.goal.cancel()
        self.node.gripper.hold()

    def _message(self, cls):
        r = self.goal.report or GripperReport(float("nan"), 0.0, False, False)
        return cls(
            position=r.position, effort=r.effort, stalled=r.stalled, reached_goal=r.reached_goal
        )

    def feedback(self):
        from control_msgs.action import GripperCommand

        if self.goal.report is None or self.goal.report is self._sent:
            return None
        self._sent = self.goal.report
        return self._message(GripperCommand.Feedback)

    def result(self):
        from control_msgs.action import GripperCommand

        return self._message(GripperCommand.Result)


def gripper_command_server(node) -> ActionEndpoint:
    """``<node>/gripper_cmd`` of the ArmControllerNode (``node.gripper``, ``node.gripper_goal``)."""
    from control_msgs.action import GripperCommand

    g = node.gripper.index
    lower, upper = node.controller.limits.lower[g], node.controller.limits.upper[g]

    def start(goal_msg) -> GripperSession:
        command = goal_msg.command
        target = float(np.clip(command.position, lower, upper))  # NaN stays NaN: refused
        reason = node.command_gripper(target, float(command.max_effort))
        goal = GripperGoal(target, node.gripper.serial, node.params.gripper_action)
        if reason is None:
            node.gripper_goal = goal
        else:
            goal.abort(reason)
        return GripperSession(node, goal)

    return serve(node, GripperCommand, f"{node.get_name()}/gripper_cmd", start)
