"""The actions' logic without ROS: FollowJointTrajectory's tolerances, refusals and goal state
machine (joint_control.goals) over a JointController, the goal joints' hold
(References.hold_joints), and the gripper's one interface and its GripperCommand goal
(manipulator_joint_controller.gripper). test_actions drives the same through an ActionClient."""

from __future__ import annotations

import numpy as np
import pytest

from joint_control.controller import JointController
from joint_control.goals import (
    Ending,
    ErrorCode,
    GoalConstraints,
    GoalRequest,
    JointTolerance,
    refusal,
    resolve,
    start_goal,
)
from joint_control.pid import PidConfig, PidGains
from joint_control.references import References
from joint_control.trajectory import TrajectoryLimits
from manipulator_joint_controller.gripper import Gripper, GripperActionParams, GripperGoal
from quadruped_grasp import names
from quadruped_grasp.robot_model import JointLimits

JOINTS = ("a", "b")
DEFAULTS = GoalConstraints()


def limits(joints=JOINTS, velocity=(2.0, 4.0)) -> JointLimits:
    n = len(joints)
    lower, upper = np.array([-1.0, -2.0][:n]), np.array([1.0, 2.0][:n])
    effort = np.array([10.0, 20.0][:n])
    return JointLimits(tuple(joints), lower, upper, effort, np.array(velocity[:n]))


def controller(joints=JOINTS) -> JointController:
    lim = limits(joints)
    cfg = PidConfig.from_gains([PidGains(100.0, 0.0, 10.0, 0.0)] * len(joints), lim.effort)
    c = JointController(joints, lim, cfg)
    c.update(1.0, np.zeros(len(joints)), np.zeros(len(joints)))
    return c


def request(target=0.5, duration=1.0, joint="a", **kw) -> GoalRequest:
    return GoalRequest((joint,), (duration,), ((target,),), ((),), kw.pop("start_time", None), **kw)


def step(c: JointController, goal, t: float, q=None):
    """One state at ``t``: ``q`` measured (default: where the joints were)."""
    q = c.last_positions.copy() if q is None else np.asarray(q, dtype=float)
    c.update(t, q, None)
    return goal.update(t, c.reference, q, c.clock.last_velocities)


def test_error_codes_are_control_msgs_own():
    from control_msgs.action import FollowJointTrajectory

    for code in ErrorCode:
        assert getattr(FollowJointTrajectory.Result, code.name) == code.value


def test_a_goal_tolerance_overrides_erases_or_keeps_the_default():
    assert resolve(0.1, 0.3) == 0.3
    assert resolve(0.1, 0.0) == 0.1
    assert resolve(0.1, -1.0) == 0.0  # erased: not checked
    with pytest.raises(ValueError, match="illegal tolerance -0.5"):
        resolve(0.1, -0.5)


def test_goals_are_refused_with_joint_trajectory_controllers_codes():
    def code(req, newest=1.0):
        out = refusal(req, JOINTS, newest)
        return None if out is None else out.code

    assert code(request()) is None
    assert code(request(joint="c")) == ErrorCode.INVALID_JOINTS
    assert code(GoalRequest(("a", "a"), (1.0,), ((0.1, 0.1),), ((),), None)) == (
        ErrorCode.INVALID_JOINTS
    )
    assert code(GoalRequest((), (1.0,), ((),), ((),), None)) == ErrorCode.INVALID_JOINTS
    elsewhere = request(goal_tolerance=(JointTolerance("b", 0.1),))
    assert code(elsewhere) == ErrorCode.INVALID_JOINTS
    assert code(request(multi_dof=True)) == ErrorCode.INVALID_GOAL
    assert code(request(goal_time_tolerance=-1.0)) == ErrorCode.INVALID_GOAL
    assert code(request(start_time=5.0), newest=6.5) == ErrorCode.OLD_HEADER_TIMESTAMP
    assert code(request(start_time=5.0), newest=5.5) is None  # ends at 6 s: still to come
    reserved = refusal(request(joint="b"), JOINTS, 1.0, {"b": "b's own action"})
    assert reserved.code == ErrorCode.INVALID_JOINTS and "b: b's own action" in reserved.text


def test_a_refused_goal_starts_nothing():
    c = controller()
    illegal = request(path_tolerance=(JointTolerance("a", position=-3.0),))
    for req, code, text in (
        (illegal, ErrorCode.INVALID_GOAL, "path_tolerance of a: illegal tolerance -3"),
        (request(target=5.0), ErrorCode.INVALID_GOAL, "beyond its limits"),
        (request(joint="c"), ErrorCode.INVALID_JOINTS, "unknown joint names ['c']"),
    ):
        goal = start_goal(c, req, DEFAULTS)
        assert goal.done and goal.outcome.ending is Ending.ABORTED
        assert goal.outcome.code == code and text in goal.outcome.text
    assert not c.trajectory_active and c.reference.trajectory_serial == 0
    c.engage_estop()
    assert "e-stop" in start_goal(c, request(), DEFAULTS).outcome.text


