"""RollingStats: the last samples of a figure and the percentiles /diagnostics reports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadruped_grasp.rolling_stats import RollingStats


def test_the_window_keeps_the_newest_samples_only():
    stats = RollingStats(window=4)
    for value in (100.0, 1.0, 2.0, 3.0, 4.0):  # the first one falls out
        stats.add(value)
    assert len(stats) == 4 and stats.count == 5
    assert stats.percentile(100) == 4.0
    assert stats.percentile(0) == 1.0
    assert stats.percentile(50) == pytest.approx(np.percentile([1.0, 2.0, 3.0, 4.0], 50))


def test_a_partly_filled_window_uses_only_what_was_added():
    stats = RollingStats(window=10)
    stats.add(0.002)
    stats.add(0.004)
    assert len(stats) == 2
    assert stats.summary_ms("lag") == {
        "lag_p50_ms": "3.00",
        "lag_p99_ms": f"{1e3 * float(np.percentile([0.002, 0.004], 99)):.2f}",
        "lag_max_ms": "4.00",
    }


def test_empty_and_cleared_windows_report_nan():
    stats = RollingStats(window=3)
    assert math.isnan(stats.percentile(50))
    assert stats.summary_ms("x") == {"x_p50_ms": "nan", "x_p99_ms": "nan", "x_max_ms": "nan"}
    stats.add(1.0)
    stats.clear()
    assert len(stats) == 0 and stats.count == 0 and math.isnan(stats.percentile(50))


def test_a_window_needs_a_sample():
    with pytest.raises(ValueError):
        RollingStats(window=0)
