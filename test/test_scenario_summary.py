"""grasp_scenario's statistics without running the graph: summarise() and eq. 26's window."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from grasp_eval.scenario_runner import (
    FAILED_FOR_S,
    EpisodeResult,
    _in_view_ratio,
    jtp_failed,
    summarise,
)


def _result(seed, success, ttg, vis, err, attempts=1, offset=(0.01, 0.005, 0.002)):
    return EpisodeResult(
        scenario="dts", seed=seed, success=success, outcome="lifted" if success else "dropped",
        time_to_grasp_s=ttg, visibility=vis, visibility_tracking=1.0, replans=10,
        attempts=attempts, grasp_poses=30,
        final_grasp_error_m=err, final_grasp_offset_m=offset, detection_error_median_m=0.02, lift_m=0.19 if success else 0.0,
        sim_time_s=9.0, wall_time_s=25.0,
    )  # fmt: skip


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


def test_eq26_window():
    t = np.arange(10) * 0.1
    seen = [True] * 6 + [False] * 4
    assert _in_view_ratio(t, seen, 0.0, 0.9) == pytest.approx(0.6)
    assert _in_view_ratio(t, seen, 0.0, 0.5) == 1.0
    assert math.isnan(_in_view_ratio(t, seen, None, 0.5))
    assert math.isnan(_in_view_ratio(t, seen, 0.5, 0.5))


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


def test_the_base_path_averages_the_crawls_sway_out():
    """1.5 m straight with the body swaying +-11 cm every 6 s (the crawl): the path counts the
    1.5 m, not the 2.75 m of the raw path; standing still is no path."""
    import math

    import numpy as np

    from grasp_eval.scenario_runner import base_path_length

    t = np.arange(0.0, 30.0, 0.02)
    xy = np.c_[0.05 * t, 0.11 * np.sin(2 * math.pi * t / 6.0)]
    raw = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
    assert raw > 2.5
    assert abs(base_path_length(xy, 50.0) - 1.5) < 0.1
    assert base_path_length(np.zeros((100, 2)), 50.0) == 0.0


def test_realtime_bench_refuses_workers_that_would_share_cores(monkeypatch, capsys):
    """Real-time episodes side by side on too few cores measure each other: refused up front,
    before any graph starts; lockstep (load changes only its wall time) is not refused."""
    from grasp_eval import scenario_runner

    assert scenario_runner.realtime_workers_crowd(2, cpus=2)
    assert not scenario_runner.realtime_workers_crowd(2, cpus=16)
    assert not scenario_runner.realtime_workers_crowd(1, cpus=2)
    monkeypatch.setattr(scenario_runner.os, "cpu_count", lambda: 2)
    started = []
    monkeypatch.setattr(scenario_runner, "run_parallel", lambda *a, **k: started.append(a) or [])
    with pytest.raises(SystemExit) as exc:
        scenario_runner.main(["bench", "--mode", "realtime", "--workers", "2", "--episodes", "1"])
    assert exc.value.code == 2 and not started
    assert "--mode realtime --workers 2" in capsys.readouterr().err


def test_keep_failed_writes_the_records_of_failed_episodes_only(tmp_path):
    from grasp_eval.scenario_runner import keep_failed

    t = [0.0, 0.5, 1.0]
    trace = {"t": t, "ee": [[0.5, 0.0, 0.4]] * 3, "target": [[0.7, 0.0, -0.5]] * 3,
             "hip_z": [[0.62] * 4] * 3, "base": [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.1]],
             "target_world": [[2.0, 0.0, 0.06]] * 3}  # fmt: skip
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