def test_a_followed_goal_succeeds_at_its_end_within_its_goal_tolerance():
    c = controller()
    goal = start_goal(c, request(goal_tolerance=(JointTolerance("a", 0.01),)), DEFAULTS)
    assert not goal.done and goal.plan.goal.position.tolist() == [0.01]
    assert goal.plan.goal.velocity.tolist() == [DEFAULTS.stopped_velocity]
    assert step(c, goal, 1.5, q=[0.2, 0.0]) is None
    s = goal.sample
    assert s.t == 1.5 and s.desired_positions[0] == pytest.approx(0.25)
    assert s.error_positions[0] == pytest.approx(0.05) and s.actual_velocities[0] == 0.4
    assert step(c, goal, 2.0, q=[0.5, 0.0]) is None  # at the end, still moving at 0.6 rad/s
    outcome = step(c, goal, 2.005, q=[0.5, 0.0])
    assert (outcome.ending, outcome.code, outcome.hold) == (Ending.SUCCEEDED, 0, False)


def test_a_joint_off_its_path_ends_the_goal_and_its_joints_hold():
    c = controller()
    goal = start_goal(c, request(path_tolerance=(JointTolerance("a", 0.05),)), DEFAULTS)
    assert step(c, goal, 1.05, q=[0.0, 0.0]) is None  # 0.025 behind
    outcome = step(c, goal, 1.15, q=[0.0, 0.0])  # 0.075 behind
    assert outcome.code == ErrorCode.PATH_TOLERANCE_VIOLATED and outcome.hold
    assert "a position error 0.075 beyond its tolerance 0.05" in outcome.text
    c.hold_joints(goal.plan.indices)
    assert c.q_ref[0] == 0.0 and not c.trajectory_active


def test_a_goal_short_of_its_end_fails_after_goal_time_tolerance_or_waits_without_one():
    c = controller()
    tolerances = {"goal_tolerance": (JointTolerance("a", 0.01),), "path_tolerance": ()}
    goal = start_goal(c, request(goal_time_tolerance=0.3, **tolerances), DEFAULTS)
    short = [0.45, 0.0]
    for t in (1.5, 2.0, 2.2, 2.3):  # path unchecked (default 0); the end + 0.3 s
        assert step(c, goal, t, q=short) is None
    outcome = step(c, goal, 2.31, q=short)
    assert outcome.code == ErrorCode.GOAL_TOLERANCE_VIOLATED and outcome.hold
    assert "goal_time_tolerance 0.3 s" in outcome.text and "a position error 0.05" in outcome.text
    waits = start_goal(c, request(target=0.0, **tolerances), DEFAULTS)  # no goal time
    for t in (2.4, 3.4, 10.0):
        assert step(c, waits, t, q=[0.04, 0.0]) is None
    assert step(c, waits, 10.1, q=[0.005, 0.0]) is None  # within, still moving
    assert step(c, waits, 10.2, q=[0.005, 0.0]).ending is Ending.SUCCEEDED


def test_the_controllers_default_tolerances_apply_where_the_goal_gives_none():
    c = controller()
    defaults = GoalConstraints(path_position=0.02, goal_time=0.1)
    goal = start_goal(c, request(), defaults)
    assert goal.plan.path.position.tolist() == [0.02] and goal.plan.goal_time_tolerance == 0.1
    erased = start_goal(c, request(path_tolerance=(JointTolerance("a", -1.0),)), defaults)
    assert erased.plan.path.position.tolist() == [0.0]


def test_a_goal_is_preempted_by_a_newer_trajectory_and_aborted_by_a_hold():
    c = controller()
    first = start_goal(c, request(), DEFAULTS)
    step(c, first, 1.1)
    assert c.set_trajectory(["b"], [1.0], [[0.1]]) is None  # the topic's, another joint
    outcome = first.check_replaced(c.reference)
    assert outcome.code == ErrorCode.INVALID_GOAL and "preempted" in outcome.text
    second = start_goal(c, request(), DEFAULTS)
    step(c, second, 1.2)
    c.engage_estop()
    assert second.check_replaced(c.reference).code == ErrorCode.PATH_TOLERANCE_VIOLATED


def test_a_stamped_goal_waits_for_its_start_and_a_canceled_one_holds():
    c = controller()
    goal = start_goal(c, request(start_time=3.0), DEFAULTS)
    assert step(c, goal, 2.0) is None and goal.sample is None  # not in force yet
    assert step(c, goal, 3.5) is None and goal.sample.desired_positions[0] == pytest.approx(0.25)
    outcome = goal.cancel()
    assert (outcome.ending, outcome.hold) == (Ending.CANCELED, True)
    assert step(c, goal, 3.6) is outcome  # ended: nothing more


