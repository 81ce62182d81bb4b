"""Algorithm 1 as a planner: phases, replanning, blind approach, squat, bad grasp poses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jtp_planner.algorithm1 import PlanningError
from jtp_planner.interpolation import sample_trajectory
from jtp_planner.kinematics import ArmKinematics, GraspPose
from jtp_planner.planner import JointTrajectoryPlanner
from jtp_planner.planner_config import PlannerConfig
from quadruped_grasp import names
from quadruped_grasp.leg_kinematics import current_hip_height
from quadruped_grasp.robot_model import ARM_HOME
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.wire import Phase, PlannerEvent, RejectionKind

DT = 0.02


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics()


def standing_state():
    pose = standing_joint_positions()
    return list(names.ALL_JOINTS), [pose[j] for j in names.ALL_JOINTS]


def home():
    return np.array([ARM_HOME[j] for j in names.ARM_JOINTS])


def _feed(planner, poses):
    """(stamp, GraspPose) pairs, each after a standing joint state of the same stamp."""
    for t, grasp in poses:
        planner.on_joint_state(*standing_state(), t)
        planner.on_grasp(grasp, t)


def quat_xyzw(rotation):
    from quadruped_grasp.frames import quaternion_xyzw_from_matrix

    return quaternion_xyzw_from_matrix(rotation)


def run(
    planner: JointTrajectoryPlanner,
    grasp: GraspPose,
    seconds: float = 30.0,
    jaw: list[float] | None = None,
    see=lambda planner: True,
):
    """Kinematic loop: perfect tracking of every trajectory; returns the event log.

    ``grasp`` is the static target in {O_0} of the standing robot; like the GDC, the loop
    reports it in the current {O_0}, which comes down with the hips during a squat. ``jaw``:
    the measured opening each close command ends at, in turn (0: nothing in the jaw); without
    it no gripper_joint is reported. ``see(planner)`` False: no grasp pose this step.
    """
    jn, jp = standing_state()
    state = dict(zip(jn, jp, strict=True))
    if jaw is not None:
        jaw = list(jaw)
        state[names.GRIPPER_JOINT] = planner.config.grasp.gripper_open / 2
    hip0 = current_hip_height(planner.legs, state)
    arm = home()
    arm_traj = leg_traj = None
    log = {"phases": [], "gripper": [], "arm_plans": [], "leg_plans": []}
    t = 0.0
    while t < seconds:
        for j, v in zip(names.ARM_JOINTS, arm, strict=True):
            state[j] = float(v)
        planner.on_joint_state(list(state), list(state.values()), t)
        seen = grasp.translated(dz=hip0 - current_hip_height(planner.legs, state))
        pose_due = round(t / DT) % 5 == 0 and see(planner)
        outs = [planner.on_grasp(seen, t)] if pose_due else []
        outs.append(planner.update(t))
        for out in outs:
            if not log["phases"] or log["phases"][-1] != out.phase:
                log["phases"].append(out.phase)
            if out.gripper_command is not None:
                log["gripper"].append(out.gripper_command)
                if jaw is not None:
                    closing = out.gripper_command <= planner.config.grasp.gripper_closed
                    opening = jaw.pop(0) if closing else out.gripper_command
                    state[names.GRIPPER_JOINT] = opening / 2
            if out.arm_trajectory is not None:
                arm_traj = out.arm_trajectory
                log["arm_plans"].append((t, arm.copy(), out.arm_trajectory))
            if out.leg_trajectory is not None:
                leg_traj = out.leg_trajectory
                leg_start = np.array([state[j] for j in names.LEG_JOINTS])
                log["leg_plans"].append(out.leg_trajectory)
        if planner.phase in (Phase.DONE, Phase.FAILED):
            log["reason"] = outs[-1].reason
            break
        t += DT
        if arm_traj is not None:
            start = log["arm_plans"][-1][1]
            arm = sample_trajectory(
                arm_traj.times_from_start, start, arm_traj.positions, t - arm_traj.start_time
            )
        if leg_traj is not None:
            legs = sample_trajectory(
                leg_traj.times_from_start, leg_start, leg_traj.positions, t - leg_traj.start_time
            )
            state.update(zip(names.LEG_JOINTS, legs.tolist(), strict=True))
    log["arm"] = arm
    log["state"] = state
    return log


def test_after_closing_the_tool_lifts_by_lift_height_keeping_its_orientation(kin):
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    grasp = GraspPose.top_down(0.7, -0.1, -0.4, roll=-0.4)
    log = run(planner, grasp, seconds=60.0)
    assert log["phases"][-3:] == [Phase.CLOSING, Phase.LIFTING, Phase.DONE]
    lifted = grasp.translated(dz=planner.config.grasp.lift_height)
    assert np.linalg.norm(kin.tool_point(log["arm"]) - lifted.position) < 1e-3
    rotation = kin.tool_rotation(log["arm"])
    assert np.abs(rotation - grasp.rotation()).max() < 1e-3
    assert log["gripper"][-1] == planner.config.grasp.gripper_closed  # the jaw stays closed


def test_an_empty_jaw_retreats_and_grasps_again(kin):
    """The jaw closes on nothing (opening 0): the tool rises retreat_height with the jaw open,
    approaches again and the second grasp (opening 0.15 m: the bag) is lifted."""
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    grasp = GraspPose.top_down(0.7, -0.1, -0.4, roll=-0.4)
    log = run(planner, grasp, seconds=60.0, jaw=[0.0, 0.15])
    assert log["phases"][-7:] == [
        Phase.CLOSING,
        Phase.RETREAT,
        Phase.APPROACH,
        Phase.BLIND_APPROACH,
        Phase.CLOSING,
        Phase.LIFTING,
        Phase.DONE,
    ]
    assert planner.attempt == 2
    closed, open_ = planner.config.grasp.gripper_closed, planner.config.grasp.gripper_open
    assert log["gripper"] == [open_, closed, open_, open_, closed]  # reopened for the retreat
    retreat = next(plan for _, _, plan in log["arm_plans"] if plan.duration == 1.5)
    top = kin.tool_point(retreat.positions[-1])
    assert (
        np.linalg.norm(top - grasp.translated(dz=planner.config.grasp.retreat_height).position)
        < 2e-3
    )


def test_a_target_lost_after_the_retreat_is_searched_for_then_failed(kin):
    """No grasp pose after the retreat: after search_timeout the arm goes back to where the
    first approach started, and after as long again the planner fails with the reason."""
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    grasp = GraspPose.top_down(0.7, -0.1, -0.4, roll=-0.4)
    log = run(planner, grasp, seconds=60.0, jaw=[0.0], see=lambda p: p.attempt == 1)
    assert log["phases"][-4:] == [Phase.CLOSING, Phase.RETREAT, Phase.APPROACH, Phase.FAILED]
    assert "target lost" in log["reason"]
    back = log["arm_plans"][-1][2]
    assert np.abs(back.positions[-1] - home()).max() < 1e-9  # the first approach's start
    assert np.allclose(log["arm"], home())


def test_retries_stop_at_max_attempts_and_a_held_object_is_not_retried(kin):
    grasp = GraspPose.top_down(0.7, -0.1, -0.4, roll=-0.4)
    once = JointTrajectoryPlanner(PlannerConfig.flat(max_attempts=1), kinematics=kin)
    log = run(once, grasp, seconds=60.0, jaw=[0.0])
    assert Phase.RETREAT not in log["phases"] and log["phases"][-1] is Phase.DONE
    twice = JointTrajectoryPlanner(PlannerConfig.flat(max_attempts=2), kinematics=kin)
    log = run(twice, grasp, seconds=90.0, jaw=[0.0, 0.0])
    assert log["phases"].count(Phase.RETREAT) == 1 and log["phases"][-1] is Phase.DONE
    held = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    log = run(held, grasp, seconds=60.0, jaw=[0.15])
    assert Phase.RETREAT not in log["phases"] and held.attempt == 1
    with pytest.raises(ValueError):
        PlannerConfig.flat(max_attempts=0)


def test_phases_from_idle_to_done_and_the_jaw(kin):
    planner = JointTrajectoryPlanner(PlannerConfig.flat(lift_height=0.0), kinematics=kin)
    assert planner.phase is Phase.IDLE
    grasp = GraspPose.top_down(0.75, 0.15, -0.35, roll=0.3)
    log = run(planner, grasp)
    assert log["phases"] == [
        Phase.APPROACH,
        Phase.BLIND_APPROACH,
        Phase.CLOSING,
        Phase.DONE,
    ]
    cfg = planner.config
    assert log["gripper"] == [cfg.grasp.gripper_open, cfg.grasp.gripper_closed]
    assert np.linalg.norm(kin.tool_point(log["arm"]) - grasp.position) < 1e-3
    assert len(log["arm_plans"]) > 3  # replanned on the way


def test_replanning_cadence_and_fixed_waypoint_count(kin):
    # only the approach plans (the lift has its own test); the paper's plan: eq. 15 to the
    # grasp, no pre-grasp pose (test_jtp_pregrasp.py has the descent)
    cfg = PlannerConfig.flat(lift_height=0.0, pregrasp_distance=0.0)
    planner = JointTrajectoryPlanner(cfg, kinematics=kin)
    log = run(planner, GraspPose.top_down(0.8, -0.2, -0.35))
    plans = log["arm_plans"]
    for _, _, traj in plans:
        assert traj.positions.shape == (cfg.plan.policy.alpha, 5)
    # Each replanning happened once the tenth of the previous plan had been passed.
    k = cfg.plan.policy.waypoints_before_replan
    for (t0, _, prev), (t1, _, _) in zip(plans, plans[1:], strict=False):
        elapsed = t1 - prev.start_time
        assert elapsed >= prev.times_from_start[k - 1] - 1e-9
        assert elapsed <= prev.times_from_start[k - 1] + 2 * DT + 1e-9
        assert t0 < t1
    # Waypoints get denser as the remaining motion shrinks.
    first = np.abs(np.diff(plans[0][2].positions, axis=0)).max()
    last = np.abs(np.diff(plans[-1][2].positions, axis=0)).max()
    assert last < first


def test_within_d_min_the_plan_is_kept_and_poses_ignored(kin):
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    grasp = GraspPose.top_down(0.7, 0.0, -0.35)
    jn, jp = standing_state()
    planner.on_joint_state(jn, jp, 0.0)
    out = planner.on_grasp(grasp, 0.0)
    plan = planner.plan
    goal = plan.goal
    near = goal.copy()
    planner.on_joint_state(names.ARM_JOINTS, near, 0.5)
    out = planner.update(0.5)
    assert out.phase is Phase.BLIND_APPROACH and out.arm_trajectory is None
    moved = planner.on_grasp(GraspPose.top_down(0.6, 0.1, -0.3), 0.6)
    assert moved.arm_trajectory is None and "ignored" in moved.reason
    assert planner.plan is plan


def _closing_time(planner, theta_at, until):
    """Feed joint states theta_at(t) at 200 Hz from 0.5 s; the time the jaw starts closing."""
    for k in range(int((until - 0.5) * 200)):
        t = 0.5 + k / 200
        planner.on_joint_state(names.ARM_JOINTS, theta_at(t), t)
        if planner.update(t).phase is Phase.CLOSING:
            return t
    return None


@pytest.mark.parametrize("tolerance", [0.005, 0.0])
def test_an_arm_stopped_short_of_the_goal_closes_without_waiting(kin, tolerance):
    """Blind approach, the arm stuck a few waypoints before the goal (a finger on the bag): with
    the stall check the jaw closes at the plan's end; without it (tolerance 0) only after
    arrival_timeout. An arm still moving is not taken as stalled."""
    cfg = PlannerConfig.flat(stall_tolerance=tolerance)
    planner = JointTrajectoryPlanner(cfg, kinematics=kin)
    planner.on_joint_state(*standing_state(), 0.0)
    planner.on_grasp(GraspPose.top_down(0.7, 0.0, -0.35), 0.0)
    plan = planner.plan
    stuck = plan.waypoints[-4]
    assert np.abs(stuck - plan.goal).max() > 2 * cfg.grasp.arrival_tolerance
    assert np.linalg.norm(kin.tool_point(stuck) - plan.grasp.position) < cfg.plan.d_min
    t_close = _closing_time(planner, lambda t: stuck, plan.end_time + 2.0)
    if tolerance > 0:
        assert plan.end_time <= t_close < plan.end_time + 0.05
    else:
        assert t_close == pytest.approx(plan.end_time + cfg.grasp.arrival_timeout, abs=0.01)
    creeping = JointTrajectoryPlanner(cfg, kinematics=kin)  # 0.1 rad/s on joint 2: moving
    creeping.on_joint_state(*standing_state(), 0.0)
    creeping.on_grasp(GraspPose.top_down(0.7, 0.0, -0.35), 0.0)
    t_close = _closing_time(
        creeping, lambda t: stuck + np.array([0.0, 0.1 * t, 0.0, 0.0, 0.0]), plan.end_time + 2.0
    )
    assert t_close == pytest.approx(creeping.plan.end_time + cfg.grasp.arrival_timeout, abs=0.01)


BAD_POSES = [  # rejected, counted and ignored: the phase stays
    ([float("nan"), 0.0, -0.3], [0, 0, 0, 1], names.ARM_BASE_FRAME, "malformed"),
    ([0.7, 0.0, float("inf")], [0, 0, 0, 1], names.ARM_BASE_FRAME, "malformed"),
    ([0.7, 0.0, -0.3], [0, 0, 0, 0], names.ARM_BASE_FRAME, "malformed"),
    ([0.7, 0.0, -0.3], [0, 0, 0, 1], "camera_link", "frame"),
]
UNREACHABLE = [  # planner-level: failed
    ([3.0, 0.0, -0.3], [0.0, 0.7071068, 0.0, 0.7071068]),
    ([0.8, 0.0, -0.3], [0.0, 0.0, 0.7071068, 0.7071068]),
]


def _no_motion(out) -> bool:
    return out.arm_trajectory is None and out.leg_trajectory is None and out.gripper_command is None


@pytest.mark.parametrize(("position", "quat", "frame", "why"), BAD_POSES)
def test_bad_grasp_poses_are_rejected_counted_and_ignored(kin, position, quat, frame, why):
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    planner.on_joint_state(*standing_state(), 0.0)
    out = planner.on_grasp_pose(position, quat, 0.0, frame)
    assert out.phase is Phase.IDLE and out.event is PlannerEvent.POSE_REJECTED
    assert why in out.reason and out.rejection is not None
    assert _no_motion(out) and planner.stats.rejected_poses == 1
    assert planner.update(0.1).arm_trajectory is None  # and nothing later either
    good = GraspPose.top_down(0.75, 0.0, -0.35)  # the next good pose is planned
    assert planner.on_grasp(good, 0.2).phase is Phase.APPROACH


@pytest.mark.parametrize(("position", "quat"), UNREACHABLE)
def test_unreachable_grasp_poses_fail_with_a_reason_and_no_motion(kin, position, quat):
    # walking off: a pose 3 m away is walked to otherwise (test_jtp_walk_to.py)
    planner = JointTrajectoryPlanner(PlannerConfig.flat(walk_trigger_distance=0.0), kinematics=kin)
    planner.on_joint_state(*standing_state(), 0.0)
    out = planner.on_grasp_pose(position, quat, 0.0)
    assert out.phase is Phase.FAILED and out.event is PlannerEvent.FAILED
    assert "unreachable" in out.reason and _no_motion(out)
    assert planner.stats.failures == 1 and planner.stats.rejected_poses == 0
    assert planner.update(0.1).arm_trajectory is None


def test_bad_pose_during_an_approach_is_ignored_and_the_approach_goes_on(kin):
    """Attack case 3: a NaN pose during the approach is ignored; it does not put jtp in failed."""
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    planner.on_joint_state(*standing_state(), 0.0)
    good = GraspPose.top_down(0.75, 0.0, -0.35)
    assert planner.on_grasp_pose(good.position, quat_xyzw(good.rotation()), 0.0).arm_trajectory
    plan = planner.plan
    out = planner.on_grasp_pose([0.7, float("nan"), -0.3], [0, 0, 0, 1], 0.1)
    assert out.phase is Phase.APPROACH and out.event is PlannerEvent.POSE_REJECTED
    assert _no_motion(out) and planner.plan is plan
    assert planner.on_grasp(good, 0.2).event is PlannerEvent.POSE_UPDATED


@pytest.mark.parametrize("phase", [Phase.DONE, Phase.LIFTING, Phase.CLOSING, Phase.BLIND_APPROACH])
def test_poses_after_the_approach_are_ignored_before_validation(kin, phase):
    """Attack case 3: a wrong-frame pose once the bag was lifted turned done into failed."""
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    planner.on_joint_state(*standing_state(), 0.0)
    planner.phase = phase
    for args in (
        ([0.7, 0.0, -0.3], [0, 0, 0, 1], 0.1, "camera_link"),
        ([float("nan"), 0.0, -0.3], [0, 0, 0, 1], 0.1),
    ):
        out = planner.on_grasp_pose(*args)
        assert out.phase is phase and out.event is PlannerEvent.POSE_IGNORED and _no_motion(out)
    assert planner.stats.rejected_poses == 0


def test_a_future_stamped_pose_is_rejected_and_does_not_block_later_ones(kin):
    """Attack case 4: a pose stamped now + 1000 s was planned and then blocked every pose."""
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    planner.on_joint_state(*standing_state(), 10.0)
    good = GraspPose.top_down(0.75, 0.0, -0.35)
    out = planner.on_grasp(good, 1010.0)
    assert out.event is PlannerEvent.POSE_REJECTED and out.rejection is RejectionKind.FUTURE_STAMP
    assert out.phase is Phase.IDLE and _no_motion(out)
    tol = planner.config.target.stamp_tolerance
    assert planner.on_grasp(good, 10.0 + 2 * tol).rejection is RejectionKind.FUTURE_STAMP
    out = planner.on_grasp(good, 10.0 + 0.5 * tol)  # within the tolerance: fine
    assert out.phase is Phase.APPROACH and out.arm_trajectory is not None


def test_a_stale_pose_is_rejected(kin):
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    planner.on_joint_state(*standing_state(), 10.0)
    out = planner.on_grasp(GraspPose.top_down(0.75, 0.0, -0.35), 10.0 - 3.0)
    assert out.rejection is RejectionKind.STALE and out.phase is Phase.IDLE and _no_motion(out)


def test_joint_states_naming_a_joint_twice_or_none_or_nan_are_rejected_whole(kin):
    """Attack case 1: ``arm_joint_2: 1.5`` appended to a real state won (the last copy)."""
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    jn, jp = standing_state()
    assert planner.on_joint_state(jn, jp, 0.0) is None
    before = planner.theta_real.copy()
    nan = list(jp)
    nan[jn.index("arm_joint_3")] = float("nan")
    for bad_names, bad_positions, fragment in (
        ([*jn, "arm_joint_2"], [*jp, 1.5], "more than once"),
        ([], [], "no joint names"),
        (jn, nan, "non-finite"),
        (jn, jp[:-1], "positions for"),
    ):
        out = planner.on_joint_state(bad_names, bad_positions, 0.01)
        assert out.event is PlannerEvent.STATE_REJECTED and fragment in out.reason
        np.testing.assert_array_equal(planner.theta_real, before)
    assert planner.stats.rejected_joint_states == 4
    assert planner.on_joint_state(jn, jp, 0.02, [0.0] * len(jn)) is None


def test_time_going_back_resets_the_planner_and_a_second_episode_plans(kin):
    """Attack case 5: after /sim/reset (time 87 -> 0 s) jtp ignored every pose as old."""
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    jn, jp = standing_state()
    good = GraspPose.top_down(0.75, 0.0, -0.35)
    planner.on_joint_state(jn, jp, 87.0)
    assert planner.on_grasp(good, 87.0).phase is Phase.APPROACH
    # one late state is ignored, not a reset
    assert planner.on_joint_state(jn, jp, 3.0).event is PlannerEvent.STATE_REJECTED
    assert planner.phase is Phase.APPROACH and planner.stats.old_joint_states == 1
    outs = [planner.on_joint_state(jn, jp, t) for t in (0.0, 0.005, 0.01)]
    assert outs[-1] is not None and outs[-1].event is PlannerEvent.RESET
    assert planner.phase is Phase.IDLE and planner.plan is None
    assert planner.stats.time_resets == 1
    out = planner.on_grasp(good, 0.01)
    assert out.phase is Phase.APPROACH and out.arm_trajectory is not None


def test_squat_for_a_target_on_the_ground(kin):
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    ground = GraspPose.top_down(0.75, 0.05, 0.06 - 0.72)
    planner.on_joint_state(*standing_state(), 0.0)
    out = planner.on_grasp(ground, 0.0)
    assert out.phase is Phase.APPROACH
    arm, legs = out.arm_trajectory, out.leg_trajectory
    assert legs is not None
    assert np.array_equal(arm.times_from_start, legs.times_from_start)  # arrive together
    squat = planner.plan.squat
    final_legs = dict(zip(names.LEG_JOINTS, legs.positions[-1], strict=True))
    assert current_hip_height(planner.legs, final_legs) == pytest.approx(
        squat.hip_height_ref, abs=1e-9
    )
    # the squat is done when eq. 15 reaches the pre-grasp pose, before the descent
    squat_time = arm.times_from_start[planner.plan.descent_start - 1]
    assert squat.hip_speed == pytest.approx(squat.delta_z / squat_time)
    assert legs.positions[planner.plan.descent_start - 1] == pytest.approx(legs.positions[-1])
    # the arm's goal is the grasp as seen from the lowered base
    lifted = ground.translated(dz=squat.delta_z)
    assert kin.tool_point(arm.positions[-1]) == pytest.approx(lifted.position, abs=1e-9)
    # and the whole grasp completes in the kinematic loop
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    log = run(planner, ground)
    assert log["phases"][-1] is Phase.DONE, log.get("reason")
    hip = current_hip_height(planner.legs, log["state"])
    assert hip == pytest.approx(squat.hip_height_ref, abs=5e-3)


def test_bad_pose_during_a_squat_is_ignored_and_the_squat_goes_on(kin):
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    jn, jp = standing_state()
    planner.on_joint_state(jn, jp, 0.0)
    assert planner.on_grasp(GraspPose.top_down(0.75, 0.0, -0.66), 0.0).leg_trajectory
    out = planner.on_grasp_pose([0.7, 0.0, -0.6], [0, 0, 0, 0], 0.1)
    assert out.phase is Phase.APPROACH and "malformed" in out.reason and _no_motion(out)


def test_a_failure_during_a_squat_holds_arm_and_legs(kin):
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    jn, jp = standing_state()
    planner.on_joint_state(jn, jp, 0.0)
    assert planner.on_grasp(GraspPose.top_down(0.75, 0.0, -0.66), 0.0).leg_trajectory
    out = planner.phases[Phase.FAILED].enter(0.0, RejectionKind.UNREACHABLE, "unreachable: test")
    assert out.phase is Phase.FAILED
    standing = dict(zip(jn, jp, strict=True))
    assert out.leg_trajectory.positions[0] == pytest.approx([standing[j] for j in names.LEG_JOINTS])
    assert out.arm_trajectory.positions[0] == pytest.approx(home())


def test_plan_from_reports_unreachable_grasps(kin):
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    with pytest.raises(PlanningError, match="unreachable"):
        planner.plan_from(home(), GraspPose.top_down(0.2, 0.0, 0.9))
    plan = planner.plan_from(home(), GraspPose.top_down(0.7, 0.1, -0.35))
    assert plan.descent_start == planner.config.plan.policy.alpha  # eq. 15, then the descent
    assert plan.waypoints.shape[1] == 5 and len(plan.waypoints) > plan.descent_start
    assert np.all(np.diff(plan.times) > 0)
    assert math.isfinite(plan.end_time)


def test_outlier_grasp_poses_are_gated_until_they_persist():
    planner = JointTrajectoryPlanner(
        PlannerConfig.flat(max_pose_jump=0.04, max_target_speed=0.3, outlier_patience=3)
    )
    jn, jp = standing_state()
    planner.on_joint_state(jn, jp, 0.0)
    good = GraspPose.top_down(0.75, 0.0, -0.3, roll=0.0)
    assert planner.on_grasp(good, 0.0).reason == "planned"
    # 15 cm away 0.1 and 0.2 s later (allowed: 4 cm + 0.3 m/s * dt <= 10 cm): ignored, twice
    far = good.translated(dx=0.15)
    for t in (0.1, 0.2):
        out = planner.on_grasp(far, t)
        assert "outlier" in out.reason and planner.grasp.position[0] == pytest.approx(0.75)
    # a small move is accepted and resets the gate
    near = good.translated(dx=0.02)
    assert planner.on_grasp(near, 0.3).reason == "grasp pose updated"
    assert planner.stats.outlier_poses == 2
    # a target that really moved: after 3 outliers in a row the 4th is taken
    moved = good.translated(dy=0.2)
    reasons = [planner.on_grasp(moved, 0.3 + 0.05 * k).reason for k in range(1, 5)]
    assert all("outlier" in r for r in reasons[:3]) and reasons[3] == "grasp pose updated"
    assert planner.grasp.position[1] == pytest.approx(0.2)


def test_approach_holds_without_fresh_poses_and_resumes_on_the_next():
    planner = JointTrajectoryPlanner(PlannerConfig.flat(pose_timeout=1.0))
    jn, jp = standing_state()
    planner.on_joint_state(jn, jp, 0.0)
    grasp = GraspPose.top_down(0.75, 0.0, -0.3, roll=0.0)
    assert planner.on_grasp(grasp, 0.0).reason == "planned"
    assert planner.update(0.5).arm_trajectory is None or not planner.holding
    for t in (1.19, 1.195, 1.2):  # a gap: the forward jump is followed once seen 3 times
        planner.on_joint_state(jn, jp, t)
    out = planner.update(1.2)  # GDC silent for 1.2 s
    assert planner.holding and out.phase is Phase.APPROACH and "holding" in out.reason
    assert out.arm_trajectory is not None and len(out.arm_trajectory.positions) == 1
    assert out.arm_trajectory.positions[0] == pytest.approx(planner.theta_real)
    assert planner.update(1.5).arm_trajectory is None  # holds quietly
    planner.on_joint_state(jn, jp, 1.6)
    planner.on_joint_state(jn, jp, 2.0)
    out = planner.on_grasp(grasp, 2.0)
    assert not planner.holding and out.reason == "fresh grasp pose: approach resumed"
    assert out.arm_trajectory is not None
    assert len(out.arm_trajectory.positions) == len(planner.plan.waypoints) > 30


def test_plans_lead_a_moving_target_and_not_a_still_one():
    def planned_goal(planner, poses):
        jn, jp = standing_state()
        out = None
        for t, grasp in poses:
            planner.on_joint_state(jn, jp, t)
            out = planner.on_grasp(grasp, t)
        return planner.kin.tool_point(planner.plan.goal), out

    base = GraspPose.top_down(0.75, -0.1, -0.3, roll=0.0)
    moving = [(0.1 * k, base.translated(dy=0.01 * k)) for k in range(8)]  # 0.1 m/s along +y
    still = [(0.1 * k, base) for k in range(8)]
    planner = JointTrajectoryPlanner(PlannerConfig.flat(velocity_window=0.6, max_lead=0.10))
    planner.plan = None  # every pose plans afresh (as after a replan)
    goal_still, _ = planned_goal(planner, still)
    assert planner.target_velocity() == pytest.approx([0.0, 0.0])
    assert goal_still[:2] == pytest.approx([0.75, -0.1], abs=1e-6)
    planner = JointTrajectoryPlanner(PlannerConfig.flat(velocity_window=0.6, max_lead=0.10))
    _feed(planner, moving[:-1])
    assert planner.target_velocity() == pytest.approx([0.0, 0.1], abs=1e-6)
    plan = planner.make_plan(planner.theta_real, moving[-1][1], moving[-1][0])
    lead = planner.kin.tool_point(plan.goal)[1] - moving[-1][1].y
    assert 0.0 < lead <= 0.10 + 1e-9  # ahead along the motion, capped
    assert lead == pytest.approx(min(0.1 * plan.times[-1], 0.10), abs=0.02)
    no_lead = JointTrajectoryPlanner(PlannerConfig.flat(velocity_window=0.0))
    _feed(no_lead, moving)
    assert no_lead.target_velocity() == pytest.approx([0.0, 0.0])


def test_one_bad_pose_does_not_fake_a_motion():
    planner = JointTrajectoryPlanner(PlannerConfig.flat(velocity_window=0.6, max_pose_jump=0.2))
    base = GraspPose.top_down(0.75, -0.1, -0.3, roll=0.0)
    for k in range(8):
        planner.on_joint_state(*standing_state(), 0.1 * k)
        planner.on_grasp(base.translated(dx=0.06 if k == 7 else 0.0), 0.1 * k)
    assert planner.target_velocity() == pytest.approx([0.0, 0.0])


def test_scatter_of_a_still_target_is_not_read_as_motion():
    # GDC-like scatter: 1.5 cm per axis at 10 Hz over 1 s. The significance test keeps the
    # velocity at zero (a plain difference of the poses reads such scatter as several cm/s).
    base = GraspPose.top_down(0.75, -0.1, -0.3, roll=0.0)
    rng = np.random.default_rng(0)
    moving = 0
    for _ in range(100):
        planner = JointTrajectoryPlanner(PlannerConfig.flat(max_pose_jump=0.5))
        noise = rng.normal(0.0, 0.015, (11, 2))
        _feed(planner, [(0.1 * k, base.translated(*noise[k])) for k in range(11)])
        moving += bool(np.any(planner.target_velocity()))
    assert moving <= 3


def test_noisy_moving_target_velocity_is_found():
    base = GraspPose.top_down(0.75, -0.1, -0.3, roll=0.0)
    rng = np.random.default_rng(1)
    for _ in range(20):
        planner = JointTrajectoryPlanner(PlannerConfig.flat(max_pose_jump=0.5))
        noise = rng.normal(0.0, 0.005, (11, 2))
        _feed(
            planner,
            [(0.1 * k, base.translated(noise[k, 0], 0.01 * k + noise[k, 1])) for k in range(11)],
        )
        assert planner.target_velocity() == pytest.approx([0.0, 0.1], abs=0.03)


def test_plan_aims_at_the_fit_not_at_a_last_bad_pose():
    # Ten poses that flip between two spots 5 cm apart, then two close-up poses 6 cm off in x
    # (as GDC gives just before d_min): the plan aims at the fit of the window, within 2.5 cm
    # of the true point, where the newest pose is 6 cm off.
    truth = np.array([0.75, -0.10])
    base = GraspPose.top_down(*truth, -0.3, roll=0.0)
    poses = [(0.1 * k, base.translated(dy=0.025 if k % 2 else -0.025)) for k in range(10)]
    poses += [(1.0, base.translated(dx=0.06)), (1.1, base.translated(dx=0.06))]
    planner = JointTrajectoryPlanner(PlannerConfig.flat(max_pose_jump=0.5))
    _feed(planner, poses)
    plan = planner.make_plan(planner.theta_real, planner.current_grasp(), 1.1)
    goal = planner.kin.tool_point(plan.goal)[:2]
    assert np.linalg.norm(goal - truth) < 0.025
    raw = JointTrajectoryPlanner(PlannerConfig.flat(max_pose_jump=0.5, smooth_target=False))
    _feed(raw, poses)
    plan = raw.make_plan(raw.theta_real, raw.current_grasp(), 1.1)
    assert np.linalg.norm(raw.kin.tool_point(plan.goal)[:2] - truth) > 0.05


def test_motion_is_found_through_a_flipping_grasp_spot():
    # GDC's best grasp on the bag flips between two spots 5 cm apart along its long axis (here
    # y) from frame to frame; over the default 1.5 s window a 0.08 m/s drag is still found, and
    # a still bag is not read as moving.
    base = GraspPose.top_down(0.75, -0.1, -0.3, roll=0.0)
    rng = np.random.default_rng(2)

    def fitted_speed(v):
        planner = JointTrajectoryPlanner(PlannerConfig.flat(max_pose_jump=0.5))
        poses = []
        for k in range(20):  # 8 Hz for 2.5 s
            t = k / 8.0
            flip = 0.025 if rng.random() < 0.5 else -0.025
            dx, dy = rng.normal(0.0, 0.008, 2)
            poses.append((t, base.translated(dx, v * t + flip + dy)))
        _feed(planner, poses)
        return planner.target_velocity()

    still = [fitted_speed(0.0) for _ in range(50)]
    assert sum(bool(np.any(v)) for v in still) <= 1
    moving = [fitted_speed(0.08) for _ in range(50)]
    found = [v for v in moving if np.any(v)]
    assert len(found) >= 45
    assert np.median([v[1] for v in found]) == pytest.approx(0.08, abs=0.015)


def test_a_pose_before_the_first_arm_state_is_planned_once_the_state_comes(kin):
    """In real time gdc can answer the first frame before jtp has heard /joint_states: the pose
    is kept and planned by the first tick with the arm's state, unless it is stale by then."""
    planner = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    grasp = GraspPose.top_down(0.75, 0.15, -0.35, roll=0.3)
    out = planner.on_grasp(grasp, 1.0)
    assert out.phase is Phase.IDLE and "kept" in out.reason
    planner.on_joint_state(*standing_state(), 1.05)
    out = planner.update(1.05)
    assert out.phase is Phase.APPROACH and out.arm_trajectory is not None

    late = JointTrajectoryPlanner(PlannerConfig(), kinematics=kin)
    late.on_grasp(grasp, 1.0)
    late.on_joint_state(*standing_state(), 1.0 + late.config.target.max_pose_age + 0.5)
    out = late.update(1.0 + late.config.target.max_pose_age + 0.5)
    assert out.phase is Phase.IDLE and out.arm_trajectory is None


