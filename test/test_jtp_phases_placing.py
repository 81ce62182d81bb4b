"""Carry and place (jtp_planner/phases/placing.py, issue 33) without ROS: after the lift in a
clearing run the arm tucks, the bag's mass comes from the arm's efforts, the base walks to the
drop box, the bag is lowered into it and released, the arm goes home; a dropped bag fails the
carry; the crawl stays statically stable with the bag in the carry pose."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from jtp_phase_helpers import GRASP, HOME, STAND, kinematics, planner, state

from jtp_planner.payload import EffortWindow, com_with_payload, estimate_payload_mass
from jtp_planner.phases.placing import jaw_level
from jtp_planner.targets import RobotPose
from leg_joint_controller.crawl import CrawlGait
from quadruped_grasp import names
from quadruped_grasp.leg_kinematics import default_leg_geometry, feet_in_base, support_margin
from quadruped_grasp.standing import standing_com_xy
from quadruped_grasp.wire import Phase, PlannerEvent, RejectionKind

BAG_KG = 1.0  # the clear world's supply bag (world.xml's target_bag)
# the held bag below the tool point: its height (0.12 m) from a grasp at its top surface, and
# its half length (0.125 m), whichever way it hangs
BAG_HANG, BAG_HALF_LENGTH = 0.13, 0.125
BOX_ODOM = np.array([-1.4, 1.4])  # the clear world's drop box
HOLDING = 0.10  # m: the jaw's opening round a bag
DT = 0.02


def loaded_model(mass: float) -> pin.Model:
    """The description with ``mass`` kg more at the tool point (a copy: the loaded model is
    shared)."""
    robot = kinematics().robot
    model = pin.Model(robot.model)
    frame = model.frames[robot.frame_id(names.EE_FRAME)]
    extra = frame.placement.act(pin.Inertia(mass, np.zeros(3), np.eye(3) * 1e-6))
    model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + extra
    return model


def efforts_of(model: pin.Model, joints: dict[str, float]) -> dict[str, float]:
    """The static efforts holding ``joints`` under ``model``'s gravity."""
    robot = kinematics().robot
    g = pin.computeGeneralizedGravity(model, model.createData(), robot.q_from_joints(joints))
    return {j: float(g[robot.joint_v_index(j)]) for j in names.ARM_JOINTS}


class World:
    """A kinematic robot: the arm follows its last trajectory exactly, the base integrates the
    cmd_vel, the legs stand, the jaw is where it was last told (``HOLDING`` while closed on the
    bag); each step feeds the planner the joint state, the efforts of ``model`` and the box."""

    def __init__(
        self,
        p,
        model: pin.Model,
        arm: np.ndarray,
        t: float,
        raise_m: float = 0.0,
        axis: float | None = None,
        holding: float = HOLDING,
    ):
        """``axis``: the slot's long axis (odom; None: none given); ``holding``: the jaw's
        opening round the bag."""
        self.p, self.model, self.t, self.raise_m = p, model, t, raise_m
        self.axis, self.holding = axis, holding
        self.pose = RobotPose(0.0, 0.0, 0.0)
        self.arm, self.traj, self.cmd = np.asarray(arm, dtype=float), None, np.zeros(3)
        self.jaw = holding
        self.legs = None  # the legs' joints (None: the standing pose)
        self.box_odom = np.asarray(BOX_ODOM, dtype=float)  # where the node says the box is
        self.phases, self.outs = [], []

    def arm_at(self, t: float) -> np.ndarray:
        tr = self.traj
        if tr is None:
            return self.arm
        times = np.concatenate([[0.0], tr.times_from_start])
        points = np.vstack([self.start, tr.positions])
        s = min(max(t - tr.start_time, 0.0), times[-1])
        return np.array([np.interp(s, times, points[:, k]) for k in range(points.shape[1])])

    def step(self):
        self.t += DT
        x, y, yaw = self.pose.x, self.pose.y, self.pose.yaw
        vx, vy, wz = self.cmd
        c, s = math.cos(yaw), math.sin(yaw)
        self.pose = RobotPose(x + (c * vx - s * vy) * DT, y + (s * vx + c * vy) * DT, yaw + wz * DT)
        self.arm = self.arm_at(self.t)
        joints = state(self.p, self.t, arm=self.arm, gripper=self.jaw, legs=self.legs)
        tau = efforts_of(self.model, joints)
        self.p.on_joint_efforts(list(tau), [joints[j] for j in tau], list(tau.values()), self.t)
        slot = [*self.pose.to_base(self.box_odom), self.raise_m]
        self.p.place_in(slot if self.axis is None else [*slot, self.axis - self.pose.yaw])
        out = self.p.update(self.t)
        self.outs.append(out)
        if out.arm_trajectory is not None:
            self.traj, self.start = out.arm_trajectory, self.arm.copy()
        if out.base_velocity is not None:
            self.cmd = np.asarray(out.base_velocity, dtype=float)
        if out.gripper_command is not None:
            closed = out.gripper_command < self.holding
            self.jaw = self.holding if closed else out.gripper_command
        if not self.phases or self.phases[-1] is not out.phase:
            self.phases.append(out.phase)
        return out


