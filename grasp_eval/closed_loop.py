"""The controllers and the simulator's drives in one process, without ROS (issue 29).

``ClosedLoop``: the simulator (``sim_bridge.simulation.Simulation``, its drives) and both
controllers with the gains of ``config/*.yaml``; each control period a joint state, one command
per controller through either command interface (``drive``, the default, or ``effort``), and
the commands' arrival ``latency_periods`` later or after a jittered delay (``Delays``), as in the
bridge (an older command arriving after a newer one is dropped). ``WalkLoop`` adds the Walker
(the crawl's references streamed into the leg controller, as leg_controller_node does) and the
leg odometry beside the ground truth.

Used by test/test_controller_closed_loop.py, test/test_walking.py, grasp_eval.drive_bench and
scripts/crawl_mujoco_try.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from joint_control.controller import JointController
from joint_control.params import joint_type_group, own_group
from leg_joint_controller.feedforward import StanceFeedForward
from leg_joint_controller.params import LegControllerParams
from leg_joint_controller.walking import WalkConfig, Walker, drive
from manipulator_joint_controller.feedforward import ArmGravityFeedForward
from manipulator_joint_controller.gripper import with_gripper_effort
from manipulator_joint_controller.params import ArmControllerParams
from quadruped_grasp import names
from quadruped_grasp.grasp_pose import heading
from quadruped_grasp.joint_states import select_joint_state
from quadruped_grasp.leg_kinematics import default_leg_geometry, rpy_from_rotation
from quadruped_grasp.leg_odometry import LegOdometry
from quadruped_grasp.params import build_config, load_parameters_file
from quadruped_grasp.robot_model import RobotModel
from quadruped_grasp.standing import standing_com_xy
from sim_bridge.scenarios import make_scenario
from sim_bridge.simulation import Simulation

REPO = Path(__file__).resolve().parents[1]
PHYSICS_DT = 0.001
SUBSTEPS = 5
CONTROL_DT = PHYSICS_DT * SUBSTEPS


def make_controller(node: str, joints, group_of, feedforward, params_cls, robot: RobotModel):
    params = build_config(params_cls, load_parameters_file(REPO / "config" / f"{node}.yaml", node))
    limits = robot.limits(joints)
    if names.GRIPPER_JOINT in joints:
        limits = with_gripper_effort(limits, params.gripper_max_effort)  # as the node does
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
        self.leg = make_controller(
            names.LEG_CONTROLLER_NODE,
            names.LEG_JOINTS,
            joint_type_group,
            StanceFeedForward,
            LegControllerParams,
            self.robot,
        )
        self.arm = make_controller(
            names.ARM_CONTROLLER_NODE,
            names.ARM_CONTROLLER_JOINTS,
            own_group,
            ArmGravityFeedForward,
            ArmControllerParams,
            self.robot,
        )
        self.controllers = [self.leg, self.arm]
        for controller in self.controllers:
            controller.feedforward_enabled = gravity_feedforward
        self.interface = interface
        if interface == "drive":
            for group, controller in zip(GROUPS, self.controllers, strict=True):
                self.sim.set_drive_gains(group, *controller.pid.drive_gains())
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
            command = (
                controller.update_drive(*args)
                if self.interface == "drive"
                else controller.update(*args)
            )
            self._in_flight.append((arrives, group, stamp, command))
        self._apply_due()
        self.sim.step_control()

    def _apply_due(self) -> None:
        now = self.time + 1e-9
        due = sorted((c for c in self._in_flight if c[0] <= now), key=lambda c: c[0])
        self._in_flight = [c for c in self._in_flight if c[0] > now]
        for _, group, stamp, command in due:  # in order of arrival, as the bridge gets them
            if self.interface == "drive":
                self.sim.set_drive_command(
                    group, command.position, command.velocity, command.effort, stamp=stamp
                )
            else:
                self.sim.set_command(group, command, stamp=stamp)

    def run(self, seconds: float, each=None) -> None:
        for _ in range(round(seconds / CONTROL_DT)):
            self.step()
            if each is not None:
                each()


@dataclass
class WalkRecord:
    start: np.ndarray  # base x, y, z (world) at the start
    start_yaw: float
    moved: np.ndarray = field(default_factory=lambda: np.zeros(2))  # in the start frame
    yaw: float = 0.0  # rad turned
    odometry: np.ndarray = field(default_factory=lambda: np.zeros(2))  # in the start frame
    odometry_yaw: float = 0.0
    # m, the worst |odometry's height change - the base's| along the way
    odometry_height_error: float = 0.0
    min_height: float = math.inf
    max_height: float = 0.0
    worst_roll: float = 0.0  # rad
    worst_pitch: float = 0.0
    steps: int = 0
    walking_at_end: bool = False
    refused: str = ""


class WalkLoop:
    """A ClosedLoop (MuJoCo + both controllers) with a Walker driving the legs; ``delays``
    (a :class:`Delays`) puts a real-time loop's jittered state-to-command delay in it."""

    def __init__(
        self,
        config: WalkConfig | None = None,
        settle_s: float = 1.0,
        delays: Delays | None = None,
        interface: str = "drive",
        odometry_height_from_feet: bool = False,
    ):
        self.loop = ClosedLoop(delays=delays, interface=interface)
        self.loop.run(settle_s)
        self.geom = default_leg_geometry()
        config = replace(config or WalkConfig(), drives_close_loop=interface == "drive")
        self.walker = Walker(self.geom, standing_com_xy(self.loop.robot), config)
        self.odometry = LegOdometry(self.geom, height_from_feet=odometry_height_from_feet)
        self.base = self.loop.model.body("base_link").id
        self._odometry_update()

    def _base(self) -> tuple[np.ndarray, np.ndarray]:
        d = self.loop.data
        return d.xpos[self.base].copy(), d.xmat[self.base].reshape(3, 3).copy()

    def _odometry_update(self) -> None:
        w, x, y, z = self.loop.data.xquat[self.base]  # the IMU's orientation
        q = dict(zip(names.LEG_JOINTS, self.loop.positions(names.LEG_JOINTS), strict=True))
        self.odometry.update(self.loop.time, q, (x, y, z, w), self.walker.stance)

    def step(self) -> str | None:
        """One control period: the walker's references into the leg controller (``drive``, as
        the node does), then physics; the controller's refusal, if any (no physics then)."""
        step = drive(self.walker, self.loop.leg, self.loop.time)
        if step.ended == "refused":
            return step.reason
        self.loop.step()
        self._odometry_update()
        return None

    def run(
        self, schedule: list[tuple[float, tuple[float, float, float]]], settle_s: float = 12.0
    ) -> WalkRecord:
        """``schedule``: (seconds, (vx, vy, yaw rate)) in turn, the command re-sent every
        control period; then a zero command for up to ``settle_s`` until the gait stands."""
        p0, r0 = self._base()
        rec = WalkRecord(start=p0, start_yaw=heading(r0))
        odo0 = self.odometry.state.position[:2].copy()
        odo_yaw0 = self.odometry.state.yaw
        odo_z0 = float(self.odometry.state.position[2])

        def watch():
            p, r = self._base()
            height_error = abs(float(self.odometry.state.position[2]) - odo_z0 - (p[2] - p0[2]))
            rec.odometry_height_error = max(rec.odometry_height_error, height_error)
            rec.min_height = min(rec.min_height, float(p[2]))
            rec.max_height = max(rec.max_height, float(p[2]))
            roll, pitch, _ = rpy_from_rotation(r)
            rec.worst_roll = max(rec.worst_roll, abs(roll))
            rec.worst_pitch = max(rec.worst_pitch, abs(pitch))

        segments = [(s, c, False) for s, c in schedule] + [(settle_s, (0.0, 0.0, 0.0), True)]
        for seconds, cmd, settling in segments:
            for _ in range(round(seconds / CONTROL_DT)):
                self.walker.command(*cmd, now=self.loop.time)
                if reason := self.step():
                    rec.refused = reason
                    break
                watch()
                if settling and not self.walker.walking:
                    break
        p, r = self._base()
        yaw = heading(r)
        c, s = math.cos(rec.start_yaw), math.sin(rec.start_yaw)
        to_start = np.array([[c, s], [-s, c]])
        rec.moved = to_start @ (p - p0)[:2]
        rec.yaw = math.remainder(yaw - rec.start_yaw, 2 * math.pi)
        rec.odometry = to_start @ (self.odometry.state.position[:2] - odo0)
        rec.odometry_yaw = math.remainder(self.odometry.state.yaw - odo_yaw0, 2 * math.pi)
        rec.steps = self.walker.counters.steps
        rec.walking_at_end = self.walker.walking
        return rec


