"""The gripper seen by the arm controller: opening in metres <-> gripper_joint, grip force, and
its one command interface (GripperCommand's goals, and the two topics as aliases of it).

Two symmetric fingers: gripper_joint is one finger's travel, the opening is twice that
(models/robot/sdu150_arm.xml; the mimic finger follows through an equality constraint).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from quadruped_grasp import names
from quadruped_grasp.params import param
from quadruped_grasp.robot_model import (  # noqa: F401 (re-exported: the gripper's API)
    JointLimits,
    gripper_travel_for_opening,
)

DEFAULT_GRIPPER_MAX_EFFORT = 200.0  # N per finger


def with_gripper_effort(limits: JointLimits, max_effort: float) -> JointLimits:
    """``limits`` with the gripper's effort limit lowered to the grip force ``max_effort``."""
    i = limits.names.index(names.GRIPPER_JOINT)
    effort = limits.effort.copy()
    if not 0.0 < max_effort <= effort[i]:
        raise ValueError(f"gripper_max_effort must be in (0, {effort[i]}] N, got {max_effort}")
    effort[i] = max_effort
    return dataclasses.replace(limits, effort=effort)


@dataclass(frozen=True)
class GripperActionParams:
    """GripperCommand's success and stall, as gripper_action_controller's parameters."""

    goal_tolerance: float = field(
        default=0.002,
        metadata=param(
            "m of gripper_joint travel: a GripperCommand goal within this of its position has "
            "reached it",
            name="gripper_goal_tolerance",
            min=0.0,
            min_open=True,
        ),
    )
    stall_velocity_threshold: float = field(
        default=0.001,
        metadata=param(
            "m/s: the finger slower than this, short of its goal, is not moving",
            name="gripper_stall_velocity_threshold",
            min=0.0,
        ),
    )
    stall_timeout: float = field(
        default=0.5,
        metadata=param(
            "s (joint-state time) the finger may not move short of its goal before the goal "
            "ends stalled (on an object)",
            name="gripper_stall_timeout",
            min=0.0,
        ),
    )
    allow_stalling: bool = field(
        default=True,
        metadata=param(
            "a stalled GripperCommand goal succeeds (a grasp stalls on its object); false: "
            "it is aborted, gripper_action_controller's default",
            name="gripper_allow_stalling",
        ),
    )


@dataclass(frozen=True)
class GripperReport:
    """GripperCommand's feedback and result."""

    position: float  # gripper_joint travel, m
    effort: float  # N, the finger's
    stalled: bool
    reached_goal: bool


class GripperGoal:
    """One GripperCommand goal (command ``serial`` of :class:`Gripper`), judged at each joint
    state: reached within the goal tolerance, or stalled once the finger stood still short of
    it for the stall timeout; a newer gripper command preempts it."""

    def __init__(self, target: float, serial: int, params: GripperActionParams):
        self.target = target
        self.serial = serial
        self.params = params
        self.report: GripperReport | None = None
        self.ending: str | None = None  # succeeded | aborted | canceled
        self.text = ""
        self._moved_at: float | None = None

    @property
    def done(self) -> bool:
        return self.ending is not None

    def _end(self, ending: str, text: str) -> str:
        self.ending, self.text = ending, text
        return ending

    def update(
        self, t: float, position: float, velocity: float, effort: float, serial: int
    ) -> str | None:
        """The goal at the state at ``t``; its ending once it ended."""
        if self.check_replaced(serial) is not None:
            return self.ending
        if self._moved_at is None or abs(velocity) > self.params.stall_velocity_threshold:
            self._moved_at = t
        reached = abs(position - self.target) < self.params.goal_tolerance
        stalled = not reached and t - self._moved_at > self.params.stall_timeout
        self.report = GripperReport(position, effort, stalled, reached)
        if reached:
            return self._end("succeeded", "reached")
        if stalled:
            allowed = self.params.allow_stalling
            return self._end("succeeded" if allowed else "aborted", "stalled short of the goal")
        return None

    def check_replaced(self, serial: int) -> str | None:
        """The goal's ending; a newer command (``serial``, the gripper's newest) preempts it."""
        if self.ending is None and serial != self.serial:
            self._end("aborted", "preempted by a newer gripper command")
        return self.ending

    def abort(self, why: str) -> None:
        self._end("aborted", why)

    def cancel(self) -> None:
        self._end("canceled", "canceled: holding the measured position")


class Gripper:
    """The one way the gripper is commanded: GripperCommand goals and the two topic aliases
    (``/gripper/command``, ``/gripper/joint_trajectory``) all call :meth:`command`, which
    numbers the commands so that a goal sees a newer one."""

    def __init__(self, controller, default_max_effort: float):
        self.controller = controller
        self.default_max_effort = default_max_effort
        self.index = controller.joints.index(names.GRIPPER_JOINT)
        self.serial = 0

    def command(
        self, travel: float, max_effort: float = 0.0, start_time: float | None = None
    ) -> tuple[str | None, bool]:
        """gripper_joint to ``travel`` (m, clamped to its range) at once (``start_time`` None)
        or from the first state after ``start_time`` (a stamped command), squeezing with at most ``max_effort`` N (0: the
        controller's ``gripper_max_effort``, which also caps it): (why it is refused or None,
        whether the grip force changed)."""
        if not (math.isfinite(max_effort) and max_effort >= 0.0):
            self.controller.counters.rejected_gripper_commands += 1
            return f"max_effort {max_effort} (>= 0 N; 0 = gripper_max_effort)", False
        c, joint = self.controller, names.GRIPPER_JOINT
        if start_time is None:
            reason = c.set_joint_reference(joint, travel)
        else:
            reason = c.set_joint_reference_at(joint, travel, start_time)
        if reason is not None:
            return reason, False
        self.serial += 1
        force = min(max_effort, self.default_max_effort) or self.default_max_effort
        return None, self.controller.set_effort_limit(names.GRIPPER_JOINT, force)

    def hold(self) -> None:
        """The finger stops where it was last measured (a canceled goal)."""
        self.serial += 1
        self.controller.hold_joints([self.index])

    def state(self) -> tuple[float, float, float] | None:
        """(position, velocity, effort) of the finger at the newest state, None before one."""
        c = self.controller
        if c.last_positions is None:
            return None
        i = self.index
        return (
            float(c.last_positions[i]),
            float(c.clock.last_velocities[i]),
            float(c.last_effort[i]),
        )
