"""The node registry: ROS node name -> executable -> Python entry point -> config file.

Written once, here, with the standard library only, so that ``setup.py`` (console scripts),
``grasp_launch`` (which processes to start) and the tests all read the same table.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from quadruped_grasp import names

PACKAGE = "quadruped_grasp"
_SOURCE_ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph and how to start it."""

    name: str  # ROS node name; also the top-level key of its config file
    executable: str  # console script in lib/quadruped_grasp
    entry_point: str  # "module:function", the console script's target
    publishes_clock: bool = False  # the clock source never runs on sim time itself
    # a lifecycle node: it starts unconfigured, its launcher configures and activates it
    # (quadruped_grasp.ros.managed_node; docs/running.md "Managed nodes")
    managed: bool = False

    @property
    def module(self) -> str:
        return self.entry_point.partition(":")[0]

    @property
    def function(self) -> str:
        return self.entry_point.partition(":")[2] or "main"

    @property
    def respawns(self) -> bool:
        """The exit policy: every node but the clock source (the simulator, standing for the
        hardware) is started again when it exits on its own; the clock source's exit ends the
        graph (grasp_launch, and the launch file's respawn / OnProcessExit)."""
        return not self.publishes_clock

    @property
    def config_file(self) -> str:
        """File name of the node's parameter file in config/."""
        return f"{self.name}.yaml"


# In start order: the simulator (clock and state) first, the controllers, then GDC and JTP, then
# the frames on tf (which nothing in the loop waits for: episodes leave it out).
NODES: tuple[NodeSpec, ...] = (
    NodeSpec(
        names.SIM_BRIDGE_NODE,
        "sim_bridge_node",
        "sim_bridge.sim_bridge_node:main",
        publishes_clock=True,
    ),
    NodeSpec(
        names.LEG_CONTROLLER_NODE,
        "leg_controller_node",
        "leg_joint_controller.leg_controller_node:main",
    ),
    NodeSpec(
        names.ARM_CONTROLLER_NODE,
        "arm_controller_node",
        "manipulator_joint_controller.arm_controller_node:main",
    ),
    NodeSpec(names.GDC_NODE, "gdc_node", "des_lgcnn_grasp.gdc_node:main", managed=True),
    NodeSpec(names.JTP_NODE, "jtp_node", "jtp_planner.jtp_node:main", managed=True),
    NodeSpec(
        names.ROBOT_STATE_PUBLISHER_NODE,
        "robot_state_publisher_node",
        "state_publisher.robot_state_publisher_node:main",
    ),
)

NODES_BY_NAME: dict[str, NodeSpec] = {spec.name: spec for spec in NODES}

# Parameters several nodes must share, and which nodes (quadruped_grasp.approach: gdc's detection
# stop and jtp's blind approach and hold are one definition). grasp_launch gives them to every
# such node from one override, '*:d_min:=0.25', and refuses one for a single node.
SHARED_PARAMETERS: dict[str, tuple[str, ...]] = {
    name: (names.GDC_NODE, names.JTP_NODE)
    for name in ("d_min", "d_min_margin", "resume_hysteresis")
}

# Executables that are not nodes.
TOOLS: dict[str, str] = {
    "grasp_launch": "grasp_launch.launch:main",
    "des_lgcnn": "des_lgcnn_grasp.cli:main",
    "jtp_bench": "grasp_eval.jtp_bench:main",
    "grasp_scenario": "grasp_eval.scenario_runner:main",
    "gdc_eval": "grasp_eval.gdc_eval:main",
    "grasp_attack": "grasp_eval.attack:main",
}


def implemented(spec: NodeSpec, root: Path = _SOURCE_ROOT) -> bool:
    """Whether the node's module exists in the source tree (nodes land when they work)."""
    return (root / Path(*spec.module.split("."))).with_suffix(".py").is_file()


def console_scripts() -> list[str]:
    """``entry_points["console_scripts"]`` for setup.py: every implemented node, then the tools."""
    scripts = [f"{spec.executable} = {spec.entry_point}" for spec in NODES if implemented(spec)]
    scripts += [f"{exe} = {target}" for exe, target in TOOLS.items()]
    return scripts


def node_spec(name: str) -> NodeSpec:
    """The spec of node ``name``; ValueError naming the known nodes otherwise."""
    try:
        return NODES_BY_NAME[name]
    except KeyError:
        raise ValueError(
            f"unknown node '{name}' (known nodes: {', '.join(NODES_BY_NAME)})"
        ) from None
