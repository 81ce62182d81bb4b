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


class Recorded:
    """A stand-in action or event: its class name and the keyword arguments it was made with."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


@pytest.fixture
def fake_launch(monkeypatch):
    """Stand-ins for launch and launch_ros; returns the nodes made (their kwargs, and
    ``lifecycle`` for a LifecycleNode) and every other action the file returns."""
    made = []

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    class Node:
        lifecycle = False

        def __init__(self, **kwargs):
            made.append({**kwargs, "lifecycle": self.lifecycle})

    class LifecycleNode(Node):
        lifecycle = True

    class Shutdown:
        def __init__(self, reason=""):
            self.reason = reason

    def kinds(*names):
        return {n: type(n, (Recorded,), {}) for n in names}

    modules = {
        "launch": {},
        "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration},
        "launch.actions": {"Shutdown": Shutdown, **kinds("EmitEvent", "RegisterEventHandler")},
        "launch.event_handlers": kinds("OnProcessStart"),
        "launch.events": {"matches_action": lambda action: ("matches", action)},
        "launch_ros": {},
        "launch_ros.actions": {"Node": Node, "LifecycleNode": LifecycleNode},
        "launch_ros.event_handlers": kinds("OnStateTransition"),
        "launch_ros.events": {},
        "launch_ros.events.lifecycle": kinds("ChangeState"),
    }
    for name, members in modules.items():
        mod = types.ModuleType(name)
        for member, value in members.items():
            setattr(mod, member, value)
        monkeypatch.setitem(sys.modules, name, mod)
    return made


class Context(dict):
    """The launch context: argument values, and the environment the nodes start in."""

    def __init__(self, values, environment):
        super().__init__(values)
        self.environment = environment


def _context(environment=None, **kw) -> Context:
    values = {
        "namespace": "",
        "use_sim_time": "false",
        "sim": "true",
        "mode": "realtime",
        "nodes": "",
        "config_dir": "/cfg",
        "respawn_delay": "1.0",
        "remappings": "",
        "autostart": "true",
        **kw,
    }
    return Context(values, {} if environment is None else environment)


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


def test_the_managed_nodes_are_lifecycle_nodes_configured_at_each_start_then_activated(
    fake_launch,
):
    """gdc and jtp (NodeSpec.managed) are LifecycleNodes with two handlers each: configure on
    every process start (a respawn too), activate on configuring -> inactive only (a user's
    deactivate is obeyed); autostart:=false leaves them to the user; the others are Nodes."""
    from lifecycle_msgs.msg import Transition

    actions = _load().node_actions(_context())
    assert (
        {n["name"] for n in fake_launch if n["lifecycle"]}
        == {s.name for s in NODES if s.managed}
        == {"gdc", "jtp"}
    )
    handlers = [a for a in actions if type(a).__name__ == "RegisterEventHandler"]
    assert len(handlers) == 4
    for on_start, on_configured in zip(handlers[::2], handlers[1::2], strict=True):
        start = on_start.args[0]
        assert type(start).__name__ == "OnProcessStart"
        (emit,) = start.kwargs["on_start"]
        change = emit.kwargs["event"]
        assert change.kwargs["transition_id"] == Transition.TRANSITION_CONFIGURE
        node = start.kwargs["target_action"]
        assert change.kwargs["lifecycle_node_matcher"] == ("matches", node)
        then = on_configured.args[0]
        assert type(then).__name__ == "OnStateTransition"
        assert then.kwargs["target_lifecycle_node"] is node
        assert (then.kwargs["start_state"], then.kwargs["goal_state"]) == (
            "configuring",
            "inactive",
        )
        (emit,) = then.kwargs["entities"]
        assert emit.kwargs["event"].kwargs["transition_id"] == Transition.TRANSITION_ACTIVATE
    fake_launch.clear()
    actions = _load().node_actions(_context(autostart="false"))
    assert not [a for a in actions if type(a).__name__ == "RegisterEventHandler"]
    assert sum(n["lifecycle"] for n in fake_launch) == 2


def test_remappings_and_the_dds_profile_reach_every_node(fake_launch, tmp_path):
    (tmp_path / "fastdds.xml").write_text("<profiles/>")
    _load().node_actions(_context(config_dir=str(tmp_path), remappings="a:=b, camera/x:=/cam/x"))
    for node in fake_launch:
        assert node["remappings"] == [("a", "b"), ("camera/x", "/cam/x")]
        assert node["additional_env"] == {
            "FASTRTPS_DEFAULT_PROFILES_FILE": str(tmp_path / "fastdds.xml")
        }
    fake_launch.clear()
    mine = {"FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"}
    _load().node_actions(_context(environment=mine, config_dir=str(tmp_path)))
    assert all(n["additional_env"] == mine for n in fake_launch), "the user's profile stays"
    with pytest.raises(RuntimeError, match="FROM:=TO"):
        _load().node_actions(_context(remappings="a=b"))
