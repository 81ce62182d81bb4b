"""The pre-grasp pose and the descent along the jaw's axis (jtp_planner/pregrasp.py), and the
blind final approach that propagates a moving target (phases/grasping.BlindApproach)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from grasp_eval.baselines import ArmValidity
from grasp_eval.ground_truth import GroundTruthGrasp
from grasp_eval.jtp_bench import OBJECT_HALF_HEIGHT, TABLE_Z, table4_cases
from grasp_eval.kinematic_sim import run_ours
from jtp_planner.interpolation import sample_trajectory
from jtp_planner.kinematics import ArmKinematics, GraspPose
from jtp_planner.planner import JointTrajectoryPlanner
from jtp_planner.planner_config import PlannerConfig
from jtp_planner.pregrasp import approach_axis
from jtp_planner.squat import DexterousWorkspace
from quadruped_grasp import names
from quadruped_grasp.robot_model import ARM_HOME, NOMINAL_TORSO_HEIGHT
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.wire import Phase, PlannerEvent
from quadruped_grasp.world_model import target_half_size
from sim_bridge.scenarios import BAG_HALF_HEIGHT, REACH_RANGE_M

DT = 0.01
HOME = np.array([ARM_HOME[j] for j in names.ARM_JOINTS])
LEGS = {j: v for j, v in standing_joint_positions().items() if j in names.LEG_JOINTS}
# A finger (models/robot/sdu150_arm.xml, class "finger"): a box of half size (0.06, 0.01,
# 0.035) centred 0.01 + travel off the tool axis along ee +-Y, its centre level with the TCP.
FINGER_HALF = np.array([0.06, 0.01, 0.035])
OPEN_TRAVEL = names.GRIPPER_MAX_OPENING_M / 2


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics()


def fly(kin, planner, grasp, motion=lambda t: np.zeros(3), seconds=20.0, start=HOME):
    """Kinematic loop (perfect tracking, 100 Hz): a pose every 0.1 s while the tool is beyond
    d_min + 0.05 m (gdc's gate), the target at ``grasp`` + ``motion(t)``. Returns the sampled
    joints up to the jaw's closing, the target then, and the events."""
    theta, traj, t = np.array(start, dtype=float), None, 0.0
    samples, events = [], []
    while t < seconds:
        planner.on_joint_state((*names.ARM_JOINTS, *LEGS), (*theta, *LEGS.values()), t)
        target = grasp.translated(*motion(t))
        near = np.linalg.norm(kin.tool_point(theta) - target.position) < 0.25
        outs = [planner.on_grasp(target, t)] if round(t / DT) % 10 == 0 and not near else []
        outs.append(planner.update(t))
        for out in outs:
            events.append(out.event)
            traj = out.arm_trajectory or traj
        if planner.phase in (Phase.CLOSING, Phase.FAILED):
            break
        samples.append(theta.copy())
        t += DT
        if traj is not None:
            start = planner.plan.start if planner.plan.start_time == traj.start_time else None
            theta = sample_trajectory(
                traj.times_from_start,
                traj.positions[0] if start is None else start,
                traj.positions,
                t - traj.start_time,
            )
    return np.array(samples), target, events, planner.phase


def finger_points(kin, thetas: np.ndarray) -> np.ndarray:
    """(n, 2 * 27, 3): a 3 x 3 x 3 grid over each open finger's box, in {O_0}."""
    grid = np.stack(np.meshgrid(*[np.linspace(-1, 1, 3)] * 3, indexing="ij"), -1).reshape(-1, 3)
    local = []
    for side in (1.0, -1.0):
        centre = np.array([0.0, side * (0.01 + OPEN_TRAVEL), 0.0])
        local.append(centre + grid * FINGER_HALF)
    local = np.concatenate(local)  # ee_link coordinates
    rot = kin.tool_rotation(thetas)  # (n, 3, 3)
    return kin.tool_point(thetas)[:, None, :] + np.einsum("nij,kj->nki", rot, local)


def inside_bag(points: np.ndarray, centre, axes, half, shrink=2e-3) -> np.ndarray:
    q = (points - centre) @ axes  # coordinates along the bag's axes
    return np.all(np.abs(q) < np.asarray(half) - shrink, axis=-1)


def bag_at(kin, goal: np.ndarray, grasp: GraspPose):
    """The bag as the grasp takes it: centred under the TCP, its long side along ee +Z (across
    the closing direction), its short side between the fingers, its height along the axis."""
    rot = kin.tool_rotation(goal)
    axes = np.column_stack([rot[:, 2], rot[:, 1], rot[:, 0]])
    long, short, height = target_half_size()
    return grasp.position, axes, (long, short, height)


def test_the_plan_goes_to_the_pregrasp_pose_and_descends_along_the_axis(kin):
    cfg = PlannerConfig()
    pg = cfg.plan.pregrasp
    planner = JointTrajectoryPlanner(cfg, kinematics=kin)
    grasp = GraspPose.top_down(0.75, -0.15, -0.35, roll=0.6)
    plan = planner.plan_from(HOME, grasp)
    axis = approach_axis(kin, plan.goal)
    assert axis == pytest.approx([0.0, 0.0, -1.0], abs=1e-6)  # a grasp from above
    k = plan.descent_start
    assert k == cfg.plan.policy.alpha  # eq. 15 to the pre-grasp pose, then the descent
    tool = kin.tool_point(plan.waypoints)
    pre = grasp.position - pg.pregrasp_distance * axis
    assert tool[k - 1] == pytest.approx(pre, abs=1e-6)
    assert tool[-1] == pytest.approx(grasp.position, abs=1e-6)
    # every waypoint of the descent, and the joint-space segments between them, on the axis
    path = np.array(
        [
            sample_trajectory(plan.times, plan.start, plan.waypoints, t)
            for t in np.linspace(plan.times[k - 1], plan.times[-1], 400)
        ]
    )
    rel = kin.tool_point(path) - grasp.position
    depth = -(rel @ axis)
    lateral = np.linalg.norm(rel + depth[:, None] * axis, axis=1)
    assert lateral.max() < 1e-3
    assert np.all(np.diff(depth) <= 1e-9)  # straight down, never back up
    assert depth[0] == pytest.approx(pg.pregrasp_distance, abs=1e-6)
    # the jaw keeps the grasp's orientation all the way down
    rot_goal = kin.tool_rotation(plan.goal)
    for theta in path:
        assert np.abs(kin.tool_rotation(theta) - rot_goal).max() < 1e-3
    # at most descent_speed along the axis
    speed = np.abs(np.diff(-(tool[k - 1 :] - grasp.position) @ axis)) / np.diff(plan.times[k - 1 :])
    assert speed.max() <= pg.descent_speed + 1e-9
    assert all(s is None for s in plan.statuses[k:])  # eq. 22 does not move the descent


def test_without_a_pregrasp_distance_the_plan_is_the_papers(kin):
    planner = JointTrajectoryPlanner(PlannerConfig.flat(pregrasp_distance=0.0), kinematics=kin)
    plan = planner.plan_from(HOME, GraspPose.top_down(0.75, -0.15, -0.35, roll=0.6))
    assert plan.descent_start is None and len(plan.waypoints) == 30


def test_a_tool_in_the_corridor_descends_from_where_it_is(kin):
    cfg = PlannerConfig()
    planner = JointTrajectoryPlanner(cfg, kinematics=kin)
    grasp = GraspPose.top_down(0.7, 0.1, -0.35, roll=-0.4)
    above = kin.solve_ik(grasp.translated(0.01, 0.0, 0.07), seed=HOME).theta  # 1 cm off
    plan = planner.plan_from(above, grasp)
    assert plan.descent_start == 0  # no eq. 15 part, no way back up
    depth = -(kin.tool_point(plan.waypoints) - grasp.position) @ approach_axis(kin, plan.goal)
    assert depth[0] < 0.07 and np.all(np.diff(depth) < 0) and depth[-1] == pytest.approx(0.0)
    # beyond the corridor (8 cm to the side) it goes back to the pre-grasp pose first
    aside = kin.solve_ik(grasp.translated(0.08, 0.0, 0.07), seed=HOME).theta
    assert planner.plan_from(aside, grasp).descent_start == cfg.plan.policy.alpha


def _table4_like_cases(kin, n):
    cases = table4_cases([kin], n, 2, 0, DexterousWorkspace())
    return cases


def _sweeps(kin, grasp, distance, start=HOME) -> int:
    """Samples of the approach (to the jaw's closing) with an open finger inside the bag."""
    planner = JointTrajectoryPlanner(PlannerConfig.flat(pregrasp_distance=distance), kinematics=kin)
    thetas, _, _, phase = fly(kin, planner, grasp, start=start)
    assert phase is Phase.CLOSING
    inside = inside_bag(finger_points(kin, thetas), *bag_at(kin, planner.plan.goal, grasp))
    return int(inside.any(axis=1).sum())


def test_the_open_fingers_never_sweep_through_the_bag_before_closing(kin):
    """Table 4's targets and rolls, the arm starting at home (where a walk leaves it): the
    fingers stay out of the bag's box over the whole approach; with eq. 15 straight to the
    grasp (the paper's plan) they cut through it in one of the same cases."""
    distance = PlannerConfig().plan.pregrasp.pregrasp_distance
    cases = [grasp for _, grasp in _table4_like_cases(kin, 6)]
    assert sum(_sweeps(kin, grasp, distance) for grasp in cases) == 0
    assert sum(_sweeps(kin, grasp, 0.0) > 0 for grasp in cases) >= 1  # the check can fail


@pytest.mark.parametrize(("roll", "beyond"), [(math.pi / 2, (0.95, -0.15)), (1.2, (0.9, -0.05))])
def test_from_beyond_a_bag_turned_across_the_jaw_descends_beside_it(kin, roll, beyond):
    """Far seeds 107 and 109's geometry: the tool starts beyond the bag, the jaw closes along
    the arm's plane (the bag's long side across the robot's path). Eq. 15 straight to the
    grasp comes down on a diagonal through the bag; the descent from the pre-grasp pose does
    not."""
    grasp = GraspPose.top_down(0.7, 0.0, -0.35, roll=roll)
    start = kin.solve_ik(GraspPose.top_down(*beyond[:1], 0.0, beyond[1], roll=roll), seed=HOME)
    assert start.ok
    assert _sweeps(kin, grasp, 0.0, start.theta) > 10
    assert _sweeps(kin, grasp, PlannerConfig().plan.pregrasp.pregrasp_distance, start.theta) == 0


def test_a_moving_target_is_followed_within_d_min(kin):
    """A bag dragged at 10 cm/s (dts drags at 5-10): with ``blind_replan`` the plans within
    d_min aim where the fit of the last detections puts it now, and the jaw closes on the bag;
    the last plan followed frozen (its lead looks 1 s ahead at most) closes behind it."""
    grasp = GraspPose.top_down(0.72, -0.05, -0.35, roll=0.3)
    v = np.array([0.0, 0.10, 0.0])
    errors, blind_replans = {}, {}
    for blind in (True, False):
        planner = JointTrajectoryPlanner(PlannerConfig.flat(blind_replan=blind), kinematics=kin)
        thetas, target, events, phase = fly(kin, planner, grasp, motion=lambda t: v * t)
        assert phase is Phase.CLOSING
        errors[blind] = float(np.linalg.norm(kin.tool_point(thetas[-1]) - target.position))
        blind_replans[blind] = planner.stats.plans
        assert PlannerEvent.BLIND in events
    assert errors[True] < 0.01 < 0.02 < errors[False], errors
    assert blind_replans[True] > blind_replans[False]


def test_a_still_target_within_d_min_keeps_the_last_plan(kin):
    planner = JointTrajectoryPlanner(PlannerConfig.flat(blind_replan=True), kinematics=kin)
    grasp = GraspPose.top_down(0.72, -0.05, -0.35, roll=0.3)
    _, _, events, phase = fly(kin, planner, grasp)
    assert phase is Phase.CLOSING
    blind = events.index(PlannerEvent.BLIND)
    assert PlannerEvent.REPLANNED not in events[blind:]


def test_table4_at_90_deg_with_the_real_camera_loses_less_within_d_min(kin):
    """The descent along the axis against the paper's plan on a few Table 4 cases: the time
    out of view within d_min shrinks (the full bench: README "JTP")."""
    validity = ArmValidity(floor_z=TABLE_Z - OBJECT_HALF_HEIGHT)
    share = {}
    for distance in (0.0, PlannerConfig().plan.pregrasp.pregrasp_distance):
        cfg = PlannerConfig.flat(pregrasp_distance=distance)
        rs = [run_ours(kin, s, g, 90.0, validity, cfg) for s, g in _table4_like_cases(kin, 3)]
        assert all(r.reached for r in rs)
        share[distance] = float(np.mean([r.out_of_view_near / r.duration for r in rs]))
    assert share[PlannerConfig().plan.pregrasp.pregrasp_distance] < share[0.0]
    assert math.isfinite(share[0.0])


def test_a_lean_reaches_the_pregrasp_pose_and_descends_with_the_torso_at_its_goal():
    """A bag beyond the squat's reach: eq. 15 moves arm and torso to the pre-grasp pose over
    the leaned goal, then the arm alone descends along the axis (in the leaned {O_0}), every
    waypoint statically stable."""
    p = JointTrajectoryPlanner()
    p.on_joint_state((*names.ARM_JOINTS, *LEGS), (*HOME, *LEGS.values()), 1.0)
    base = pin.SE3(np.eye(3), np.array([0.0, 0.0, NOMINAL_TORSO_HEIGHT]))
    bag = pin.SE3(np.eye(3), np.array([float(np.mean(REACH_RANGE_M)), 0.0, BAG_HALF_HEIGHT]))
    p.on_grasp(GroundTruthGrasp().grasp(base, bag), 1.0)  # on the ground, beyond the squat
    plan = p.plan
    assert plan.torso is not None and plan.descent_start == p.config.plan.policy.alpha
    k = plan.descent_start
    torso = plan.torso
    assert np.allclose(torso.poses[k - 1 :], torso.goal.pose, atol=1e-9)  # torso at its goal
    assert np.all(torso.margins >= p.whole_body.config.stability_margin - 1e-3)
    axis = approach_axis(p.kin, plan.goal)
    rel = p.kin.tool_point(plan.waypoints[k - 1 :]) - plan.targets[-1]
    depth = -(rel @ axis)
    assert np.linalg.norm(rel + depth[:, None] * axis, axis=1).max() < 1e-6
    assert depth[0] == pytest.approx(p.config.plan.pregrasp.pregrasp_distance, abs=1e-6)
    assert depth[-1] == pytest.approx(0.0, abs=1e-6)
