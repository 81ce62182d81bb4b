"""The recovery phase units (jtp_planner/phases/recovery.py) without ROS: hold, retreat, search,
failed -- how each is entered, what it outputs, where it goes."""

from __future__ import annotations

import numpy as np
import pytest
from jtp_phase_helpers import GRASP, HOME, approaching, planner, state

from quadruped_grasp import names
from quadruped_grasp.wire import Phase, PlannerEvent, RejectionKind


def test_hold_is_due_only_without_fresh_poses_where_gdc_detects():
    p = planner()
    approaching(p)
    hold = p.phases[Phase.APPROACH].hold
    tool = p.kin.tool_point(HOME)
    timeout = p.config.hold.pose_timeout
    assert not hold.due(1.0 + 0.5 * timeout, tool)  # the last pose is fresh
    assert hold.due(1.0 + 1.5 * timeout, tool)  # from home, far from the pose: gdc detects
    near = GRASP.position + np.array([0.0, 0.0, 0.05])  # gdc has stopped there by design
    assert not hold.due(1.0 + 1.5 * timeout, near)
    off = planner(pose_timeout=0.0)  # 0: never hold
    approaching(off)
    assert not off.phases[Phase.APPROACH].hold.due(100.0, tool)


def test_hold_enter_holds_the_measured_arm_and_the_next_pose_resumes():
    p = planner()
    approaching(p)
    t = 1.0 + 1.5 * p.config.hold.pose_timeout
    arm = HOME + 0.05
    state(p, t, arm=arm)
    out = p.update(t)
    assert out.event is PlannerEvent.HOLDING and p.holding and p.phase is Phase.APPROACH
    assert out.arm_trajectory.positions == pytest.approx(arm[None, :])
    assert out.arm_trajectory.start_time == pytest.approx(t) and out.leg_trajectory is None
    assert p.update(t + 0.02).arm_trajectory is None  # holding: nothing new
    out = p.on_grasp(GRASP, t + 0.02)
    assert out.event is PlannerEvent.RESUMED and not p.holding


def test_a_hold_with_no_pose_for_max_hold_loses_the_target_and_a_new_pose_starts_over():
    """A hold waits ``max_hold`` for a pose (a real-time clearing run held 740 s after a pose
    for another bag); then the target is lost, the arm still held; 0: it waits for ever."""
    p = planner()
    approaching(p)
    t = 1.0 + 1.5 * p.config.hold.pose_timeout
    arm = HOME + 0.05
    state(p, t, arm=arm)
    assert p.update(t).event is PlannerEvent.HOLDING
    limit = p.config.hold.max_hold
    assert limit > 0.0
    state(p, t + limit - 0.05, arm=arm)
    assert p.update(t + limit - 0.05).event is PlannerEvent.NONE and p.holding
    state(p, t + limit, arm=arm)
    out = p.update(t + limit)
    assert out.event is PlannerEvent.FAILED and p.phase is Phase.FAILED and not p.holding
    assert out.rejection is RejectionKind.TARGET_LOST and "target lost" in out.reason
    assert out.arm_trajectory.positions == pytest.approx(arm[None, :])  # still held
    assert p.on_grasp(GRASP, t + limit + 0.02).phase is Phase.APPROACH  # a new pose: over
    forever = planner(max_hold=0.0)
    approaching(forever)
    state(forever, t, arm=arm)
    assert forever.update(t).event is PlannerEvent.HOLDING
    state(forever, t + 1000.0, arm=arm)
    assert forever.update(t + 1000.0).event is PlannerEvent.NONE and forever.holding


