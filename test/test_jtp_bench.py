"""jtp_bench subcommands at toy sizes: they run and write the documented JSON."""

from __future__ import annotations

import json

import pytest

from grasp_eval import jtp_bench as bench


def test_sweep_json_and_png(tmp_path):
    out, png = tmp_path / "sweep.json", tmp_path / "sweep.png"
    assert bench.main(["sweep", "--limit", "40", "--json", str(out), "--png", str(png)]) == 0
    data = json.loads(out.read_text())
    assert data["points"] == 40 and data["fov_deg"] == 67.0
    assert data["ratio"] == data["in_fov"] / data["points"]
    assert data["complete"] is False and data["grid_points_total"] > 30000
    assert png.stat().st_size > 1000


def test_visibility_json_schema(tmp_path):
    out = tmp_path / "vis.json"
    args = ["visibility", "--positions", "1", "--grasps", "1", "--fovs", "120", "60"]
    assert bench.main([*args, "--camera", "offset", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["fov_deg"] == [120.0, 60.0]
    assert set(data["ratio"]) == {"ours", "astar", "rrt", "rrtstar"}
    for values in [*data["ratio"].values(), data["ratio_variants"]["ours_centred"]]:
        assert len(values) == 2 and all(0.0 <= v <= 100.0 for v in values)
    # the out-of-view time splits into within / beyond d_min and completes eq. 26's ratio
    for name, ratio in data["ratio"].items():
        near = data["out_of_view_within_d_min"][name]
        far = data["out_of_view_beyond_d_min"][name]
        for r, n, f in zip(ratio, near, far, strict=True):
            assert n >= 0.0 and f >= 0.0
            assert r + n + f == pytest.approx(100.0, abs=0.05)
    assert data["out_of_view_within_d_min"]["ours"][1] > 0.0  # 60 deg: the last cm are blind


def test_timing_json_keys(tmp_path):
    out = tmp_path / "timing.json"
    assert bench.main(["timing", "--waypoints", "10", "--plans", "2", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    for key in ("slsqp_analytic_ms_median", "slsqp_numeric_ms_median", "plan_ms_median"):
        assert data[key] > 0.0
    assert data["slsqp_analytic_in_fov"] == data["waypoints_timed"]
