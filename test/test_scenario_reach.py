"""Issue 18, item 1, whole-body reach: one `reach` episode with the whole graph in lockstep: the
bag on the ground 1.63 m ahead (reach seed 0), 20 cm beyond what the arm reaches with the
paper's squat, and walking off (jtp walk_trigger_distance 0): jtp leans the torso over the
planted feet (shift, height, pitch), grasps and lifts the bag. Success: lifted and held, one
approach that leaned, the base's feet never walked (the base moved by the lean only), never
fell. ~30 s of wall time on 2 cores: slow (make test-all; the bench runs 20 seeds against the
squat-and-walk baseline, results/scenarios_reach.json)."""

from __future__ import annotations

import pytest
from ros_helpers import next_domain_id

from grasp_eval.episode_runner import run_episode
from sim_bridge.scenarios import REACH_RANGE_M, make_scenario

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_a_bag_beyond_the_squats_reach_is_grasped_by_leaning(tmp_path):
    x = make_scenario("reach", 0).layout.target_xyz_yaw[0]
    assert REACH_RANGE_M[0] <= x <= REACH_RANGE_M[1]
    result = run_episode(
        "reach",
        0,
        log_dir=tmp_path,
        domain=next_domain_id(),
        extra_params=("jtp:walk_trigger_distance:=0.0",),
    )
    logs = {p.name: p.read_text()[-1500:] for p in tmp_path.glob("*.log")}
    assert result.success, (result.outcome, result.phases, logs.get("jtp.log"))
    assert not result.fell
    assert not {"walk", "walk_stop", "scan"} & set(result.phases)
    jtp = next(v for v in result.diagnostics.values() if "leans" in v)
    assert int(jtp["leans"]) == 1
    assert result.base_path_m < 0.2  # the lean's shift, no steps
