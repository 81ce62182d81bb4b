"""Lockstep means deterministic: the same scenario and seed give the same episode record, in
every sim-time field, trace and outcome, on an idle machine and beside a busy process."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import asdict

import pytest
from ros_helpers import next_domain_id

from grasp_eval.episode_runner import run_episode

pytestmark = pytest.mark.ros

# wall clock, not sim time; the machine (its load and calibration) is where the record was made
WALL_FIELDS = {"wall_time_s", "wall_running_s", "diagnostics", "machine"}


def same(a, b) -> bool:
    """Exact equality, NaN equal to NaN, through lists, tuples and dicts."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    return a == b


def record(scenario: str, seed: int, timeout: float) -> dict:
    r = asdict(run_episode(scenario, seed, timeout_sim_s=timeout, domain=next_domain_id()))
    # every odometry state found its IMU sample (lockstep reads the IMU reliably: a lost one
    # would skip an odometry update and change odometry_error_m)
    legs = next(v for k, v in r["diagnostics"].items() if k.startswith("leg_controller"))
    assert legs["odometry_unpaired"] == "0", legs
    return {k: v for k, v in r.items() if k not in WALL_FIELDS}


# slow (two whole episodes; make test-all). The trace's ground-truth fields are compared too:
# the recorder acknowledges a state only once it holds that time's ground truth. The far
# episode walks: cmd_vel from jtp to the leg controller and gdc's target points are in the
# barrier too.
@pytest.mark.slow
# static seed 3 needs three grasps with the D435 depth model (lifted at 16.1 s, held at 18.1 s):
# its timeout leaves time for the hold to be judged
@pytest.mark.parametrize(("scenario", "seed", "timeout"), [("static", 3, 30.0), ("far", 2, 60.0)])
def test_the_same_seed_gives_the_same_record_beside_a_busy_process(scenario, seed, timeout):
    first = record(scenario, seed, timeout)
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        second = record(scenario, seed, timeout)
    finally:
        busy.kill()
        busy.wait()
    assert first["success"], first["outcome"]
    differ = [k for k in first if not same(first[k], second[k])]
    trace = [k for k in first["trace"] if not same(first["trace"][k], second["trace"][k])]
    assert differ == [], f"fields {differ} differ (trace: {trace})"


def test_same_compares_exactly_and_nan_aware():
    assert same({"a": [1.0, math.nan]}, {"a": (1.0, math.nan)})
    assert not same({"a": [1.0, 2.0]}, {"a": [1.0, 2.0 + 1e-15]})
