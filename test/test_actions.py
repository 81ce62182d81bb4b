"""control_msgs actions on the arm controller, driven through a real rclpy ActionClient, as MoveIt
drives joint_trajectory_controller and gripper_action_controller: FollowJointTrajectory's
success (with feedback), preemption, cancel, path and goal tolerance violations, refused goals;
GripperCommand reaching, stalling on an object, cancel; JointTrajectoryControllerState.

The joint states come from the test (a "plant" maps the controller's reference to the measured
positions: following it, standing still, or a finger stopped by an object); the goal logic
itself is tested without ROS in test_action_goals."""

from __future__ import annotations

import time

import numpy as np
import pytest
from control_msgs.action import FollowJointTrajectory, GripperCommand
from control_msgs.msg import JointTolerance
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from joint_control.actions import control_msgs_available
from manipulator_joint_controller.arm_controller_node import ArmControllerNode
from quadruped_grasp import names
from quadruped_grasp.ros.entry import make_executor
from quadruped_grasp.ros.qos import RELIABLE
from quadruped_grasp.ros.stamps import duration_msg, stamp_seconds, time_msg
from quadruped_grasp.standing import standing_joint_positions

pytestmark = pytest.mark.ros

POSE = standing_joint_positions()
PERIOD = 0.005  # s of state time between the states the test publishes
J1 = names.ARM_CONTROLLER_JOINTS.index("arm_joint_1")
G = names.ARM_CONTROLLER_JOINTS.index(names.GRIPPER_JOINT)
SUCCEEDED, CANCELED, ABORTED = 4, 5, 6  # action_msgs/GoalStatus
CODE = FollowJointTrajectory.Result


def _overrides():
    from pathlib import Path

    from rclpy.parameter import Parameter

    from quadruped_grasp.params import load_parameters_file

    flat = load_parameters_file(
        Path(__file__).parents[1] / "config" / "arm_controller.yaml", names.ARM_CONTROLLER_NODE
    )
    flat.pop("use_sim_time", None)
    return [Parameter(k, value=v) for k, v in flat.items()]


def follow(node, q):
    """The joints where the controller's reference is (perfect tracking)."""
    return node.controller.q_ref.copy()


def still(node, q):
    return q


class Rig:
    """The arm controller, a client node, the joint states and the clock they carry (one state
    per PERIOD of wall time too)."""

    def __init__(self, context, executor_kind: str = "single"):
        self.node = ArmControllerNode(context=context, parameter_overrides=_overrides())
        self.probe = Node("action_probe", context=context)
        if executor_kind == "single":
            self.executor = SingleThreadedExecutor(context=context)
        else:
            self.executor = make_executor(context)
        for n in (self.node, self.probe):
            self.executor.add_node(n)
        self.states = self.probe.create_publisher(JointState, names.JOINT_STATES, RELIABLE)
        self.follow = ActionClient(
            self.probe, FollowJointTrajectory, "arm_controller/follow_joint_trajectory"
        )
        self.gripper = ActionClient(self.probe, GripperCommand, "arm_controller/gripper_cmd")
        self.t = 100.0
        self.q = np.array([POSE[j] for j in names.ARM_CONTROLLER_JOINTS])
        self.plant = still
        assert self.follow.wait_for_server(timeout_sec=10)
        assert self.gripper.wait_for_server(timeout_sec=10)
        self.step(20)
        assert self.node.controller.has_state

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            if self.node.controller.q_ref is not None:
                self.q = self.plant(self.node, self.q)
            self.t += PERIOD
            q = {**POSE, **dict(zip(names.ARM_CONTROLLER_JOINTS, self.q, strict=True))}
            msg = JointState(name=list(names.ALL_JOINTS), position=[q[j] for j in names.ALL_JOINTS])
            msg.header.stamp = time_msg(self.t)
            self.states.publish(msg)
            # in real time: the goals are reported at action_monitor_rate of the steady clock.
            # One timeout for every call: rclpy's executor starts its scan afresh (tasks first)
            # when spin_once's arguments change, and the goals' tasks would starve the rest.
            deadline = time.monotonic() + PERIOD
            while time.monotonic() < deadline:
                self.executor.spin_once(timeout_sec=0.001)

    def until(self, future, steps: int = 1500):
        for _ in range(steps):
            if future.done():
                return future.result()
            self.step()
        raise AssertionError("no answer from the action server")

    def send(self, client, goal, feedback=None):
        handle = self.until(client.send_goal_async(goal, feedback_callback=feedback))
        assert handle.accepted
        return handle

    def close(self) -> None:
        self.follow.destroy()
        self.gripper.destroy()
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()


