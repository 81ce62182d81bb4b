"""Which machine made a figure (standard library and numpy only).

Machines of one kind differ about 3x in speed per core, so a latency, a real-time factor or a
test time means little without the machine it came from. ``machine_info()`` gives what every
results file and summary line carries: the CPU model, the cores (all, and those this process
may run on: ``squeeze`` pins to one), the load average, the git commit, and a calibration
measured now, in this process: a fixed single-thread Python workload and a fixed numpy
workload of small arrays (what the nodes spend their time on), in operations per second, and
``speed_index``, the Python figure over the development machine's (1.0 there; about 0.33 on a
machine 3x slower per core, or on one core shared with a busy process).

The calibration takes ``CALIBRATION_S`` seconds (``QUADRUPED_GRASP_CALIBRATION_S`` overrides:
the tests shorten it) and is measured once per process, on the first call: call it at the
start of a benchmark, before the load it measures.
"""

from __future__ import annotations

import functools
import os
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

CALIBRATION_S = 1.0
CALIBRATION_ENV = "QUADRUPED_GRASP_CALIBRATION_S"
# python_ops_per_s on the development machine (AMD EPYC, 2 cores, idle), 2026-12-24
REFERENCE_PYTHON_OPS = 7.1e6


def _python_op(x: int) -> int:
    """One unit of the Python workload: integer and float arithmetic, a branch, a call."""
    x = (x * 1103515245 + 12345) & 0x7FFFFFFF
    y = (x % 1000) * 0.001
    return x if y < 0.5 else x ^ 0x5555


_ARRAY = np.linspace(0.0, 1.0, 64)
_MATRIX = np.eye(8) + 0.01


def _numpy_op() -> float:
    """One unit of the numpy workload: the small-array calls the nodes make."""
    a = np.sin(_ARRAY) * 0.5 + _ARRAY
    m = _MATRIX @ _MATRIX
    return float(a.sum() + np.trace(m))


def _rate(work, seconds: float) -> float:
    n, start = 0, time.perf_counter()
    end = start + seconds
    while True:
        for _ in range(200):
            work()
        n += 200
        now = time.perf_counter()
        if now >= end:
            return n / (now - start)


def calibrate(seconds: float) -> dict[str, float]:
    """Operations per second of the two fixed workloads, ``seconds`` in all."""
    state = [1]

    def python_op() -> None:
        state[0] = _python_op(state[0])

    py = _rate(python_op, seconds / 2.0)
    npy = _rate(_numpy_op, seconds / 2.0)
    return {
        "python_ops_per_s": round(py),
        "numpy_ops_per_s": round(npy),
        "seconds": seconds,
        "speed_index": round(py / REFERENCE_PYTHON_OPS, 3),
    }


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _git(root: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=5)


def git_commit(root: Path | None = None) -> str | None:
    """The checkout's commit, with "+dirty" when it has uncommitted changes; None outside one."""
    root = root or Path(__file__).resolve().parents[1]
    try:
        head = _git(root, "rev-parse", "--short=12", "HEAD")
        if head.returncode != 0:
            return None
        dirty = _git(root, "status", "--porcelain", "--untracked-files=no").stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+dirty" if dirty else "")


@functools.cache
def _calibration() -> dict[str, float]:
    seconds = float(os.environ.get(CALIBRATION_ENV, CALIBRATION_S))
    return calibrate(max(seconds, 0.01))


def machine_info() -> dict:
    """The machine and its state now (the calibration: measured once, at the first call)."""
    calibration = _calibration()
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count() or 1
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "cpu_model": cpu_model(),
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "load_average": [round(v, 2) for v in load],
        "calibration": calibration,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "commit": git_commit(),
    }


def machine_line(info: dict | None = None, short: bool = False) -> str:
    """The machine in one line, for summaries (``short``: the CPU, speed index and load)."""
    m = info or machine_info()
    c = m["calibration"]
    if short:
        return (
            f"machine {m['cpu_model']} x{m['usable_cores']}, speed index "
            f"{c['speed_index']:.2f}, load {m['load_average'][0]:.2f}"
        )
    cores = (
        f"{m['usable_cores']} of {m['cores']} cores"
        if m["usable_cores"] != m["cores"]
        else f"{m['cores']} cores"
    )
    return (
        f"machine: {m['cpu_model']}, {cores}, load {m['load_average'][0]:.2f}, speed index "
        f"{c['speed_index']:.2f} ({c['python_ops_per_s'] / 1e6:.2f} M Python ops/s), "
        f"commit {m['commit'] or 'unknown'}"
    )
