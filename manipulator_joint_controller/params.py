"""The arm controller's parameters: the shared ones, the gains per joint, the grip force."""

from __future__ import annotations

from dataclasses import dataclass, field

from joint_control.params import ControllerParams, gains_map
from joint_control.pid import PidGains
from manipulator_joint_controller.gripper import DEFAULT_GRIPPER_MAX_EFFORT, GripperActionParams
from quadruped_grasp import names
from quadruped_grasp.params import param


@dataclass(frozen=True)
class ArmControllerParams(ControllerParams):
    """``ControllerParams`` with a set of gains per arm joint and the gripper's force limit."""

    gains: dict[str, PidGains] = field(
        default_factory=dict,
        metadata=gains_map(
            "PID gains per arm joint and gripper_joint", names.ARM_CONTROLLER_JOINTS
        ),
    )
    gripper_max_effort: float = field(
        default=DEFAULT_GRIPPER_MAX_EFFORT,
        metadata=param(
            "N per finger: the grip force; at most the finger's effort limit in the robot "
            "description",
            min=0.0,
            min_open=True,
        ),
    )
    gripper_action: GripperActionParams = GripperActionParams()