@pytest.fixture
def rig(rclpy_context):
    r = Rig(rclpy_context)
    try:
        yield r
    finally:
        r.close()


def arm_goal(target: float, duration: float, **tolerances) -> FollowJointTrajectory.Goal:
    goal = FollowJointTrajectory.Goal()
    goal.trajectory.joint_names = ["arm_joint_1"]
    point = JointTrajectoryPoint(positions=[POSE["arm_joint_1"] + target])
    point.time_from_start = duration_msg(duration)
    goal.trajectory.points = [point]
    for kind in ("path", "goal"):
        if f"{kind}_position" in tolerances:
            tol = JointTolerance(name="arm_joint_1", position=tolerances[f"{kind}_position"])
            setattr(goal, f"{kind}_tolerance", [tol])
    goal.goal_time_tolerance = duration_msg(tolerances.get("goal_time", 0.0))
    return goal


def test_action_servers_exist_exactly_where_control_msgs_does(rclpy_context):
    node = ArmControllerNode(context=rclpy_context, parameter_overrides=_overrides())
    try:
        assert control_msgs_available()
        assert [a.name for a in node.action_servers] == [
            "arm_controller/follow_joint_trajectory",
            "arm_controller/gripper_cmd",
        ]
    finally:
        node.destroy_node()


