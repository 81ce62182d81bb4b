"""FollowJointTrajectory's goal, plain Python: its tolerances and its state machine, as ros2_control's
joint_trajectory_controller (JTC) runs them. ``joint_control.actions`` only converts the messages.

A goal names some of the controller's joints; those are the ones checked and reported (the
others keep their references: the gripper of the arm controller goes on squeezing). At every
joint state, once the goal's trajectory is in force:

- before its last point, each joint's error (reference - measured) must stay within the path
  tolerance (position, velocity): else ``PATH_TOLERANCE_VIOLATED`` and the goal's joints hold
  where they were measured;
- from its last point on, the goal succeeds once every joint is within the goal tolerance; past
  the end plus ``goal_time_tolerance`` (when that is > 0) it fails, ``GOAL_TOLERANCE_VIOLATED``,
  holding. A tolerance of 0 is not checked, as in JTC.

A goal's tolerance of 0 takes the controller's default (:class:`GoalConstraints`), -1 erases it
(not checked), another negative value is refused (``INVALID_GOAL``; JTC logs it and falls back
to its defaults). Joints unknown to the controller, in the trajectory or a tolerance, are
``INVALID_JOINTS``, and so are joints with an interface of their own (the arm controller's
gripper_joint: GripperCommand); a trajectory stamped to end before the newest joint state,
``OLD_HEADER_TIMESTAMP``. A newer trajectory (another goal's, or the topic's) preempts the goal:
aborted with ``INVALID_GOAL``, as JTC's ``preempt_active_goal``. A hold of the whole controller
(e-stop, stale joint states) aborts it too. Accelerations are not measured, so acceleration
tolerances are accepted and not checked (JTC: without an acceleration state interface). The
topic's trajectories have no goal and are not checked (JTC checks them against its defaults):
with the defaults, 0, the two agree.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from joint_control.controller import JointController
from joint_control.references import References
from quadruped_grasp.params import param

ERASE = -1.0  # JointTolerance: this tolerance is not checked, whatever the default


class ErrorCode(enum.IntEnum):
    """control_msgs/FollowJointTrajectory.Result's error codes."""

    SUCCESSFUL = 0
    INVALID_GOAL = -1
    INVALID_JOINTS = -2
    OLD_HEADER_TIMESTAMP = -3
    PATH_TOLERANCE_VIOLATED = -4
    GOAL_TOLERANCE_VIOLATED = -5


class Ending(enum.Enum):
    """How a goal ends, as its action status."""

    SUCCEEDED = "succeeded"
    ABORTED = "aborted"
    CANCELED = "canceled"


@dataclass(frozen=True)
class GoalConstraints:
    """The controller's default tolerances (JTC's ``constraints``), one value for all joints."""

    path_position: float = field(
        default=0.0,
        metadata=param(
            "rad (m for the gripper): default path tolerance of a FollowJointTrajectory goal "
            "(JTC's constraints.<joint>.trajectory); 0 = not checked",
            name="constraints.trajectory",
            min=0.0,
        ),
    )
    goal_position: float = field(
        default=0.0,
        metadata=param(
            "rad (m): default goal tolerance at the trajectory's end (JTC's "
            "constraints.<joint>.goal); 0 = not checked",
            name="constraints.goal",
            min=0.0,
        ),
    )
    stopped_velocity: float = field(
        default=0.01,
        metadata=param(
            "rad/s (m/s): default goal velocity tolerance, the joints stopped at the end "
            "(JTC's constraints.stopped_velocity_tolerance); 0 = not checked",
            name="constraints.stopped_velocity_tolerance",
            min=0.0,
        ),
    )
    goal_time: float = field(
        default=0.0,
        metadata=param(
            "s after the trajectory's end a goal may take to come within its goal tolerance "
            "(JTC's constraints.goal_time); 0 = no limit",
            name="constraints.goal_time",
            min=0.0,
        ),
    )
    action_monitor_rate: float = field(
        default=20.0,
        metadata=param(
            "Hz (steady clock) at which the action goals' feedback is sent and their end "
            "reported, as JTC's action_monitor_rate",
            min=0.1,
            read_only=True,
        ),
    )


@dataclass(frozen=True)
class JointTolerance:
    """One control_msgs/JointTolerance: 0 = the default, -1 = not checked."""

    name: str
    position: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0


@dataclass(frozen=True)
class Tolerances:
    """Per goal joint; 0 = not checked."""

    position: np.ndarray
    velocity: np.ndarray

    def violation(self, joints: Sequence[str], e_pos: np.ndarray, e_vel: np.ndarray) -> str | None:
        """Which joint is outside which tolerance, by how much; None when all are within."""
        for what, err, tol in (
            ("position", e_pos, self.position),
            ("velocity", e_vel, self.velocity),
        ):
            over = (tol > 0.0) & ~(np.abs(err) <= tol)  # a NaN error is outside too
            if np.any(over):
                j = int(np.argmax(over))
                return f"{joints[j]} {what} error {err[j]:.4g} beyond its tolerance {tol[j]:.4g}"
        return None