def test_gdc_stopped_within_the_d_min_band_and_jtp_holding_never_deadlock():
    """The last pose gdc sent was an outlier jtp ignored, 0.24 m from the tool (gdc's detection
    has stopped: within d_min + margin), while jtp's accepted pose is 0.32 m away. Measured to
    its own pose, jtp would hold the arm (beyond 0.30 m) for poses gdc never sends again; both
    measure to the last pose gdc sent (quadruped_grasp.approach), so jtp goes on; with that
    pose 0.32 m away too it holds, as it should (there gdc detects: no pose means no target)."""
    from des_lgcnn_grasp.runtime.config import GdcNodeConfig
    from des_lgcnn_grasp.runtime.detection_gate import DetectionGate
    from quadruped_grasp.robot_model import RobotModel

    def run(outlier_distance: float):
        planner = JointTrajectoryPlanner(
            PlannerConfig.flat(pose_timeout=1.0, max_pose_jump=0.03, max_target_speed=0.0)
        )
        jn, jp = standing_state()
        planner.on_joint_state(jn, jp, 0.0)
        tool = planner.kin.tool_point(planner.theta_real)
        down = np.array([0.0, 0.0, -1.0])
        accepted = GraspPose.top_down(*(tool + down * 0.32), roll=0.0)
        assert planner.on_grasp(accepted, 0.0).reason == "planned"
        last = GraspPose.top_down(*(tool + down * outlier_distance), roll=0.0)
        out = planner.on_grasp(last, 0.1)
        assert out.event is PlannerEvent.OUTLIER or outlier_distance == 0.32
        t, outs = 0.1, []
        while t < 2.0:  # the arm stays where it is (no physics), no more poses
            t = round(t + 0.02, 3)
            planner.on_joint_state(jn, jp, t)
            outs.append(planner.update(t))
        return planner, tool, last, outs

    planner, tool, last, outs = run(0.24)
    cfg = GdcNodeConfig()
    robot = RobotModel()
    gate = DetectionGate(robot, cfg.stop_distance, cfg.resume_distance)
    stopped, _ = gate.update(standing_joint_positions(), last.position)
    assert stopped  # gdc: within d_min + margin of its last pose, no more poses
    assert not planner.holding and planner.phase is Phase.APPROACH  # jtp: goes on
    assert sum(o.arm_trajectory is not None for o in outs) >= 3  # replanned: the graph moves
    held, *_ = run(0.32)
    assert held.holding  # no outlier: the pose 0.32 m away, gdc detects there: hold
