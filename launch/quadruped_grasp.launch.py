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
- ``remappings`` (default empty): ``FROM:=TO`` pairs, separated by spaces or commas, given to
  every node (as ``-r FROM:=TO``), e.g. a camera driver's topic names.
- ``autostart`` (default true): the managed nodes (gdc, jtp: ``NodeSpec.managed``) run as
  launch_ros ``LifecycleNode`` s and are configured when their process starts (again after a
  respawn) and activated once configured, as grasp_launch does; false leaves them
  unconfigured (``ros2 lifecycle set /jtp configure``).

Every node gets grasp_launch's Fast DDS profile (config/fastdds.xml) in
``FASTRTPS_DEFAULT_PROFILES_FILE`` unless the environment names one already.
"""

from __future__ import annotations

from pathlib import Path


def _config_dir() -> Path:
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("quadruped_grasp")) / "config"
    except Exception:  # a source checkout
        return Path(__file__).resolve().parents[1] / "config"


def parse_remappings(text: str) -> list[tuple[str, str]]:
    """``a:=b c:=d`` (or comma-separated) -> [(a, b), (c, d)]; an item without ``:=`` is an
    error."""
    pairs = []
    for item in text.replace(",", " ").split():
        source, sep, target = item.partition(":=")
        if not (sep and source and target):
            raise RuntimeError(f"remappings:= needs FROM:=TO pairs, got {item!r}")
        pairs.append((source, target))
    return pairs


def autostart_actions(node) -> list:
    """configure when the process starts (each respawn too), activate once configured: the
    event handlers launch_ros's lifecycle examples use (nav2's lifecycle_manager does the same
    over the services). Only configuring -> inactive activates: a deactivate by the user is
    left alone."""
    from launch.actions import EmitEvent, RegisterEventHandler
    from launch.event_handlers import OnProcessStart
    from launch.events import matches_action
    from launch_ros.event_handlers import OnStateTransition
    from launch_ros.events.lifecycle import ChangeState
    from lifecycle_msgs.msg import Transition

    def change(transition_id: int):
        return EmitEvent(
            event=ChangeState(
                lifecycle_node_matcher=matches_action(node), transition_id=transition_id
            )
        )

    return [
        RegisterEventHandler(
            OnProcessStart(target_action=node, on_start=[change(Transition.TRANSITION_CONFIGURE)])
        ),
        RegisterEventHandler(
            OnStateTransition(
                target_lifecycle_node=node,
                start_state="configuring",
                goal_state="inactive",
                entities=[change(Transition.TRANSITION_ACTIVATE)],
            )
        ),
    ]


def node_actions(context, *args, **kwargs):
    """The launch_ros Node actions for the arguments' values (an OpaqueFunction)."""
    from launch.actions import Shutdown
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import LifecycleNode, Node

    from grasp_launch.launch import DDS_PROFILE_ENV, with_dds_profile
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
    remappings = parse_remappings(arg("remappings"))
    autostart = arg("autostart").lower() in ("true", "1")
    dds = with_dds_profile(dict(context.environment), config_dir)
    env = {DDS_PROFILE_ENV: dds[DDS_PROFILE_ENV]} if DDS_PROFILE_ENV in dds else {}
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
        node = (LifecycleNode if spec.managed else Node)(
            package=PACKAGE,
            executable=spec.executable,
            name=spec.name,
            namespace=arg("namespace"),
            parameters=params,
            remappings=remappings,
            additional_env=env,
            output="screen",
            **policy,
        )
        actions.append(node)
        if spec.managed and autostart:
            actions += autostart_actions(node)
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
            DeclareLaunchArgument(
                "remappings",
                default_value="",
                description="FROM:=TO pairs (spaces or commas) given to every node",
            ),
            DeclareLaunchArgument(
                "autostart",
                default_value="true",
                description="configure and activate gdc and jtp (lifecycle nodes) at each start",
            ),
            OpaqueFunction(function=node_actions),
        ]
    )