def resolve(default: float, given: float) -> float:
    """A tolerance from the goal's value over the controller's default (JointTolerance.msg)."""
    if given > 0.0:
        return float(given)
    if math.isclose(given, ERASE, abs_tol=1e-6):
        return 0.0
    if given == 0.0:
        return float(default)
    raise ValueError(f"illegal tolerance {given} (> 0, 0 = default or -1 = not checked)")


def goal_tolerances(
    joints: Sequence[str],
    given: Sequence[JointTolerance],
    default_position: float,
    default_velocity: float,
    which: str,
) -> Tolerances:
    """The tolerances of ``joints`` (a goal's), ``given`` resolved over the defaults; a
    ValueError names what is illegal."""
    position = np.full(len(joints), float(default_position))
    velocity = np.full(len(joints), float(default_velocity))
    index = {name: i for i, name in enumerate(joints)}
    for tol in given:
        i = index[tol.name]  # refusal() checked that the goal names it
        try:
            position[i] = resolve(position[i], tol.position)
            velocity[i] = resolve(velocity[i], tol.velocity)
            resolve(0.0, tol.acceleration)  # checked, not measured
        except ValueError as exc:
            raise ValueError(f"{which} of {tol.name}: {exc}") from None
    return Tolerances(position, velocity)


@dataclass(frozen=True)
class GoalRequest:
    """A FollowJointTrajectory goal without its messages."""

    joint_names: tuple[str, ...]
    times_from_start: tuple[float, ...]
    positions: tuple[tuple[float, ...], ...]
    velocities: tuple[tuple[float, ...], ...]
    start_time: float | None  # header.stamp; None (zero stamp): the next state
    path_tolerance: tuple[JointTolerance, ...] = ()
    goal_tolerance: tuple[JointTolerance, ...] = ()
    goal_time_tolerance: float = 0.0
    multi_dof: bool = False  # multi_dof_trajectory or component tolerances given


@dataclass(frozen=True)
class Outcome:
    ending: Ending
    code: ErrorCode
    text: str
    hold: bool = False  # the goal's joints are to hold where they were measured


@dataclass(frozen=True)
class Sample:
    """What a goal's feedback reports at one joint state (the goal's joints)."""

    t: float
    desired_positions: np.ndarray
    desired_velocities: np.ndarray
    actual_positions: np.ndarray
    actual_velocities: np.ndarray

    @property
    def error_positions(self) -> np.ndarray:
        return self.desired_positions - self.actual_positions

    @property
    def error_velocities(self) -> np.ndarray:
        return self.desired_velocities - self.actual_velocities


def refusal(
    request: GoalRequest,
    controller_joints: Sequence[str],
    newest_state: float | None,
    reserved: Mapping[str, str] | None = None,
) -> Outcome | None:
    """Why the goal is refused before the trajectory's own checks, or None. ``reserved``:
    joints of the controller that trajectories may not name, with the interface to use."""
    names = list(request.joint_names)
    elsewhere = sorted(set(names) & set(reserved or {}))
    if elsewhere:
        where = ", ".join(f"{j}: {reserved[j]}" for j in elsewhere)
        return aborted(ErrorCode.INVALID_JOINTS, f"commanded through their own interface ({where})")
    unknown = sorted(set(names) - set(controller_joints))
    tolerance_names = {t.name for t in request.path_tolerance + request.goal_tolerance}
    if not names or unknown or len(set(names)) != len(names):
        why = "no joint names" if not names else f"unknown joint names {unknown}"
        if names and not unknown:
            why = f"duplicated joint names in {names}"
        return aborted(
            ErrorCode.INVALID_JOINTS, f"{why} (this controller: {list(controller_joints)})"
        )
    if not tolerance_names <= set(names):
        extra = sorted(tolerance_names - set(names))
        return aborted(ErrorCode.INVALID_JOINTS, f"tolerances for joints {extra} not in the goal")
    if request.multi_dof:
        return aborted(
            ErrorCode.INVALID_GOAL,
            "multi-DOF trajectories and component tolerances are not supported",
        )
    if not math.isfinite(request.goal_time_tolerance) or request.goal_time_tolerance < 0.0:
        return aborted(ErrorCode.INVALID_GOAL, f"goal_time_tolerance {request.goal_time_tolerance}")
    if request.start_time is not None and request.times_from_start and newest_state is not None:
        end = request.start_time + request.times_from_start[-1]
        if end < newest_state:
            return aborted(
                ErrorCode.OLD_HEADER_TIMESTAMP,
                f"the trajectory ends at {end:.3f} s, before the newest joint state "
                f"({newest_state:.3f} s)",
            )
    return None


def aborted(code: ErrorCode, text: str, hold: bool = False) -> Outcome:
    return Outcome(Ending.ABORTED, code, text, hold)


@dataclass(frozen=True)
class GoalPlan:
    """A valid goal's joints (names, controller indices) and resolved tolerances."""

    joints: tuple[str, ...]
    indices: np.ndarray
    path: Tolerances
    goal: Tolerances
    goal_time_tolerance: float  # s; 0: no limit


