"""``ros2 launch quadruped_grasp quadruped_grasp.launch.py`` on a real ROS 2 install.

The nodes come from the project's one registry (quadruped_grasp.nodes.NODES: name, executable,
config file), so this file cannot drift from grasp_launch, which does the same without
launch_ros on a pip-only install. Arguments:

- ``namespace`` (default empty): every node in it; topics are relative, configs ``/**/<node>``.
- ``use_sim_time`` (default auto): the nodes but sim_bridge run on /clock; auto is true when
  sim_bridge is started (it publishes /clock in both modes), false otherwise (the robot).
- ``sim`` (default true): start sim_bridge (false on the robot: the drivers publish
  /joint_states and the camera).
- ``mode`` (default realtime): sim_bridge's mode, realtime or lockstep.
- ``nodes`` (default all): comma-separated node names to start, e.g. ``gdc,jtp`` on the
  perception computer of a two-host setup.
- ``config_dir`` (default the package's share/quadruped_grasp/config).
- ``respawn_delay`` (default 1.0): the exit policy is grasp_launch's, from the same registry
  (``NodeSpec.respawns``): every node but sim_bridge respawns after this many seconds; the
  simulator's exit shuts the launch down (``on_exit``).
"""

from __future__ import annotations

from pathlib import Path


def _config_dir() -> Path:
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("quadruped_grasp")) / "config"
    except Exception:  # a source checkout
        return Path(__file__).resolve().parents[1] / "config"


def node_actions(context, *args, **kwargs):
    """The launch_ros Node actions for the arguments' values (an OpaqueFunction)."""
    from launch.actions import Shutdown
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    from quadruped_grasp.nodes import NODES, PACKAGE

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    wanted = [n.strip() for n in arg("nodes").split(",") if n.strip()] or [s.name for s in NODES]
    unknown = sorted(set(wanted) - {s.name for s in NODES})
    if unknown:
        raise RuntimeError(f"nodes:= names unknown nodes {unknown}")
    sim_started = arg("sim").lower() in ("true", "1")
    wanted_sim_time = arg("use_sim_time").lower()
    sim_time = sim_started if wanted_sim_time == "auto" else wanted_sim_time in ("true", "1")
    config_dir = Path(arg("config_dir") or _config_dir())
    respawn_delay = float(arg("respawn_delay"))
    actions = []
    for spec in NODES:
        if spec.name not in wanted or (
            spec.publishes_clock and arg("sim").lower() not in ("true", "1")
        ):
            continue
        params: list = [str(config_dir / spec.config_file)]
        if spec.publishes_clock:
            params.append({"mode": arg("mode")})
        else:
            params.append({"use_sim_time": sim_time})
        policy = (
            {"respawn": True, "respawn_delay": respawn_delay}
            if spec.respawns
            else {"on_exit": Shutdown(reason=f"{spec.name} exited")}
        )
        actions.append(
            Node(
                package=PACKAGE,
                executable=spec.executable,
                name=spec.name,
                namespace=arg("namespace"),
                parameters=params,
                output="screen",
                **policy,
            )
        )
    return actions


def generate_launch_description():
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "namespace", default_value="", description="namespace of every node"
            ),
            DeclareLaunchArgument(
                "use_sim_time",
                default_value="auto",
                description="nodes on /clock: true, false, or auto (true when sim_bridge runs)",
            ),
            DeclareLaunchArgument("sim", default_value="true", description="start sim_bridge"),
            DeclareLaunchArgument("mode", default_value="realtime", description="sim_bridge mode"),
            DeclareLaunchArgument(
                "nodes", default_value="", description="node names (default all)"
            ),
            DeclareLaunchArgument(
                "config_dir", default_value="", description="folder of <node>.yaml"
            ),
            DeclareLaunchArgument(
                "respawn_delay",
                default_value="1.0",
                description="s before a node that exited is started again (all but sim_bridge)",
            ),
            OpaqueFunction(function=node_actions),
        ]
    )
