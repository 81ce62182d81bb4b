"""The simulator's drive interface (sim_bridge.drives, issue 29), without ROS: the drive's law
and set-point extrapolation, its checks, its hold on a lost stream, and the robot standing on
it in MuJoCo."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadruped_grasp import names
from quadruped_grasp.robot_model import NOMINAL_TORSO_HEIGHT
from quadruped_grasp.standing import standing_joint_positions
from sim_bridge.drives import POSITION_MARGIN, CommandRejected
from sim_bridge.simulation import SimConfig, Simulation

LEG = names.LEG_CONTROLLER_NODE
ARM = names.ARM_CONTROLLER_NODE
N_LEG = len(names.LEG_JOINTS)
KP, KD = 3000.0, 80.0


@pytest.fixture
def sim():
    s = Simulation(SimConfig(camera_width=64, camera_height=48))
    s.reset()
    yield s
    s.close()


def standing_legs() -> np.ndarray:
    pose = standing_joint_positions()
    return np.array([pose[j] for j in names.LEG_JOINTS])


def leg_gains(sim: Simulation, cap: float = 1e9) -> None:
    sim.set_drive_gains(LEG, [KP] * N_LEG, [KD] * N_LEG, [cap] * N_LEG)


def leg_ctrl(sim: Simulation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ctrl, -bias position gain, -bias velocity gain) of the leg actuators."""
    ids = [sim.model.actuator(j).id for j in names.LEG_JOINTS]
    prm = sim.model.actuator_biasprm[ids]
    return sim.data.ctrl[ids].copy(), -prm[:, 1], -prm[:, 2]


def test_the_drive_law_moves_a_late_set_point_on_along_its_velocity(sim):
    """tau = kp (q* - q) + kd (qd* - qd) + ff with q* = q_des + qd_des * age (age: since the
    state it answers, at most the extrapolation horizon), as MuJoCo's affine actuator."""
    leg_gains(sim)
    q, qd, ff = standing_legs(), np.full(N_LEG, 0.2), np.linspace(-3.0, 3.0, N_LEG)
    t = sim.time
    sim.set_drive_command(LEG, q, qd, ff, stamp=t - 0.04)  # answers a state 40 ms old
    sim.step_control()
    ctrl, kp, kd = leg_ctrl(sim)
    np.testing.assert_allclose(kp, KP)
    np.testing.assert_allclose(kd, KD)
    q_star = q + qd * 0.04
    np.testing.assert_allclose(ctrl, KP * q_star + KD * qd + ff, rtol=1e-12, atol=1e-9)

    # much older than the horizon: moved on by the horizon only
    horizon = sim.config.drive_extrapolation_horizon
    sim.set_drive_command(LEG, q, qd, ff, stamp=sim.time - 10.0)
    assert sim.drives[LEG].out_of_order == 1  # older than the command in force: ignored
    sim.reset()
    leg_gains(sim)
    sim.set_drive_command(LEG, q, qd, ff, stamp=sim.time - 10.0)
    sim.step_control()
    ctrl, _, _ = leg_ctrl(sim)
    np.testing.assert_allclose(ctrl, KP * (q + qd * horizon) + KD * qd + ff, atol=1e-9)


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda q, qd, ff: (q[:-1], qd, ff), "11 values"),
        (lambda q, qd, ff: (q, np.r_[qd[:-1], math.nan], ff), "non-finite"),
        (lambda q, qd, ff: (q + np.r_[10.0, np.zeros(N_LEG - 1)], qd, ff), "far outside"),
        (lambda q, qd, ff: (q, qd + 1e3, ff), "velocity set-points"),
        (lambda q, qd, ff: (q, qd, ff + 1e9), "actuator limit"),
    ],
)
def test_a_bad_drive_command_is_rejected_counted_and_the_last_one_stays(sim, change, match):
    leg_gains(sim, cap=500.0)
    q, qd, ff = standing_legs(), np.zeros(N_LEG), np.zeros(N_LEG)
    sim.set_drive_command(LEG, q, qd, ff, stamp=sim.time)
    sim.step_control()
    before = leg_ctrl(sim)[0]
    with pytest.raises(CommandRejected, match=match):
        sim.set_drive_command(LEG, *change(q, qd, ff), stamp=sim.time)
    assert sim.drives[LEG].rejected == 1
    sim.step_control()
    np.testing.assert_allclose(leg_ctrl(sim)[0], before)