# --- the acceptance figures (test/test_controller_closed_loop.py bounds them; drive_bench
# prints them for both interfaces and several delays) ---------------------------------------

# Out over the workspace in front of the robot and back home, the wrist turning (the last row
# is ARM_HOME's joints).
ARM_WAYPOINTS = np.array([
    [0.3, 1.6, -2.0, -0.6, 0.4],
    [0.6, 1.2, -1.6, -0.3, 0.8],
    [0.2, 0.9, -1.2, -0.5, -0.4],
    [-0.3, 1.3, -1.8, -0.7, 0.0],
])  # fmt: skip
ARM_WAYPOINT_TIMES = np.array([0.6, 1.2, 1.8, 2.4, 3.0])


def arm_waypoints() -> np.ndarray:
    from quadruped_grasp.robot_model import ARM_HOME

    return np.vstack([ARM_WAYPOINTS, [ARM_HOME[j] for j in names.ARM_JOINTS]])


def stand_error(loop: ClosedLoop, seconds: float = 10.0) -> float:
    """Max |torso height - nominal| (m) standing for ``seconds``."""
    from quadruped_grasp.robot_model import NOMINAL_TORSO_HEIGHT

    heights: list[float] = []
    loop.run(seconds, lambda: heights.append(loop.torso_height))
    return float(np.max(np.abs(np.array(heights) - NOMINAL_TORSO_HEIGHT)))


