"""grasp_scenario's statistics without running the graph: summarise() and eq. 26's window."""

from __future__ import annotations

import json
import math

import pytest

from grasp_eval.episode_result import EpisodeResult
from grasp_eval.episode_runner import FAILED_FOR_S, jtp_failed
from grasp_eval.scenario_summary import compare_batches, episode_line, summarise


def _result(seed, success, ttg, vis, err, attempts=1, offset=(0.01, 0.005, 0.002)):
    return EpisodeResult(
        scenario="dts",
        seed=seed,
        success=success,
        outcome="lifted" if success else "dropped",
        time_to_grasp_s=ttg,
        visibility=vis,
        visibility_tracking=1.0,
        replans=10,
        attempts=attempts,
        grasp_poses=30,
        final_grasp_error_m=err,
        final_grasp_offset_m=offset,
        detection_error_median_m=0.02,
        lift_m=0.19 if success else 0.0,
        sim_time_s=9.0,
        wall_time_s=25.0,
    )


def test_summary_statistics_and_per_episode_rows():
    results = [
        _result(100, True, 3.0, 0.8, 0.02),
        _result(101, False, 5.0, 0.6, 0.15),
        _result(102, True, 4.0, math.nan, math.nan, attempts=2, offset=(math.nan,) * 3),
        _result(103, True, 3.2, 0.9, 0.04, offset=(0.03, 0.015, 0.004)),
    ]
    out = summarise(results)
    assert out["episodes"] == 4 and out["success_rate"] == pytest.approx(3 / 4)
    assert out["visibility_mean"] == pytest.approx(0.7667, abs=1e-4)  # NaN episodes left out
    assert out["time_to_grasp_median_s"] == pytest.approx(3.2)  # successes only
    # per axis (along the bag, across it, height) over the episodes with a closing
    assert out["final_grasp_offset_median_m"] == pytest.approx([0.01, 0.005, 0.002])
    rows = out["per_episode"]
    assert [r["seed"] for r in rows] == [100, 101, 102, 103]
    assert rows[1]["outcome"] == "dropped" and rows[1]["final_grasp_error_m"] == 0.15
    assert rows[2]["visibility"] is None  # NaN -> null: the JSON stays standard
    assert rows[2]["final_grasp_offset_m"] == [None, None, None]
    assert rows[3]["final_grasp_offset_m"] == [0.03, 0.015, 0.004]
    assert [r["attempts"] for r in rows] == [1, 1, 2, 1] and out["retried"] == 1
    json.loads(json.dumps(out, allow_nan=False))


@pytest.mark.parametrize("bad", ["foo", "gdc:d_min=0.25", "camera:d_min:=0.25"])
def test_param_overrides_are_validated(bad, capsys):
    from grasp_eval.scenario_runner import main

    with pytest.raises(SystemExit) as exc:
        main(["batch", "--episodes", "1", "--param", bad])
    assert exc.value.code == 2
    assert "NODE:NAME:=VALUE" in capsys.readouterr().err


def test_a_failed_jtp_ends_the_episode_only_when_it_stays_failed():
    """jtp's `failed` after a rejected pose is recoverable (a valid pose starts over): the
    episode fails only after FAILED_FOR_S in `failed`, with jtp's last rejection reason."""
    diag = {"jtp: planner": {"phase": "failed", "last_rejection": "grasp pose unreachable"}}
    phases = [(0.0, "idle"), (0.2, "approach"), (6.2, "failed")]
    assert jtp_failed(phases, 6.2 + FAILED_FOR_S - 0.01, diag) is None
    out = jtp_failed(phases, 6.2 + FAILED_FOR_S, diag)
    assert out == "failed: jtp phase failed (grasp pose unreachable)"
    assert jtp_failed(phases, 6.2 + FAILED_FOR_S, {}) == "failed: jtp phase failed"
    recovered = [*phases, (7.0, "approach")]
    assert jtp_failed(recovered, 20.0, diag) is None
    assert jtp_failed([], 20.0, diag) is None


def test_realtime_bench_refuses_workers_that_would_share_cores(monkeypatch, capsys):
    """Real-time episodes side by side on too few cores measure each other: refused up front,
    before any graph starts; lockstep (load changes only its wall time) is not refused."""
    from grasp_eval import scenario_batch, scenario_runner

    assert scenario_batch.realtime_workers_crowd(2, cpus=2)
    assert not scenario_batch.realtime_workers_crowd(2, cpus=16)
    assert not scenario_batch.realtime_workers_crowd(1, cpus=2)
    monkeypatch.setattr(scenario_batch.os, "cpu_count", lambda: 2)
    started = []
    monkeypatch.setattr(scenario_batch, "run_parallel", lambda *a, **k: started.append(a) or [])
    with pytest.raises(SystemExit) as exc:
        scenario_runner.main(["bench", "--mode", "realtime", "--workers", "2", "--episodes", "1"])
    assert exc.value.code == 2 and not started
    assert "--mode realtime --workers 2" in capsys.readouterr().err


