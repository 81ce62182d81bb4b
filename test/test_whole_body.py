"""Whole-body reach with the feet planted (issue 18, item 1): the torso's pose chosen with the
arm's IK (jtp_planner.whole_body), its per-leg IK, static stability, the lean in Algorithm 1's
plans, eq. 22 with the torso's variables, and the estimator in the stance frame."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from grasp_eval.ground_truth import GroundTruthGrasp
from jtp_planner.algorithm1 import PlanningError
from jtp_planner.kinematics import ArmKinematics
from jtp_planner.phases import grasping
from jtp_planner.planner import JointTrajectoryPlanner
from jtp_planner.planner_config import PlannerConfig
from jtp_planner.visibility import (
    OptStatus,
    VisibilityOptimizer,
    _Problem,
    _TorsoProblem,
)
from jtp_planner.whole_body import WholeBody, WholeBodyConfig, WholeBodyError, feasible_grasp
from quadruped_grasp import names
from quadruped_grasp.grasp_pose import GraspPose
from quadruped_grasp.leg_kinematics import LegIKError, default_leg_geometry, feet_in_base
from quadruped_grasp.robot_model import ARM_HOME, NOMINAL_TORSO_HEIGHT
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.wire import Phase, PlannerEvent
from sim_bridge.scenarios import BAG_HALF_HEIGHT, REACH_RANGE_M, SQUAT_REACH_M

STAND = standing_joint_positions()
HOME = np.array([ARM_HOME[j] for j in names.ARM_JOINTS])
LIFT = PlannerConfig().grasp.lift_height


@pytest.fixture(scope="module")
def wb():
    return WholeBody(ArmKinematics(), default_leg_geometry(), lift_height=LIFT)


def bag_grasp(distance: float, lateral: float = 0.0) -> GraspPose:
    """The true grasp of the bag on the ground ``distance`` m ahead of the standing base."""
    base = pin.SE3(np.eye(3), np.array([0.0, 0.0, NOMINAL_TORSO_HEIGHT]))
    bag = pin.SE3(np.eye(3), np.array([distance, lateral, BAG_HALF_HEIGHT]))
    return GroundTruthGrasp().grasp(base, bag)


def _state(planner, joints, t):
    """A joint state at ``t``; after a gap longer than the timeline's jump, as the stream
    continues (a forward jump counts once seen 3 times in a row: one stray stamp of another
    clock cannot move the planner's time)."""
    newest = planner.timeline.newest
    gap = newest is not None and t - newest > planner.timeline.jump
    for s in (t - 0.002, t - 0.001, t) if gap else (t,):
        planner.on_joint_state(list(joints), list(joints.values()), s)


def test_random_torso_poses_round_trip_through_the_per_leg_ik(wb):
    """A pose -> the 12 leg joints (each leg's own IK, feet planted) -> the pose back from the
    feet (what the planner measures), for random poses within the bounds."""
    stance = wb.stance(STAND)
    assert np.abs(stance.pose).max() < 1e-12  # standing: the stance frame itself
    rng = np.random.default_rng(7)
    done = 0
    for _ in range(60):
        pose = rng.uniform(wb.lower, wb.upper)
        try:
            legs = wb.legs_at(stance, pose)
        except LegIKError:
            continue  # a corner of the box beyond a knee's limit: the solve keeps clear of it
        done += 1
        joints = {**STAND, **legs}
        back = wb.stance(joints)
        assert np.allclose(back.pose, pose, atol=1e-9)
        for leg, foot in back.feet.items():  # every foot where it stood
            assert np.allclose(foot, stance.feet[leg], atol=1e-9)
        assert wb.check_leg_limits(legs) >= -1e-9
    assert done >= 45


def test_the_reach_scenario_lies_15_to_25_cm_beyond_the_squat(wb):
    """The paper's planner (the squat only) reaches the bag at SQUAT_REACH_M and not 15 cm
    further, where ``reach`` begins; the lean reaches the whole of ``reach``'s range."""
    squat_only = JointTrajectoryPlanner(PlannerConfig.flat(whole_body=False))
    _state(squat_only, STAND, 0.0)
    base_x = squat_only.context.base_T_arm.translation[0]
    squat_only.plan_from(HOME, bag_grasp(SQUAT_REACH_M))
    for distance in (REACH_RANGE_M[0], REACH_RANGE_M[1]):
        with pytest.raises(PlanningError):
            squat_only.plan_from(HOME, bag_grasp(distance))
    stance = wb.stance(STAND)
    for distance in np.linspace(*REACH_RANGE_M, 4):
        grasp = bag_grasp(distance)
        goal = wb.solve(stance, grasp, HOME)
        assert goal.ik.ok and goal.margin >= wb.config.stability_margin - 1e-3
        assert goal.approach_error <= wb.config.max_approach_error + 1e-6
        # the lean brings the arm base forward and down: the target nearer, higher
        assert goal.grasp.x < grasp.x and goal.grasp.z > grasp.z
        assert abs(distance - base_x - grasp.x) < 0.05  # the bag where the scenario puts it


def test_a_lean_beyond_the_bounds_or_the_stability_margin_is_refused(wb):
    stance = wb.stance(STAND)
    with pytest.raises(WholeBodyError, match="no lean reaches"):
        wb.solve(stance, bag_grasp(2.5), HOME)
    with pytest.raises(WholeBodyError):
        wb.solve(stance, bag_grasp(REACH_RANGE_M[1] + 0.25), HOME)
    # the support polygon is 0.40 m wide: no pose keeps the centre of mass 0.35 m inside it
    strict = WholeBody(wb.kin, wb.legs, WholeBodyConfig(stability_margin=0.35), lift_height=LIFT)
    with pytest.raises(WholeBodyError):
        strict.solve(stance, bag_grasp(REACH_RANGE_M[0]), HOME)


def test_the_stability_margin_shapes_the_lean(wb):
    """A target to the side that a yaw of the torso brings into D: asked for 1 cm more margin
    than that lean leaves, the solve shifts the torso away from the arm to keep it."""
    grasp = GraspPose.top_down(0.3, 0.9, -0.5)
    stance = wb.stance(STAND)
    loose = wb.solve(stance, grasp, HOME)
    assert abs(loose.pose[5]) > 0.1  # the yaw does the work
    tight = WholeBody(
        wb.kin, wb.legs, WholeBodyConfig(stability_margin=loose.margin + 0.01), lift_height=LIFT
    )
    goal = tight.solve(stance, grasp, HOME)
    assert goal.margin >= loose.margin + 0.01 - 1e-3
    assert goal.pose[1] < loose.pose[1] - 0.005  # shifted to the right, away from the arm


def test_feasible_grasp_keeps_an_approach_the_arm_can_take():
    top = GraspPose.top_down(0.8, 0.2, -0.4, roll=0.3)
    same, error = feasible_grasp(top.position, top.rotation())
    assert error < 1e-9 and np.allclose(same.rotation(), top.rotation(), atol=1e-9)
    tilted = pin.rpy.rpyToMatrix(0.1, 0.0, 0.0) @ top.rotation()  # tilted out of the plane
    g, error = feasible_grasp(top.position, tilted)
    assert 0.05 < error < 0.11
    assert ArmKinematics().solve_ik(g, HOME).ok


def test_a_grasp_beyond_the_squat_gets_a_whole_body_plan():
    """Algorithm 1 with the lean: the torso's pose at every waypoint, its per-leg IK, each
    statically stable, the legs under the arm's joint speed law, the tool at the target at the
    end (in the leaned {O_0}); replans go on leaning from the same goal."""
    p = JointTrajectoryPlanner()
    _state(p, {**STAND, **ARM_HOME}, 1.0)
    grasp = bag_grasp(np.mean(REACH_RANGE_M))
    out = p.on_grasp(grasp, 1.0)
    plan = p.plan
    assert p.phase is Phase.APPROACH and plan.torso is not None and plan.squat is None
    torso, wb = plan.torso, p.whole_body
    assert torso.legs.shape == (len(plan.waypoints), 12)
    assert np.all(torso.margins >= wb.config.stability_margin - 1e-3)
    assert np.allclose(torso.poses[-1], torso.goal.pose, atol=1e-9)
    assert out.leg_trajectory is not None and p.stats.leans == 1
    assert np.allclose(out.leg_trajectory.positions, torso.legs)
    path = np.vstack(
        [np.r_[HOME, [STAND[j] for j in names.LEG_JOINTS]], np.hstack([plan.waypoints, torso.legs])]
    )
    speeds = np.abs(np.diff(path, axis=0)).max(axis=1) / np.diff(np.r_[0.0, plan.times])
    assert speeds.max() <= p.config.plan.timing.max_joint_speed + 1e-9
    assert np.linalg.norm(p.kin.tool_point(plan.goal) - plan.targets[-1]) < 1e-3
    # the torso a third of the way: the planner sees the grasp from there, replans, same goal
    k = len(plan.waypoints) // 3
    legs = dict(zip(names.LEG_JOINTS, torso.legs[k], strict=True))
    arm = dict(zip(names.ARM_JOINTS, plan.waypoints[k], strict=True))
    _state(p, {**STAND, **legs, **arm}, 1.0 + plan.times[k])
    seen = p.current_grasp()
    stance = wb.stance({**STAND, **legs})
    expect = wb.point_in_arm(stance.pose, wb.to_stance(wb.stance(STAND), grasp.position))
    assert np.allclose(seen.position, expect, atol=1e-6)
    out = p.update(1.0 + plan.times[k])
    assert out.leg_trajectory is not None and p.plan.torso is not None
    assert np.allclose(p.plan.torso.goal.pose, torso.goal.pose, atol=2e-3)
    assert p.stats.leans == 1  # one approach that leans, replanned


def test_the_lean_is_off_with_the_papers_squat_only():
    p = JointTrajectoryPlanner(PlannerConfig.flat(whole_body=False, walk_trigger_distance=0.0))
    _state(p, {**STAND, **ARM_HOME}, 1.0)
    assert p.on_grasp(bag_grasp(np.mean(REACH_RANGE_M)), 1.0).phase is Phase.FAILED


def test_a_leaning_robot_stands_up_before_it_walks():
    """A lean failed (the target went out of reach): the walk starts with a leg trajectory that
    puts the torso back over its planted feet (the crawl starts from the stand)."""
    p = JointTrajectoryPlanner()
    _state(p, {**STAND, **ARM_HOME}, 1.0)
    p.on_grasp(bag_grasp(np.mean(REACH_RANGE_M)), 1.0)
    legs = dict(zip(names.LEG_JOINTS, p.plan.torso.legs[-1], strict=True))
    _state(p, {**STAND, **legs, **ARM_HOME}, 2.0)
    p.reset()
    _state(p, {**STAND, **legs, **ARM_HOME}, 2.1)
    out = p.on_target_point((2.5, 0.0, -0.6), 2.1)
    assert p.phase is Phase.WALK and out.leg_trajectory is not None
    stood = dict(zip(names.LEG_JOINTS, out.leg_trajectory.positions[-1], strict=True))
    assert np.abs(p.whole_body.stance({**STAND, **stood}).pose).max() < 1e-9
    feet_then, feet_now = feet_in_base(p.legs, legs), feet_in_base(p.legs, {**STAND, **stood})
    assert all(np.linalg.norm(feet_now[k] - feet_then[k]) > 0.01 for k in feet_then)


def test_eq22_torso_gradients_match_finite_differences(wb):
    kin = wb.kin
    pose = np.array([0.05, 0.0, -0.05, 0.0, 0.08, 0.05])
    freedom = wb.gaze_freedom(pose, [1.5, 0.2, 0.1])
    assert freedom.bounds == ((-0.15, 0.15), (-0.1, 0.1))
    theta = np.array([0.2, 1.2, -1.8, -0.4, 0.1])
    prob = _Problem(kin.geometry, theta[4], freedom.target(np.zeros(2)), theta[:4], 0.0, 1e-3)
    torso = _TorsoProblem(prob, freedom, z_max=0.5)
    x = np.r_[theta[:4], 0.05, -0.03]
    f, df = torso.fun_and_grad(x)
    dg = torso.cons_jac(x).copy()
    g = torso.cons(x)
    h = 1e-6
    for i in range(6):
        e = np.zeros(6)
        e[i] = h
        fp, _ = torso.fun_and_grad(x + e)
        gp = torso.cons(x + e)
        fm, _ = torso.fun_and_grad(x - e)
        gm = torso.cons(x - e)
        assert abs((fp - fm) / (2 * h) - df[i]) < 1e-5
        assert abs((gp - gm) / (2 * h) - dg[i]) < 1e-5
    assert math.isfinite(f) and math.isfinite(g)


def test_eq22_with_the_torso_brings_in_view_what_the_arm_alone_cannot(wb):
    """A target 70 deg to the side with the arm's yaw and wrist pitch boxed in: eq. 22 on the
    arm's joints leaves it out of view (IMPROVED); with the torso's yaw and pitch it is in
    view (OPTIMISED), the torso's variables within their bounds."""
    kin = ArmKinematics()
    lower, upper = kin.geometry.lower.copy(), kin.geometry.upper.copy()
    lower[0], upper[0] = -0.02, 0.02
    lower[3], upper[3] = HOME[3] - 0.05, HOME[3] + 0.05
    kin.geometry = replace(kin.geometry, lower=lower, upper=upper)
    opt = VisibilityOptimizer(kin)
    a = math.radians(70.0)
    target_n = wb.to_stance(wb.stance(STAND), [0.8 * math.cos(a), 0.8 * math.sin(a), -0.5])
    turn = WholeBody(wb.kin, wb.legs, WholeBodyConfig(gaze_torso_yaw=0.35))
    freedom = turn.gaze_freedom(np.zeros(6), target_n)
    arm = opt.process(HOME, freedom.target(np.zeros(2)))
    assert arm.status is OptStatus.IMPROVED and arm.angle_after > opt.half_angle
    result, delta = opt.process_with_torso(HOME, freedom, x0=arm.theta)
    assert result.status is OptStatus.OPTIMISED and result.angle_after < opt.half_angle
    assert np.all(np.abs(delta) <= [0.35 + 1e-9, 0.1 + 1e-9])
    assert kin.within_limits(result.theta)


def test_a_still_target_seen_from_a_leaning_torso_does_not_move_for_the_estimator():
    """While the torso leans the bag slides through {O_0} (2 cm/s here); the estimator fits
    the stance frame's positions, so it stays still there: no lead, no lag."""
    p = JointTrajectoryPlanner()
    _state(p, {**STAND, **ARM_HOME}, 1.0)
    grasp = bag_grasp(np.mean(REACH_RANGE_M))
    p.on_grasp(grasp, 1.0)
    plan, wb = p.plan, p.whole_body
    target_n = wb.to_stance(wb.stance(STAND), grasp.position)
    seen, fitted = [], []
    for k in range(len(plan.waypoints) * 2 // 3):
        t = 1.0 + float(plan.times[k])
        legs = dict(zip(names.LEG_JOINTS, plan.torso.legs[k], strict=True))
        arm = dict(zip(names.ARM_JOINTS, plan.waypoints[k], strict=True))
        _state(p, {**STAND, **legs, **arm}, t)
        pose = wb.stance({**STAND, **legs}).pose
        position = wb.point_in_arm(pose, target_n)
        seen.append(position)
        p.on_grasp(GraspPose(*position, grasp.roll, grasp.yaw, grasp.pitch), t)
        fitted.append(p.estimator.fit()[0] is not None)
    span = plan.times[len(seen) - 1] - plan.times[0]
    assert np.linalg.norm(seen[-1][:2] - seen[0][:2]) / span > 0.015  # in {O_0} the bag moved
    assert sum(fitted) >= 5  # the fit had its poses
    # in the stance frame it did not: the fit is the bag's place there, still
    assert np.allclose(p.estimator.fit()[0], target_n[:2], atol=1e-3)
    assert np.linalg.norm(p.target_velocity()) < 1e-6


def test_a_replans_goal_stays_until_the_target_moves_beyond_the_hysteresis(wb):
    """The torso's goal from the first plan is kept while the grasp stays within REACH_RELIEF
    of reach (a target that jitters by millimetres does not move the torso), and solved
    afresh when it moved further out."""
    from jtp_planner.whole_body import REACH_RELIEF

    stance = wb.stance(STAND)
    grasp = bag_grasp(np.mean(REACH_RANGE_M))
    first = wb.solve(stance, grasp, HOME)
    kept = wb.solve(stance, grasp.translated(dx=0.005), HOME, warm=first.pose)
    assert np.array_equal(kept.pose, first.pose)
    moved = wb.solve(stance, grasp.translated(dx=REACH_RELIEF + 0.02), HOME, warm=first.pose)
    assert moved.pose[0] > first.pose[0] + 0.005 or moved.pose[4] > first.pose[4] + 0.01


def test_a_top_down_grasp_seen_from_a_pitched_torso_means_the_worlds_vertical(wb):
    """gdc's grasp pitch ("from above") is measured from the arm base, which a leaning torso
    tilts; the lean reads it in the stance frame: the same goal from the stand and from 0.13 rad
    of pitch (as mid-lean in reach seed 100)."""
    stance = wb.stance(STAND)
    grasp = bag_grasp(1.64, -0.04)
    first = wb.solve(stance, grasp, HOME)
    part = np.array([0.109, -0.005, -0.120, 0.0, 0.135, -0.010])
    leaned = wb.stance({**STAND, **wb.legs_at(stance, part)})
    target_n = wb.to_stance(stance, grasp.position)
    seen = GraspPose.top_down(*wb.point_in_arm(part, target_n), roll=grasp.roll)
    again = wb.solve(leaned, seen, HOME, warm=first.pose)
    assert np.allclose(again.pose, first.pose, atol=1e-3)
    a_first = wb.arm_frame(first.pose)[0] @ first.grasp.rotation()[:, 0]
    assert a_first[2] < -0.999  # vertical in the stance frame


def test_a_failed_replan_leaves_the_plan_under_way_running_until_its_end():
    """reach seed 109: a replan mid-lean found no pose (the torso 8 mm past its bound) and jtp
    failed with the plan still running. Now the plan under way goes on, the replan is tried
    again 0.1 s later, and only a plan that ends without a successor fails."""
    p = JointTrajectoryPlanner(PlannerConfig.flat(whole_body=False, walk_trigger_distance=0.0))
    _state(p, {**STAND, **ARM_HOME}, 1.0)
    p.on_grasp(GraspPose.top_down(0.7, 0.0, -0.35), 1.0)
    plan = p.plan
    far = GraspPose.top_down(1.3, 0.0, -0.35)  # out of the arm's reach
    for k in range(4):  # the outlier gate takes the fourth in a row as a real move
        p.on_grasp(far, 1.01 + 0.01 * k)
    assert p.grasp.x == pytest.approx(1.3)
    t = 1.0 + float(plan.times[p.config.plan.policy.waypoints_before_replan])
    _state(p, {**STAND, **ARM_HOME}, t)
    out = p.update(t)
    assert out.event is PlannerEvent.REPLAN_FAILED and p.phase is Phase.APPROACH
    assert p.plan is plan and p.stats.replan_failures == 1
    assert p.update(t + 0.05).event is not PlannerEvent.REPLAN_FAILED  # not before 0.1 s
    assert p.update(t + 0.11).event is PlannerEvent.REPLAN_FAILED
    end = plan.end_time + 0.01
    _state(p, {**STAND, **ARM_HOME}, end)
    p.on_grasp(far, end)  # still seen (else the approach holds for want of poses)
    assert p.update(end).phase is Phase.FAILED


def test_a_lean_leaves_the_lift_after_the_grasp_within_reach(wb):
    """far seed 2 (the bag 1.74 m away, 25 deg aside): a lean reached the bag, closed the jaw
    and could not lift (the tool 0.2 m up was out of the stretched arm's reach). The lift is
    now a constraint: every lean's lift is reachable, and a bag only the grasp could reach is
    walked to instead."""
    stance = wb.stance(STAND)
    for distance in np.linspace(*REACH_RANGE_M, 3):
        goal = wb.solve(stance, bag_grasp(distance), HOME)
        assert wb.kin.solve_ik(goal.grasp.translated(dz=LIFT), goal.ik.theta).ok
    beyond = bag_grasp(1.72)
    WholeBody(wb.kin, wb.legs).solve(stance, beyond, HOME)  # the grasp alone: a lean reaches
    with pytest.raises(WholeBodyError):  # the lift too, with the same 3 cm of slack: none
        wb.solve(stance, beyond, HOME)
    a = math.radians(25.0)
    with pytest.raises(WholeBodyError):  # far seed 2: walked to
        wb.solve(stance, bag_grasp(1.74 * math.cos(a), 1.74 * math.sin(a)), HOME)


def test_when_the_arm_cannot_lift_a_leaning_torso_stands_up_and_lifts_the_bag(monkeypatch):
    """The arm's lift out of reach at the end of a lean (the bag farther than the plan was
    made for): the torso stands up over its feet with the arm held, and the tool rises with
    it -- more than the 10 cm a lift needs."""
    p = JointTrajectoryPlanner()
    _state(p, {**STAND, **ARM_HOME}, 1.0)
    p.on_grasp(bag_grasp(REACH_RANGE_M[1]), 1.0)
    plan, wb = p.plan, p.whole_body
    legs = dict(zip(names.LEG_JOINTS, plan.torso.legs[-1], strict=True))
    arm = dict(zip(names.ARM_JOINTS, plan.goal, strict=True))
    _state(p, {**STAND, **legs, **arm}, 10.0)
    monkeypatch.setattr(grasping, "rise", lambda *a: (None, "out of reach (forced)"))
    out = p.phases[Phase.LIFTING].enter(10.0)
    assert p.phase is Phase.LIFTING and out.leg_trajectory is not None
    assert out.arm_trajectory is None  # the arm holds its joints
    stood = dict(zip(names.LEG_JOINTS, out.leg_trajectory.positions[-1], strict=True))
    stance = wb.stance({**STAND, **legs})
    tool = p.kin.tool_point(plan.goal)
    before = wb.to_stance(stance, tool)
    after = wb.to_stance(wb.stance({**STAND, **stood}), tool)
    assert after[2] - before[2] > 0.1