def test_drive_gains_are_checked_and_a_command_needs_them_first(sim):
    q, z = standing_legs(), np.zeros(N_LEG)
    with pytest.raises(CommandRejected, match="before its drive gains"):
        sim.set_drive_command(LEG, q, z, z)
    with pytest.raises(CommandRejected, match="stiffness"):
        sim.set_drive_gains(LEG, [-1.0] * N_LEG, [KD] * N_LEG, [100.0] * N_LEG)
    with pytest.raises(CommandRejected, match="damping"):
        sim.set_drive_gains(LEG, [KP] * N_LEG, [1e9] * N_LEG, [100.0] * N_LEG)
    with pytest.raises(CommandRejected, match="effort limits"):
        sim.set_drive_gains(LEG, [KP] * N_LEG, [KD] * N_LEG, [0.0] * N_LEG)
    assert sim.drives[LEG].rejected == 4
    # a cap above the description's limit is the description's; below, it bounds the force
    sim.set_drive_gains(LEG, [KP] * N_LEG, [KD] * N_LEG, [50.0] * N_LEG)
    sim.set_drive_command(LEG, q + 0.3, z, z, stamp=sim.time)  # 900 N*m asked, capped at 50
    sim.step_control()
    dofs = [sim.model.joint(j).dofadr[0] for j in names.LEG_JOINTS]
    # MuJoCo clamps the force at the joint (actuatorfrcrange); actuator_force is the law's
    assert np.abs(sim.data.qfrc_actuator[dofs]).max() <= 50.0 + 1e-9
    assert sim.drives[LEG].saturated_periods >= 1


def test_a_set_point_just_outside_the_range_is_clamped_into_it(sim):
    """Within POSITION_MARGIN a set-point is accepted and the drive aims at the range's end."""
    leg_gains(sim)
    q, z = standing_legs(), np.zeros(N_LEG)
    upper = sim.model.jnt_range[sim.model.joint(names.LEG_JOINTS[0]).id, 1]
    q[0] = upper + 0.5 * POSITION_MARGIN
    sim.set_drive_command(LEG, q, z, z, stamp=sim.time)
    sim.step_control()
    assert leg_ctrl(sim)[0][0] == pytest.approx(KP * upper)


def test_a_lost_drive_stream_holds_where_it_was_lost_and_a_new_command_resumes(sim):
    leg_gains(sim)
    q, z = standing_legs(), np.zeros(N_LEG)
    ff = np.full(N_LEG, 5.0)
    sim.set_drive_command(LEG, q, z, ff, stamp=sim.time)
    periods = int(round(sim.config.drive_command_timeout / sim.config.control_dt))
    for _ in range(periods):  # within the timeout: no fallback
        sim.step_control()
    assert not sim.holding(LEG) and sim.drives[LEG].fallbacks == 0
    for _ in range(3):
        sim.step_control()
    assert sim.holding(LEG)
    assert sim.drives[LEG].fallbacks == 1 and sim.drives[LEG].fallback_periods >= 1
    ctrl, kp, kd = leg_ctrl(sim)
    np.testing.assert_allclose(kp, sim.config.leg_hold_stiffness)
    np.testing.assert_allclose(kd, sim.config.leg_hold_damping)
    held = sim.actuation.groups[LEG].command.hold_q
    np.testing.assert_allclose(ctrl, sim.config.leg_hold_stiffness * held + ff)
    sim.set_drive_command(LEG, q, z, ff, stamp=sim.time)
    sim.step_control()
    assert not sim.holding(LEG)
    np.testing.assert_allclose(leg_ctrl(sim)[1], KP)
    assert sim.drives[LEG].fallbacks == 1


