"""The phase units before a grasp (jtp_planner/phases/walking.py) without ROS: idle, scan, walk,
walk_stop and the decisions that start a walk -- entry, outputs, transitions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from jtp_phase_helpers import GRASP, HOME, planner, state

from jtp_planner.algorithm1 import PlanningError
from jtp_planner.gaze import gaze_angle
from jtp_planner.kinematics import GraspPose
from jtp_planner.phases.walking import HOME as WALK_HOME
from jtp_planner.phases.walking import walk_target, walks_closer, walks_to
from quadruped_grasp import names
from quadruped_grasp.robot_model import NOMINAL_TORSO_HEIGHT
from quadruped_grasp.wire import Phase, PlannerEvent, RejectionKind


def _arm_point(p, base_xy, z=None):
    """A point of base_link (on the ground by default) in arm_base_link."""
    z = -NOMINAL_TORSO_HEIGHT + 0.06 if z is None else z
    return np.asarray(p.context.base_T_arm.actInv(np.array([*base_xy, z])), dtype=float)


def test_idle_starts_the_scan_after_scan_after_seconds_of_nothing_if_allowed():
    p = planner(scan_after=1.0)
    for t in (0.0, 0.5, 1.0):
        state(p, t)
        assert p.update(t).phase is Phase.IDLE
    state(p, 1.02)
    out = p.update(1.02)
    assert p.phase is Phase.SCAN and out.event is PlannerEvent.SCANNING and p.stats.scans == 1
    assert out.base_velocity is None  # the base was not walking
    barred = planner(scan_after=1.0)
    barred.scan_allowed = False  # no grasp requested
    for t in (0.0, 2.0):
        state(barred, t)
        assert barred.update(t).phase is Phase.IDLE
    never = planner()  # scan_after 0: idle stays idle
    state(never, 0.0)
    state(never, 30.0)
    assert never.update(30.0).phase is Phase.IDLE


def test_scan_gazes_at_the_scan_points_in_turn_and_idles_when_a_target_is_seen():
    p = planner(scan_after=1.0)
    state(p, 0.0)
    p.phases[Phase.SCAN].enter(0.0, reason="test")
    out = p.update(0.0)
    assert out.arm_trajectory is not None and p.context.walk.scan_index == 1
    first = out.arm_trajectory.positions[-1]
    dwell = p.config.walk.scan_dwell
    state(p, 0.5 * dwell)
    assert p.update(0.5 * dwell).arm_trajectory is None  # dwells
    state(p, dwell)
    second = p.update(dwell).arm_trajectory.positions[-1]
    assert np.abs(second - first).max() > 0.05  # another point
    p.context.walk.target, p.context.walk.target_stamp = np.array([1.2, 0.0, -0.6]), dwell
    state(p, dwell + 0.02)
    assert p.update(dwell + 0.02).phase is Phase.IDLE


def test_walk_enter_starts_a_new_episode_and_the_walk_steers_towards_the_standoff():
    p = planner()
    state(p, 1.0)
    p.context.episode.grasp = GRASP
    out = walk_target(p.context, _arm_point(p, (2.5, 0.0)), 1.0)
    assert p.phase is Phase.WALK and out.event is PlannerEvent.WALKING and p.stats.walks == 1
    assert p.grasp is None and out.leg_trajectory is None  # standing: no stand-up
    state(p, 1.02)
    out = p.update(1.02)
    assert out.base_velocity[0] > 0.0 and abs(out.base_velocity[2]) < 0.05
    target = _arm_point(p, (2.5, 0.0))
    goal = out.arm_trajectory.positions[-1]  # the camera gazes at the target
    assert gaze_angle(p.kin, goal, target) < math.radians(2.0)
    late = 1.0 + p.config.walk.target_timeout + 0.1
    state(p, late)
    assert not np.any(p.update(late).base_velocity)  # unseen a while: stand and look
    assert p.phase is Phase.WALK


def test_without_the_gaze_the_walk_keeps_the_arm_at_home():
    """``gaze:=false`` (the baseline): the walk steers the same, the arm goes home once and is
    then left there."""
    p = planner(gaze=False)
    away = HOME + np.array([0.3, -0.2, 0.1, 0.0, 0.0])
    state(p, 1.0, arm=away)
    walk_target(p.context, _arm_point(p, (2.5, 0.0)), 1.0)
    state(p, 1.02, arm=away)
    out = p.update(1.02)
    assert out.base_velocity[0] > 0.0
    np.testing.assert_allclose(out.arm_trajectory.positions[-1], WALK_HOME)
    t = 1.02 + p.config.walk.gaze_period
    state(p, t)  # at home now
    out = p.update(t)
    assert out.arm_trajectory is None and out.base_velocity[0] > 0.0


def test_a_walk_whose_target_is_lost_fails_or_scans():
    for scan_after, phase in ((0.0, Phase.FAILED), (2.0, Phase.SCAN)):
        p = planner(scan_after=scan_after)
        state(p, 0.0)
        walk_target(p.context, _arm_point(p, (2.5, 0.3)), 0.0)
        t = p.config.walk.lost_timeout + 0.1
        state(p, t)
        out = p.update(t)
        assert p.phase is phase and not np.any(out.base_velocity)
        assert p.context.walk.target is None
        if phase is Phase.FAILED:
            assert out.rejection is RejectionKind.TARGET_LOST and p.stats.failures == 1


def test_at_the_standoff_the_walk_stops_sends_the_arm_home_and_idles():
    p = planner()
    state(p, 0.0, arm=HOME + 0.3)
    standoff = p.config.walk.standoff
    walk_target(p.context, _arm_point(p, (standoff, 0.0)), 0.0, force=True)
    state(p, 0.02, arm=HOME + 0.3)
    out = p.update(0.02)
    assert p.phase is Phase.WALK_STOP and out.event is PlannerEvent.WALK_ARRIVED
    assert not np.any(out.base_velocity)
    t, home = 0.02, None
    while home is None and t < 5.0:  # the stand check: the legs still for a while
        t += 0.02
        state(p, t, arm=HOME + 0.3)
        walk_target(p.context, _arm_point(p, (standoff, 0.0)), t)
        home = p.update(t).arm_trajectory
    assert home is not None and home.positions[-1] == pytest.approx(WALK_HOME)
    end = p.context.walk.home_end
    assert end == pytest.approx(t + home.duration) and home.duration >= 1.0
    state(p, end - 0.02, arm=WALK_HOME)
    assert p.update(end - 0.02).phase is Phase.WALK_STOP
    state(p, end, arm=WALK_HOME)
    out = p.update(end)
    assert p.phase is Phase.IDLE and out.event is PlannerEvent.WALK_ARRIVED
    assert p.stats.walks_arrived == 1 and p.context.walk.idle_since == end


def test_at_the_standoff_with_a_foot_off_the_stance_the_arm_goes_home_after_stand_timeout():
    """The gait may end with a foot off the walk's start stance: the legs still, the stop goes
    on ``stand_timeout`` after it began, from where the robot stands (it waited for ever)."""
    from jtp_phase_helpers import STAND

    p = planner()
    knee = names.LEG_JOINTS[2]
    off = {knee: STAND[knee] + 0.1}
    state(p, 0.0, legs=off)
    standoff = p.config.walk.standoff
    walk_target(p.context, _arm_point(p, (standoff, 0.0)), 0.0, force=True)
    state(p, 0.02, legs=off)
    p.update(0.02)
    assert p.phase is Phase.WALK_STOP
    t, out = 0.02, None
    while t < 30.0:
        t += 0.02
        state(p, t, legs=off)
        walk_target(p.context, _arm_point(p, (standoff, 0.0)), t)
        out = p.update(t)
        if out.arm_trajectory is not None:
            break
    timeout = p.config.walk.stand_timeout
    assert timeout <= t < timeout + 0.5 and p.phase is Phase.WALK_STOP
    assert out.arm_trajectory.positions[-1] == pytest.approx(WALK_HOME)
    assert "off the stance" in out.reason
    assert p.context.walk.stand.feet_offset > p.config.walk.stand_tolerance


def test_walk_stop_walks_again_when_the_target_moved_away():
    p = planner()
    state(p, 0.0)
    walk_target(p.context, _arm_point(p, (p.config.walk.standoff, 0.0)), 0.0, force=True)
    state(p, 0.02)
    assert p.update(0.02).phase is Phase.WALK_STOP
    state(p, 0.04)
    walk_target(p.context, _arm_point(p, (2.5, 0.0)), 0.04)
    out = p.update(0.04)
    assert p.phase is Phase.WALK and out.event is PlannerEvent.WALKING
    assert p.stats.walks == 1  # the same walk goes on


def test_walk_target_steers_only_newer_points_and_a_near_one_ends_a_scan():
    p = planner()
    state(p, 1.0)
    p.phases[Phase.SCAN].enter(1.0, reason="test")
    out = walk_target(p.context, _arm_point(p, (1.0, 0.0), z=-0.35), 1.0)  # near
    assert p.phase is Phase.IDLE and out.event is PlannerEvent.POSE_UPDATED
    assert p.context.walk.idle_since is None
    assert walk_target(p.context, _arm_point(p, (3.0, 0.0)), 0.5) is None  # older: dropped
    assert p.phase is Phase.IDLE and p.stats.target_points == 1


def test_which_grasp_poses_walk():
    p = planner()
    state(p, 1.0)
    assert not walks_to(p.context, GRASP)  # near: planned
    assert walks_to(p.context, GraspPose.top_down(2.5, 0.0, -0.6))  # far, no lean reaches
    assert not walks_to(p.context, GraspPose.top_down(1.15, 0.0, -0.6))  # a lean may reach it
    p.phases[Phase.SCAN].enter(1.0, reason="test")
    assert walks_to(p.context, GRASP)  # walking phases: every pose is where to walk to
    q = planner(whole_body=False)
    state(q, 1.0)
    out_of_reach = GraspPose.top_down(0.933, -0.13, -0.52)
    unreachable = PlanningError(RejectionKind.UNREACHABLE, "test")
    assert walks_closer(q.context, unreachable, out_of_reach)
    assert not walks_closer(q.context, PlanningError(RejectionKind.NON_FINITE, "x"), out_of_reach)
    assert not walks_closer(planner(walk_trigger_distance=0.0).context, unreachable, out_of_reach)


def test_a_grasp_pose_older_than_the_walk_s_target_is_ignored_with_a_reason():
    """While walking, a grasp pose stamped before the walk's newest target (a target point of
    a later joint state: the look at a remembered bag) used to give no output at all, and
    jtp_node raised on it (28 times in one real-time clear run): now it is ignored, said."""
    p = planner()
    state(p, 1.0)
    walk_target(p.context, _arm_point(p, (2.5, 0.0)), 2.0)  # the walk's target at t = 2
    assert p.phase is Phase.WALK
    far = _arm_point(p, (2.4, 0.1))
    out = p.on_grasp_pose(far, (0.0, 0.0, 0.0, 1.0), 1.5)  # an image of t = 1.5
    assert out is not None and out.event is PlannerEvent.POSE_IGNORED
    assert "older than the walk's target" in out.reason


def test_an_out_of_reach_grasp_pose_older_than_the_look_is_ignored_with_a_reason():
    """Idle after a look at a near remembered bag (the walk's target stamped t = 2): a pose of
    the bag out of the arm's reach, from an image of t = 1.5, would walk up to it
    (``walks_closer``) but is older than the look: ignored, said. It gave no output, and
    jtp_node's guard reset the planner on the error it raised."""
    p = planner(whole_body=False)
    state(p, 1.0)
    walk_target(p.context, _arm_point(p, (1.0, 0.0)), 2.0)  # near: no walk
    assert p.phase is Phase.IDLE
    out_of_reach = GraspPose.top_down(0.933, -0.13, -0.52)
    out = p.on_grasp(out_of_reach, 1.5)
    assert out is not None and out.event is PlannerEvent.POSE_IGNORED, out
    assert "older than the walk's target" in out.reason and p.phase is Phase.IDLE
    state(p, 2.6)
    walked = p.on_grasp(out_of_reach, 2.5)  # a newer image: the walk up to it
    assert walked.event is PlannerEvent.WALKING and p.phase is Phase.WALK
