"""The simulator's diagnostic level from thresholds (sim_bridge.health, issue 29): OK only when
every figure is within its threshold, ERROR when the robot has fallen."""

from __future__ import annotations

import math

import pytest

from quadruped_grasp.robot_model import FALL_HEIGHT_M, FALL_TILT_RAD, has_fallen
from sim_bridge.health import ERROR, OK, WARN, Fall, HealthInputs, health

DT = 0.005
TIMEOUTS = {"leg_controller": 0.25, "arm_controller": 0.25}


def inputs(**kw) -> HealthInputs:
    base = dict(
        realtime=True,
        rtf=1.0,
        control_dt=DT,
        command_timeout=TIMEOUTS,
        latency_p99={"leg_controller": 0.004, "arm_controller": 0.005},
        periods=200,
        missed=0,
    )
    base.update(kw)
    return HealthInputs(**base)


def test_a_healthy_loop_is_ok():
    assert health(inputs()) == (OK, [])


@pytest.mark.parametrize(
    "rtf, level", [(0.95, OK), (0.89, WARN), (0.51, WARN), (0.49, ERROR), (0.0, ERROR)]
)
def test_the_real_time_factor_warns_below_0_9_and_errs_below_0_5(rtf, level):
    got, problems = health(inputs(rtf=rtf))
    assert got == level
    assert (level == OK) == (not problems)


def test_lockstep_is_not_judged_by_its_real_time_factor_or_missed_periods():
    assert health(inputs(realtime=False, rtf=0.1, missed=200))[0] == OK


@pytest.mark.parametrize(
    "p99, level", [(0.009, OK), (0.011, WARN), (0.25, WARN), (0.26, ERROR), (math.nan, OK)]
)
def test_command_latency_warns_above_two_periods_and_errs_above_the_timeout(p99, level):
    got, problems = health(inputs(latency_p99={"leg_controller": p99}))
    assert got == level
    if level == ERROR:
        assert "leg_controller" in problems[0] and "hold" in problems[0]


def test_missed_periods_warn_above_a_tenth():
    assert health(inputs(missed=20))[0] == OK
    level, problems = health(inputs(missed=21))
    assert level == WARN and "21 of 200" in problems[0]


def test_a_fall_is_an_error_that_says_when_and_how_whatever_else_is_fine():
    fall = Fall(time=6.2, height=0.21, roll=math.radians(40.0), pitch=0.0)
    level, problems = health(inputs(fall=fall))
    assert level == ERROR
    assert "6.20 s" in problems[0] and "0.21 m" in problems[0] and "roll 40" in problems[0]


def test_worst_level_wins_and_every_problem_is_named():
    level, problems = health(inputs(rtf=0.7, missed=100, latency_p99={"arm_controller": 0.3}))
    assert level == ERROR and len(problems) == 3


def test_fallen_means_low_or_tilted():
    assert not has_fallen(0.62, 0.0, 0.0)
    assert has_fallen(FALL_HEIGHT_M - 0.01, 0.0, 0.0)
    assert has_fallen(0.62, FALL_TILT_RAD + 0.01, 0.0)
    assert has_fallen(0.62, 0.0, -FALL_TILT_RAD - 0.01)
    assert not has_fallen(0.62, FALL_TILT_RAD - 0.01, FALL_TILT_RAD - 0.01)
