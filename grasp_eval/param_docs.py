"""docs/parameters.md, written from the nodes' config dataclasses (their one source of defaults).

python -m grasp_eval.param_docs            # rewrite docs/parameters.md
python -m grasp_eval.param_docs --check    # exit 1 when the file is out of date (a test runs it)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from quadruped_grasp import names
from quadruped_grasp.params import ParamField, ParamMap, parameter_fields, parameter_maps

DOC = Path(__file__).resolve().parents[1] / "docs" / "parameters.md"


def node_configs() -> list[tuple[str, type, str]]:
    """(node, config class, where it is defined) in start order."""
    from des_lgcnn_grasp.runtime.config import GdcNodeConfig
    from jtp_planner.planner_config import JtpNodeConfig
    from leg_joint_controller.params import LegControllerParams
    from manipulator_joint_controller.params import ArmControllerParams
    from sim_bridge.bridge_config import SimBridgeConfig
    from state_publisher.params import StatePublisherConfig

    return [
        (names.SIM_BRIDGE_NODE, SimBridgeConfig, "sim_bridge/bridge_config.py"),
        (names.LEG_CONTROLLER_NODE, LegControllerParams, "leg_joint_controller/params.py"),
        (names.ARM_CONTROLLER_NODE, ArmControllerParams, "manipulator_joint_controller/params.py"),
        (names.GDC_NODE, GdcNodeConfig, "des_lgcnn_grasp/runtime/config.py"),
        (names.JTP_NODE, JtpNodeConfig, "jtp_planner/planner_config.py"),
        (names.ROBOT_STATE_PUBLISHER_NODE, StatePublisherConfig, "state_publisher/params.py"),
    ]


def _default(f: ParamField) -> str:
    v = f.ros_default
    if isinstance(v, str):
        return f"`{v}`" if v else "''"
    if isinstance(v, float):
        return f"{v:g}"
    return f"`{v}`" if isinstance(v, list) else str(v)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _range(f: ParamField) -> str:
    s = f.spec
    if s.choices:
        return " \\| ".join(f"`{c}`" for c in s.choices)
    if s.min is None and s.max is None:
        return ""
    lo = "" if s.min is None else f"{s.min:g}"
    hi = "" if s.max is None else f"{s.max:g}"
    return f"{'(' if s.min_open else '['}{lo}, {hi}]"


def _map_name(m: ParamMap) -> str:
    """``gains.<haa|hfe|kfe>.<p|i|d|i_clamp>``: every key and leaf."""
    return f"{m.name}.<{'|'.join(m.spec.keys)}>.<{'|'.join(m.spec.leaves)}>"


def render() -> str:
    lines = [
        "# Node parameters",
        "",
        "Written by `python -m grasp_eval.param_docs` from each node's config dataclass, the one",
        "source of the defaults (a test fails when this file is out of date). `config/<node>.yaml`",
        "holds only what differs from them. Names are flat, as in the YAML and `-p name:=value`.",
        "A float parameter also takes an integer; values outside a range are refused at start-up",
        "(exit 2). Every parameter but the controllers' gains is read at start-up only: a set on",
        "a running node is refused with the reason, and its descriptor says `read_only`; the",
        'column "fixed" marks those the robot or the scene fixes (another value: another robot',
        "or world). The gains change at runtime.",
        "",
    ]
    for node, cls, where in node_configs():
        lines += [f"## `{node}`", "", f"From `{cls.__name__}` (`{where}`).", ""]
        lines += ["| parameter | default | range | fixed | |", "|---|---|---|---|---|"]
        for f in parameter_fields(cls):
            ro = "yes" if f.spec.read_only else ""
            lines.append(
                f"| `{f.name}` | {_default(f)} | {_range(f)} | {ro} | {_cell(f.spec.description)} |"
            )
        for m in parameter_maps(cls):
            text = _cell(m.spec.description)
            lines.append(f"| `{_cell(_map_name(m))}` | (config file) |  |  | {text} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 when the file differs")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        if not DOC.is_file() or DOC.read_text(encoding="utf-8") != text:
            print(f"{DOC} is out of date: run python -m grasp_eval.param_docs", file=sys.stderr)
            return 1
        return 0
    DOC.write_text(text, encoding="utf-8")
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