def test_keep_failed_writes_the_records_of_failed_episodes_only(tmp_path):
    from grasp_eval.scenario_batch import keep_failed

    t = [0.0, 0.5, 1.0]
    trace = {
        "t": t,
        "ee": [[0.5, 0.0, 0.4]] * 3,
        "target": [[0.7, 0.0, -0.5]] * 3,
        "hip_z": [[0.62] * 4] * 3,
        "base": [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.1]],
        "target_world": [[2.0, 0.0, 0.06]] * 3,
    }
    ok, bad = _result(1, True, 3.0, 0.9, 0.02), _result(2, False, math.nan, 0.5, math.nan)
    bad.trace, bad.diagnostics = (
        trace,
        {"leg_controller: joint controller": {"missed_periods": "7"}},
    )
    written = keep_failed([ok, bad], tmp_path / "failed")
    assert sorted(p.name for p in written) == ["episode.json", "trajectory.png"]
    assert not (tmp_path / "failed" / "dts_1").exists()
    kept = json.loads((tmp_path / "failed" / "dts_2" / "episode.json").read_text())
    assert kept["seed"] == 2 and kept["trace"]["t"] == t
    assert kept["diagnostics"]["leg_controller: joint controller"]["missed_periods"] == "7"


def test_compare_batches_pairs_the_seeds_both_ran():
    """Success and time to grasp differ seed by seed over the seeds of both batches only; the
    time over the seeds both lifted."""

    def batch(rows):
        keys = ("seed", "outcome", "time_to_grasp_s", "visibility", "final_grasp_error_m")
        return {"per_episode": [dict(zip(keys, row, strict=True)) for row in rows]}

    method = batch(
        [(1, "lifted", 3.0, 0.9, 0.02), (2, "lifted", 4.0, 0.8, 0.03),
         (3, "dropped", None, 0.5, None), (9, "lifted", 1.0, 1.0, 0.01)]
    )  # fmt: skip
    baseline = batch(
        [(1, "lifted", 5.0, 0.7, 0.05), (2, "dropped", None, 0.6, None),
         (3, "lifted", 6.0, 0.9, 0.02), (4, "lifted", 2.0, 0.9, 0.02)]
    )  # fmt: skip
    out = compare_batches(method, baseline)
    assert out["seeds"] == 3  # 1, 2, 3: seed 9 and seed 4 ran in one batch only
    assert out["success_diff"] == pytest.approx((0 + 1 - 1) / 3)
    assert out["both_lifted"] == 1 and out["time_to_grasp_diff_median_s"] == pytest.approx(-2.0)
    # visibility and grasp error over the seeds both lifted (seed 1 only)
    assert out["visibility_diff_median"] == pytest.approx(0.2)
    assert out["grasp_error_m_diff_median"] == pytest.approx(-0.03)


def test_the_episode_line_names_what_happened():
    plain = _result(5, True, 3.25, 0.8, 0.02)
    line = episode_line(plain)
    assert line.startswith("dts seed 5: SUCCESS (lifted); time to grasp 3.25 s, visibility 0.800")
    assert "grasp error 2.0 cm (0.5 across the bag)" in line
    assert "walked" not in line and "FELL" not in line and "faults" not in line
    walked = _result(6, False, math.nan, 0.5, math.nan)
    walked.base_path_m, walked.odometry_error_m, walked.fell = 1.234, 0.05, True
    walked.faults = ["gdc stopped at 1.00 s"]
    line = episode_line(walked)
    assert line.startswith("dts seed 6: FAILURE (dropped)")
    assert "walked 1.23 m, odometry off by 5.0 cm" in line
    assert "; FELL" in line and "; faults: gdc stopped at 1.00 s" in line


def _batch_args(**kw):
    import argparse
    from pathlib import Path

    base = dict(
        mode="lockstep",
        timeout=None,
        domain=None,
        gdc_restart=None,
        drop_frames=0.0,
        hide_target=None,
        param=["jtp:d_min:=0.3"],
        distractors=2,
        seed=10,
        episodes=2,
        ray=None,
        workers=1,
        squeeze=False,
        keep_failed=None,
        baseline_param=[],
    )
    base.update(kw)
    if isinstance(base["keep_failed"], str):
        base["keep_failed"] = Path(base["keep_failed"])
    return argparse.Namespace(**base)