def test_holding_some_joints_keeps_the_others_references():
    r = References(JOINTS, limits(velocity=(np.inf, 1.0)), TrajectoryLimits())
    r.hold(np.zeros(2))
    r.set_joint_reference("b", 1.0)  # b ramps at 0.8 rad/s
    r.set_trajectory(["a"], [1.0], [[0.5]], None, None, 0.0)
    r.advance(0.5, 0.5)
    r.hold_joints(np.array([0]), np.array([0.1, 0.0]))
    assert r.q_ref[0] == 0.1 and r.qd_ref[0] == 0.0 and not r.trajectory_active
    assert r.aborted_serial == 1
    r.advance(1.0, 0.5)
    assert r.q_ref.tolist() == pytest.approx([0.1, 0.8])  # b went on ramping


# --- the gripper -----------------------------------------------------------------------------


def arm() -> JointController:
    joints = names.ARM_CONTROLLER_JOINTS
    n = len(joints)
    lim = JointLimits(joints, np.full(n, -1.0), np.full(n, 1.0), np.full(n, 400.0), np.full(n, 0.3))
    lim.lower[-1], lim.upper[-1] = 0.0, 0.15
    cfg = PidConfig.from_gains([PidGains(3000.0, 0.0, 40.0, 0.0)] * n, lim.effort)
    c = JointController(joints, lim, cfg)
    c.update(1.0, np.r_[np.zeros(n - 1), 0.15], None)
    return c


def test_every_gripper_command_goes_through_one_interface_with_its_grip_force():
    c = arm()
    gripper = Gripper(c, default_max_effort=200.0)
    g = gripper.index
    assert gripper.command(0.05, max_effort=80.0) == (None, True)
    assert c.pid.config.effort_limit[g] == 80.0 and gripper.serial == 1
    assert gripper.command(0.05, max_effort=500.0) == (None, True)  # capped
    assert c.pid.config.effort_limit[g] == 200.0
    assert gripper.command(0.06) == (None, False)  # 0: the default, unchanged
    reason, _ = gripper.command(0.05, max_effort=-1.0)
    assert "max_effort -1.0" in reason and gripper.serial == 3
    reason, _ = gripper.command(float("nan"))
    assert "non-finite" in reason and c.counters.rejected_gripper_commands == 2
    assert gripper.command(0.02, start_time=2.0)[0] is None  # stamped: from the state after 2 s
    c.update(1.01, c.last_positions, None)
    assert c.q_ref[g] == pytest.approx(0.15 - 0.24 * 0.01) and c.qd_ref[g] < 0.0  # to 0.06
    c.update(2.0, c.last_positions, None)
    assert c.q_ref[g] == pytest.approx(0.06)
    c.update(2.01, c.last_positions, None)
    assert c.q_ref[g] < 0.06  # the stamped command took over after its stamp: to 0.02
    position, _, effort = gripper.state()
    assert position == 0.15 and -200.0 <= effort < 0.0  # squeezing, within the grip force


def gripper_params(**kw) -> GripperActionParams:
    return GripperActionParams(**{"stall_timeout": 0.2, **kw})


def test_a_gripper_goal_reaches_its_position():
    goal = GripperGoal(0.05, 1, gripper_params())
    assert goal.update(1.0, 0.10, -0.2, -30.0, 1) is None
    assert goal.report.position == 0.10 and not goal.report.reached_goal
    assert goal.update(1.1, 0.0515, -0.05, -5.0, 1) == "succeeded"
    assert goal.report.reached_goal and not goal.report.stalled and goal.report.effort == -5.0


def test_a_gripper_goal_stalls_on_an_object_or_is_aborted_without_allow_stalling():
    for allow, ending in ((True, "succeeded"), (False, "aborted")):
        goal = GripperGoal(0.0, 1, gripper_params(allow_stalling=allow))
        assert goal.update(1.0, 0.05, -0.2, -10.0, 1) is None
        for t in (1.1, 1.2):  # stopped on the object, not long enough yet
            assert goal.update(t, 0.03, 0.0, -200.0, 1) is None
        assert goal.update(1.25, 0.03, 0.0, -200.0, 1) == ending
        assert goal.report.stalled and not goal.report.reached_goal


def test_a_gripper_goal_is_preempted_by_a_newer_command_and_can_be_canceled():
    goal = GripperGoal(0.0, 1, gripper_params())
    assert goal.check_replaced(1) is None
    assert goal.update(1.0, 0.05, 0.0, 0.0, 2) == "aborted" and "preempted" in goal.text
    other = GripperGoal(0.0, 3, gripper_params())
    other.cancel()
    assert other.ending == "canceled" and other.check_replaced(4) == "canceled"
