"""sim_bridge's GL environment: MUJOCO_GL at import (mujoco reads it when first imported), and
PyOpenGL's platform only when a renderer is about to be made (select_pyopengl_platform)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

PROBE = """
import json, os
import sim_bridge
at_import = os.environ.get("PYOPENGL_PLATFORM")
sim_bridge.select_pyopengl_platform()
print(json.dumps([os.environ["MUJOCO_GL"], at_import, os.environ["PYOPENGL_PLATFORM"]]))
"""


def run_probe(**env_vars: str) -> list:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env.update(env_vars, PYTHONPATH=str(REPO))
    done = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, check=True
    )
    return json.loads(done.stdout)


@pytest.mark.parametrize(
    ("env_vars", "expected"),
    [
        ({}, ["egl", None, "egl"]),  # the headless default
        ({"MUJOCO_GL": "osmesa"}, ["osmesa", None, "osmesa"]),  # follows MuJoCo's choice
        ({"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}, ["egl", "egl", "egl"]),  # kept
    ],
)
def test_pyopengl_platform_is_chosen_when_asked_not_at_import(env_vars, expected):
    assert run_probe(**env_vars) == expected