def test_the_robot_stands_on_one_drive_command_and_on_the_hold_after_it(sim):
    """One set of standing set-points, then silence: the drive's PD and then the hold keep the
    torso up (no controller runs here at all)."""
    leg_gains(sim)
    arm_pose = standing_joint_positions()
    arm_q = np.array([arm_pose.get(j, 0.0) for j in names.ARM_CONTROLLER_JOINTS])
    sim.set_drive_gains(ARM, [800.0] * 6, [30.0] * 6, [1e9] * 6)
    sim.set_drive_command(LEG, standing_legs(), np.zeros(N_LEG), np.zeros(N_LEG), stamp=sim.time)
    sim.set_drive_command(ARM, arm_q, np.zeros(6), np.zeros(6), stamp=sim.time)
    heights = []
    for _ in range(400):  # 2 s
        sim.step_control()
        heights.append(sim.base_pose()[0][2])
    assert sim.holding(LEG) and sim.holding(ARM)
    assert np.abs(np.array(heights) - NOMINAL_TORSO_HEIGHT).max() < 0.03


def test_switching_back_to_efforts_restores_the_description_limits(sim):
    leg_gains(sim, cap=50.0)
    sim.set_drive_command(LEG, standing_legs(), np.zeros(N_LEG), np.zeros(N_LEG), stamp=sim.time)
    assert sim.actuation.interface(LEG) == "drive"
    sim.set_command(LEG, np.zeros(N_LEG), stamp=sim.time + 0.005)
    assert sim.actuation.interface(LEG) == "effort"
    jnt = sim.model.joint(names.LEG_JOINTS[0]).id
    assert sim.model.jnt_actfrcrange[jnt, 1] == pytest.approx(sim.effort_limits[LEG][0])
    sim.step_control()
    _, kp, kd = leg_ctrl(sim)
    assert np.all(kp == 0.0) and np.all(kd == 0.0)


def test_a_world_reset_keeps_the_drive_gains(sim):
    """/sim/reset resets the world, not the drives' configuration: the controllers send their
    latched gains once, so a reset that dropped them refused every drive command after it."""
    leg_gains(sim, cap=150.0)
    sim.set_drive_command(LEG, standing_legs(), np.zeros(N_LEG), np.zeros(N_LEG), stamp=sim.time)
    sim.reset()
    assert sim.has_drive_gains(LEG) and not sim.has_drive_gains(ARM)
    joint = sim.model.joint(names.LEG_JOINTS[0]).id
    np.testing.assert_allclose(sim.model.jnt_actfrcrange[joint], [-150.0, 150.0])
    sim.set_drive_command(LEG, standing_legs(), np.zeros(N_LEG), np.zeros(N_LEG), stamp=sim.time)
    assert sim.drives[LEG].rejected == 0


@pytest.mark.ros
def test_the_bridge_applies_a_drive_command_that_came_before_its_gains(rclpy_context):
    """The gains (latched) and the first set-points come on two topics in either order: a
    command before the gains waits for them and is applied then, never refused (lockstep's
    first step then does not depend on which came first)."""
    from ros_helpers import realtime_bridge_without_camera
    from sensor_msgs.msg import JointState

    node = realtime_bridge_without_camera(rclpy_context)
    try:
        legs = list(names.LEG_JOINTS)
        command = JointState(
            name=legs, position=list(standing_legs()), velocity=[0.0] * N_LEG, effort=[0.0] * N_LEG
        )
        gains = JointState(
            name=legs, position=[KP] * N_LEG, velocity=[KD] * N_LEG, effort=[200.0] * N_LEG
        )
        node._on_command(LEG, command, drive=True)
        assert not node.sim.actuation.commanded(LEG)
        node._on_drive_gains(LEG, gains)
        assert node.sim.actuation.commanded(LEG) and node.sim.drives[LEG].rejected == 0
        assert node.sim.actuation.interface(LEG) == "drive"
    finally:
        node.destroy_node()
