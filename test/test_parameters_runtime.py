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
        r = node.set_parameters([Parameter("d_min", value=0.3)])[0]
        assert not r.successful and "restart the node with -p d_min:=" in r.reason
        r = node.set_parameters([Parameter("d_min", value=-1.0)])[0]
        assert not r.successful and ">=" in r.reason  # the range, as at start-up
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
