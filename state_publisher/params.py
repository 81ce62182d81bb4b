"""robot_state_publisher's parameters (the names of ROS's robot_state_publisher where they mean
the same)."""

from __future__ import annotations

from dataclasses import dataclass, field

from quadruped_grasp.params import param


@dataclass(frozen=True)
class StatePublisherConfig:
    robot_description: str = field(
        default="",
        metadata=param(
            "the URDF (XML text); '' = models/robot/sdu150.urdf, the one sim_bridge publishes "
            "on robot_description",
            read_only=True,
        ),
    )
    publish_frequency: float = field(
        default=50.0,
        metadata=param(
            "Hz (joint-state stamps) of the moving joints' transforms on tf; 0 = every state",
            min=0.0,
            read_only=True,
        ),
    )
    publish_ground_truth: bool = field(
        default=False,
        metadata=param(
            "also world -> odom on tf from the simulator's ground truth (sim/base_pose with "
            "odom): a view of the odometry's drift in simulation, never on a robot",
            read_only=True,
        ),
    )
