"""The graph survives faults mid-episode (scenario issue, section 5): gdc stopped and restarted
during the approach (jtp holds without fresh grasp poses, then continues), with the whole graph in
lockstep through `grasp_scenario`'s runner."""

from __future__ import annotations

import pytest
from ros_helpers import next_domain_id

from grasp_eval.episode_graph import Faults
from grasp_eval.episode_runner import run_episode

# A minute of wall time (a whole episode with gdc stopped and restarted): `make test-all`.
pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_gdc_restart_mid_approach_jtp_holds_then_continues(tmp_path):
    result = run_episode(
        "static",
        2,
        timeout_sim_s=40.0,
        log_dir=tmp_path,
        domain=next_domain_id(),
        faults=Faults(gdc_stop_at=0.3, gdc_down_s=2.0),
    )
    jtp_log = (tmp_path / "jtp.log").read_text()
    assert any(f.startswith("gdc stopped") for f in result.faults), result.faults
    assert any(f.startswith("gdc restarted") for f in result.faults), result.faults
    assert (tmp_path / "gdc_restarted" / "gdc.log").is_file()
    # the planner noticed the silence and held, then a pose from the new gdc resumed it
    assert "holding" in jtp_log, jtp_log[-2000:]
    assert "approach resumed" in jtp_log, jtp_log[-2000:]
    assert "graph exited" not in result.outcome  # no node of the main graph died
    # ... and the episode went on through closing and lifting to the end (whether the bag stays
    # in the jaws is the grasp statistics' business, `grasp_scenario bench`)
    assert result.phases[-3:] == ["closing", "lifting", "done"], (result.outcome, result.phases)


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_jtp_killed_mid_approach_the_robot_stays_up_jtp_comes_back_and_grasps(tmp_path, mode):
    """Issue 27: SIGKILL jtp 1 s into the approach. The launcher respawns it (every node but
    sim_bridge respawns); meanwhile the controllers hold the robot; the new jtp starts idle,
    gdc's d_min gate opens again for it, it scans (nothing in view up close) and grasps."""
    result = run_episode(
        "static",
        2,
        timeout_sim_s=40.0,
        mode=mode,
        log_dir=tmp_path,
        domain=next_domain_id(),
        extra_params=("jtp:scan_after:=2.0",),
        faults=Faults(kill=("jtp", 1.0)),
    )
    assert any(f.startswith("jtp killed at") for f in result.faults), result.faults
    assert result.respawns.get("jtp", 0) >= 1, (result.respawns, result.faults)
    assert not result.fell, result.outcome
    assert "graph exited" not in result.outcome
    launcher = next(v for k, v in result.diagnostics.items() if k.startswith("grasp_launch"))
    assert launcher["jtp_exits"] == "1" and launcher["jtp_last_exit_code"] == "-9", launcher
    assert result.success, (result.outcome, result.phases)