def squat_error(loop: ClosedLoop, drop: float = 0.15) -> float:
    """|torso - target| (m) 1 s after a 2 s leg trajectory lowering the torso by ``drop``."""
    from quadruped_grasp.robot_model import NOMINAL_TORSO_HEIGHT
    from quadruped_grasp.standing import standing_joint_positions

    loop.run(0.5)
    target = NOMINAL_TORSO_HEIGHT - drop
    pose = standing_joint_positions(target)
    reason = loop.leg.set_trajectory(names.LEG_JOINTS, [2.0], [[pose[j] for j in names.LEG_JOINTS]])
    if reason is not None:
        raise ValueError(reason)
    loop.run(3.0)
    return abs(loop.torso_height - target)


def arm_rms(loop: ClosedLoop) -> float:
    """RMS joint error (rad) tracking ``arm_waypoints`` over 3 s, from 0.5 s in."""
    loop.run(0.5)
    waypoints = arm_waypoints()
    home = waypoints[-1]
    t0 = loop.time
    reason = loop.arm.set_trajectory(names.ARM_JOINTS, ARM_WAYPOINT_TIMES, waypoints)
    if reason is not None:
        raise ValueError(reason)
    errors = []

    def record():
        t = loop.time - t0
        if t > 0.5:
            wanted = [
                np.interp(t, [0.0, *ARM_WAYPOINT_TIMES], [home[k], *waypoints[:, k]])
                for k in range(5)
            ]
            errors.append(loop.positions(names.ARM_JOINTS) - wanted)

    loop.run(3.0, record)
    return float(np.sqrt(np.mean(np.array(errors) ** 2)))
