"""The leg controller's parameters: the shared ones, the gains per joint type, walking and
odometry."""

from __future__ import annotations

from dataclasses import dataclass, field

from joint_control.params import ControllerParams, gains_map, joint_type_group
from joint_control.pid import PidGains
from leg_joint_controller.walking import WalkConfig
from quadruped_grasp import names
from quadruped_grasp.params import param

IMU_RELIABILITIES = ("best_effort", "reliable")


@dataclass(frozen=True)
class LegControllerParams(ControllerParams):
    """``ControllerParams`` with the legs' gains (all four legs share one set per joint type)."""

    gains: dict[str, PidGains] = field(
        default_factory=dict,
        metadata=gains_map(
            "PID gains per joint group", {joint_type_group(j) for j in names.LEG_JOINTS}
        ),
    )
    odom_rate_hz: float = field(
        default=50.0,
        metadata=param(
            "Hz (joint-state stamps) of the leg odometry on odom; 0 = off",
            min=0.0,
            read_only=True,
        ),
    )
    odom_height_from_feet: bool = field(
        default=True,
        metadata=param(
            "the odometry's height over the feet down (flat ground), not integrated: integrated "
            "it drifts, 2 m in a real-time clear run (quadruped_grasp.leg_odometry)",
            read_only=True,
        ),
    )
    enable_odom_tf: bool = field(
        default=True,
        metadata=param(
            "also the odometry's pose as odom -> base_link on tf (diff_drive_controller's name)",
            read_only=True,
        ),
    )
    cmd_vel_timeout: float = field(
        default=WalkConfig.cmd_timeout,
        metadata=param(
            "s (joint-state time) a cmd_vel stays in force; then the gait stops",
            min=0.0,
            min_open=True,
            max=10.0,
            read_only=True,
        ),
    )
    cmd_vel_stamped: bool = field(
        default=False,
        metadata=param(
            "cmd_vel is geometry_msgs/TwistStamped (nav2's enable_stamped_cmd_vel): a command "
            "takes effect at the first joint state after its stamp, and each one received is "
            "acknowledged on /lockstep/ack; false: geometry_msgs/Twist, at once",
            read_only=True,
        ),
    )
    imu_reliability: str = field(
        default="best_effort",
        metadata=param(
            "/imu/data subscription QoS: best_effort (a robot's IMU driver, sensor-data QoS) | "
            "reliable (the simulator in lockstep: no sample lost)",
            choices=IMU_RELIABILITIES,
            read_only=True,
        ),
    )