def test_retreat_opens_the_jaw_rises_and_then_waits_for_a_pose():
    p = planner()
    approaching(p)
    goal = p.plan.goal
    state(p, 20.0, arm=goal, gripper=0.0)
    for k in range(8):
        p.estimator.remember(GRASP, 19.0 + 0.125 * k)
    assert p.estimator.fit()[0] is not None
    out = p.phases[Phase.RETREAT].enter(20.0, why="test")
    g, ep = p.config.grasp, p.context.episode
    assert p.phase is Phase.RETREAT and out.event is PlannerEvent.RETREAT
    assert out.gripper_command == g.gripper_open and p.plan is None and p.attempt == 2
    risen = p.kin.tool_point(out.arm_trajectory.positions[-1]) - p.kin.tool_point(goal)
    assert risen == pytest.approx([0, 0, g.retreat_height], abs=1e-3)
    assert p.estimator.fit()[0] is None  # the fit starts afresh
    end = ep.retreat_end
    assert end == pytest.approx(20.0 + g.retreat_duration)
    assert p.update(end - 0.01).phase is Phase.RETREAT
    out = p.update(end)
    assert p.phase is Phase.APPROACH and out.event is PlannerEvent.WAITING
    assert ep.waiting_since == end and not ep.searched and "attempt 2" in out.reason


def test_search_goes_back_to_the_first_start_then_fails_the_target_lost():
    p = planner(search_timeout=2.0)
    approaching(p)
    search = p.phases[Phase.APPROACH].search
    arm = HOME + np.array([0.2, -0.1, 0.1, 0.0, 0.0])
    state(p, 10.0, arm=arm)
    search.enter(10.0)
    assert p.update(11.9).arm_trajectory is None  # waits search_timeout
    out = p.update(12.0)
    assert out.event is PlannerEvent.SEARCHING and p.phase is Phase.APPROACH
    assert out.arm_trajectory.positions[-1] == pytest.approx(HOME)  # the first approach's start
    assert len(out.arm_trajectory.positions) == 10
    assert np.all(np.diff(out.arm_trajectory.times_from_start) > 0)
    assert p.update(13.9).event is PlannerEvent.NONE
    out = p.update(14.0)
    assert p.phase is Phase.FAILED and out.rejection is RejectionKind.TARGET_LOST
    assert out.arm_trajectory is None and p.stats.failures == 1  # no hold: it was waiting


def test_a_pose_during_the_search_plans_the_next_attempt():
    p = planner()
    approaching(p)
    state(p, 10.0)
    p.phases[Phase.APPROACH].search.enter(10.0)
    state(p, 10.5)
    out = p.on_grasp(GRASP, 10.5)
    assert out.event is PlannerEvent.PLANNED and p.plan is not None
    assert p.context.episode.waiting_since is None and p.update(10.6).event is PlannerEvent.NONE


def test_failed_from_the_approach_holds_arm_and_legs_of_a_squat():
    p = planner()
    low = GRASP.translated(dx=0.05, dz=-0.31)  # below the dexterous workspace: a squat
    approaching(p, grasp=low)
    assert p.plan.squat is not None
    arm = HOME + 0.02
    joints = state(p, 2.0, arm=arm)
    out = p.phases[Phase.FAILED].enter(2.0, kind=RejectionKind.UNREACHABLE, reason="test")
    assert p.phase is Phase.FAILED and out.event is PlannerEvent.FAILED and p.plan is None
    assert out.rejection is RejectionKind.UNREACHABLE and p.stats.failures == 1
    assert out.arm_trajectory.positions[0] == pytest.approx(arm)
    legs = [joints[j] for j in names.LEG_JOINTS]
    assert out.leg_trajectory.positions[0] == pytest.approx(legs)
    assert p.update(3.0).arm_trajectory is None  # failed: nothing more until a pose


def test_failed_without_hold_or_outside_the_approach_sends_no_motion():
    p = planner()
    approaching(p)
    out = p.phases[Phase.FAILED].enter(2.0, kind=RejectionKind.TARGET_LOST, reason="x", hold=False)
    assert out.arm_trajectory is None and out.base_velocity is None
    q = planner()
    state(q, 1.0)
    stop = np.zeros(3)
    out = q.phases[Phase.FAILED].enter(
        1.0, kind=RejectionKind.TARGET_LOST, reason="lost", base_velocity=stop
    )
    assert q.phase is Phase.FAILED and out.arm_trajectory is None
    assert np.array_equal(out.base_velocity, stop)
