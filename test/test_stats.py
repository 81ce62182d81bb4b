"""The benchmarks' confidence intervals."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_eval.stats import bootstrap_interval, scenario_table, wilson_interval


def test_wilson_interval_matches_the_textbook_values():
    assert wilson_interval(19, 20) == pytest.approx((0.7639, 0.9911), abs=1e-4)
    assert wilson_interval(20, 20) == pytest.approx((0.8389, 1.0), abs=1e-4)  # not a point
    assert wilson_interval(0, 10)[0] == 0.0
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_bootstrap_interval_is_reproducible_and_covers_the_mean():
    rng = np.random.default_rng(1)
    x = rng.normal(0.9, 0.05, 40)
    lo, hi = bootstrap_interval(x)
    assert lo < x.mean() < hi and hi - lo < 0.05
    assert bootstrap_interval(x) == (lo, hi)  # a fixed seed
    assert bootstrap_interval([None, float("nan"), 0.5]) == (0.5, 0.5)


def test_scenario_table_reads_the_per_episode_rows():
    eps = [{"outcome": "lifted", "visibility": 0.9, "time_to_grasp_s": 3.0}] * 19 + [
        {"outcome": "dropped", "visibility": 0.8, "time_to_grasp_s": None}
    ]
    table = scenario_table({"scenarios": {"dts": {"per_episode": eps, "retried": 2}}})
    assert "| dts | 19/20 [76, 99 %] | 0.895" in table and "| 2 |" in table
