"""Leg Joint Controller node: PID + stance feed-forward for the 12 leg joints."""

from __future__ import annotations

from joint_control.controller import joint_type_group
from joint_control.node import JointControllerNode
from leg_joint_controller.feedforward import StanceFeedForward
from quadruped_grasp import names
from quadruped_grasp.ros_entry import spin_node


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


def main(args: list[str] | None = None) -> None:
    spin_node(LegControllerNode, args)


if __name__ == "__main__":
    main()
