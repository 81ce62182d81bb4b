"""Namespaces: ``grasp_launch --namespace /robot1`` moves the whole graph, and the shipped
config files still apply there (keys ``/**/<node>``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from ros_helpers import next_domain_id

from grasp_launch.launch import LaunchError, check_namespace, plan_children
from quadruped_grasp import names
from quadruped_grasp.nodes import NODES
from quadruped_grasp.params import load_parameters_file

REPO = Path(__file__).resolve().parents[1]


def test_every_topic_is_relative_but_clock_and_diagnostics():
    topics = {k: v for k, v in vars(names).items() if k.isupper() and isinstance(v, str)}
    absolute = {k for k, v in topics.items() if v.startswith("/")}
    assert absolute == {"CLOCK", "DIAGNOSTICS"}


def test_namespaces_are_checked_and_given_to_every_node():
    assert check_namespace("robot1") == "/robot1"
    assert check_namespace("/fleet/robot_2") == "/fleet/robot_2"
    for bad in ("/1robot", "/a//b", "/a-b", "/robot1/"):
        with pytest.raises(LaunchError, match="namespace"):
            check_namespace(bad)
    children = plan_children(None, namespace="/robot1", sim_time=True)
    assert {c.name for c in children} == {spec.name for spec in NODES}
    for child in children:
        args = list(child.command)
        assert args[args.index("-r") + 1] == "__ns:=/robot1", child.name


@pytest.mark.ros
@pytest.mark.parametrize("spec", NODES, ids=lambda s: s.name)
def test_config_files_apply_under_a_namespace(spec):
    """rcl itself reads the file (as at launch): every value in it reaches the node in
    /robot1. A bare ``<node>:`` key did not (jtp ran with its default d_min)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    config = REPO / "config" / spec.config_file
    expected = load_parameters_file(config, spec.name)
    args = ["--ros-args", "-r", "__ns:=/robot1", "--params-file", str(config)]
    context = Context()
    rclpy.init(args=args, context=context, domain_id=next_domain_id())
    try:
        node = Node(
            spec.name, context=context, automatically_declare_parameters_from_overrides=True
        )
        assert node.get_namespace() == "/robot1"
        got = {name: node.get_parameter(name).value for name in expected}
        node.destroy_node()
    finally:
        context.try_shutdown()
    for name, value in expected.items():
        assert got[name] == (list(value) if isinstance(value, tuple) else value), name


@pytest.mark.ros
@pytest.mark.slow
def test_the_lockstep_graph_grasps_under_a_namespace():
    from grasp_eval.episode_runner import run_episode

    r = run_episode("static", 3, timeout_sim_s=20.0, domain=next_domain_id(), namespace="/robot1")
    assert r.success, r.outcome
    assert r.diagnostics, "/diagnostics (absolute) reached the recorder in /robot1"
