"""Issue 33, clearing: a `clear` episode with the whole graph in lockstep (clear seed 7: five
bags, three of them ahead of the robot). The runner starts clearing (jtp/clear/start); jtp picks
the memory's choice, carries it on a finger to the drop box and puts it in; the record has the
clearing figures (before the carry pose held the bag on a finger, it crept out of the jaw on the
walk). And the episode is deterministic in lockstep: two runs of its first 40 s give the same
record. Slow (make test-all): 10-20 min of wall time on 2 loaded cores."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
from ros_helpers import next_domain_id
from test_lockstep_records import records as lockstep_records

from grasp_eval.episode_runner import run_episode

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.timeout(1800)]

FIRST_PLACE_S = 200.0  # sim s: the first bag picked, carried to the box and placed (seed 7)
FIRST_LIFT_S = 40.0  # sim s: the first bag lifted, the carry begun


@pytest.fixture(scope="module")
def first_place(tmp_path_factory):
    """One clear episode up to the first bag's place (seed 7)."""
    log_dir = tmp_path_factory.mktemp("clear")
    result = run_episode(
        "clear", 7, timeout_sim_s=FIRST_PLACE_S, log_dir=log_dir, domain=next_domain_id()
    )
    return result, {p.name: p.read_text()[-1500:] for p in log_dir.glob("*.log")}


def test_the_first_bag_is_picked_and_carried_without_a_wrong_pick_or_a_fall(first_place):
    result, logs = first_place
    fig = result.clearing
    assert fig is not None and fig["bags"] == 5, result.outcome
    assert math.isfinite(fig["started_at_s"]), logs.get("jtp.log")
    assert {"lifting", "done", "carry"} <= set(result.phases), (result.phases, logs.get("jtp.log"))
    assert fig["bags_lifted"] >= 1 and fig["status"]["mode"] == "clearing"
    assert fig["wrong_picks"] == 0 and fig["falls"] == 0 and not result.fell


def test_the_first_bag_is_placed_in_the_drop_box(first_place):
    result, logs = first_place
    fig = result.clearing
    assert {"place", "placed"} <= set(result.phases), (result.phases, logs.get("jtp.log"))
    assert fig["bags_in_box"] >= 1 and fig["drops"] == 0, fig


def test_a_clear_episode_is_deterministic_in_lockstep(tmp_path):
    """The bag memory is fed by gdc/detections and the odometry: the bridge waits for jtp's
    detections ack, and jtp places them at the state after them, so two runs agree on every
    sim-time field (lockstep_records' comparison)."""
    runs = []
    for run in range(2):
        result = run_episode(
            "clear",
            7,
            timeout_sim_s=FIRST_LIFT_S,
            log_dir=tmp_path / str(run),
            domain=next_domain_id(),
        )
        assert result.clearing is not None and math.isfinite(result.clearing["started_at_s"])
        runs.append(json.loads(json.dumps(dataclasses.asdict(result))))
    assert lockstep_records.differing_fields(*runs) == []