def plan_goal(
    request: GoalRequest, controller_joints: Sequence[str], defaults: GoalConstraints
) -> GoalPlan | Outcome:
    """The goal's tolerances over the controller's defaults, or why they are illegal
    (``INVALID_GOAL``); ``request`` passed :func:`refusal`."""
    joints = tuple(request.joint_names)
    try:
        path = goal_tolerances(
            joints, request.path_tolerance, defaults.path_position, 0.0, "path_tolerance"
        )
        goal = goal_tolerances(
            joints,
            request.goal_tolerance,
            defaults.goal_position,
            defaults.stopped_velocity,
            "goal_tolerance",
        )
    except ValueError as exc:
        return aborted(ErrorCode.INVALID_GOAL, str(exc))
    index = {name: i for i, name in enumerate(controller_joints)}
    given = request.goal_time_tolerance
    goal_time = given if given > 0.0 else defaults.goal_time
    return GoalPlan(joints, np.array([index[n] for n in joints]), path, goal, goal_time)


class FollowGoal:
    """One goal: the trajectory of ``serial`` followed under its plan's tolerances (or a goal
    refused at once: ``plan`` None, its outcome set)."""

    def __init__(self, plan: GoalPlan | None, serial: int, outcome: Outcome | None = None):
        self.plan = plan
        self.serial = serial
        self.outcome = outcome
        self.sample: Sample | None = None  # the newest, for the feedback

    @property
    def done(self) -> bool:
        return self.outcome is not None

    def check_replaced(self, references: References) -> Outcome | None:
        """Preempted by a newer trajectory, or aborted by a hold of the controller."""
        if self.outcome is None:
            if references.trajectory_serial > self.serial:
                self.outcome = aborted(ErrorCode.INVALID_GOAL, "preempted by a newer trajectory")
            elif references.aborted_serial == self.serial:
                self.outcome = aborted(
                    ErrorCode.PATH_TOLERANCE_VIOLATED,
                    "the controller holds (e-stop, stale joint states or a fault)",
                )
        return self.outcome

    def update(
        self, t: float, references: References, q: np.ndarray, qd: np.ndarray
    ) -> Outcome | None:
        """The goal at the joint state at ``t`` (``q``, ``qd``: the controller's joints), once
        the references have taken that state in; its outcome once it ended."""
        if self.outcome is not None or self.check_replaced(references) is not None:
            return self.outcome
        end = references.end_time_of(self.serial)
        if end is None or self.plan is None:
            return None  # waiting for its start time
        plan, idx = self.plan, self.plan.indices
        s = Sample(
            t,
            references.q_ref[idx].copy(),
            references.qd_ref[idx].copy(),
            np.asarray(q, dtype=float)[idx],
            np.asarray(qd, dtype=float)[idx],
        )
        self.sample = s
        if t < end:
            why = plan.path.violation(plan.joints, s.error_positions, s.error_velocities)
            if why is not None:
                self.outcome = aborted(
                    ErrorCode.PATH_TOLERANCE_VIOLATED, f"path tolerance: {why}", hold=True
                )
            return self.outcome
        why = plan.goal.violation(plan.joints, s.error_positions, s.error_velocities)
        late = t - end
        if why is None:
            self.outcome = Outcome(Ending.SUCCEEDED, ErrorCode.SUCCESSFUL, "goal reached")
        elif plan.goal_time_tolerance > 0.0 and late > plan.goal_time_tolerance:
            self.outcome = aborted(
                ErrorCode.GOAL_TOLERANCE_VIOLATED,
                f"{late:.3f} s after the trajectory's end (goal_time_tolerance "
                f"{plan.goal_time_tolerance:g} s): {why}",
                hold=True,
            )
        return self.outcome

    def cancel(self) -> Outcome:
        """Canceled by its client: the goal's joints hold where they were measured."""
        self.outcome = Outcome(
            Ending.CANCELED,
            ErrorCode.SUCCESSFUL,
            "canceled: holding the measured position",
            hold=True,
        )
        return self.outcome


def start_goal(
    controller: JointController,
    request: GoalRequest,
    defaults: GoalConstraints,
    reserved: Mapping[str, str] | None = None,
) -> FollowGoal:
    """Check the goal, start its trajectory (the topic's checks: limits, sizes, e-stop) and
    return it to follow; a refused goal comes back with its outcome set."""
    outcome = refusal(request, controller.joints, controller.last_time, reserved)
    plan = outcome or plan_goal(request, controller.joints, defaults)
    if isinstance(plan, Outcome):
        return FollowGoal(None, -1, plan)
    reason = controller.set_trajectory(
        list(request.joint_names),
        list(request.times_from_start),
        [list(p) for p in request.positions],
        start_time=request.start_time,
        velocities=[list(v) for v in request.velocities],
    )
    if reason is not None:
        return FollowGoal(None, -1, aborted(ErrorCode.INVALID_GOAL, reason))
    return FollowGoal(plan, controller.reference.trajectory_serial)
