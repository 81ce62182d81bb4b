"""The parts JointController composes, each on its own (joint_control.pid, .trajectory,
.references, .timing, .safety), and the controllers' parameter schema (their config
dataclasses, the gains as a ``param_map``), without ROS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from joint_control.params import ControllerParams, gains_from_flat
from joint_control.pid import Pid, PidConfig, PidGains
from joint_control.references import References
from joint_control.safety import ControllerCounters, Safety
from joint_control.timing import DelayEstimator, DelaySchedule, StateClock
from joint_control.trajectory import TrajectoryLimits, point_velocity_violation
from leg_joint_controller.params import LegControllerParams
from manipulator_joint_controller.params import ArmControllerParams
from quadruped_grasp import names
from quadruped_grasp.params import (
    build_config,
    param,
    param_map,
    parameter_fields,
    parameter_maps,
)
from quadruped_grasp.robot_model import JointLimits

JOINTS = ("a", "b")


def limits(velocity=(2.0, 4.0)) -> JointLimits:
    return JointLimits(
        JOINTS,
        np.array([-1.0, -2.0]),
        np.array([1.0, 2.0]),
        np.array([10.0, 20.0]),
        np.array(velocity),
    )


# --- pid ---------------------------------------------------------------------------------------


def test_the_drive_interface_gets_kp_kd_and_limits_and_the_integral_with_the_feedforward():
    p = Pid(PidConfig.from_gains([PidGains(100.0, 10.0, 2.0, 5.0)] * 2, [10.0, 20.0]))
    kp, kd, limit = p.drive_gains()
    assert kp.tolist() == [100.0, 100.0] and kd.tolist() == [2.0, 2.0]
    assert limit.tolist() == [10.0, 20.0]
    kp[0] = 0.0  # a copy: the PID's gains stay
    assert p.config.kp[0] == 100.0
    e = np.array([0.01, -0.02])
    effort = p.drive_effort(e, np.zeros(2), 0.1, np.array([1.0, 30.0]))
    np.testing.assert_allclose(p.i_term, 10.0 * e * 0.1)
    np.testing.assert_allclose(effort, [1.0 + 0.01, 20.0])  # the feed-forward clamped to 20


# --- trajectory limits -------------------------------------------------------------------------


def test_point_velocities_beyond_the_limit_and_its_margin_are_named():
    lim, idx, cfg = limits(), np.array([0, 1]), TrajectoryLimits(speed_margin=0.1)
    ok = np.array([[2.2, -4.4], [0.0, 0.0]])
    assert point_velocity_violation(JOINTS, ok, lim, idx, cfg) is None
    fast = np.array([[0.0, 0.0], [0.0, -4.5]])
    assert "point 1: b velocity -4.5/s beyond its limit 4/s" in point_velocity_violation(
        JOINTS, fast, lim, idx, cfg
    )
    bad = np.array([[math.nan, 0.0]])
    assert "point 0: a velocity nan/s" in point_velocity_violation(JOINTS, bad, lim, idx, cfg)


# --- references --------------------------------------------------------------------------------


def test_references_count_clamped_points_and_a_refused_trajectory_starts_nothing():
    r = References(JOINTS, limits(), TrajectoryLimits())
    r.hold(np.array([0.0, 5.0]))  # the hold is clamped to the limits
    np.testing.assert_allclose(r.q_ref, [0.0, 2.0])
    reason, clamped = r.set_trajectory(["a"], [1.0, 2.0], [[1.005], [0.0]], None, None, 0.0)
    assert reason is None and clamped == 1 and r.trajectory_active and r.trajectory_serial == 1
    reason, clamped = r.set_trajectory(["b"], [0.01], [[0.0]], None, None, 0.0)
    assert "asks" in reason and clamped == 0 and r.trajectory_serial == 1
    r.advance(0.5, 0.5)  # the accepted one runs: halfway to the clamped 1.0
    np.testing.assert_allclose(r.q_ref, [0.5, 2.0])


def test_a_stamped_reference_waits_for_a_state_after_its_stamp_then_ramps():
    r = References(JOINTS, limits(velocity=(2.0, 0.5)), TrajectoryLimits())
    r.hold(np.zeros(2))
    r.set_joint_reference_at("b", 1.0, 1.0)
    r.advance(1.0, 0.1)  # not after its stamp yet
    assert r.q_ref[1] == 0.0
    r.advance(1.1, 0.1)
    assert r.q_ref[1] == pytest.approx(0.04) and r.qd_ref[1] == pytest.approx(0.4)


# --- timing ------------------------------------------------------------------------------------


def test_the_state_clock_steps_differences_velocities_and_sees_time_go_back():
    c = StateClock(2)
    assert c.take(1.0, np.zeros(2), None) == (0.0, pytest.approx(np.zeros(2)), False)
    dt, qd, reset = c.take(1.1, np.array([0.01, -0.02]), None)
    assert dt == pytest.approx(0.1) and not reset
    np.testing.assert_allclose(qd, [0.1, -0.2])
    dt, qd, reset = c.take(1.2, np.zeros(2), np.array([3.0, 4.0]))  # measured: used as is
    assert qd.tolist() == [3.0, 4.0] and c.last_velocities.tolist() == [3.0, 4.0]
    dt, qd, reset = c.take(0.5, np.ones(2), None)
    assert reset and dt == 0.0 and qd.tolist() == [0.0, 0.0] and c.last_time == 0.5


def test_the_delay_estimate_takes_twice_the_lag_or_a_gap_and_decays():
    d = DelayEstimator(DelaySchedule(full_delay=0.02, p=0.5, i=0.5, d=0.5, decay_time=1.0))
    assert d.update(0.0, None, 0.0) == (1.0, 1.0, 1.0) and d.estimate == 0.0
    d.update(0.005, 0.005, 0.005)
    d.update(0.010, 0.015, 0.005)  # 5 ms late
    assert d.estimate == pytest.approx(0.010)
    assert d.factors() == pytest.approx((0.75, 0.75, 0.75))
    d.update(0.030, 0.030, 0.020)  # on time, after a 20 ms gap: 15 ms missed
    assert d.estimate == pytest.approx(0.030)
    assert d.update(1.030, 1.030, 1.0) == pytest.approx((0.5, 0.5, 0.5))  # beyond full delay
    assert d.estimate == pytest.approx(max(2 * 0.995, 0.030 * math.exp(-1.0)))
    d.update(1.035, 1.035, 0.005)  # on time, one period on: the peak decays
    assert d.estimate == pytest.approx(2 * 0.995 * math.exp(-0.005))


# --- safety ------------------------------------------------------------------------------------


def safety() -> tuple[Safety, References, Pid, StateClock]:
    r = References(JOINTS, limits(), TrajectoryLimits())
    p = Pid(PidConfig.from_gains([PidGains(1.0, 1.0, 0.0, 10.0)] * 2, [10.0, 20.0]))
    clock = StateClock(2)
    return Safety(r, p, clock, ControllerCounters()), r, p, clock


def test_safety_refuses_commands_under_estop_and_before_the_first_state():
    s, _r, _p, clock = safety()
    assert s.refusal() == "no joint state received yet"
    clock.take(0.0, np.zeros(2), None)
    assert s.refusal() is None
    s.engage_estop()
    assert s.refusal() == "e-stop engaged"
    s.release_estop()
    assert s.refusal() is None


def test_safety_holds_reset_the_integral_and_freeze_the_measured_position():
    s, r, p, clock = safety()
    s.on_stale()  # nothing measured yet: nothing to hold, counted
    assert r.q_ref is None and s.counters.stale_events == 1
    clock.take(0.0, np.array([0.3, -0.4]), None)
    r.hold(np.zeros(2))
    p.i_term[:] = [1.0, 2.0]
    s.on_fault()
    np.testing.assert_allclose(r.q_ref, [0.3, -0.4])
    assert s.counters.fault_holds == 1 and not p.i_term.any()
    s.on_time_reset(np.array([0.1, 0.1]))
    np.testing.assert_allclose(r.q_ref, [0.1, 0.1])
    assert s.counters.time_resets == 1


# --- parameters --------------------------------------------------------------------------------


def test_each_controller_declares_its_gain_groups_as_a_parameter_family():
    (legs,) = parameter_maps(LegControllerParams)
    assert legs.names[:4] == ("gains.haa.p", "gains.haa.i", "gains.haa.d", "gains.haa.i_clamp")
    assert len(legs.names) == 12
    (arm,) = parameter_maps(ArmControllerParams)
    assert {n.split(".")[1] for n in arm.names} == set(names.ARM_CONTROLLER_JOINTS)
    assert parameter_maps(ControllerParams) == []  # the shared class names no groups
    leg_names = {f.name for f in parameter_fields(LegControllerParams)}
    assert {"odom_rate_hz", "cmd_vel_timeout", "imu_reliability"} <= leg_names
    assert "gripper_max_effort" in {f.name for f in parameter_fields(ArmControllerParams)}
    assert "gripper_max_effort" not in leg_names


ARM_GAINS = {f"gains.{j}.p": 1.0 for j in names.ARM_CONTROLLER_JOINTS}
LEG_GAINS = {f"gains.{g}.p": 1.0 for g in ("haa", "hfe", "kfe")}


@pytest.mark.parametrize(
    ("cls", "values", "message"),
    [
        (LegControllerParams, {"cmd_vel_timeout": 0.0}, r"cmd_vel_timeout' must be > 0"),
        (LegControllerParams, {"cmd_vel_timeout": 10.5}, r"cmd_vel_timeout' must be <= 10"),
        (LegControllerParams, {"odom_rate_hz": -1.0}, r"odom_rate_hz' must be >= 0"),
        (LegControllerParams, {"imu_reliability": "fast"}, r"imu_reliability.*not one of"),
        (ArmControllerParams, {"gripper_max_effort": 0.0}, r"gripper_max_effort' must be > 0"),
        (ArmControllerParams, {"gains.arm_joint_2.p": -1.0}, r"PID gains must be .* >= 0"),
        (ArmControllerParams, {"gains.arm_joint_2.p": None}, r"missing .*gains\.arm_joint_2\.p"),
    ],
)
def test_controller_parameters_out_of_range_are_refused(cls, values, message):
    gains = LEG_GAINS if cls is LegControllerParams else ARM_GAINS
    with pytest.raises(ValueError, match=message):
        build_config(cls, {**gains, **values})


def test_controller_parameters_at_their_bounds_are_taken():
    legs = build_config(
        LegControllerParams, {**LEG_GAINS, "cmd_vel_timeout": 10, "odom_rate_hz": 0}
    )
    assert legs.cmd_vel_timeout == 10.0 and legs.odom_rate_hz == 0.0
    assert legs.gains == gains_from_flat(LEG_GAINS, ["haa", "hfe", "kfe"])
    arm = build_config(ArmControllerParams, {**ARM_GAINS, "gripper_max_effort": 1e-3})
    assert arm.gripper_max_effort == 1e-3 and set(arm.gains) == set(names.ARM_CONTROLLER_JOINTS)


def test_a_param_map_builds_its_field_from_its_names_in_a_nested_config():
    from dataclasses import dataclass, field

    def build(values, keys):
        return {k: values[f"weights.{k}.w"] for k in keys}

    @dataclass(frozen=True)
    class Inner:
        weights: dict = field(
            default_factory=dict,
            metadata=param_map("w per key", keys=("x", "y"), leaves=("w",), build=build),
        )
        level: float = field(default=1.0, metadata=param("a level", min=0.0, min_open=True))

    @dataclass(frozen=True)
    class Outer:
        inner: Inner = Inner()

    (m,) = parameter_maps(Outer)
    assert m.path == ("inner", "weights") and m.names == ("weights.x.w", "weights.y.w")
    cfg = build_config(Outer, {"weights.x.w": 2, "weights.y.w": None, "level": 0.5})
    assert cfg.inner.weights == {"x": 2, "y": None} and cfg.inner.level == 0.5
    with pytest.raises(ValueError, match="unknown parameters"):
        build_config(Outer, {"weights.z.w": 1})
    with pytest.raises(ValueError, match="'level' must be > 0.0"):
        build_config(Outer, {"level": 0.0})


def test_the_parameter_reference_lists_every_controller_parameter():
    from grasp_eval import param_docs

    text = param_docs.render()
    arm = text.split("## `arm_controller`")[1].split("## ")[0]
    assert "| `gripper_max_effort` | 200 | (0, ] |" in arm
    assert "gains.<arm_joint_1\\|arm_joint_2" in arm
    legs = text.split("## `leg_controller`")[1].split("## ")[0]
    assert "| `cmd_vel_timeout` | 0.5 | (0, 10] | yes |" in legs
    assert "| `gains.<haa\\|hfe\\|kfe>.<p\\|i\\|d\\|i_clamp>` | (config file) |" in legs
