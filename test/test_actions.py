"""control_msgs actions on the controllers: created where control_msgs is importable (a real ROS
install, or the package `make install` builds from its definitions), and driven like
joint_trajectory_controller's through a real ActionClient. The goal logic itself (succeeded /
preempted / aborted) is tested in test_joint_control."""

from __future__ import annotations

import pytest

from joint_control.actions import control_msgs_available
from manipulator_joint_controller.arm_controller_node import ArmControllerNode
from quadruped_grasp import names

pytestmark = pytest.mark.ros


def _overrides():
    from pathlib import Path

    from rclpy.parameter import Parameter

    from quadruped_grasp.params import load_parameters_file

    flat = load_parameters_file(
        Path(__file__).parents[1] / "config" / "arm_controller.yaml", names.ARM_CONTROLLER_NODE
    )
    flat.pop("use_sim_time", None)
    return [Parameter(k, value=v) for k, v in flat.items()]


def test_action_servers_exist_exactly_where_control_msgs_does(rclpy_context):
    node = ArmControllerNode(context=rclpy_context, parameter_overrides=_overrides())
    try:
        assert bool(node.action_servers) == control_msgs_available()
    finally:
        node.destroy_node()


@pytest.mark.skipif(not control_msgs_available(), reason="control_msgs: a real ROS install")
def test_follow_joint_trajectory_goal_runs_to_success(rclpy_context):
    from control_msgs.action import FollowJointTrajectory
    from rclpy.action import ActionClient
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectoryPoint

    from quadruped_grasp.ros.qos import RELIABLE
    from quadruped_grasp.standing import standing_joint_positions

    node = ArmControllerNode(context=rclpy_context, parameter_overrides=_overrides())
    probe = Node("action_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    for n in (node, probe):
        executor.add_node(n)
    states = probe.create_publisher(JointState, names.JOINT_STATES, RELIABLE)
    client = ActionClient(probe, FollowJointTrajectory, "arm_controller/follow_joint_trajectory")
    pose = standing_joint_positions()
    clock = {"t": 1.0}

    def state():
        t = clock["t"]
        msg = JointState(name=list(names.ALL_JOINTS), position=[pose[j] for j in names.ALL_JOINTS])
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int((t % 1) * 1e9)
        states.publish(msg)

    try:
        assert client.wait_for_server(timeout_sec=10)
        for _ in range(20):
            state()
            executor.spin_once(timeout_sec=0.01)
        goal = FollowJointTrajectory.Goal()
        goal.trajectory.joint_names = ["arm_joint_1"]
        goal.trajectory.points = [JointTrajectoryPoint(positions=[pose["arm_joint_1"] + 0.05])]
        goal.trajectory.points[0].time_from_start.nanosec = 500_000_000
        sent = client.send_goal_async(goal)
        while not sent.done():
            executor.spin_once(timeout_sec=0.01)
        result = sent.result().get_result_async()
        while not result.done():
            clock["t"] += 0.005
            state()
            executor.spin_once(timeout_sec=0.005)
        assert result.result().result.error_code == FollowJointTrajectory.Result.SUCCESSFUL
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
