"""docs/architecture.md stays true: every file and module it names exists."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MAP = REPO / "docs" / "architecture.md"
PACKAGES = (
    "quadruped_grasp",
    "des_lgcnn_grasp",
    "jtp_planner",
    "joint_control",
    "leg_joint_controller",
    "manipulator_joint_controller",
    "sim_bridge",
    "grasp_launch",
    "grasp_eval",
)
ANY_PACKAGE = "|".join(PACKAGES)


def named_paths(text: str) -> list[str]:
    """`package/.../file.py` and `package/dir/` in backticks."""
    return re.findall(rf"`((?:{ANY_PACKAGE})/[\w/]*(?:\.py|/))`", text)


def named_modules(text: str) -> list[str]:
    """`package.module[.attribute...]` in backticks: the longest importable module prefix must
    exist, and the rest must be attributes of it."""
    return re.findall(rf"`((?:{ANY_PACKAGE})(?:\.\w+)+)`", text)


def resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        module = ".".join(parts[:k])
        try:
            found = importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:
            found = False
        if found:
            obj = importlib.import_module(module)
            for attr in parts[k:]:
                if not hasattr(obj, attr):
                    return False
                obj = getattr(obj, attr)
            return True
    return False


def test_every_file_the_map_names_exists():
    text = MAP.read_text()
    paths = named_paths(text)
    assert len(paths) > 30, "the map names the files to open"
    missing = [p for p in paths if not (REPO / p).exists()]
    assert missing == [], f"docs/architecture.md names files that do not exist: {missing}"


def test_every_module_and_name_the_map_names_exists():
    modules = named_modules(MAP.read_text())
    assert len(modules) > 20
    missing = sorted({m for m in modules if not resolves(m)})
    assert missing == [], (
        f"docs/architecture.md names modules or names that do not exist: {missing}"
    )


def test_the_check_catches_a_stale_name():
    assert named_paths("open `jtp_planner/phases/` or `grasp_eval/nothing.py`") == [
        "jtp_planner/phases/",
        "grasp_eval/nothing.py",
    ]
    assert not (REPO / "grasp_eval/nothing.py").exists()
    assert resolves("jtp_planner.phases.grasping.BlindApproach")
    assert not resolves("jtp_planner.planner.NoSuchPhase")
    assert not resolves("grasp_eval.no_such_module")
