"""The controllers' law and the gains in config/*.yaml against the MuJoCo robot, without ROS.

The simulator's own drives (``sim_bridge.simulation.Simulation``, ``sim_bridge.drives``): physics
dt 1 ms, one state -> one command every 5 ms, through either command interface: ``effort`` (the
torque held over the control period) or ``drive`` (set-points, feed-forward, the drive's PD at
the physics rate; the default). Commands act as a real loop's would: ``latency_periods`` after
their state (0: lockstep), or after a jittered delay (:class:`Delays`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from joint_control.controller import (
    ControllerParams,
    JointController,
    Pid,
    PidConfig,
    joint_type_group,
    own_group,
    select_joint_state,
)
from leg_joint_controller.feedforward import StanceFeedForward
from manipulator_joint_controller.feedforward import ArmGravityFeedForward
from manipulator_joint_controller.gripper import (
    DEFAULT_GRIPPER_MAX_EFFORT,
    gripper_travel_for_opening,
    with_gripper_effort,
)
from quadruped_grasp import names
from quadruped_grasp.params import load_parameters_file
from quadruped_grasp.robot_model import (
    ARM_HOME,
    GRIPPER_MIMIC_JOINT,
    NOMINAL_TORSO_HEIGHT,
    RobotModel,
    standing_joint_positions,
)
from sim_bridge.scenarios import make_scenario
from sim_bridge.simulation import Simulation

REPO = Path(__file__).resolve().parents[1]
PHYSICS_DT = 0.001
SUBSTEPS = 5
CONTROL_DT = PHYSICS_DT * SUBSTEPS


def make_controller(node: str, joints, group_of, feedforward, robot: RobotModel):
    flat = load_parameters_file(REPO / "config" / f"{node}.yaml", node)
    params = ControllerParams.from_flat(flat, sorted({group_of(j) for j in joints}))
    limits = robot.limits(joints)
    if names.GRIPPER_JOINT in joints:
        grip = flat.get("gripper_max_effort", DEFAULT_GRIPPER_MAX_EFFORT)  # as the node reads it
        limits = with_gripper_effort(limits, float(grip))
    ff = feedforward(robot) if params.gravity_feedforward else None
    pid = params.pid_config(joints, group_of, limits.effort)
    return JointController(joints, limits, pid, ff, params.delay)


class Delays:
    """Jittered loop delays: each state reaches the controllers ``d1`` after its stamp and their
    command reaches the drives ``d2`` later, each uniform in [lo, hi] / 2 (so the loop delay is
    in [lo, hi]); seeded. The controllers see ``d1`` (their clock minus the stamp), not ``d2``."""

    def __init__(self, lo: float, hi: float, seed: int = 0):
        self.lo, self.hi = lo, hi
        self.rng = np.random.default_rng(seed)

    def __call__(self) -> tuple[float, float]:
        d1, d2 = self.rng.uniform(self.lo / 2, self.hi / 2, size=2)
        return float(d1), float(d2)


GROUPS = (names.LEG_CONTROLLER_NODE, names.ARM_CONTROLLER_NODE)


class ClosedLoop:
    """The simulator (its drives) + both controllers; ``step()`` is one control period.

    Each state's commands reach the drives ``latency_periods`` control periods after it (0:
    lockstep, the next period), or after a random delay from ``delays``; a command is applied
    at the first control period at or after it arrives, and an older one that arrives after a
    newer one is dropped by the drives (out of order), as in the bridge."""

    def __init__(
        self,
        latency_periods: int = 0,
        gravity_feedforward: bool = True,
        delays: Delays | None = None,
        interface: str = "drive",
    ):
        self.sim = Simulation()
        self.sim.reset(make_scenario("idle").layout)
        self.model, self.data = self.sim.model, self.sim.data
        assert self.model.opt.timestep == PHYSICS_DT
        self.robot = RobotModel()
        self.leg = make_controller(names.LEG_CONTROLLER_NODE, names.LEG_JOINTS,
                                   joint_type_group, StanceFeedForward, self.robot)  # fmt: skip
        self.arm = make_controller(names.ARM_CONTROLLER_NODE, names.ARM_CONTROLLER_JOINTS,
                                   own_group, ArmGravityFeedForward, self.robot)  # fmt: skip
        self.controllers = [self.leg, self.arm]
        for controller in self.controllers:
            controller.feedforward_enabled = gravity_feedforward
        self.interface = interface
        if interface == "drive":
            for group, controller in zip(GROUPS, self.controllers, strict=True):
                self.sim.set_drive_gains(group, *controller.drive_gains())
        # Commands computed but not yet applied: (time they arrive, group, stamp, command).
        self._in_flight: list[tuple[float, str, float, object]] = []
        self.latency_periods = latency_periods
        self.delays = delays

    @property
    def time(self) -> float:
        return self.sim.time

    @property
    def torso_height(self) -> float:
        return float(self.sim.base_pose()[0][2])

    def positions(self, joints=names.ALL_JOINTS) -> np.ndarray:
        js = self.sim.joint_state()
        by_name = dict(zip(js.names, js.position, strict=True))
        return np.array([by_name[j] for j in joints])

    def step(self) -> None:
        """Joint state -> one command per controller -> the commands due -> one period."""
        js = self.sim.joint_state()
        stamp = self.time
        d1, d2 = self.delays() if self.delays is not None else (0.0, 0.0)
        all_positions = dict(zip(js.names, js.position, strict=True))
        arrives = stamp + d1 + d2 + self.latency_periods * CONTROL_DT
        for group, controller in zip(GROUPS, self.controllers, strict=True):
            state = select_joint_state(js.names, js.position, js.velocity, controller.joints)
            assert not isinstance(state, str), state
            args = (stamp, state.positions, state.velocities, all_positions, stamp + d1)
            command = (controller.update_drive(*args) if self.interface == "drive"
                       else controller.update(*args))  # fmt: skip
            self._in_flight.append((arrives, group, stamp, command))
        self._apply_due()
        self.sim.step_control()

    def _apply_due(self) -> None:
        now = self.time + 1e-9
        due = sorted((c for c in self._in_flight if c[0] <= now), key=lambda c: c[0])
        self._in_flight = [c for c in self._in_flight if c[0] > now]
        for _, group, stamp, command in due:  # in order of arrival, as the bridge gets them
            if self.interface == "drive":
                self.sim.set_drive_command(group, command.position, command.velocity,
                                           command.effort, stamp=stamp)  # fmt: skip
            else:
                self.sim.set_command(group, command, stamp=stamp)

    def run(self, seconds: float, each=None) -> None:
        for _ in range(round(seconds / CONTROL_DT)):
            self.step()
            if each is not None:
                each()


@pytest.fixture(
    params=[
        (0, True, None, "drive"), (1, True, None, "drive"), (0, False, None, "drive"),
        (0, True, (0.05, 0.25), "drive"),
        (0, True, None, "effort"), (0, True, (0.005, 0.05), "effort"),
    ],
    ids=["lockstep", "one-period-late", "no-feedforward", "drive-delayed-50-250ms",
         "effort-lockstep", "effort-delayed-5-50ms"],
)  # fmt: skip
def loop(request) -> ClosedLoop:
    """The drive interface (the default) as the lockstep bridge runs it, a period late, with
    the feed-forward off, and in a real-time loop whose state-to-command delay jitters between
    50 and 250 ms (issue 29: what a machine 3x slower measured); the effort interface in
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
    # Out over the workspace in front of the robot and back home, wrist turning.
    waypoints = np.array(
        [
            [0.3, 1.6, -2.0, -0.6, 0.4],
            [0.6, 1.2, -1.6, -0.3, 0.8],
            [0.2, 0.9, -1.2, -0.5, -0.4],
            [-0.3, 1.3, -1.8, -0.7, 0.0],
            home,
        ]
    )
    limits = loop.robot.limits(names.ARM_JOINTS)
    assert np.all(waypoints > limits.lower + 0.05) and np.all(waypoints < limits.upper - 0.05)
    times = np.array([0.6, 1.2, 1.8, 2.4, 3.0])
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
        controller.pid = Pid(PidConfig(zero, zero, zero, zero, controller.limits.effort))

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
