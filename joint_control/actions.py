"""control_msgs on the controllers, where control_msgs is importable (a real ROS install, or the
one `make install` builds from its definitions: scripts/build_interfaces.sh). Wiring only: the
goals' logic is ``joint_control.goals`` (FollowJointTrajectory) and
``manipulator_joint_controller.gripper`` (GripperCommand), which the tests drive without ROS.

- ``<controller>/follow_joint_trajectory`` (control_msgs/FollowJointTrajectory), as
  ros2_control's joint_trajectory_controller serves it, so MoveIt can execute on these
  controllers: every goal is accepted and then followed at each joint state; a refused one
  ends at once, aborted with its error code (INVALID_JOINTS, INVALID_GOAL,
  OLD_HEADER_TIMESTAMP; JTC rejects those goals, and a rejected goal has no result to say
  why). Feedback (header, joint_names, desired, actual, error) and the end go out at
  ``action_monitor_rate`` (steady clock); a cancel holds the goal's joints where they were
  measured.
- ``<controller>/controller_state`` (control_msgs/JointTrajectoryControllerState): reference,
  feedback, error and output at ``state_publish_rate`` (``joint_control.node``).
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from dataclasses import dataclass

from joint_control.goals import Ending, FollowGoal, GoalRequest, JointTolerance, start_goal


def control_msgs_available() -> bool:
    return importlib.util.find_spec("control_msgs") is not None


@dataclass
class ActionEndpoint:
    """One action server and its goal entry: ``start`` takes the goal message and returns the
    session the execute callback follows (the fuzz calls it directly, as it calls the
    subscriptions' callbacks)."""

    name: str
    action_type: type
    start: Callable
    server: object


class Session:
    """What the execute callback follows for one goal: ``ending()`` (None while it runs, else
    succeeded | aborted | canceled), ``cancel()``, ``feedback()`` (a message, or None when
    nothing new), ``result()``."""

    def ending(self) -> str | None:
        raise NotImplementedError

    def cancel(self) -> None:
        raise NotImplementedError

    def feedback(self):
        raise NotImplementedError

    def result(self):
        raise NotImplementedError


async def _sleep(node, seconds: float) -> None:
    from rclpy.clock import Clock, ClockType
    from rclpy.task import Future

    done = Future()
    steady = Clock(clock_type=ClockType.STEADY_TIME)
    timer = node.create_timer(seconds, lambda: done.done() or done.set_result(None), clock=steady)
    try:
        await done
    finally:
        node.destroy_timer(timer)


def serve(node, action_type, name: str, start: Callable[[object], Session]) -> ActionEndpoint:
    """An action server on ``node`` that starts a session per goal and reports it at the
    node's ``action_monitor_rate`` until it ends; a cancel request is passed on to it."""
    from rclpy.action import ActionServer, CancelResponse

    period = 1.0 / node.params.constraints.action_monitor_rate
    start = node.guard(f"action {name}", start)  # an error in it: counted, the goal aborted

    async def execute(goal_handle):
        session = start(goal_handle.request)
        if session is None:
            goal_handle.abort()
            return action_type.Result()
        while session.ending() is None:
            await _sleep(node, period)
            if goal_handle.is_cancel_requested and session.ending() is None:
                session.cancel()
            feedback = session.feedback()
            if feedback is not None and goal_handle.is_active:
                goal_handle.publish_feedback(feedback)
        ending = session.ending()
        if ending == Ending.SUCCEEDED.value:
            goal_handle.succeed()
        elif ending == Ending.CANCELED.value:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return session.result()

    server = ActionServer(
        node,
        action_type,
        name,
        execute_callback=execute,
        cancel_callback=lambda _goal: CancelResponse.ACCEPT,
    )
    return ActionEndpoint(name, action_type, start, server)


def goal_request(goal) -> GoalRequest:
    """A FollowJointTrajectory goal message as plain values."""
    from quadruped_grasp.ros.stamps import stamp_seconds

    def tolerances(msgs) -> tuple[JointTolerance, ...]:
        return tuple(
            JointTolerance(t.name, float(t.position), float(t.velocity), float(t.acceleration))
            for t in msgs
        )

    trajectory = goal.trajectory
    start = stamp_seconds(trajectory.header.stamp)
    multi = goal.multi_dof_trajectory
    return GoalRequest(
        joint_names=tuple(trajectory.joint_names),
        times_from_start=tuple(stamp_seconds(p.time_from_start) for p in trajectory.points),
        positions=tuple(tuple(p.positions) for p in trajectory.points),
        velocities=tuple(tuple(p.velocities) for p in trajectory.points),
        start_time=start if start > 0.0 else None,
        path_tolerance=tolerances(goal.path_tolerance),
        goal_tolerance=tolerances(goal.goal_tolerance),
        goal_time_tolerance=stamp_seconds(goal.goal_time_tolerance),
        multi_dof=bool(
            multi.joint_names
            or multi.points
            or goal.component_path_tolerance
            or goal.component_goal_tolerance
        ),
    )


class FollowSession(Session):
    """A FollowJointTrajectory goal of a JointControllerNode (``node.goal`` is the newest,
    which the node updates at each joint state)."""

    def __init__(self, node, goal: FollowGoal):
        self.node = node
        self.goal = goal
        self._sent = None  # the sample last sent as feedback

    def ending(self) -> str | None:
        outcome = self.goal.check_replaced(self.node.controller.reference)
        return None if outcome is None else outcome.ending.value

    def cancel(self) -> None:
        self.goal.cancel()
        self.node.controller.hold_joints(self.goal.plan.indices)

    def feedback(self):
        from control_msgs.action import FollowJointTrajectory

        from quadruped_grasp.ros.stamps import time_msg

        s = self.goal.sample
        if s is None or s is self._sent:
            return None
        self._sent = s
        fb = FollowJointTrajectory.Feedback(joint_names=list(self.goal.plan.joints))
        fb.header.stamp = time_msg(s.t)
        for point, (pos, vel) in (
            (fb.desired, (s.desired_positions, s.desired_velocities)),
            (fb.actual, (s.actual_positions, s.actual_velocities)),
            (fb.error, (s.error_positions, s.error_velocities)),
        ):
            point.positions, point.velocities = pos.tolist(), vel.tolist()
        return fb

    def result(self):
        from control_msgs.action import FollowJointTrajectory

        outcome = self.goal.outcome
        return FollowJointTrajectory.Result(error_code=int(outcome.code), error_string=outcome.text)


def follow_joint_trajectory_server(node) -> ActionEndpoint:
    """``<controller>/follow_joint_trajectory`` of a JointControllerNode."""
    from control_msgs.action import FollowJointTrajectory

    def start(goal_msg) -> FollowSession:
        request = goal_request(goal_msg)
        goal = start_goal(node.controller, request, node.params.constraints, node.reserved_joints)
        outcome = goal.outcome
        if outcome is None:
            node.goal = goal
            node.get_logger().info(f"FollowJointTrajectory goal accepted: {goal.plan.joints}")
        else:
            node.get_logger().warning(
                f"FollowJointTrajectory goal refused ({outcome.code.name}): {outcome.text}"
            )
        return FollowSession(node, goal)

    return serve(node, FollowJointTrajectory, f"{node.get_name()}/follow_joint_trajectory", start)
