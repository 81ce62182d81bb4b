"""control_msgs actions on the controllers, where control_msgs is importable (a real ROS install,
or the one `make install` builds from its definitions: scripts/build_interfaces.sh).

- ``<controller>/follow_joint_trajectory`` (control_msgs/FollowJointTrajectory), as
  ros2_control's joint_trajectory_controller serves it, so MoveIt can execute on these
  controllers: the goal's trajectory goes the topic's way (validated, limits, stamped start),
  ``TrajectoryGoal`` follows it to ``succeeded``, ``preempted`` (a newer trajectory) or
  ``aborted`` (e-stop, stale states); a cancel holds the measured position.
- ``arm_controller/gripper_cmd`` (control_msgs/GripperCommand), as gripper_action_controller:
  ``position`` is gripper_joint's travel (m), reached at the finger's speed limit; the goal
  ends reached, or stalled when the fingers stop on an object.
"""

from __future__ import annotations

import importlib.util

from joint_control.references import TrajectoryGoal

POLL_S = 0.02  # steady s between checks of a running goal
STALL_S = 0.3  # the finger still this long short of its goal: stalled (an object in the jaw)


def control_msgs_available() -> bool:
    return importlib.util.find_spec("control_msgs") is not None


async def _sleep(node, seconds: float) -> None:
    from rclpy.clock import Clock, ClockType
    from rclpy.task import Future

    done = Future()
    timer = node.create_timer(
        seconds,
        lambda: done.done() or done.set_result(None),
        clock=Clock(clock_type=ClockType.STEADY_TIME),
    )
    try:
        await done
    finally:
        node.destroy_timer(timer)


def follow_joint_trajectory_server(node) -> list:
    """The action servers of a JointControllerNode ([] without control_msgs)."""
    if not control_msgs_available():
        return []
    from control_msgs.action import FollowJointTrajectory
    from rclpy.action import ActionServer, CancelResponse

    async def execute(goal_handle):
        result = FollowJointTrajectory.Result()
        reason = node.apply_trajectory(goal_handle.request.trajectory)
        if reason is not None:
            result.error_code = FollowJointTrajectory.Result.INVALID_GOAL
            result.error_string = reason
            goal_handle.abort()
            return result
        references = node.controller.reference
        goal = TrajectoryGoal(references, references.trajectory_serial)
        while True:
            await _sleep(node, POLL_S)
            if goal_handle.is_cancel_requested:
                node.controller.safety.hold_measured()
                goal_handle.canceled()
                result.error_string = "canceled: holding the measured position"
                return result
            status = goal.status()
            if status == "succeeded":
                goal_handle.succeed()
                result.error_code = FollowJointTrajectory.Result.SUCCESSFUL
                return result
            if status != "running":
                goal_handle.abort()
                result.error_code = FollowJointTrajectory.Result.PATH_TOLERANCE_VIOLATED
                result.error_string = f"{status}: " + (
                    "a newer trajectory replaced it"
                    if status == "preempted"
                    else "held (e-stop or no joint states)"
                )
                return result

    action_names = [f"{node.get_name()}/follow_joint_trajectory"]
    servers = [
        ActionServer(
            node,
            FollowJointTrajectory,
            action_names[0],
            execute_callback=execute,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
        )
    ]
    if "gripper_joint" in node.joints:
        action_names.append(f"{node.get_name()}/gripper_cmd")
        servers.append(_gripper_server(node, action_names[-1]))
    node.get_logger().info(f"control_msgs actions: {action_names}")
    return servers


def _gripper_server(node, action_name: str):
    import time

    from control_msgs.action import GripperCommand
    from rclpy.action import ActionServer, CancelResponse

    g = node.joints.index("gripper_joint")

    async def execute(goal_handle):
        target = float(goal_handle.request.command.position)
        result = GripperCommand.Result()
        reason = node.controller.set_joint_reference("gripper_joint", target)
        if reason is not None:
            goal_handle.abort()
            return result
        still_since, last = None, None
        while True:
            await _sleep(node, POLL_S)
            q = node.controller.last_positions
            if q is None:
                continue
            position = float(q[g])
            result.position = feedback_position = position
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                return result
            if abs(position - target) < 2e-3:
                result.reached_goal = True
                goal_handle.succeed()
                return result
            moving = last is None or abs(position - last) > 1e-4
            last = position
            still_since = None if moving else (still_since or time.monotonic())
            if still_since is not None and time.monotonic() - still_since > STALL_S:
                result.stalled = True  # the fingers stopped on something: a grasp
                goal_handle.succeed()
                return result
            fb = GripperCommand.Feedback(position=feedback_position)
            goal_handle.publish_feedback(fb)

    return ActionServer(
        node,
        GripperCommand,
        action_name,
        execute_callback=execute,
        cancel_callback=lambda _goal: CancelResponse.ACCEPT,
    )
