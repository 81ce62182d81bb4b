"""The grasp's phase units (jtp_planner/phases/grasping.py) without ROS: approach, blind
approach, closing, lifting, done -- how each is entered, what it outputs, where it goes."""

from __future__ import annotations

import numpy as np
import pytest
from jtp_phase_helpers import GRASP, HOME, approaching, planner, state

from jtp_planner.phases.grasping import jaw_empty
from quadruped_grasp.wire import Phase, PlannerEvent


def test_approach_enter_opens_the_jaw_on_the_first_plan_and_resumes_after_a_hold():
    p = planner()
    out = approaching(p)
    ep = p.context.episode
    assert out.event is PlannerEvent.PLANNED and out.gripper_command == pytest.approx(0.30)
    assert np.array_equal(ep.observe, HOME) and ep.waiting_since is None
    assert out.arm_trajectory.start_time == pytest.approx(1.0)
    assert out.arm_trajectory.positions[-1] == pytest.approx(p.plan.goal)
    ep.holding = True
    out = p.phases[Phase.APPROACH].enter(1.1, plan=p.plan, theta=HOME + 0.1)
    assert out.event is PlannerEvent.RESUMED and out.gripper_command is None
    assert not ep.holding and np.array_equal(ep.observe, HOME)  # the first start is kept


def test_approach_replans_after_the_policys_waypoints_and_not_before():
    p = planner()
    approaching(p)
    plan = p.plan
    k = p.config.plan.policy.waypoints_before_replan
    early = 1.0 + float(plan.times[k - 1]) - 1e-3
    state(p, early)
    out = p.update(early)
    assert out.event is PlannerEvent.NONE and out.arm_trajectory is None and p.plan is plan
    due = 1.0 + float(plan.times[k])
    state(p, due)
    out = p.update(due)
    assert out.event is PlannerEvent.REPLANNED and p.plan is not plan
    assert out.arm_trajectory.start_time == pytest.approx(due) and p.phase is Phase.APPROACH
    assert p.stats.plans == 2


def test_approach_within_d_min_goes_blind_and_the_blind_approach_ignores_poses():
    p = planner()
    approaching(p)
    goal = p.plan.goal
    state(p, 1.5, arm=goal)  # the tool at the grasp: d = 0 < d_min
    out = p.update(1.5)
    assert p.phase is Phase.BLIND_APPROACH and out.event is PlannerEvent.BLIND
    assert "within d_min" in out.reason and out.arm_trajectory is None
    assert p.on_grasp(GRASP.translated(dx=0.05), 1.5).event is PlannerEvent.POSE_IGNORED
    assert p.plan.goal == pytest.approx(goal)


def test_the_blind_approach_closes_at_the_plans_end_arrived_or_timed_out():
    p = planner(stall_tolerance=0.0)  # no stall check: arrival or the timeout
    approaching(p)
    plan, g = p.plan, p.config.grasp
    p.phases[Phase.BLIND_APPROACH].enter(1.2, distance=0.1)
    off = plan.goal + 2 * g.arrival_tolerance
    state(p, plan.end_time - 0.01, arm=plan.goal)
    assert p.update(plan.end_time - 0.01).phase is Phase.BLIND_APPROACH  # not yet at its end
    state(p, plan.end_time + 0.01, arm=off)
    assert p.update(plan.end_time + 0.01).phase is Phase.BLIND_APPROACH  # not there, waits
    t = plan.end_time + g.arrival_timeout + 0.01
    state(p, t, arm=off)
    out = p.update(t)
    assert p.phase is Phase.CLOSING and out.event is PlannerEvent.CLOSING
    assert out.gripper_command == g.gripper_closed and p.context.episode.close_start == t
    q = planner()
    approaching(q)
    q.phases[Phase.BLIND_APPROACH].enter(1.2, distance=0.1)
    state(q, q.plan.end_time, arm=q.plan.goal)
    assert q.update(q.plan.end_time).phase is Phase.CLOSING  # arrived: at once


def _closed(p, opening: float, t: float = 20.0):
    """``p`` with the jaw closed at ``t`` on the grasp's goal, measuring ``opening``."""
    approaching(p)
    goal = p.plan.goal
    p.phases[Phase.CLOSING].enter(t)
    state(p, t + 0.5, arm=goal, gripper=opening)
    return goal


def test_closing_waits_close_duration_then_lifts_a_held_target():
    p = planner()
    goal = _closed(p, opening=0.05)
    assert p.update(20.5).phase is Phase.CLOSING  # close_duration 1 s
    state(p, 21.0, arm=goal, gripper=0.05)
    out = p.update(21.0)
    assert p.phase is Phase.LIFTING and out.event is PlannerEvent.LIFTING
    lifted = p.kin.tool_point(out.arm_trajectory.positions[-1])
    assert lifted - p.kin.tool_point(goal) == pytest.approx([0, 0, 0.20], abs=1e-3)
    assert out.arm_trajectory.duration == pytest.approx(p.config.grasp.lift_duration)
    assert p.context.episode.lift_end == pytest.approx(21.0 + p.config.grasp.lift_duration)


def test_closing_on_nothing_retreats_while_attempts_are_left():
    p = planner(max_attempts=2)
    goal = _closed(p, opening=0.0)
    assert jaw_empty(p.context)
    state(p, 21.0, arm=goal, gripper=0.0)
    out = p.update(21.0)
    assert p.phase is Phase.RETREAT and "closed on nothing" in out.reason and p.attempt == 2
    last = planner(max_attempts=1)  # no attempt left: an empty jaw lifts (the check is off)
    goal = _closed(last, opening=0.0)
    assert not jaw_empty(last.context)
    state(last, 21.0, arm=goal, gripper=0.0)
    assert last.update(21.0).phase is Phase.LIFTING


def test_lifting_ends_done_at_lift_end_and_retreats_when_the_target_slips():
    p = planner()
    goal = _closed(p, opening=0.05)
    p.phases[Phase.LIFTING].enter(21.0)
    end = p.context.episode.lift_end
    state(p, end - 0.1, arm=goal, gripper=0.05)
    assert p.update(end - 0.1).phase is Phase.LIFTING
    state(p, end, arm=goal, gripper=0.05)
    out = p.update(end)
    assert p.phase is Phase.DONE and out.event is PlannerEvent.LIFTED
    assert p.update(end + 1.0).arm_trajectory is None  # done: nothing more
    slip = planner()
    goal = _closed(slip, opening=0.05)
    slip.phases[Phase.LIFTING].enter(21.0)
    state(slip, 21.5, arm=goal, gripper=0.01)
    out = slip.update(21.5)
    assert slip.phase is Phase.RETREAT and "slipped" in out.reason


def test_no_lift_height_means_done_when_the_jaw_has_closed():
    p = planner(lift_height=0.0)
    _closed(p, opening=0.05)
    out = p.phases[Phase.LIFTING].enter(21.0)
    assert p.phase is Phase.DONE and out.event is PlannerEvent.GRASP_CLOSED
    assert out.arm_trajectory is None and out.leg_trajectory is None
