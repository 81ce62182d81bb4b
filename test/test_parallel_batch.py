"""grasp_scenario batch|bench --workers N: episodes in local processes, merged in seed order, a
dead worker reported as that episode's failure."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import asdict

import pytest
from batch_args import batch_args

from grasp_eval import scenario_batch as batch
from grasp_eval import scenario_runner as sr
from grasp_eval.distributed import ray_available
from grasp_eval.episode_result import EpisodeResult, failed_result


def test_workers_merge_in_episode_order_and_report_a_dead_worker(monkeypatch, tmp_path):
    domains = []

    def fake_worker(scenario, seed, args, domain, out):
        domains.append(domain)
        if seed == 2:  # this worker dies without a result
            return [sys.executable, "-c", "import sys; sys.exit(3)"]
        r = failed_result(scenario, seed, "stand-in")
        r = EpisodeResult(**{**asdict(r), "success": True, "outcome": "lifted"})
        delay = 0.5 if seed == 0 else 0.0  # the first finishes last
        text = json.dumps(asdict(r))
        code = f"import time; time.sleep({delay}); open({str(out)!r}, 'w').write({text!r})"
        return [sys.executable, "-c", code]

    monkeypatch.setattr(batch, "_worker_command", fake_worker)
    episodes = [("static", s) for s in range(4)]
    results = batch.run_parallel(episodes, batch_args(domain=40), workers=2)
    assert [r.seed for r in results] == [0, 1, 2, 3]
    assert [r.success for r in results] == [True, True, False, True]
    assert "worker exited with code 3" in results[2].outcome
    assert set(domains) == {40, 41}  # one domain per slot
    assert math.isnan(results[2].time_to_grasp_s)


def test_worker_command_carries_the_episode_and_its_faults(tmp_path):
    args = batch_args(
        gdc_restart=0.5,
        drop_frames=0.2,
        hide_target=[1.0, 2.0],
        param=["gdc:d_min:=0.25"],
        distractors=2,
    )
    cmd = batch._worker_command("dts", 7, args, 101, tmp_path / "r.json")
    text = " ".join(cmd)
    # --distractors too: without it a worker's `run` would have none while the JSON says 2
    for part in (
        "run --scenario dts --seed 7",
        "--domain 101",
        "--gdc-restart 0.5",
        "--drop-frames 0.2",
        "--hide-target 1.0 2.0",
        "--param gdc:d_min:=0.25",
        "--distractors 2",
    ):
        assert part in text


@pytest.mark.slow
@pytest.mark.ros
def test_two_workers_give_the_serial_batch(tmp_path):
    """Deterministic lockstep episodes are independent: 2 local workers, and Ray, merge to the
    serial JSON."""

    def batch(*how: str) -> dict:
        out = tmp_path / f"batch_{'_'.join(how)}.json"
        episodes = ["--scenario", "static", "--episodes", "2", "--seed", "3"]
        rest = ["--timeout", "20", "--distractors", "1", "--json", str(out)]
        code = sr.main(["batch", *episodes, *how, *rest])
        assert code == 0
        return json.loads(out.read_text())

    serial = batch("--workers", "1")
    fanned = [batch("--workers", "2")]
    if ray_available():  # Ray's own local cluster, 2 episodes at once
        fanned.append(batch("--ray", "local", "--ray-cpus", "1"))
    for parallel in fanned:
        assert [e["seed"] for e in parallel["per_episode"]] == [3, 4]
        assert parallel["per_episode"] == serial["per_episode"]
        for key in ("success_rate", "visibility_mean", "time_to_grasp_median_s", "outcomes"):
            assert parallel[key] == serial[key], key