def torso_box() -> tuple[np.ndarray, np.ndarray]:
    """The torso geom's half sizes and centre (base_link) from the description."""
    from quadruped_grasp.robot_model import mjcf_geom, robot_mjcf_path

    geom = mjcf_geom(str(robot_mjcf_path()), "torso")
    centre = np.array([float(v) for v in geom.get("pos", "0 0 0").split()])
    return np.array([float(v) for v in geom["size"].split()]), centre


def bag_clear_of_torso(tool_base: np.ndarray, margin: float = 0.03) -> bool:
    """The bag hanging from the tool point is outside the torso box by ``margin`` (beyond its
    front, or above its top)."""
    half, centre = torso_box()
    front = centre[0] + half[0] + margin
    top = centre[2] + half[2] + margin
    return tool_base[0] - BAG_HALF_LENGTH > front or tool_base[2] - BAG_HANG > top


def lifted(t: float = 1.0):
    """A planner that has just lifted the bag of ``GRASP`` (phase done), arm at the lift."""
    p = planner()
    kin = kinematics()
    ik = kin.solve_ik(GRASP.translated(dz=p.config.grasp.lift_height), seed=HOME)
    assert ik.ok
    state(p, t, arm=ik.theta, gripper=HOLDING)
    p.phases[Phase.DONE].enter(t, event=PlannerEvent.LIFTED, reason="lifted")
    return p, ik.theta


def test_a_lift_without_a_drop_box_stays_done():
    p, arm = lifted()
    for k in range(1, 5):
        state(p, 1.0 + k * DT, arm=arm, gripper=HOLDING)
        assert p.update(1.0 + k * DT).phase is Phase.DONE


@pytest.mark.parametrize("raise_m", [0.0, 0.12])
def test_carry_weighs_the_bag_walks_to_the_box_lowers_it_in_and_goes_home(raise_m):
    """``raise_m``: the slot's raise (a bag released on the bags below)."""
    p, arm = lifted()
    world = World(p, loaded_model(BAG_KG), arm, 1.0, raise_m)
    cfg = p.config.place
    release = None
    while world.t < 400.0 and p.phase is not Phase.PLACED:
        out = world.step()
        if out.gripper_command is not None and p.phase is Phase.PLACE:
            release = (world.pose, kinematics().tool_point(world.arm), world.t)
        assert p.phase is not Phase.FAILED, out.reason
        if p.phase is Phase.CARRY or (p.phase is Phase.PLACE and release is None):
            tool = np.asarray(p.context.base_T_arm.act(kinematics().tool_point(world.arm)))
            assert bag_clear_of_torso(tool), (p.phase, p.carry.stage, tool)
    assert world.phases == [Phase.CARRY, Phase.PLACE, Phase.PLACED], world.phases
    # the mass from the efforts (the carry pose, standing still)
    assert p.carry.mass == pytest.approx(BAG_KG, abs=0.02)
    # stopped at the standoff, facing the box
    box = world.pose.to_base(BOX_ODOM)
    assert math.hypot(*box) == pytest.approx(cfg.place_standoff, abs=p.config.walk.stop_distance)
    assert abs(math.atan2(box[1], box[0])) <= p.config.walk.stop_bearing
    # the jaw opened with the tool over the box's centre, at place_height above the ground
    pose, tool_arm, _ = release
    tool_base = np.asarray(p.context.base_T_arm.act(tool_arm))
    np.testing.assert_allclose(tool_base[:2], pose.to_base(BOX_ODOM), atol=0.01)
    ground = -p.context.hip_height()
    assert tool_base[2] - ground == pytest.approx(cfg.place_height + raise_m, abs=0.01)
    assert world.jaw == pytest.approx(p.config.grasp.gripper_open)
    # then home, the base still
    for _ in range(5):
        world.step()
    np.testing.assert_allclose(world.arm, HOME, atol=1e-6)
    assert not np.any(world.cmd) and p.phase is Phase.PLACED


