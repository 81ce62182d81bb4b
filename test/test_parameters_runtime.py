"""Parameters at runtime: a change is validated and applied, or refused with the reason; a
misspelled override stops the node with exit code 2 (it was silently ignored)."""

from __future__ import annotations

import subprocess
import sys

import pytest
from rclpy.parameter import Parameter

from jtp_planner.jtp_node import JtpNode
from manipulator_joint_controller.arm_controller_node import ArmControllerNode
from quadruped_grasp import names

pytestmark = pytest.mark.ros


def _overrides(node: str) -> list[Parameter]:
    from pathlib import Path

    from quadruped_grasp.params import load_parameters_file

    flat = load_parameters_file(Path(__file__).parents[1] / "config" / f"{node}.yaml", node)
    flat.pop("use_sim_time", None)
    return [Parameter(k, value=v) for k, v in flat.items()]


def test_controller_gains_change_live_and_bad_ones_are_refused(rclpy_context):
    node = ArmControllerNode(
        context=rclpy_context, parameter_overrides=_overrides(names.ARM_CONTROLLER_NODE)
    )
    try:
        j = names.ARM_JOINTS.index("arm_joint_1")
        before = node.controller.pid.config.kp[j]
        ok = node.set_parameters([Parameter("gains.arm_joint_1.p", value=before * 2)])[0]
        assert ok.successful, ok.reason
        assert node.controller.pid.config.kp[j] == pytest.approx(before * 2)
        bad = node.set_parameters([Parameter("gains.arm_joint_1.p", value=-5.0)])[0]
        assert not bad.successful and "gains" in bad.reason.lower()
        assert node.controller.pid.config.kp[j] == pytest.approx(before * 2)  # unchanged
        fixed = node.set_parameters([Parameter("state_timeout", value=2.0)])[0]
        assert not fixed.successful and "start-up" in fixed.reason
    finally:
        node.destroy_node()


def test_config_parameters_say_why_they_do_not_change_at_runtime(rclpy_context):
    node = JtpNode(context=rclpy_context)
    try:
        d = node.describe_parameter("d_min")
        assert d.read_only and "restart the node with -p d_min:=" in d.additional_constraints
        r = node.set_parameters([Parameter("d_min", value=0.3)])[0]
        assert not r.successful and "read-only" in r.reason
        assert "restart the node with -p d_min:=" in r.reason
        r = node.set_parameters_atomically([Parameter("d_min", value=0.3)])
        assert not r.successful and "restart the node with -p d_min:=" in r.reason
        assert node.get_parameter("d_min").value == pytest.approx(0.2)
    finally:
        node.destroy_node()


def test_a_misspelled_override_stops_the_node_with_exit_2(child_env):
    proc = subprocess.run(
        [sys.executable, "-m", "jtp_planner.jtp_node", "--ros-args", "-p", "d_mni:=0.3"],
        env=child_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "unknown parameter(s) ['d_mni']" in proc.stderr + proc.stdout


NODE_CLASSES = {
    names.SIM_BRIDGE_NODE: "sim_bridge.sim_bridge_node.SimBridgeNode",
    names.LEG_CONTROLLER_NODE: "leg_joint_controller.leg_controller_node.LegControllerNode",
    names.ARM_CONTROLLER_NODE: "manipulator_joint_controller.arm_controller_node.ArmControllerNode",
    names.GDC_NODE: "des_lgcnn_grasp.gdc_node.GdcNode",
    names.JTP_NODE: "jtp_planner.jtp_node.JtpNode",
    names.ROBOT_STATE_PUBLISHER_NODE: (
        "state_publisher.robot_state_publisher_node.RobotStatePublisherNode"
    ),
}


def test_every_live_node_refuses_a_set_exactly_where_its_descriptor_says_read_only(
    rclpy_context,
):
    """Over the parameter services, as ``ros2 param`` talks to a node: every parameter of every
    node is described and set to its own value; the set is refused if and only if the
    descriptor says read_only (a config parameter read at start-up only says so, and how to
    change it)."""
    import importlib

    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
    from rcl_interfaces.srv import SetParameters as SetParametersSrv
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from ros_helpers import spin_until

    from quadruped_grasp.nodes import NODES

    assert set(NODE_CLASSES) == {s.name for s in NODES}
    nodes = []
    for name, path in NODE_CLASSES.items():
        module, cls = path.rsplit(".", 1)
        node_cls = getattr(importlib.import_module(module), cls)
        nodes.append(node_cls(context=rclpy_context, parameter_overrides=_overrides(name)))
    probe = Node("param_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    for n in (*nodes, probe):
        executor.add_node(n)

    def call(srv_type, service: str, request):
        client = probe.create_client(srv_type, service)
        assert spin_until(probe, executor, client.service_is_ready, 20), service
        future = client.call_async(request)
        assert spin_until(probe, executor, future.done, 20), service
        probe.destroy_client(client)
        return future.result()

    checked = {}
    try:
        for node in nodes:
            name = node.get_name()
            listed = call(ListParameters, f"/{name}/list_parameters", ListParameters.Request())
            params = list(listed.result.names)
            described = call(
                DescribeParameters,
                f"/{name}/describe_parameters",
                DescribeParameters.Request(names=params),
            ).descriptors
            values = call(
                GetParameters, f"/{name}/get_parameters", GetParameters.Request(names=params)
            ).values
            from rcl_interfaces.msg import Parameter as ParameterMsg

            request = SetParametersSrv.Request(
                parameters=[
                    ParameterMsg(name=p, value=v)
                    for p, v in zip(params, values, strict=True)
                    if v.type != ParameterType.PARAMETER_NOT_SET
                ]
            )
            results = call(SetParametersSrv, f"/{name}/set_parameters", request).results
            read_only = {d.name: d for d in described}
            for p, r in zip(request.parameters, results, strict=True):
                d = read_only[p.name]
                assert r.successful != d.read_only, (name, p.name, d.read_only, r.reason)
                if d.read_only and d.additional_constraints:
                    assert d.additional_constraints in r.reason, (name, p.name, r.reason)
                checked[(name, p.name)] = d.read_only
    finally:
        executor.shutdown()
        for n in (*nodes, probe):
            n.destroy_node()
    assert checked[(names.JTP_NODE, "d_min")] and checked[(names.GDC_NODE, "grasp_model")]
    assert not checked[(names.ARM_CONTROLLER_NODE, "gains.arm_joint_1.p")]  # live gains
    assert not checked[(names.JTP_NODE, "use_sim_time")]
