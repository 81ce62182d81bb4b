"""Leg Joint Controller node: PID + stance feed-forward for the 12 leg joints."""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException

from leg_joint_controller.feedforward import StanceFeedForward
from quadruped_grasp import names
from quadruped_grasp.joint_control import joint_type_group
from quadruped_grasp.joint_controller_node import JointControllerNode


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
    rclpy.init(args=args)
    node = None
    try:
        node = LegControllerNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