@pytest.mark.parametrize(
    ("axis", "holding"), [(0.0, 0.15), (math.pi / 2, 0.15), (0.6, 0.15), (0.6, 0.25)]
)
def test_the_bag_is_released_with_its_long_axis_along_the_slots(axis, holding):
    """The slot's long axis (odom) given with the box: the wrist turns the bag to it over the
    box. A bag held across its width (the jaw 0.15 m open) lies along the tool's z axis, one
    held across its length (0.25 m) along the jaw's closing, the tool's y axis."""
    p, arm = lifted()
    world = World(p, loaded_model(BAG_KG), arm, 1.0, axis=axis, holding=holding)
    release = None
    while world.t < 400.0 and p.phase is not Phase.PLACED:
        out = world.step()
        assert p.phase is not Phase.FAILED, out.reason
        if out.gripper_command is not None and p.phase is Phase.PLACE and release is None:
            release = (world.pose, world.arm.copy())
    pose, theta = release
    rotation = np.asarray(p.context.base_T_arm.rotation) @ kinematics().tool_rotation(theta)
    assert rotation[2, 0] == pytest.approx(-1.0, abs=1e-6)  # the tool points down
    along = rotation[:, 1 if holding > 0.2 else 2]
    heading = pose.yaw + math.atan2(along[1], along[0])
    assert math.remainder(heading - axis, math.pi) == pytest.approx(0.0, abs=1e-3)


def test_a_box_measured_elsewhere_while_the_arm_comes_over_it_is_where_the_bag_goes():
    """The camera measures the box while the arm brings the bag over it (measure_drop_box):
    the place is aimed again from there, and the jaw opens over the box as measured; a shift
    the arm cannot reach is taken as far as it can."""
    p, arm = lifted()
    world = World(p, loaded_model(BAG_KG), arm, 1.0)
    while world.t < 400.0 and p.phase is not Phase.PLACE:
        world.step()
    assert p.phase is Phase.PLACE and p.carry.stage == "over"
    moved = world.box_odom + (0.06, -0.05)
    world.box_odom = moved  # measured 8 cm from where the place was aimed
    release, reasons = None, []
    while world.t < 400.0 and p.phase is not Phase.PLACED:
        out = world.step()
        reasons.append(out.reason)
        if out.gripper_command is not None and release is None:
            release = kinematics().tool_point(world.arm)
    assert any("from where the place was aimed" in r and "100 %" in r for r in reasons)
    tool_base = np.asarray(p.context.base_T_arm.act(release))
    np.testing.assert_allclose(tool_base[:2], world.pose.to_base(moved), atol=0.01)


def test_at_the_box_with_a_foot_off_the_stance_the_place_goes_on_after_stand_timeout():
    """The gait may end with a foot off the stance the walk began from; with the legs still,
    the place starts ``stand_timeout`` after the robot stopped, from where it stands (it used
    to wait for the stance for ever)."""
    p, arm = lifted()
    world = World(p, loaded_model(BAG_KG), arm, 1.0)
    knee = names.LEG_JOINTS[2]
    while world.t < 400.0 and p.carry.stage != "stand":
        world.step()
    assert p.carry.stage == "stand"
    world.legs = {knee: STAND[knee] + 0.1}  # a foot some cm off, and still
    stopped = world.t
    while world.t < stopped + 30.0 and p.phase is Phase.CARRY:
        out = world.step()
    assert p.phase is Phase.PLACE, p.carry.stage
    waited = world.t - stopped
    assert p.config.walk.stand_timeout <= waited < p.config.walk.stand_timeout + 0.5
    assert p.carry.stand.feet_offset > p.config.walk.stand_tolerance
    assert "off the stance" in out.reason and "lowering" in out.reason, out.reason


