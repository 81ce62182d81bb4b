"""The layers (docs/architecture.md): which package may import which, checked on the source.

Every import statement of every module (module level or inside functions, absolute or relative)
is read from the AST, so a lazy import inside a function cannot hide an upward dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

CONTRACT = "quadruped_grasp"
# The three peers over the contract: perception, planning, simulation. None imports another.
PEERS = ("des_lgcnn_grasp", "jtp_planner", "sim_bridge")
# Package -> the project packages it may import (besides itself).
ALLOWED: dict[str, frozenset[str]] = {
    CONTRACT: frozenset(),
    "des_lgcnn_grasp": frozenset({CONTRACT}),
    "jtp_planner": frozenset({CONTRACT}),
    "sim_bridge": frozenset({CONTRACT}),
    # The control layer: the PID core and its node, then the two controllers built on it.
    "joint_control": frozenset({CONTRACT}),
    "leg_joint_controller": frozenset({CONTRACT, "joint_control"}),
    "manipulator_joint_controller": frozenset({CONTRACT, "joint_control"}),
    # The process supervisor starts nodes by their registry entry, never by importing them.
    "grasp_launch": frozenset({CONTRACT}),
}
HARNESS = "grasp_eval"  # the top floor: may import every package, and none imports it
PACKAGES = (*ALLOWED, HARNESS)


def project_packages(root: Path = REPO) -> list[str]:
    """Top-level folders with an __init__.py, except the tests."""
    return sorted(
        p.name for p in root.iterdir() if (p / "__init__.py").is_file() and p.name != "test"
    )


def imported_packages(source: str, module: str) -> list[tuple[int, str]]:
    """(line, top-level package) of every import in ``source``; ``module`` is its dotted name
    (resolves relative imports)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # from . import x / from ..pkg import y: inside the same package
                base = module.split(".")[: -node.level] or [module.split(".")[0]]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            out.append((node.lineno, name.split(".")[0]))
    return out


def violations(package: str, source: str, module: str) -> list[str]:
    """Imports of ``source`` (a module of ``package``) that go up or sideways."""
    allowed = PACKAGES if package == HARNESS else {package, *ALLOWED[package]}
    bad = []
    for line, top in imported_packages(source, module):
        if top in PACKAGES and top not in allowed:
            bad.append(f"{module}:{line} imports {top}")
    return bad


def test_every_package_has_a_layer():
    assert set(project_packages()) == set(PACKAGES), (
        "a new top-level package needs a row in ALLOWED (and docs/architecture.md)"
    )


@pytest.mark.parametrize("package", PACKAGES)
def test_imports_follow_the_layers(package):
    bad = []
    for path in sorted((REPO / package).rglob("*.py")):
        module = ".".join(path.relative_to(REPO).with_suffix("").parts)
        bad += violations(package, path.read_text(encoding="utf-8"), module)
    assert not bad, "imports across the layers:\n" + "\n".join(bad)


def test_nothing_imports_the_harness_or_the_launcher_from_below():
    for package in ALLOWED:
        assert HARNESS not in ALLOWED[package]
    for peer in PEERS:
        assert ALLOWED[peer] == {CONTRACT}


@pytest.mark.parametrize(
    ("package", "source", "expected"),
    [
        # upward: perception into the harness, the contract into a peer
        ("des_lgcnn_grasp", "from grasp_eval.ground_truth import X\n", 1),
        ("quadruped_grasp", "import jtp_planner.planner\n", 1),
        # sideways between the peers, also hidden inside a function
        ("des_lgcnn_grasp", "def f():\n    from jtp_planner.planner import P\n", 1),
        ("sim_bridge", "import des_lgcnn_grasp\nimport jtp_planner as j\n", 2),
        ("jtp_planner", "from sim_bridge import simulation\n", 1),
        # the launcher does not import the nodes it starts
        ("grasp_launch", "from sim_bridge.sim_bridge_node import main\n", 1),
        # allowed: down into the contract, within the package, third-party, relative
        ("jtp_planner", "from quadruped_grasp import names\nimport numpy\n", 0),
        ("des_lgcnn_grasp", "from .grasp import Grasp\nfrom . import networks\n", 0),
        ("leg_joint_controller", "from joint_control.node import JointControllerNode\n", 0),
        ("grasp_eval", "import des_lgcnn_grasp, jtp_planner, sim_bridge\n", 0),
    ],
)
def test_the_check_catches_planted_imports(package, source, expected):
    assert len(violations(package, source, f"{package}.planted")) == expected
