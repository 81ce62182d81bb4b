"""The parameters both controllers share (``ControllerParams``; each controller's own extends
it: ``leg_joint_controller.params``, ``manipulator_joint_controller.params``) and their PID
gains per joint group, ``gains.<group>.<p|i|d|i_clamp>``."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from joint_control.goals import GoalConstraints
from joint_control.pid import AntiWindup, PidConfig, PidGains
from joint_control.timing import DelaySchedule
from joint_control.trajectory import TrajectoryLimits
from quadruped_grasp.params import param, param_map

GAIN_FIELDS = ("p", "i", "d", "i_clamp")
INITIAL_POSES = ("hold", "stand")
COMMAND_INTERFACES = ("drive", "effort")


def joint_type_group(joint: str) -> str:
    """Gains shared per joint type: ``lf_kfe`` -> ``kfe`` (the legs)."""
    return joint.rsplit("_", 1)[1]


def own_group(joint: str) -> str:
    """Every joint its own gains (the arm)."""
    return joint


def gains_from_flat(flat: Mapping[str, Any], groups: Sequence[str]) -> dict[str, PidGains]:
    """Per-group gains from ``gains.<group>.<p|i|d|i_clamp>``; p is required (no default: the
    gains' one source is config/*.yaml)."""
    gains = {}
    for group in groups:
        keys = [f"gains.{group}.{f}" for f in GAIN_FIELDS]
        if flat.get(keys[0]) is None:
            raise ValueError(f"missing parameter {keys[0]} (start with the config/*.yaml)")
        gains[group] = PidGains(*[float(flat.get(k) or 0.0) for k in keys])
    return gains


def gains_for_joints(
    joints: Sequence[str], groups: Mapping[str, PidGains], group_of: Callable[[str], str]
) -> list[PidGains]:
    """Per-joint gains from per-group gains (e.g. all ``*_kfe`` joints share ``kfe``)."""
    missing = sorted({group_of(j) for j in joints} - set(groups))
    if missing:
        raise ValueError(f"no gains for joint groups {missing}")
    return [groups[group_of(j)] for j in joints]


def gains_map(description: str, groups: Sequence[str]) -> dict:
    """The ``param_map`` metadata of a controller's ``gains`` field: ``gains.<group>.<p|i|d|i_clamp>``
    for each of ``groups``, p required, the others 0 when absent."""
    return param_map(
        f"{description}; no default (p required; i, d, i_clamp 0 when absent)",
        keys=tuple(sorted(groups)),
        leaves=GAIN_FIELDS,
        build=gains_from_flat,
    )


@dataclass(frozen=True)
class ControllerParams:
    """Parameters common to both controllers; a controller's own subclass gives ``gains`` its
    groups (:func:`gains_map`)."""

    gains: dict[str, PidGains] = field(default_factory=dict)
    command_interface: str = field(
        default="drive",
        metadata=param(
            "drive (position and velocity set-points, feed-forward, the drive's stiffness and "
            "damping: kp and kd run at the physics rate) | effort (the whole PID here)",
            choices=COMMAND_INTERFACES,
            read_only=True,
        ),
    )
    antiwindup: AntiWindup = field(
        default=AntiWindup.CONDITIONAL_INTEGRATION,
        metadata=param(
            "conditional_integration | back_calculation | none",
            choices=tuple(a.value for a in AntiWindup),
            read_only=True,
        ),
    )
    tracking_time_constant: float = field(
        default=0.0,
        metadata=param(
            "s, back_calculation only; 0 = control_toolbox's default", min=0.0, read_only=True
        ),
    )
    gravity_feedforward: bool = field(
        default=True, metadata=param("gravity / stance feed-forward on", read_only=True)
    )
    state_timeout: float = field(
        default=0.1,
        metadata=param("s (steady clock) without a usable /joint_states -> hold", min=1e-6),
    )
    initial_pose: str = field(
        default="hold",
        metadata=param(
            "hold (measured position) or stand (ramp to the standing pose)",
            choices=INITIAL_POSES,
            read_only=True,
        ),
    )
    initial_pose_duration: float = field(
        default=2.0,
        metadata=param("s, ramp duration for initial_pose: stand", min=1e-6, read_only=True),
    )
    state_publish_rate: float = field(
        default=50.0,
        metadata=param(
            "Hz (state stamps) of <controller>/controller_state (control_msgs/"
            "JointTrajectoryControllerState) and its aliases <controller>/controller_state/"
            "{reference,feedback,error} (JointState), as joint_trajectory_controller's "
            "state_publish_rate; 0 = off",
            min=0.0,
            read_only=True,
        ),
    )
    delay: DelaySchedule = DelaySchedule()
    trajectory_limits: TrajectoryLimits = TrajectoryLimits()
    constraints: GoalConstraints = GoalConstraints()

    def __post_init__(self) -> None:
        if not self.state_timeout > 0.0:
            raise ValueError("state_timeout must be > 0")
        if self.initial_pose not in INITIAL_POSES:
            raise ValueError(f"initial_pose must be one of {INITIAL_POSES}")
        if self.command_interface not in COMMAND_INTERFACES:
            raise ValueError(f"command_interface must be one of {COMMAND_INTERFACES}")
        if not self.initial_pose_duration > 0.0:
            raise ValueError("initial_pose_duration must be > 0")

    def pid_config(
        self, joints: Sequence[str], group_of: Callable[[str], str], effort_limit: np.ndarray
    ) -> PidConfig:
        return PidConfig.from_gains(
            gains_for_joints(joints, self.gains, group_of),
            effort_limit,
            self.antiwindup,
            self.tracking_time_constant,
        )