def test_a_bag_that_drops_while_carrying_fails_the_carry_and_stops_the_base():
    p, arm = lifted()
    world = World(p, loaded_model(BAG_KG), arm, 1.0)
    while not np.any(world.cmd) and world.t < 60.0:  # until the base walks
        world.step()
    assert p.phase is Phase.CARRY and np.any(world.cmd)
    world.jaw = 0.0  # the bag slipped out: the jaw closes on nothing
    out = world.step()
    assert p.phase is Phase.FAILED and out.rejection is RejectionKind.TARGET_LOST
    assert "dropped" in out.reason and not np.any(out.base_velocity)


def test_the_mass_estimate_and_the_effort_window():
    robot = kinematics().robot
    p, arm = lifted()
    joints = {**STAND, **dict(zip(names.ARM_JOINTS, arm, strict=True))}
    for mass in (0.0, 0.6, 2.5):
        tau = efforts_of(loaded_model(mass) if mass else robot.model, joints)
        assert estimate_payload_mass(robot, joints, tau) == pytest.approx(mass, abs=1e-6)
    window = EffortWindow(window=0.25, still_tolerance=0.003)
    names_ = list(names.ARM_JOINTS)
    dt = 0.0625  # exact in binary: the window's edge is no rounding question
    for k in range(10):  # the arm moving: no mean
        window.add(dt * k, names_, arm + 0.01 * k, np.ones(5))
    assert window.still_mean() is None
    for k in range(10, 20):  # still for 0.56 s: the mean of the last 0.25 s (k = 15..19)
        window.add(dt * k, names_, arm, np.full(5, float(k)))
    q, tau = window.still_mean()
    np.testing.assert_allclose(q, arm)
    np.testing.assert_allclose(tau, np.full(5, 17.0))
    window.add(20 * dt, names_[:4], arm[:4], np.ones(4))  # not every arm joint: ignored
    assert window.still_mean()[1][0] == pytest.approx(17.0)


def _crawl_worst_margin(gait_com_xy, true_com_xy, cmd, seconds: float = 12.0) -> float:
    """The crawl's worst static margin for the true centre of mass when the gait sways for
    ``gait_com_xy`` (the leg controller's: standing, arm home, no bag)."""
    geom = default_leg_geometry()
    gait = CrawlGait(geom, feet_in_base(geom, STAND), com_xy=gait_com_xy)
    gait.command(*cmd)
    worst = math.inf
    for _ in range(round(seconds / 0.005)):
        feet, stance, _ = gait.step(0.005)
        pts = np.array([feet[leg][:2] for leg in names.LEGS if leg in stance])
        worst = min(worst, support_margin(pts, true_com_xy))
    return worst


@pytest.mark.parametrize(
    "cmd", [(0.055, 0.0, 0.0), (0.0, 0.0, 0.045), (0.04, 0.0, 0.03), (0.0, 0.025, 0.0)]
)
def test_the_crawl_stays_statically_stable_carrying_the_bag_tucked(cmd):
    """The gait sways for the standing robot's centre of mass (the leg controller's); carrying
    the bag in the carry pose moves the true one by millimetres (the robot weighs 240 kg): the
    crawl's worst margin over two cycles loses at most 3 mm and stays above 2.5 cm (without the
    bag: 3.1 cm for the slowest of these, the turn while walking)."""
    robot = kinematics().robot
    p, arm = lifted()
    cfg = p.config.place
    tuck = jaw_level(p.context, (cfg.carry_x, 0.0, cfg.carry_z), arm)
    assert tuck is not None
    joints = {**STAND, **dict(zip(names.ARM_JOINTS, tuck, strict=True))}
    carried = com_with_payload(robot, joints, BAG_KG)[:2]
    nominal = standing_com_xy(robot)
    worst = _crawl_worst_margin(nominal, carried, cmd)
    unloaded = _crawl_worst_margin(nominal, nominal, cmd)
    assert np.linalg.norm(carried - nominal) < 0.006  # the arm folded up, the bag 4 mm
    assert worst >= 0.025, f"COM {worst * 100:.1f} cm from the support polygon's edge"
    assert unloaded - worst <= 0.003
