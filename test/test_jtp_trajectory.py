"""Eq. 15 interpolation, the time law and the replanning policy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jtp_planner.interpolation import (
    ReplanPolicy,
    TimingConfig,
    interpolate_joints,
    sample_trajectory,
    segment_times,
    speed_scale,
)


def test_interpolation_matches_eq15():
    real = np.array([0.1, 1.2, -1.9, -0.5, 0.0])
    goal = np.array([0.4, 0.3, -1.2, -0.7, 1.0])
    alpha = 10
    wps = interpolate_joints(real, goal, alpha)
    assert wps.shape == (alpha, 5)
    for k in range(1, alpha + 1):  # theta_ref(k) = theta_real + (theta_goal - theta_real) k / a
        assert wps[k - 1] == pytest.approx(real + (goal - real) * k / alpha)
    assert wps[-1] == pytest.approx(goal)
    assert np.diff(wps, n=2, axis=0) == pytest.approx(np.zeros((alpha - 2, 5)), abs=1e-12)


@pytest.mark.parametrize(
    ("real", "goal", "alpha"),
    [([0.0, 0.0], [1.0, 1.0], 0), ([0.0, np.nan], [1.0, 1.0], 5), ([0.0], [1.0, 1.0], 5)],
)
def test_interpolation_rejects_bad_input(real, goal, alpha):
    with pytest.raises(ValueError):
        interpolate_joints(real, goal, alpha)


def test_joint_speed_decreases_near_the_target():
    cfg = TimingConfig(slow_distance=0.25, min_speed_scale=0.5)
    real, goal = np.zeros(5), np.full(5, 1.0)
    wps = interpolate_joints(real, goal, 40)
    distances = np.linspace(0.8, 0.0, 40)  # the tool closes in on the target
    times = segment_times(real, wps, distances, cfg)
    speed = (1.0 / 40) / np.diff(np.concatenate([[0.0], times]))
    assert np.all(np.diff(speed) <= 1e-12)
    assert speed[0] == pytest.approx(cfg.max_joint_speed)
    assert speed[-1] == pytest.approx(cfg.max_joint_speed * cfg.min_speed_scale)
    assert speed_scale(cfg.slow_distance / 2, cfg) == pytest.approx(0.5)


def test_replanning_after_a_tenth_with_fixed_waypoints():
    assert ReplanPolicy(alpha=30).waypoints_before_replan == 3
    assert ReplanPolicy(alpha=25, fraction=0.1).waypoints_before_replan == math.ceil(2.5)
    with pytest.raises(ValueError):
        ReplanPolicy(alpha=0)


def test_trajectory_sampling_is_piecewise_linear():
    start = np.zeros(2)
    wps = np.array([[1.0, 0.0], [1.0, 2.0]])
    times = np.array([1.0, 3.0])
    assert sample_trajectory(times, start, wps, -1.0) == pytest.approx([0, 0])
    assert sample_trajectory(times, start, wps, 0.5) == pytest.approx([0.5, 0])
    assert sample_trajectory(times, start, wps, 2.0) == pytest.approx([1.0, 1.0])
    assert sample_trajectory(times, start, wps, 9.0) == pytest.approx([1.0, 2.0])
