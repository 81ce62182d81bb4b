"""ament_python packaging: console scripts land in lib/quadruped_grasp so `ros2 run` finds them."""

import sys
from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from quadruped_grasp.nodes import PACKAGE, console_scripts  # noqa: E402  (stdlib-only module)


def tree(folder: str) -> list[tuple[str, list[str]]]:
    """data_files entries that install ``folder`` recursively under share/quadruped_grasp."""
    entries: dict[str, list[str]] = {}
    for path in sorted((HERE / folder).rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            rel = path.relative_to(HERE)
            entries.setdefault(str(Path("share") / PACKAGE / rel.parent), []).append(str(rel))
    return sorted(entries.items())


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        *tree("config"),
        *tree("models"),
        *tree("launch"),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="quadruped_grasp maintainers",
    maintainer_email="maintainers@quadruped-grasp.invalid",
    description="Grasp detection and visibility-aware grasping for a quadruped with a manipulator",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": console_scripts()},
)
