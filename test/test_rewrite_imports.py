"""scripts/dev/rewrite_imports.py: the old -> new module mapping applied to source.

The old module names are taken from the script's own tables, never written here, so that the
script run over test/ leaves this file as it is.
"""

from __future__ import annotations

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "dev" / "rewrite_imports.py"

_spec = importlib.util.spec_from_file_location("rewrite_imports", SCRIPT)
rw = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rw)

OLD_ENTRY = next(old for old, new in rw.MODULES.items() if new == "quadruped_grasp.ros.entry")
OLD_QOS = next(old for old, new in rw.MODULES.items() if new == "quadruped_grasp.ros.qos")
OLD_STANDING = next(old for (old, name) in rw.NAMES if name == "standing_joint_positions")
OLD_DIAGNOSTICS = next(old for (old, name) in rw.NAMES if name == "RollingStats")


def _path(module: str) -> Path:
    return (REPO / Path(*module.split("."))).with_suffix(".py")


def _defined(module: str) -> set[str]:
    """The names a module defines at its top level."""
    tree = ast.parse(_path(module).read_text(encoding="utf-8"))
    out = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            out.add(node.name)
        elif isinstance(node, ast.Assign):
            out |= {t.id for t in node.targets if isinstance(t, ast.Name)}
    return out


def test_the_mapping_matches_the_tree():
    for old, new in rw.MODULES.items():
        assert _path(new).is_file() and not _path(old).is_file(), (old, new)
    for (old, name), new in rw.NAMES.items():
        assert name in _defined(new), (name, new)
        assert not _path(old).is_file() or name not in _defined(old), (name, old)


def test_a_whole_module_import_is_renamed_with_its_comment_kept():
    src = f"from {OLD_QOS} import LATCHED, RELIABLE  # noqa: E402\n"
    assert (
        rw.rewrite(src, ".py")
        == "from quadruped_grasp.ros.qos import LATCHED, RELIABLE  # noqa: E402\n"
    )


def test_names_that_part_ways_get_one_statement_each_at_the_same_depth():
    src = (
        "def f():\n"
        f"    from {OLD_STANDING} import (\n"
        "        RobotModel,\n"
        "        standing_joint_positions as stand,\n"
        "    )\n"
        "    return RobotModel, stand\n"
    )
    assert rw.rewrite(src, ".py") == (
        "def f():\n"
        f"    from {OLD_STANDING} import RobotModel\n"
        "    from quadruped_grasp.standing import standing_joint_positions as stand\n"
        "    return RobotModel, stand\n"
    )


def test_a_split_module_sends_each_name_to_its_new_home():
    src = f"from {OLD_DIAGNOSTICS} import RollingStats, diagnostic_array\n"
    assert rw.rewrite(src, ".py") == (
        "from quadruped_grasp.rolling_stats import RollingStats\n"
        "from quadruped_grasp.ros.diagnostics import diagnostic_array\n"
    )


def test_a_module_imported_by_name_keeps_its_local_name():
    package, _, last = OLD_ENTRY.rpartition(".")
    src = f"from {package} import names, {last}\n{last}.spin_node(f)\n"
    assert rw.rewrite(src, ".py") == (
        f"from {package} import names\nfrom quadruped_grasp.ros import entry as {last}\n"
        f"{last}.spin_node(f)\n"
    )


def test_dotted_mentions_in_strings_and_prose():
    src = f'monkeypatch.setattr("{OLD_ENTRY}._stop", x)\nimport {OLD_QOS} as q\n'
    assert rw.rewrite(src, ".py") == (
        'monkeypatch.setattr("quadruped_grasp.ros.entry._stop", x)\n'
        "import quadruped_grasp.ros.qos as q\n"
    )
    md = f"see `{OLD_STANDING}.standing_com_xy` and `{OLD_QOS.replace('.', '/')}.py`\n"
    assert rw.rewrite(md, ".md") == (
        "see `quadruped_grasp.standing.standing_com_xy` and `quadruped_grasp/ros/qos.py`\n"
    )


def test_the_camera_info_method_becomes_a_function_imported_beside_the_camera():
    src = (
        "import math\n\n\ndef f(k):\n"
        "    from quadruped_grasp.camera import PinholeIntrinsics\n\n"
        "    a = k.to_camera_info()\n"
        "    return PinholeIntrinsics.from_vertical_fov(\n        40.0, 64, 48\n    ).to_camera_info().k, a\n"
    )
    assert rw.rewrite(src, ".py") == (
        "import math\n\n\ndef f(k):\n"
        "    from quadruped_grasp.camera import PinholeIntrinsics\n"
        "    from quadruped_grasp.ros.camera_info import camera_info_msg\n\n"
        "    a = camera_info_msg(k)\n"
        "    return camera_info_msg(PinholeIntrinsics.from_vertical_fov(\n        40.0, 64, 48\n    )).k, a\n"
    )


def test_a_second_run_changes_nothing_and_unrelated_imports_stay():
    src = (
        f"from {OLD_STANDING} import ARM_HOME, standing_com_xy\n"
        f"from {OLD_QOS} import RELIABLE\n"
        "from quadruped_grasp.params import param\nfrom . import sibling\n"
        "info = k.to_camera_info()\n"
    )
    once = rw.rewrite(src, ".py")
    assert once != src and rw.rewrite(once, ".py") == once
    assert "from quadruped_grasp.params import param\nfrom . import sibling\n" in once


def test_check_mode_lists_without_writing(tmp_path):
    target = tmp_path / "mod.py"
    target.write_text(f"from {OLD_QOS} import RELIABLE\n")
    check = subprocess.run(
        [sys.executable, str(SCRIPT), "--check", str(tmp_path)], capture_output=True, text=True
    )
    assert check.returncode == 1 and str(target) in check.stdout
    assert target.read_text() == f"from {OLD_QOS} import RELIABLE\n"
    subprocess.run([sys.executable, str(SCRIPT), str(tmp_path)], check=True, capture_output=True)
    assert target.read_text() == "from quadruped_grasp.ros.qos import RELIABLE\n"
