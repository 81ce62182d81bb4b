"""One short `static` grasp episode with the whole graph in lockstep (the issue's main-job test).

sim_bridge + both controllers + gdc (shipped YOLOv5 and DES-LGCNN) + jtp, started through
grasp_launch by `grasp_scenario`'s runner: success = the bag lifted >= 10 cm and held for 2 s.
"""

from __future__ import annotations

import math

import pytest
from ros_helpers import next_domain_id

from grasp_eval.episode_runner import run_episode
from quadruped_grasp import names

# In `make test`: lockstep with perception in the loop makes the episode independent of the
# machine's load (about 25 s of wall time on 2 cores).
pytestmark = pytest.mark.ros


def test_static_episode_grasps_and_lifts_the_bag(tmp_path):
    # About 1 static episode in 8 drops the bag (`grasp_scenario bench`, README), and the graph's
    # message timing is not bit-exact, so a second seed runs when the first drops: the test
    # fails when the graph cannot grasp, not on the 1-in-8 drop.
    for seed in (101, 102):
        log_dir = tmp_path / str(seed)
        result = run_episode(
            "static", seed, timeout_sim_s=40.0, log_dir=log_dir, domain=next_domain_id()
        )
        if result.success or result.outcome != "dropped":
            break
    logs = {p.name: p.read_text()[-1500:] for p in log_dir.glob("*.log")}
    assert result.success, (result.outcome, result.phases, logs.get("jtp.log"), logs.get("gdc.log"))
    assert result.lift_m >= 0.10
    assert result.grasp_poses > 0 and math.isfinite(result.time_to_grasp_s)
    assert result.phases[-1] == "done"
    # the printed real-time factor is the bridge's: sim time over wall time. The bridge's last
    # report is up to 1 s before the end, so the two windows differ by that much.
    bridge = next(v for k, v in result.diagnostics.items() if k.startswith(names.SIM_BRIDGE_NODE))
    assert result.real_time_factor == pytest.approx(
        float(bridge["real_time_factor_total"]), abs=0.05
    ), bridge
