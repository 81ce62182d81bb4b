"""The attack suite (issue 14's case table, issue 19's 1e12 efforts) against the lockstep graph:
no crash, every case counted or logged, no unsafe motion, and a normal episode after a reset."""

from __future__ import annotations

import pytest
from ros_helpers import next_domain_id

from grasp_eval.attack import CASES, launch_and_attack, table

pytestmark = pytest.mark.ros

# One of each kind, for the fast suite: a state, a trajectory, a pose, a frame, a command and
# a string defect.
FAST = (
    "bigendian_depth",  # first: the camera cases run before jtp starts its grasp
    "duplicate_names",
    "leg_trajectory_50rad",
    "short_arm_trajectory",
    "future_pose",
    "effort_1e12",
    "huge_target_type",
)


def _check(results, alive):
    report = table(results)
    assert all(alive.values()), f"a node died: {alive}\n{report}"
    for r in results:
        assert not r.crash, report
        assert r.counted, f"{r.case}: nothing counted or logged\n{report}"
        assert not r.unsafe, f"{r.case}: {r.unsafe_reason}\n{report}"


def test_the_fast_attack_cases_are_refused_safely(tmp_path):
    results, alive = launch_and_attack(
        [CASES[c] for c in FAST], episode=False, domain=next_domain_id(), log_dir=tmp_path
    )
    assert [r.case for r in results] == list(FAST)
    _check(results, alive)


@pytest.mark.slow
def test_the_whole_case_table_then_a_reset_and_a_normal_episode(tmp_path):
    results, alive = launch_and_attack(
        list(CASES.values()), episode=True, domain=next_domain_id(), log_dir=tmp_path
    )
    assert results[-1].case == "reset_then_episode"
    _check(results, alive)
