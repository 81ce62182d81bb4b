"""package.xml is complete for rosdep: every ROS interface package and Python library the
project imports is a dependency (a missing one fails `rosdep install` users at run time), or,
where the rosdistro index has no key for it, named in package.xml's comment (and pip
installs it)."""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = (
    "quadruped_grasp",
    "sim_bridge",
    "des_lgcnn_grasp",
    "jtp_planner",
    "joint_control",
    "leg_joint_controller",
    "manipulator_joint_controller",
    "grasp_launch",
    "grasp_eval",
    "state_publisher",
)
SOURCES = [p for d in PACKAGES for p in (REPO / d).rglob("*.py")]
# import name -> rosdep key, for the Python libraries the nodes and tools need
PYTHON_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "cv2": "python3-opencv",
    "pinocchio": "pinocchio",
    "torch": "python3-torch",
    "mujoco": "python3-mujoco-pip",
    "onnxruntime": "python3-onnxruntime-pip",
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
}
# ROS Python packages (their own rosdep keys)
ROS_PYTHON = {"rclpy", "ament_index_python", "launch", "launch_ros"}
# imported, no key in the rosdistro index (rosdep/python.yaml, rosdep/base.yaml): package.xml's
# comment names each, pip installs it
NO_ROSDEP_KEY = {"onnx", "ompl", "ray", "mpl_toolkits"}


def _imported_tops() -> set[str]:
    tops = set()
    for path in SOURCES:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                tops |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                tops.add(node.module.split(".")[0])
    return tops


def test_every_imported_ros_package_and_library_is_a_dependency():
    deps = {e.text for e in ET.parse(REPO / "package.xml").getroot() if e.tag.endswith("depend")}
    tops = _imported_tops()
    ros = {t for t in tops if t.endswith(("_msgs", "_srvs", "_interfaces")) or t == "rclpy"}
    assert ros - deps == set(), "add <exec_depend> for these"
    libs = {PYTHON_KEYS[t] for t in tops if t in PYTHON_KEYS}
    assert libs - deps == set()
    assert "python3-pytest-timeout" in deps  # colcon test runs pytest --timeout
    assert {t for t in tops if t in ROS_PYTHON} - deps == set()


def test_every_third_party_import_has_a_key_or_is_named_without_one():
    tops = _imported_tops() - set(PACKAGES) - set(sys.stdlib_module_names)
    ros = {t for t in tops if t.endswith(("_msgs", "_srvs", "_interfaces"))} | ROS_PYTHON
    unknown = tops - ros - set(PYTHON_KEYS) - NO_ROSDEP_KEY
    assert unknown == set(), "give each a rosdep key (PYTHON_KEYS) or name it in NO_ROSDEP_KEY"
    text = (REPO / "package.xml").read_text()
    comments = " ".join(text[a + 4 : text.index("-->", a)] for a in _find_all(text, "<!--"))
    for name in NO_ROSDEP_KEY:
        assert name in comments, f"package.xml's comment must say {name} has no rosdep key"


def _find_all(text: str, sub: str) -> list[int]:
    out, i = [], text.find(sub)
    while i >= 0:
        out.append(i)
        i = text.find(sub, i + 1)
    return out
