"""launch/quadruped_grasp.launch.py (for ``ros2 launch`` on a real ROS install) starts the
registry's nodes with their config files, namespace and use_sim_time. Here launch and
launch_ros are not installed: stand-ins record what the file asks for; with the real packages
the file is loaded as ros2 launch would (skipped here)."""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from quadruped_grasp.nodes import NODES, PACKAGE

LAUNCH_FILE = Path(__file__).resolve().parents[1] / "launch" / "quadruped_grasp.launch.py"


def _load():
    spec = importlib.util.spec_from_file_location("quadruped_grasp_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def fake_launch(monkeypatch):
    made = []

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    class Node:
        def __init__(self, **kwargs):
            made.append(kwargs)

    class Shutdown:
        def __init__(self, reason=""):
            self.reason = reason

    launch = types.ModuleType("launch")
    subs = types.ModuleType("launch.substitutions")
    subs.LaunchConfiguration = LaunchConfiguration
    launch_actions = types.ModuleType("launch.actions")
    launch_actions.Shutdown = Shutdown
    launch_ros = types.ModuleType("launch_ros")
    actions = types.ModuleType("launch_ros.actions")
    actions.Node = Node
    for name, mod in {
        "launch": launch,
        "launch.substitutions": subs,
        "launch_ros": launch_ros,
        "launch_ros.actions": actions,
        "launch.actions": launch_actions,
    }.items():
        monkeypatch.setitem(sys.modules, name, mod)
    return made


def _context(**kw) -> dict:
    return {
        "namespace": "",
        "use_sim_time": "false",
        "sim": "true",
        "mode": "realtime",
        "nodes": "",
        "config_dir": "/cfg",
        "respawn_delay": "1.0",
        **kw,
    }


def test_every_registry_node_with_its_config(fake_launch):
    _load().node_actions(_context())
    assert [n["name"] for n in fake_launch] == [s.name for s in NODES]
    for spec, node in zip(NODES, fake_launch, strict=True):
        assert node["package"] == PACKAGE and node["executable"] == spec.executable
        assert node["parameters"][0] == f"/cfg/{spec.config_file}"
        extra = node["parameters"][1]
        assert extra == ({"mode": "realtime"} if spec.publishes_clock else {"use_sim_time": False})


def test_the_exit_policy_is_grasp_launchs(fake_launch):
    """Every node but the simulator respawns (launch_ros's respawn, respawn_delay); the
    simulator's exit shuts the launch down."""
    _load().node_actions(_context(respawn_delay="2.5"))
    for spec, node in zip(NODES, fake_launch, strict=True):
        if spec.respawns:
            assert node["respawn"] is True and node["respawn_delay"] == 2.5
            assert "on_exit" not in node
        else:
            assert "respawn" not in node and "exited" in node["on_exit"].reason
    assert [s.name for s in NODES if not s.respawns] == ["sim_bridge"]


def test_sim_time_auto_follows_the_simulator(fake_launch):
    _load().node_actions(_context(use_sim_time="auto"))
    assert all(n["parameters"][1] == {"use_sim_time": True} for n in fake_launch[1:])
    fake_launch.clear()
    _load().node_actions(_context(use_sim_time="auto", sim="false"))
    assert all(n["parameters"][1] == {"use_sim_time": False} for n in fake_launch)


def test_namespace_sim_time_and_a_split_graph(fake_launch):
    _load().node_actions(
        _context(namespace="/robot1", use_sim_time="true", sim="false", nodes="gdc,jtp")
    )
    assert [n["name"] for n in fake_launch] == ["gdc", "jtp"]
    assert all(n["namespace"] == "/robot1" for n in fake_launch)
    assert all(n["parameters"][1] == {"use_sim_time": True} for n in fake_launch)


def test_unknown_node_names_are_an_error(fake_launch):
    with pytest.raises(RuntimeError, match="unknown nodes"):
        _load().node_actions(_context(nodes="gdc,planner"))


@pytest.mark.skipif(
    importlib.util.find_spec("launch_ros") is None, reason="launch_ros: a real ROS install"
)
def test_the_launch_file_loads_as_ros2_launch_loads_it():
    from launch import LaunchDescription

    assert isinstance(_load().generate_launch_description(), LaunchDescription)
