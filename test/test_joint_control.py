"""PID, anti-windup, clamps, trajectory sampling and validation, without ROS."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from joint_control.controller import JointController
from joint_control.pid import AntiWindup, Pid, PidConfig, PidGains
from joint_control.trajectory import TrajectorySampler, validate_trajectory
from leg_joint_controller.params import LegControllerParams
from manipulator_joint_controller.params import ArmControllerParams
from quadruped_grasp import names
from quadruped_grasp.joint_states import select_joint_state
from quadruped_grasp.params import build_config, load_parameters_file
from quadruped_grasp.robot_model import JointLimits, RobotModel

REPO = Path(__file__).resolve().parents[1]
JOINTS = ("a", "b")


def limits(
    lower=(-1.0, -2.0), upper=(1.0, 2.0), effort=(10.0, 20.0), velocity=(np.inf, np.inf)
) -> JointLimits:
    return JointLimits(
        JOINTS, np.array(lower), np.array(upper), np.array(effort), np.array(velocity)
    )


DEFAULT_GAINS = (PidGains(10.0, 5.0, 1.0, 4.0),) * 2


def pid(gains=DEFAULT_GAINS, effort=(10.0, 20.0), **kw) -> Pid:
    return Pid(PidConfig.from_gains(list(gains), effort, **kw))


# --- PID ------------------------------------------------------------------------------------


def test_pid_terms_and_integral_accumulation():
    p = pid(effort=(1e6, 1e6))
    e, ed = np.array([0.1, -0.2]), np.array([0.5, 0.0])
    out0 = p.compute(e, ed, dt=0.01)
    np.testing.assert_allclose(out0, 10.0 * e + 1.0 * ed)  # integral starts at 0
    np.testing.assert_allclose(p.i_term, 5.0 * e * 0.01)
    out1 = p.compute(e, ed, dt=0.01, feedforward=np.array([1.0, 2.0]))
    np.testing.assert_allclose(out1, 10.0 * e + ed + 5.0 * e * 0.01 + [1.0, 2.0])


def test_pid_output_clamped_to_effort_limits():
    p = pid()
    out = p.compute(np.array([100.0, -100.0]), np.zeros(2), dt=0.0)
    np.testing.assert_allclose(out, [10.0, -20.0])


def test_integral_clamp():
    p = pid(antiwindup=AntiWindup.NONE, effort=(1e6, 1e6))
    for _ in range(1000):
        p.compute(np.array([1.0, -1.0]), np.zeros(2), dt=0.01)
    np.testing.assert_allclose(p.i_term, [4.0, -4.0])


def test_zero_dt_does_not_integrate():
    p = pid()
    p.compute(np.array([0.1, 0.1]), np.zeros(2), dt=0.0)
    np.testing.assert_array_equal(p.i_term, 0.0)


def test_conditional_integration_freezes_integral_in_saturation():
    gains = (PidGains(100.0, 50.0, 0.0, 1e3),) * 2
    p = pid(gains, antiwindup=AntiWindup.CONDITIONAL_INTEGRATION)
    for _ in range(100):  # kp * e = 100 > 10, 20: saturated, error pushes further
        p.compute(np.array([1.0, 1.0]), np.zeros(2), dt=0.01)
    np.testing.assert_array_equal(p.i_term, 0.0)
    # Saturated on the other side while the error points back: integrate.
    p.compute(np.array([-1.0, -1.0]), np.zeros(2), dt=0.01, feedforward=np.array([200.0, 200.0]))
    np.testing.assert_allclose(p.i_term, [-0.5, -0.5])


def test_back_calculation_bleeds_integral_in_saturation():
    gains = (PidGains(100.0, 50.0, 0.0, 1e3),) * 2
    p = pid(gains, antiwindup=AntiWindup.BACK_CALCULATION, tracking_time_constant=0.1)
    p.i_term[:] = [50.0, 50.0]
    out = p.compute(np.array([1.0, 1.0]), np.zeros(2), dt=0.01)
    np.testing.assert_allclose(out, [10.0, 20.0])
    # i += dt * (ki e + (sat - unsat) / trk_tc) = 0.5 + 0.1 * (sat - 150)
    np.testing.assert_allclose(p.i_term, [50.0 + 0.5 - 14.0, 50.0 + 0.5 - 13.0])


def test_back_calculation_default_time_constant_matches_control_toolbox():
    p = pid((PidGains(100.0, 25.0, 4.0, 1.0), PidGains(100.0, 25.0, 0.0, 1.0)), effort=(1, 1))
    np.testing.assert_allclose(p._trk_tc, [math.sqrt(4.0 / 25.0), 100.0 / 25.0])


def test_windup_recovery_conditional_beats_none():
    """After a long saturation, anti-windup leaves far less integral to unwind."""
    gains = (PidGains(5.0, 20.0, 0.0, 100.0),) * 2
    results = {}
    for strategy in AntiWindup:
        p = pid(gains, effort=(10.0, 10.0), antiwindup=strategy)
        for _ in range(500):
            p.compute(np.array([5.0, 5.0]), np.zeros(2), dt=0.01)
        results[strategy] = p.i_term[0]
    assert results[AntiWindup.NONE] == pytest.approx(100.0)
    assert results[AntiWindup.CONDITIONAL_INTEGRATION] < 1.0
    assert results[AntiWindup.BACK_CALCULATION] < 20.0


def test_gains_must_be_finite_and_non_negative():
    with pytest.raises(ValueError):
        PidGains(-1.0)
    with pytest.raises(ValueError):
        PidGains(1.0, math.nan)
    with pytest.raises(ValueError):
        PidConfig.from_gains([PidGains(1.0)], [0.0])


# --- trajectory validation and sampling ------------------------------------------------------


@pytest.mark.parametrize(
    ("joint_names", "times", "positions", "velocities", "fragment"),
    [
        (["a", "x"], [1.0], [[0.0, 0.0]], None, "unknown joint names ['x']"),
        (["a", "a"], [1.0], [[0.0, 0.0]], None, "duplicated"),
        ([], [1.0], [[]], None, "no joint names"),
        (["a"], [], [], None, "no points"),
        (["a"], [1.0, 1.0], [[0.0], [0.1]], None, "not strictly increasing at point 1"),
        (["a"], [1.0, 0.5], [[0.0], [0.1]], None, "not strictly increasing"),
        (["a"], [-0.1], [[0.0]], None, "negative"),
        (["a", "b"], [1.0, 2.0], [[0.0, 0.0], [0.1]], None, "point 1 has 1 positions for 2"),
        (["a"], [1.0], [[math.nan]], None, "non-finite positions"),
        (["a"], [math.inf], [[0.0]], None, "non-finite time"),
        (["a"], [1.0], [[0.0]], [[0.0, 1.0]], "velocities"),
    ],
)
def test_validate_trajectory_reasons(joint_names, times, positions, velocities, fragment):
    reason = validate_trajectory(joint_names, times, positions, JOINTS, velocities)
    assert reason is not None and fragment in reason


def test_validate_trajectory_accepts_subset_and_empty_velocities():
    assert validate_trajectory(["b"], [0.0, 1.0], [[0.0], [1.0]], JOINTS, [[], []]) is None


def test_sampler_interpolates_from_start_position_and_holds_last():
    s = TrajectorySampler(10.0, np.array([0.0]), [1.0, 3.0], np.array([[1.0], [-1.0]]))
    assert s.sample(9.0).positions[0] == 0.0 and s.sample(9.0).velocities[0] == 0.0
    mid = s.sample(10.5)
    assert mid.positions[0] == pytest.approx(0.5) and mid.velocities[0] == pytest.approx(1.0)
    late = s.sample(12.0)
    assert late.positions[0] == pytest.approx(0.0) and late.velocities[0] == pytest.approx(-1.0)
    end = s.sample(20.0)
    assert end.finished and end.positions[0] == -1.0 and end.velocities[0] == 0.0


def test_sampler_first_point_at_time_zero_jumps():
    s = TrajectorySampler(0.0, np.array([5.0]), [0.0, 1.0], np.array([[1.0], [2.0]]))
    assert s.sample(0.0).positions[0] == pytest.approx(1.0)
    assert s.sample(0.25).positions[0] == pytest.approx(1.25)


# --- the controller core ---------------------------------------------------------------------


def controller(feedforward=None, **limit_kw) -> JointController:
    cfg = PidConfig.from_gains([PidGains(100.0, 10.0, 1.0, 5.0)] * 2, [10.0, 20.0])
    return JointController(JOINTS, limits(**limit_kw), cfg, feedforward)


def test_first_state_holds_measured_position():
    c = controller()
    out = c.update(1.0, np.array([0.3, -0.4]), np.zeros(2))
    np.testing.assert_allclose(c.q_ref, [0.3, -0.4])
    np.testing.assert_allclose(out, 0.0)


def test_trajectory_within_the_tolerance_is_clamped_to_joint_limits_and_subset_keeps_others():
    c = controller()
    c.update(0.0, np.array([0.0, 0.5]), np.zeros(2))
    assert c.set_trajectory(["a"], [1.0], [[1.005]]) is None  # 5 mrad over: within 10 mrad
    assert c.counters.clamped_trajectory_points == 1
    c.update(0.5, np.array([0.0, 0.5]), np.zeros(2))
    np.testing.assert_allclose(c.q_ref, [0.5, 0.5])  # halfway to the clamped 1.0
    c.update(2.0, np.array([0.0, 0.5]), np.zeros(2))
    np.testing.assert_allclose(c.q_ref, [1.0, 0.5])
    assert not c.trajectory_active


@pytest.mark.parametrize(
    ("times", "points", "fragment"),
    [
        ([1.0], [[50.0, 0.0]], "a = 50 is beyond its limits [-1, 1]"),  # the attack's +-50 rad
        ([1.0], [[0.0, -50.0]], "b = -50 is beyond its limits [-2, 2]"),
        ([1.0, 2.0], [[0.5, 0.0], [1.02, 0.0]], "point 1: a = 1.02 is beyond"),
        ([0.1], [[0.5, 0.0]], "a from the current reference asks 5/s"),  # limit 2 rad/s
        ([1.0, 1.1], [[0.5, 0.0], [0.5, 1.0]], "point 1: b from point 0 asks 10/s"),
        ([0.0], [[0.5, 0.0]], "asks a jump"),
    ],
)
def test_trajectory_beyond_the_limits_or_too_fast_is_rejected_not_clamped(times, points, fragment):
    c = controller(velocity=(2.0, 4.0))
    c.update(0.0, np.zeros(2), np.zeros(2))
    reason = c.set_trajectory(["a", "b"], times, points)
    assert reason is not None and fragment in reason
    assert c.counters.rejected_trajectories == 1 and c.counters.clamped_trajectory_points == 0
    assert not c.trajectory_active
    c.update(0.5, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(c.q_ref, 0.0)  # still holding


def test_trajectory_at_the_velocity_limit_with_its_margin_is_accepted():
    c = controller(velocity=(2.0, 4.0))
    c.update(0.0, np.zeros(2), np.zeros(2))
    assert c.set_trajectory(["a", "b"], [0.25, 0.5], [[0.5, 0.0], [0.5, 1.05]]) is None
    assert c.set_trajectory(["a", "b"], [0.0], [[0.0, 0.0]]) is None  # at 0 s, where it is
    assert c.set_trajectory(["a", "b"], [0.0, 1.0], [[0.005, 0.0], [0.5, 0.0]]) is None  # ~there


def test_robot_description_gives_every_drive_a_velocity_limit():
    lim = RobotModel().limits(names.ALL_JOINTS)
    assert np.all(np.isfinite(lim.velocity)) and np.all(lim.velocity > 0.0)
    # the planner's arm speed is well inside the arm drives' limit
    assert np.all(lim.velocity[12:17] >= 2.0 * 0.6)


def test_trajectory_with_future_start_time_waits():
    c = controller()
    c.update(0.0, np.zeros(2), np.zeros(2))
    assert c.set_trajectory(["a", "b"], [1.0], [[0.5, 0.5]], start_time=2.0) is None
    c.update(1.5, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(c.q_ref, 0.0)
    c.update(2.5, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(c.q_ref, 0.25)


def test_rejected_trajectory_is_counted_and_keeps_reference():
    c = controller()
    assert "no joint state" in c.set_trajectory(["a"], [1.0], [[0.1]])
    c.update(0.0, np.zeros(2), np.zeros(2))
    assert "unknown" in c.set_trajectory(["z"], [1.0], [[0.1]])
    assert c.counters.rejected_trajectories == 2
    np.testing.assert_allclose(c.q_ref, 0.0)


def test_stale_aborts_trajectory_resets_integral_and_holds_last_measurement():
    c = controller()
    c.update(0.0, np.zeros(2), np.zeros(2))
    c.set_trajectory(["a", "b"], [1.0], [[0.2, 0.2]])
    c.update(0.5, np.array([0.05, 0.06]), np.zeros(2))
    c.update(0.6, np.array([0.1, 0.2]), np.zeros(2))
    assert np.all(c.pid.i_term != 0.0)
    c.on_stale()
    assert c.counters.stale_events == 1 and not c.trajectory_active
    np.testing.assert_array_equal(c.pid.i_term, 0.0)
    np.testing.assert_allclose(c.q_ref, [0.1, 0.2])
    c.update(2.0, np.array([0.0, 0.0]), np.zeros(2))  # states resume: hold, no trajectory
    np.testing.assert_allclose(c.q_ref, [0.1, 0.2])


def test_estop_holds_with_zero_feedforward_and_rejects_trajectories():
    c = controller(feedforward=lambda _positions: np.array([3.0, 3.0]))
    out = c.update(0.0, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(out, 3.0)
    c.set_trajectory(["a"], [1.0], [[0.5]])
    c.update(0.5, np.array([0.2, 0.0]), np.zeros(2))
    c.engage_estop()
    assert not c.trajectory_active
    np.testing.assert_allclose(c.q_ref, [0.2, 0.0])
    out = c.update(0.6, np.array([0.2, 0.0]), np.zeros(2))
    np.testing.assert_allclose(out, 0.0)  # at the held position, no feed-forward
    assert c.set_trajectory(["a"], [1.0], [[0.5]]) == "e-stop engaged"
    assert c.set_joint_reference("a", 0.1) == "e-stop engaged"
    c.update(0.7, np.array([0.15, 0.0]), np.zeros(2))  # sagging: the PID holds, integral grows
    c.update(0.8, np.array([0.15, 0.0]), np.zeros(2))
    assert c.pid.i_term[0] > 0.0
    c.release_estop()
    np.testing.assert_array_equal(c.pid.i_term, 0.0)
    assert c.set_trajectory(["a"], [1.0], [[0.5]]) is None


def test_time_going_backwards_resets_to_hold():
    c = controller()
    c.update(5.0, np.zeros(2), np.zeros(2))
    c.set_trajectory(["a"], [1.0], [[0.5]])
    c.update(5.5, np.zeros(2), np.zeros(2))
    c.update(0.0, np.array([0.1, 0.1]), np.zeros(2))
    assert c.counters.time_resets == 1 and not c.trajectory_active
    np.testing.assert_allclose(c.q_ref, [0.1, 0.1])


def test_missing_velocities_are_differenced():
    c = controller()
    c.update(0.0, np.zeros(2), None)
    out = c.update(0.1, np.array([0.01, 0.0]), None)  # q_ref 0, qd estimate 0.1 rad/s
    assert out[0] == pytest.approx(-100.0 * 0.01 - 1.0 * 0.1, abs=1e-9)


def test_joint_reference_overrides_trajectory_for_that_joint():
    c = controller()
    c.update(0.0, np.zeros(2), np.zeros(2))
    c.set_trajectory(["a", "b"], [1.0], [[0.5, 0.5]])
    assert c.set_joint_reference("b", -3.0) is None  # clamped to -2
    c.update(0.5, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(c.q_ref, [0.25, -2.0])
    assert "non-finite" in c.set_joint_reference("b", math.nan)


# --- joint-state selection and parameters ----------------------------------------------------


def test_select_joint_state_reorders_and_rejects():
    state = select_joint_state(["b", "x", "a"], [2.0, 9.0, 1.0], [0.2, 0.0, 0.1], JOINTS, ["x"])
    np.testing.assert_allclose(state.positions, [1.0, 2.0])
    np.testing.assert_allclose(state.velocities, [0.1, 0.2])
    assert state.all_positions == {"a": 1.0, "b": 2.0, "x": 9.0}
    assert select_joint_state(["b", "a"], [2.0, 1.0], [], JOINTS).velocities is None
    assert "lacks joints ['b']" in select_joint_state(["a"], [1.0], [0.0], JOINTS)
    assert "non-finite" in select_joint_state(["a", "b"], [1.0, math.nan], [], JOINTS)
    assert "non-finite" in select_joint_state(["a", "b"], [1.0, 1.0], [0.0, math.inf], JOINTS)
    assert "non-finite" in select_joint_state(
        ["a", "b", "x"], [1.0, 1.0, math.nan], [], JOINTS, ["x"]
    )
    assert "positions for" in select_joint_state(["a", "b"], [1.0], [], JOINTS)


@pytest.mark.parametrize(
    ("node", "params_cls", "groups"),
    [
        (names.LEG_CONTROLLER_NODE, LegControllerParams, ["haa", "hfe", "kfe"]),
        (names.ARM_CONTROLLER_NODE, ArmControllerParams, list(names.ARM_CONTROLLER_JOINTS)),
    ],
)
def test_config_files_parse(node, params_cls, groups):
    flat = load_parameters_file(REPO / "config" / f"{node}.yaml", node)
    params = build_config(params_cls, flat)
    assert set(params.gains) == set(groups)
    # the clock follows the simulator's mode (grasp_launch sets use_sim_time), not the file
    assert "use_sim_time" not in flat and params.gravity_feedforward


def test_params_missing_gains_rejected():
    with pytest.raises(ValueError, match=r"gains\.haa\.p"):
        build_config(LegControllerParams, {})
    flat = {f"gains.{g}.p": 1.0 for g in ("haa", "hfe", "kfe")}
    with pytest.raises(ValueError, match="initial_pose"):
        build_config(LegControllerParams, {**flat, "initial_pose": "dance"})
    with pytest.raises(ValueError, match="unknown parameters"):
        build_config(LegControllerParams, {**flat, "gains.arm_joint_1.p": 1.0})
    gains = build_config(LegControllerParams, {**flat, "gains.kfe.d": 2.0}).gains
    assert gains["kfe"] == PidGains(1.0, 0.0, 2.0, 0.0) and gains["haa"] == PidGains(1.0)


def test_gripper_opening_maps_to_half_travel_clamped_and_grip_force_limit():
    from manipulator_joint_controller.gripper import (
        gripper_travel_for_opening,
        with_gripper_effort,
    )

    assert gripper_travel_for_opening(0.1) == pytest.approx(0.05)
    assert gripper_travel_for_opening(-0.2) == 0.0
    assert gripper_travel_for_opening(1.0) == pytest.approx(names.GRIPPER_MAX_OPENING_M / 2)
    assert math.isnan(gripper_travel_for_opening(math.nan))  # rejected downstream
    limits = RobotModel().limits(names.ARM_CONTROLLER_JOINTS)
    grip = with_gripper_effort(limits, 150.0)
    assert grip.effort[-1] == 150.0 and np.array_equal(grip.effort[:-1], limits.effort[:-1])
    with pytest.raises(ValueError):
        with_gripper_effort(limits, limits.effort[-1] + 1.0)


def test_a_directly_set_reference_moves_at_the_joints_velocity_limit():
    """A directly set reference (the gripper command) ramps at the joint's velocity limit: a
    step would close the fingers at ~2.7 m/s."""
    c = controller(velocity=(2.0, 0.5))
    c.update(0.0, np.zeros(2), np.zeros(2))
    assert c.set_joint_reference("b", 1.0) is None
    c.update(0.1, np.zeros(2), np.zeros(2))
    assert c.q_ref[1] == pytest.approx(0.04) and c.qd_ref[1] == pytest.approx(0.4)  # 0.8 x 0.5
    for k in range(2, 30):
        c.update(0.1 * k, np.zeros(2), np.zeros(2))
    assert c.q_ref[1] == pytest.approx(1.0) and c.qd_ref[1] == 0.0
    c.set_joint_reference("b", 0.0)
    c.update(3.0, np.zeros(2), np.zeros(2))
    c.on_stale()  # a hold ends the ramp where the joint is
    c.update(3.1, np.zeros(2), np.zeros(2))
    assert c.q_ref[1] == pytest.approx(0.0) and c.qd_ref[1] == 0.0


def test_trajectory_with_velocities_is_a_cubic_spline_through_them():
    """As joint_trajectory_controller: positions + velocities -> cubic Hermite; at every point
    the reference is the point's position and velocity, in between the C1 spline."""
    pts = np.array([[0.0], [1.0], [1.5]])
    vel = np.array([[0.5], [1.0], [0.0]])
    s = TrajectorySampler(10.0, np.array([0.0]), [0.0, 1.0, 2.0], pts, vel)
    for t, p, v in ((10.0, 0.0, 0.5), (11.0, 1.0, 1.0)):
        sample = s.sample(t)
        assert sample.positions[0] == pytest.approx(p) and sample.velocities[0] == pytest.approx(v)
    mid = s.sample(10.5)  # Hermite: (p0 + p1) / 2 + (v0 - v1) h / 8
    assert mid.positions[0] == pytest.approx(0.5 + (0.5 - 1.0) / 8)
    eps = 1e-6  # its velocity is the derivative of its position
    d = (s.sample(10.5 + eps).positions[0] - s.sample(10.5 - eps).positions[0]) / (2 * eps)
    assert mid.velocities[0] == pytest.approx(d, rel=1e-5)
    end = s.sample(12.5)
    assert end.finished and end.positions[0] == pytest.approx(1.5) and end.velocities[0] == 0.0
    linear = TrajectorySampler(10.0, np.array([0.0]), [0.0, 1.0, 2.0], pts).sample(10.5)
    assert linear.positions[0] == pytest.approx(0.5) and linear.velocities[0] == pytest.approx(1.0)


def test_a_spline_trajectory_follows_its_velocities_and_refuses_too_fast_ones():
    c = controller(velocity=(2.0, 4.0))
    c.update(0.0, np.zeros(2), np.zeros(2))
    too_fast = c.set_trajectory(["a"], [1.0], [[0.5]], velocities=[[3.0]])
    assert too_fast is not None and "velocity 3/s beyond its limit 2/s" in too_fast
    assert c.set_trajectory(["a"], [1.0, 2.0], [[0.4], [0.8]], velocities=[[0.6], [0.0]]) is None
    c.update(0.005, np.zeros(2), np.zeros(2))  # takes over at the next state
    c.update(1.0, np.zeros(2), np.zeros(2))
    assert c.q_ref[0] == pytest.approx(0.4) and c.qd_ref[0] == pytest.approx(0.6)  # the knot's