@pytest.mark.parametrize("executor_kind", ["single", "events"])
def test_a_goal_runs_to_success_with_feedback(rclpy_context, executor_kind):
    """On both executors (the nodes spin on the events one): the trajectory is followed,
    feedback names the goal's joints and carries desired, actual and error."""
    rig = Rig(rclpy_context, executor_kind)
    try:
        rig.plant = follow
        feedback = []
        handle = rig.send(
            rig.follow,
            arm_goal(0.05, 0.5, path_position=0.05, goal_position=0.01),
            lambda m: feedback.append(m.feedback),
        )
        res = rig.until(handle.get_result_async())
        assert res.status == SUCCEEDED
        assert res.result.error_code == CODE.SUCCESSFUL, res.result.error_string
        assert abs(rig.q[J1] - (POSE["arm_joint_1"] + 0.05)) < 0.01
        assert len(feedback) >= 3
        fb = feedback[len(feedback) // 2]
        assert list(fb.joint_names) == ["arm_joint_1"]
        assert 0.0 < fb.desired.positions[0] - POSE["arm_joint_1"] < 0.05
        assert fb.desired.velocities[0] == pytest.approx(0.1)  # 0.05 rad in 0.5 s
        error = fb.desired.positions[0] - fb.actual.positions[0]
        assert fb.error.positions[0] == pytest.approx(error)
        assert stamp_seconds(feedback[-1].header.stamp) > stamp_seconds(feedback[0].header.stamp)
    finally:
        rig.close()


def test_a_newer_goal_preempts_the_running_one(rig):
    rig.plant = follow
    first = rig.send(rig.follow, arm_goal(0.3, 2.0))
    rig.step(40)
    second = rig.send(rig.follow, arm_goal(-0.05, 0.3))
    res = rig.until(first.get_result_async())
    assert res.status == ABORTED and res.result.error_code == CODE.INVALID_GOAL
    assert "preempted" in res.result.error_string
    res = rig.until(second.get_result_async())
    assert res.status == SUCCEEDED and res.result.error_code == CODE.SUCCESSFUL
    assert rig.q[J1] == pytest.approx(POSE["arm_joint_1"] - 0.05, abs=0.01)


def test_a_canceled_goal_holds_where_the_joints_were_measured(rig):
    rig.plant = follow
    handle = rig.send(rig.follow, arm_goal(0.3, 2.0))
    rig.step(100)
    moved = rig.node.controller.q_ref[J1]
    assert moved > POSE["arm_joint_1"] + 0.05
    rig.until(handle.cancel_goal_async())
    res = rig.until(handle.get_result_async())
    assert res.status == CANCELED
    rig.step(50)
    held = rig.node.controller.q_ref[J1]
    assert held == pytest.approx(moved, abs=0.01)  # near where it was, no longer moving
    rig.step(50)
    assert rig.node.controller.q_ref[J1] == held and not rig.node.controller.trajectory_active


def test_a_joint_off_its_path_aborts_the_goal_and_holds(rig):
    """The joint does not move (the plant stands still): the error grows past the path
    tolerance while the trajectory runs."""
    handle = rig.send(rig.follow, arm_goal(0.3, 1.0, path_position=0.02))
    res = rig.until(handle.get_result_async())
    assert res.status == ABORTED and res.result.error_code == CODE.PATH_TOLERANCE_VIOLATED
    assert "arm_joint_1 position error" in res.result.error_string
    rig.step(20)
    assert rig.node.controller.q_ref[J1] == pytest.approx(POSE["arm_joint_1"])  # measured


def test_a_goal_short_of_its_end_fails_after_goal_time_tolerance(rig):
    start = rig.t
    handle = rig.send(
        rig.follow, arm_goal(0.05, 0.2, path_position=-1.0, goal_position=0.01, goal_time=0.3)
    )
    res = rig.until(handle.get_result_async())
    assert res.status == ABORTED and res.result.error_code == CODE.GOAL_TOLERANCE_VIOLATED
    assert "goal_time_tolerance 0.3" in res.result.error_string
    assert rig.t - start > 0.2 + 0.3
    assert rig.node.controller.q_ref[J1] == pytest.approx(POSE["arm_joint_1"])


def test_refused_goals_end_with_their_error_codes(rig):
    unknown = arm_goal(0.05, 0.5)
    unknown.trajectory.joint_names = ["lf_haa"]
    tolerance_elsewhere = arm_goal(0.05, 0.5)
    tolerance_elsewhere.path_tolerance = [JointTolerance(name="arm_joint_2", position=0.1)]
    illegal = arm_goal(0.05, 0.5, goal_position=-2.0)
    old = arm_goal(0.05, 0.5)
    old.trajectory.header.stamp = time_msg(rig.t - 2.0)
    too_far = arm_goal(10.0, 0.5)
    gripper = arm_goal(0.05, 0.5)
    gripper.trajectory.joint_names = [names.GRIPPER_JOINT]
    for goal, code in (
        (gripper, CODE.INVALID_JOINTS),
        (unknown, CODE.INVALID_JOINTS),
        (tolerance_elsewhere, CODE.INVALID_JOINTS),
        (illegal, CODE.INVALID_GOAL),
        (old, CODE.OLD_HEADER_TIMESTAMP),
        (too_far, CODE.INVALID_GOAL),
    ):
        res = rig.until(rig.send(rig.follow, goal).get_result_async())
        assert (res.status, res.result.error_code) == (ABORTED, code), res.result.error_string
        assert res.result.error_string
    assert not rig.node.controller.trajectory_active
    from trajectory_msgs.msg import JointTrajectory  # the topic refuses the gripper too

    topic = JointTrajectory(joint_names=["arm_joint_1", names.GRIPPER_JOINT])
    topic.points = [JointTrajectoryPoint(positions=[0.0, 0.1], time_from_start=duration_msg(1))]
    assert "gripper_cmd (GripperCommand)" in rig.node.apply_trajectory(topic)


def test_controller_state_is_joint_trajectory_controller_state(rig):
    from control_msgs.msg import JointTrajectoryControllerState

    got = []
    rig.probe.create_subscription(
        JointTrajectoryControllerState, "arm_controller/controller_state", got.append, RELIABLE
    )
    rig.plant = follow
    rig.send(rig.follow, arm_goal(0.2, 1.0))
    rig.step(60)
    assert got
    m = got[-1]
    assert list(m.joint_names) == list(names.ARM_CONTROLLER_JOINTS)
    reference, feedback = np.array(m.reference.positions), np.array(m.feedback.positions)
    np.testing.assert_allclose(m.error.positions, reference - feedback)
    assert m.reference.velocities[J1] == pytest.approx(0.2)
    assert list(m.output.positions) == pytest.approx(list(reference))  # the drive's set-points
    assert len(m.output.effort) == len(names.ARM_CONTROLLER_JOINTS)


def gripper_goal(position: float, max_effort: float = 0.0) -> GripperCommand.Goal:
    goal = GripperCommand.Goal()
    goal.command.position, goal.command.max_effort = position, max_effort
    return goal


def test_the_gripper_reaches_its_goal_with_the_grip_force_asked(rig):
    rig.plant = follow
    feedback = []
    handle = rig.send(rig.gripper, gripper_goal(0.05, 80.0), lambda m: feedback.append(m.feedback))
    assert rig.node.controller.pid.config.effort_limit[G] == 80.0
    res = rig.until(handle.get_result_async())
    r = res.result
    assert res.status == SUCCEEDED and r.reached_goal and not r.stalled
    assert r.position == pytest.approx(0.05, abs=0.002)
    assert feedback and 0.05 < feedback[0].position < 0.15
    rig.until(rig.send(rig.gripper, gripper_goal(0.15)).get_result_async())
    assert rig.node.controller.pid.config.effort_limit[G] == 200.0  # 0: gripper_max_effort


def test_the_gripper_stalls_on_an_object(rig):
    """Closing on an object 6 cm wide: the finger stops at 0.03 m of travel (the joint states
    stop there) short of its goal, squeezing."""

    def on_object(node, q):
        q = node.controller.q_ref.copy()
        q[G] = max(q[G], 0.03)
        return q

    rig.plant = on_object
    handle = rig.send(rig.gripper, gripper_goal(0.0))
    res = rig.until(handle.get_result_async())
    r = res.result
    assert res.status == SUCCEEDED and r.stalled and not r.reached_goal  # gripper_allow_stalling
    assert r.position == pytest.approx(0.03)
    assert -200.0 <= r.effort < -10.0  # closing, within gripper_max_effort


def test_a_canceled_gripper_goal_holds_the_finger(rig):
    rig.plant = follow
    handle = rig.send(rig.gripper, gripper_goal(0.0))
    rig.step(40)
    rig.until(handle.cancel_goal_async())
    res = rig.until(handle.get_result_async())
    assert res.status == CANCELED and not res.result.reached_goal
    rig.step(40)
    held = rig.node.controller.q_ref[G]
    assert 0.05 < held < 0.15
    rig.step(40)
    assert rig.node.controller.q_ref[G] == held


def test_a_gripper_topic_command_preempts_the_goal(rig):
    """/gripper/command is an alias of the same interface: it replaces a running goal."""
    from std_msgs.msg import Float64

    rig.plant = follow
    topic = rig.probe.create_publisher(Float64, names.GRIPPER_COMMAND, RELIABLE)
    handle = rig.send(rig.gripper, gripper_goal(0.0))
    rig.step(10)
    topic.publish(Float64(data=0.2))  # opening: travel 0.1
    res = rig.until(handle.get_result_async())
    assert res.status == ABORTED and not res.result.reached_goal
    rig.step(200)
    assert rig.node.controller.q_ref[G] == pytest.approx(0.1)
