"""The controllers' law and the gains in config/*.yaml against the MuJoCo robot, without ROS.

The simulator's own drives (``sim_bridge.simulation.Simulation``, ``sim_bridge.drives``): physics
dt 1 ms, one state -> one command every 5 ms, through either command interface: ``effort`` (the
torque held over the control period) or ``drive`` (set-points, feed-forward, the drive's PD at
the physics rate; the default). Commands act as a real loop's would: ``latency_periods`` after
their state (0: lockstep), or after a jittered delay (:class:`Delays`).
"""

from __future__ import annotations

import numpy as np
import pytest

from grasp_eval.closed_loop import ARM_WAYPOINT_TIMES, ClosedLoop, Delays, arm_waypoints
from joint_control.controller import JointController
from joint_control.pid import PidConfig
from manipulator_joint_controller.gripper import gripper_travel_for_opening
from quadruped_grasp import names
from quadruped_grasp.robot_model import ARM_HOME, GRIPPER_MIMIC_JOINT, NOMINAL_TORSO_HEIGHT
from quadruped_grasp.standing import standing_joint_positions


@pytest.fixture(
    params=[
        (0, True, None, "drive"),
        (1, True, None, "drive"),
        (0, False, None, "drive"),
        (0, True, (0.05, 0.25), "drive"),
        (0, True, None, "effort"),
        (0, True, (0.005, 0.05), "effort"),
    ],
    ids=[
        "lockstep",
        "one-period-late",
        "no-feedforward",
        "drive-delayed-50-250ms",
        "effort-lockstep",
        "effort-delayed-5-50ms",
    ],
)
def loop(request) -> ClosedLoop:
    """The drive interface (the default) as the lockstep bridge runs it, a period late, with
    the feed-forward off, and in a real-time loop whose state-to-command delay jitters between
    50 and 250 ms (what a machine 3x slower measured); the effort interface in
    lockstep and with 5-50 ms (the PID across the loop: it needs the delay schedule)."""
    latency, feedforward, delays, interface = request.param
    return ClosedLoop(
        latency_periods=latency,
        gravity_feedforward=feedforward,
        delays=None if delays is None else Delays(*delays, seed=1),
        interface=interface,
    )


def test_stands_for_10_s_within_3_cm_and_joint_limits(loop: ClosedLoop):
    limits = loop.robot.limits(names.ALL_JOINTS)
    heights, worst = [], []

    def record():
        q = loop.positions()
        heights.append(loop.torso_height)
        worst.append(max(np.max(limits.lower - q), np.max(q - limits.upper)))  # > 0: outside

    loop.run(10.0, record)
    error = np.max(np.abs(np.array(heights) - NOMINAL_TORSO_HEIGHT))
    print(f"standing 10 s: max |torso height - 0.62| = {error * 1000:.2f} mm")
    assert error < 0.03
    assert max(worst) <= 1e-6, f"a joint left its limits by {max(worst):.6f}"  # 1 um, 1 urad


def test_leg_trajectory_lowers_torso_15_cm_within_2_cm(loop: ClosedLoop):
    loop.run(0.5)
    target_height = NOMINAL_TORSO_HEIGHT - 0.15
    pose = standing_joint_positions(target_height)
    reason = loop.leg.set_trajectory(names.LEG_JOINTS, [2.0], [[pose[j] for j in names.LEG_JOINTS]])
    assert reason is None
    loop.run(2.0)
    error = abs(loop.torso_height - target_height)
    print(
        f"lowering 15 cm: torso {loop.torso_height:.4f} m at the end, error {error * 1000:.2f} mm"
    )
    assert error < 0.02
    loop.run(1.0)
    assert abs(loop.torso_height - target_height) < 0.02


