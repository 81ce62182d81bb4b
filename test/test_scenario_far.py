"""Issue 18, walk to grasp: one `far` episode with the whole graph in lockstep: the bag on the
ground 2.65 m ahead (far seed 5); jtp walks the base to the standoff (cmd_vel -> the leg
controller's crawl), keeps the camera on the bag, stops, squares up and grasps it. Success:
lifted and held; the robot never fell; the walking phases were entered; the legs' odometry
stayed within 10 cm of the ground truth. ~110 s of wall time on 2 cores: slow (make test-all;
the bench runs 20 seeds, results/scenarios_far.json)."""

from __future__ import annotations

import pytest
from ros_helpers import next_domain_id

from grasp_eval.episode_runner import run_episode

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_a_far_bag_is_walked_to_and_grasped(tmp_path):
    """Not seed 2 (1.74 m off): its bag is within the whole-body reach (the arm's links add
    up to 1.31 m), and it is taken without a walk."""
    result = run_episode("far", 5, log_dir=tmp_path, domain=next_domain_id())
    logs = {p.name: p.read_text()[-1500:] for p in tmp_path.glob("*.log")}
    assert result.success, (result.outcome, result.phases, logs.get("jtp.log"))
    assert not result.fell
    assert {"walk", "walk_stop", "approach"} <= set(result.phases)
    assert result.base_path_m > 0.3 and result.odometry_error_m < 0.10
