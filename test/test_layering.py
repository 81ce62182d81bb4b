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
    # The URDF's frames on tf (robot_state_publisher's role), over the contract only.
    "state_publisher": frozenset({CONTRACT}),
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


# --- import circles between modules -------------------------------------------------------------


def project_modules(root: Path = REPO) -> dict[str, tuple[Path, bool]]:
    """Dotted name -> (file, is a package's __init__) of every module of the packages."""
    out = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            is_package = parts[-1] == "__init__"
            out[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return out


def imported_modules(source: str, module: str, is_package: bool, known) -> set[str]:
    """The modules of ``known`` that ``source`` (module ``module``) imports, at any depth:
    ``from pkg import sub`` is the module ``pkg.sub`` when there is one, else ``pkg``."""

    def deepest(name: str) -> str | None:
        while name and name not in known:
            name = name.rpartition(".")[0]
        return name or None

    tree = ast.parse(source)
    # imports for type annotations only (``if TYPE_CHECKING:``) never run: no circle
    typing_only = {
        id(n)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and ast.unparse(block.test).endswith("TYPE_CHECKING")
        for stmt in block.body
        for n in ast.walk(stmt)
    }
    out = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = module.split(".") if is_package else module.split(".")[:-1]
                parts = parts[: len(parts) - (node.level - 1)]
                base = ".".join([*parts, base] if base else parts)
            names = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names
            ]
        else:
            continue
        out |= {m for m in map(deepest, names) if m is not None and m != module}
    return out


def import_graph(root: Path = REPO) -> dict[str, set[str]]:
    modules = project_modules(root)
    return {
        name: imported_modules(path.read_text(encoding="utf-8"), name, is_package, modules)
        for name, (path, is_package) in modules.items()
    }


def import_circles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(frozenset(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return circles


def test_no_import_circle_between_modules():
    circles = import_circles(import_graph())
    assert not circles, "modules importing each other (put the shared piece below both):\n" + (
        "\n".join(" <-> ".join(sorted(c)) for c in circles)
    )


@pytest.mark.parametrize(
    ("sources", "expected"),
    [
        # two modules, one importing the other lazily inside a function
        ({"p.a": "import p.b\n", "p.b": "def f():\n    from p import a\n"}, [{"p.a", "p.b"}]),
        # three in a ring, relative imports
        (
            {"p.a": "from . import b\n", "p.b": "from .c import X\n", "p.c": "from .a import Y\n"},
            [{"p.a", "p.b", "p.c"}],
        ),
        # through a package's __init__ (from p import name: the package itself)
        ({"p": "from p.a import X\n", "p.a": "from p import Y\n"}, [{"p", "p.a"}]),
        # the way back for annotations only (if TYPE_CHECKING): no circle
        (
            {
                "p.a": "import p.b\n",
                "p.b": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from p.a import A\n",
            },
            [],
        ),
        # one way only: no circle
        ({"p.a": "import p.b\nimport numpy\n", "p.b": "from p.c import X\n", "p.c": ""}, []),
    ],
)
def test_the_circle_check_catches_planted_circles(sources, expected):
    known = set(sources)
    graph = {name: imported_modules(src, name, name == "p", known) for name, src in sources.items()}
    assert sorted(map(sorted, import_circles(graph))) == sorted(map(sorted, expected))