def test_arm_tracks_5_waypoints_over_3_s_rms_below_0_05_rad(loop: ClosedLoop):
    loop.run(0.5)
    home = np.array([ARM_HOME[j] for j in names.ARM_JOINTS])
    waypoints, times = arm_waypoints(), ARM_WAYPOINT_TIMES
    limits = loop.robot.limits(names.ARM_JOINTS)
    assert np.all(waypoints > limits.lower + 0.05) and np.all(waypoints < limits.upper - 0.05)
    t0 = loop.time
    assert loop.arm.set_trajectory(names.ARM_JOINTS, times, waypoints) is None
    errors, ee_heights = [], []

    def record():
        t = loop.time - t0
        q = loop.positions(names.ARM_JOINTS)
        wanted = [np.interp(t, [0.0, *times], [home[k], *waypoints[:, k]]) for k in range(5)]
        if t > 0.5:
            errors.append(q - wanted)
        base_q = loop.robot.q_from_joints(
            dict(zip(names.ALL_JOINTS, loop.positions(), strict=True))
        )
        ee_heights.append(loop.robot.frame_pose(base_q, names.EE_FRAME).translation[2])

    loop.run(3.0, record)
    errors = np.array(errors)
    rms = float(np.sqrt(np.mean(errors**2)))
    per_joint = np.sqrt(np.mean(errors**2, axis=0))
    print(f"arm 5 waypoints / 3 s: RMS {rms:.4f} rad, per joint {np.round(per_joint, 4)}")
    assert len(errors) > 400
    assert rms < 0.05
    print(f"  lowest tool point {min(ee_heights):+.3f} m relative to the hips")
    assert min(ee_heights) > -0.3  # the gripper stays clear of the ground (hips at 0.62 m)


def test_gripper_closes_and_opens(loop: ClosedLoop):
    loop.run(0.2)
    mimic = loop.model.jnt_qposadr[loop.model.joint(GRIPPER_MIMIC_JOINT).id]
    assert (
        loop.arm.set_joint_reference(names.GRIPPER_JOINT, gripper_travel_for_opening(0.0)) is None
    )
    loop.run(1.0)
    closed = loop.positions([names.GRIPPER_JOINT])[0]
    assert closed < 0.005 and loop.data.qpos[mimic] < 0.005
    opening = names.GRIPPER_MAX_OPENING_M
    assert (
        loop.arm.set_joint_reference(names.GRIPPER_JOINT, gripper_travel_for_opening(opening))
        is None
    )
    loop.run(1.0)
    opened = loop.positions([names.GRIPPER_JOINT])[0]
    print(f"gripper: closed {2 * closed * 1000:.1f} mm, opened {2 * opened * 1000:.1f} mm")
    assert opened > 0.145 and loop.data.qpos[mimic] > 0.145


def test_stance_feedforward_alone_holds_the_robot_up():
    """Signs of tau = g - J^T f checked against MuJoCo: feed-forward only (PID gains zero)."""

    def feedforward_only(controller: JointController) -> None:
        zero = np.zeros(len(controller.joints))
        controller.pid.set_config(PidConfig(zero, zero, zero, zero, controller.limits.effort))

    def drop(with_feedforward: bool) -> float:
        sim = ClosedLoop(interface="effort")  # the PID's own output: zero here
        feedforward_only(sim.leg)
        if not with_feedforward:
            sim.leg.feedforward_enabled = False
        sim.run(0.3)
        return NOMINAL_TORSO_HEIGHT - sim.torso_height

    held, fallen = drop(True), drop(False)
    print(
        f"feed-forward only: torso drops {held * 1000:.2f} mm in 0.3 s (without: {fallen * 1000:.0f})"
    )
    assert abs(held) < 0.005
    assert fallen > 0.03
    loop = ClosedLoop(interface="effort")
    forces = loop.leg.feedforward.foot_forces_and_torques(
        loop.robot.q_from_joints(standing_joint_positions())
    )[0]
    total_weight = 9.81 * loop.model.body_subtreemass[loop.model.body(names.BASE_FRAME).id]
    assert forces.sum() == pytest.approx(total_weight, rel=1e-6)
    assert forces[:2].mean() > forces[2:].mean()  # the arm on the front loads the front feet


def test_estop_holds_the_robot_up_and_release_does_not_jump():
    loop = ClosedLoop()
    loop.run(0.5)
    for controller in loop.controllers:
        controller.engage_estop()
    heights: list[float] = []
    loop.run(3.0, lambda: heights.append(loop.torso_height))
    print(f"e-stop: torso sags at most {(NOMINAL_TORSO_HEIGHT - min(heights)) * 1000:.1f} mm")
    assert NOMINAL_TORSO_HEIGHT - min(heights) < 0.03
    for controller in loop.controllers:
        controller.release_estop()
    after: list[float] = []
    loop.run(2.0, lambda: after.append(loop.torso_height))
    assert max(after) < NOMINAL_TORSO_HEIGHT + 0.01 and min(after) > min(heights) - 0.005