def test_a_batch_runs_its_seeds_and_its_baseline_beside_it(monkeypatch, tmp_path):
    """The serial batch: args.episodes seeds from args.seed, the baseline's parameters on top
    of the batch's, the baseline's failures kept under their own label."""
    from grasp_eval import scenario_batch
    from grasp_eval.episode_graph import Faults

    ran = []

    def fake_episode(scenario, seed, timeout, **kw):
        ran.append((scenario, seed, timeout, kw["extra_params"]))
        whole_body = "jtp:whole_body:=false" not in kw["extra_params"]
        return _result(seed, whole_body, 3.0, 0.8, 0.02)

    monkeypatch.setattr(scenario_batch, "run_episode", fake_episode)
    args = _batch_args(keep_failed=str(tmp_path / "kept"))
    params = ("jtp:d_min:=0.3", "sim_bridge:distractors:=2")
    out = scenario_batch.run_batch("dts", args, Faults(), params, ("jtp:whole_body:=false",))
    assert [(s, seed) for s, seed, *_ in ran] == [("dts", 10), ("dts", 11)] * 2
    assert ran[0][2] == 45.0 and ran[0][3] == params
    assert ran[2][3] == (*params, "jtp:whole_body:=false")
    assert out["success_rate"] == 1.0 and out["baseline"]["success_rate"] == 0.0
    assert out["baseline"]["params"] == ["jtp:whole_body:=false"]
    assert out["versus_baseline"]["success_diff"] == 1.0
    # the baseline's failures are kept under its label, the method's (none here) beside it
    assert sorted(p.name for p in (tmp_path / "kept").iterdir()) == ["baseline"]
    kept = json.loads((tmp_path / "kept" / "baseline" / "dts_11" / "episode.json").read_text())
    assert kept["seed"] == 11 and kept["outcome"] == "dropped"


def test_labelled_baselines_each_run_beside_the_batch(monkeypatch):
    """``LABEL=NODE:NAME:=VALUE`` items group into one baseline per label, each its own run
    of the seeds with its own comparison; unlabelled items stay ``baseline``."""
    from grasp_eval import scenario_batch
    from grasp_eval.episode_graph import Faults

    assert scenario_batch.split_baseline_label("jtp:choice_policy:=nearest") == (
        "baseline",
        "jtp:choice_policy:=nearest",
    )
    assert scenario_batch.split_baseline_label("home_arm=jtp:gaze:=false") == (
        "home_arm",
        "jtp:gaze:=false",
    )
    items = ("nearest=jtp:choice_policy:=nearest", "home_arm=jtp:gaze:=false", "home_arm=a:b:=1")
    assert scenario_batch.baseline_sets(items) == {
        "nearest": ("jtp:choice_policy:=nearest",),
        "home_arm": ("jtp:gaze:=false", "a:b:=1"),
    }
    ran = []

    def fake_episode(scenario, seed, timeout, **kw):
        ran.append(kw["extra_params"])
        return _result(seed, "jtp:gaze:=false" not in kw["extra_params"], 3.0, 0.8, 0.02)

    monkeypatch.setattr(scenario_batch, "run_episode", fake_episode)
    out = scenario_batch.run_batch("clear", _batch_args(), Faults(), (), items[:2])
    nearest, home = ("jtp:choice_policy:=nearest",), ("jtp:gaze:=false",)
    assert ran == [(), (), nearest, nearest, home, home]
    assert "baseline" not in out and set(out["baselines"]) == {"nearest", "home_arm"}
    assert out["baselines"]["home_arm"]["params"] == ["jtp:gaze:=false"]
    assert out["baselines"]["home_arm"]["success_rate"] == 0.0
    assert out["versus_baselines"]["home_arm"]["success_diff"] == 1.0
    assert out["versus_baselines"]["nearest"]["success_diff"] == 0.0


def test_the_bench_records_its_command_line_and_each_scenario(monkeypatch):
    from grasp_eval import scenario_batch
    from grasp_eval.episode_graph import Faults

    monkeypatch.setattr(
        scenario_batch, "run_batch", lambda name, *a: {"scenario": name, "baseline": a[-1]}
    )
    args = _batch_args(workers=3, timeout=90.0, baseline_param=["jtp:whole_body:=false"])
    out = scenario_batch.run_bench(["static", "reach"], args, Faults(), ())
    assert out["command"] == (
        "grasp_scenario bench --episodes 2 --seed 10 --mode lockstep --scenarios static,reach "
        "--workers 3 --distractors 2 --timeout 90 --param jtp:d_min:=0.3 "
        "--baseline-param jtp:whole_body:=false"
    )
    assert out["seeds"] == [10, 11] and out["episodes_per_scenario"] == 2
    assert out["scenarios"]["reach"] == {
        "scenario": "reach",
        "baseline": ("jtp:whole_body:=false",),
    }
    assert out["wall_time_s"] >= 0.0
