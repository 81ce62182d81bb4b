"""Episodes fanned out: a ROS domain per episode per host, Ray tasks merged in order, a failed
or lost worker reported as that episode's failure."""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
from dataclasses import asdict

import pytest
from batch_args import batch_args

from grasp_eval import scenario_batch as batch
from grasp_eval import scenario_runner as sr
from grasp_eval.distributed import DomainClaim, episode_command, ray_available
from grasp_eval.episode_result import failed_result


def test_domain_claims_are_exclusive_and_go_with_their_process(tmp_path):
    with DomainClaim(230, tmp_path) as a, DomainClaim(230, tmp_path) as b:
        assert (a.domain, b.domain) == (230, 231)
        with DomainClaim(232, tmp_path) as c:
            assert c.domain == 232
            with DomainClaim(232, tmp_path) as d:
                assert d.domain == 0  # wraps round past 232
    with DomainClaim(230, tmp_path) as again:
        assert again.domain == 230  # released
    # a process holding a claim dies: its domain is free again
    code = (
        f"import sys, time, pathlib; sys.path.insert(0, {os.getcwd()!r}); from "
        f"grasp_eval.distributed import DomainClaim; c = DomainClaim(5, "
        f"pathlib.Path({str(tmp_path)!r})); print(c.domain, flush=True); time.sleep(60)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "5"
        assert DomainClaim(5, tmp_path).domain == 6
    finally:
        proc.kill()
        proc.wait()
    assert DomainClaim(5, tmp_path).domain == 5


def test_episode_command_is_grasp_scenario_run_with_the_claimed_domain(tmp_path):
    cmd = episode_command(["--scenario", "dts", "--seed", "7"], 141, tmp_path / "r.json")
    assert cmd[:4] == [sys.executable, "-m", "grasp_eval.scenario_runner", "run"]
    assert cmd[-4:] == ["--domain", "141", "--json", str(tmp_path / "r.json")]


def _args(**kw) -> argparse.Namespace:
    return batch_args(**{"ray": "local", "ray_cpus": 0.5, **kw})


@pytest.mark.skipif(not ray_available(), reason="ray is not installed")
def test_ray_tasks_merge_in_order_and_report_failures_per_episode(monkeypatch):
    from grasp_eval import distributed

    template = asdict(failed_result("static", 0, "stand-in"))

    def fake_episode(job, base_domain):  # runs in a Ray worker process
        import os as _os
        import time as _time

        seed = int(job[job.index("--seed") + 1])
        if seed == 1:
            raise RuntimeError("no result from the graph")
        if seed == 2:
            _os._exit(9)  # the worker process dies (a lost machine looks the same)
        _time.sleep(0.5 if seed == 0 else 0.0)  # the first finishes last
        return {**template, "seed": seed, "success": True, "outcome": "lifted"}

    real = distributed.run_on_ray
    monkeypatch.setattr(batch, "run_on_ray", lambda *a, **k: real(*a, **k, episode=fake_episode))
    results = batch.run_ray([("static", s) for s in range(4)], _args())
    assert [r.seed for r in results] == [0, 1, 2, 3]
    assert [r.success for r in results] == [True, False, False, True]
    assert "no result from the graph" in results[1].outcome
    assert results[2].outcome.startswith("failed") and "ray:" in results[2].outcome
    assert math.isnan(results[1].time_to_grasp_s)


def test_ray_and_workers_are_exclusive(capsys):
    with pytest.raises(SystemExit):
        sr.main(["batch", "--ray", "local", "--workers", "2", "--episodes", "1"])
    assert "--ray and --workers" in capsys.readouterr().err
