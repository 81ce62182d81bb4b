"""The contract's core is ROS-free: only ``quadruped_grasp/ros/`` may import ROS.

Every module of ``quadruped_grasp`` outside ``ros/`` is read from the AST (lazy imports inside
functions included) and imported in a fresh interpreter where every ROS package is blocked; it
must neither need one nor write the environment when it is imported.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CORE = REPO / "quadruped_grasp"
ROS_SUBPACKAGE = "quadruped_grasp.ros"

# The ROS client library, its message packages and the generated-code runtime.
ROS_PACKAGES = frozenset(
    {"rclpy", "rcl_interfaces", "builtin_interfaces", "rosidl_runtime_py", "rosidl_parser"}
)
ROS_SUFFIXES = ("_msgs", "_srvs", "_interfaces")


def is_ros(module: str) -> bool:
    """A ROS package, or the contract's ROS subpackage (which imports ROS)."""
    top = module.split(".")[0]
    return (
        top in ROS_PACKAGES
        or top.endswith(ROS_SUFFIXES)
        or module == ROS_SUBPACKAGE
        or module.startswith(ROS_SUBPACKAGE + ".")
    )


def core_modules() -> list[str]:
    """Dotted names of the contract's modules outside ``ros/``."""
    out = []
    for path in sorted(CORE.rglob("*.py")):
        parts = path.relative_to(REPO).with_suffix("").parts
        if parts[1:2] == ("ros",):
            continue
        out.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


def module_path(module: str) -> Path:
    path = REPO / Path(*module.split("."))
    return path / "__init__.py" if path.is_dir() else path.with_suffix(".py")


def ros_imports(source: str) -> list[str]:
    """``line: module`` of every ROS import in ``source`` (the AST, so lazy ones too)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            modules = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            base = node.module or ""
            # from quadruped_grasp import ros: the imported name is the module
            candidates = [base, *(f"{base}.{a.name}" for a in node.names)]
            modules = [m for m in candidates if is_ros(m)][:1]
        else:
            continue
        out += [f"{node.lineno}: {m}" for m in modules if is_ros(m)]
    return out


# Run in a fresh interpreter: block ROS, import the third-party modules given (their loaders may
# edit the environment: cv2 prepends to LD_LIBRARY_PATH), then the modules named on the command
# line, and print what failed and which environment variables those imports changed.
PROBE = textwrap.dedent(
    """
    import importlib, json, os, sys

    ROS_PACKAGES = set(json.loads(sys.argv[1]))
    ROS_SUFFIXES = tuple(json.loads(sys.argv[2]))


    class BlockRos:
        def find_spec(self, name, path=None, target=None):
            top = name.split(".")[0]
            if top in ROS_PACKAGES or top.endswith(ROS_SUFFIXES):
                raise ImportError(f"ROS package {name} imported by the ROS-free core")
            return None


    sys.meta_path.insert(0, BlockRos())
    for module in json.loads(sys.argv[3]):
        try:
            importlib.import_module(module)
        except ImportError:
            pass
    before = dict(os.environ)
    failed = {}
    for module in sys.argv[4:]:
        try:
            importlib.import_module(module)
        except Exception as exc:
            failed[module] = repr(exc)
    after = dict(os.environ)
    changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    print(json.dumps({"failed": failed, "environment_changed": changed}))
    """
)


def third_party(modules: list[str]) -> list[str]:
    """The top-level packages outside the project that ``modules`` import."""
    tops = set()
    for module in modules:
        for node in ast.walk(ast.parse(module_path(module).read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                tops |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                tops.add(node.module.split(".")[0])
    return sorted(t for t in tops if t != "quadruped_grasp" and not is_ros(t))


def probe(modules: list[str], extra_path: Path | None = None, preload: list[str] = ()) -> dict:
    env = dict(os.environ)
    paths = [str(REPO), *([str(extra_path)] if extra_path else [])]
    env["PYTHONPATH"] = os.pathsep.join(paths)
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            PROBE,
            json.dumps(sorted(ROS_PACKAGES)),
            json.dumps(ROS_SUFFIXES),
            json.dumps(list(preload)),
            *modules,
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_no_core_module_imports_ros_even_lazily():
    bad = []
    for module in core_modules():
        source = module_path(module).read_text(encoding="utf-8")
        bad += [f"{module}:{hit}" for hit in ros_imports(source)]
    assert not bad, "ROS imports in the ROS-free core (move them to quadruped_grasp/ros/):\n" + (
        "\n".join(bad)
    )


def test_every_core_module_imports_with_ros_blocked_and_leaves_the_environment_alone():
    modules = core_modules()
    assert "quadruped_grasp.params" in modules and "quadruped_grasp.ros.entry" not in modules
    result = probe(modules, preload=third_party(modules))
    assert result["failed"] == {}
    assert result["environment_changed"] == []


def test_the_blocked_import_catches_a_core_module_that_needs_ros(tmp_path):
    """The probe itself: a module importing a message package, or the ROS subpackage, fails;
    one writing the environment at import is named."""
    (tmp_path / "planted_msgs_user.py").write_text("from std_msgs.msg import String\n")
    (tmp_path / "planted_ros_user.py").write_text("from quadruped_grasp.ros import qos\n")
    (tmp_path / "planted_env.py").write_text("import os\nos.environ['PLANTED_BY_TEST'] = '1'\n")
    (tmp_path / "planted_fine.py").write_text("import numpy\nfrom quadruped_grasp import names\n")
    result = probe(
        ["planted_msgs_user", "planted_ros_user", "planted_env", "planted_fine"], tmp_path
    )
    assert set(result["failed"]) == {"planted_msgs_user", "planted_ros_user"}
    assert "std_msgs" in result["failed"]["planted_msgs_user"]
    assert "rclpy" in result["failed"]["planted_ros_user"]
    assert result["environment_changed"] == ["PLANTED_BY_TEST"]


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("from sensor_msgs.msg import Image\n", 1),
        ("def f():\n    from rcl_interfaces.msg import ParameterDescriptor\n", 1),
        ("import rclpy.node\nimport builtin_interfaces.msg as b\n", 2),
        ("def f():\n    from quadruped_grasp.ros.qos import RELIABLE\n", 1),
        ("from quadruped_grasp import ros\n", 1),
        ("from std_srvs.srv import Trigger\n", 1),
        # ROS-free: the contract's own modules, third-party, a name merely ending alike
        ("from quadruped_grasp import names\nimport numpy\nimport rospkg_like\n", 0),
        ("from quadruped_grasp.robot_model import RobotModel\nfrom . import x\n", 0),
    ],
)
def test_the_ast_check_catches_planted_ros_imports(source, expected):
    assert len(ros_imports(source)) == expected
