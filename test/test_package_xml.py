"""package.xml is complete for rosdep: every ROS interface package and Python library the
project imports is a dependency (a missing one fails `rosdep install` users at run time)."""

from __future__ import annotations

import ast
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
