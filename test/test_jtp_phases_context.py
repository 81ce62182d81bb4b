"""What the phases share (jtp_planner/phases/context.py, measured_joints.py) and the planner's
dispatch over its phase table, without ROS."""

from __future__ import annotations

import math

import numpy as np
import pytest
from jtp_phase_helpers import GRASP, HOME, STAND, planner, state

from jtp_planner.measured_joints import MeasuredJoints
from jtp_planner.phases.motions import hold_trajectories, rise, stand_up
from quadruped_grasp import names
from quadruped_grasp.leg_kinematics import current_hip_height
from quadruped_grasp.wire import Phase, PlannerEvent


def test_every_phase_has_a_unit_and_update_dispatches_to_it():
    p = planner()
    assert set(p.phases) == set(Phase) and p.context.phases is p.phases
    state(p, 1.0)
    p.phase = Phase.WALK  # the walk's unit: no target yet, the base stands
    out = p.update(1.0)
    assert out.phase is Phase.WALK and np.array_equal(out.base_velocity, np.zeros(3))
    p.phase = Phase.DONE  # done's unit: nothing
    out = p.update(1.0)
    assert out.phase is Phase.DONE and out.base_velocity is None and out.arm_trajectory is None


def test_a_pose_before_the_arms_state_is_planned_by_the_next_tick():
    p = planner()
    out = p.on_grasp(GRASP, 0.0)
    assert out.event is PlannerEvent.POSE_IGNORED and p.phase is Phase.IDLE
    state(p, 0.01)
    out = p.update(0.01)
    assert out.event is PlannerEvent.PLANNED and p.phase is Phase.APPROACH


def test_the_output_builder_counts_ignored_poses_and_measures_the_view_angle():
    p = planner()
    state(p, 1.0)
    ctx = p.context
    assert ctx.out().visibility is None  # no grasp yet
    ctx.out(PlannerEvent.POSE_IGNORED)
    ctx.out(PlannerEvent.NONE)
    assert p.stats.ignored_poses == 1
    p.on_grasp(GRASP, 1.0)
    angle = ctx.out().visibility
    assert 0.0 <= angle < math.pi and angle == pytest.approx(p.visibility_angle())


def test_the_current_grasp_follows_the_torso_of_a_squat():
    p = planner()
    low = GRASP.translated(dx=0.05, dz=-0.31)  # below the dexterous workspace: a squat
    state(p, 1.0)
    p.on_grasp(low, 1.0)
    assert p.current_grasp().position == pytest.approx(low.position)  # standing still
    squat = p.plan.squat.leg_waypoints(p.leg_joints)[-1]
    legs = dict(zip(names.LEG_JOINTS, squat, strict=True))
    state(p, 1.2, legs=legs)
    drop = current_hip_height(p.legs, STAND) - current_hip_height(p.legs, legs)
    assert drop > 0.05
    seen = p.current_grasp()  # the hips came down: the grasp is higher in {O_0}
    assert seen.position == pytest.approx(low.position + [0.0, 0.0, drop], abs=2e-3)
    assert (seen.roll, seen.yaw, seen.pitch) == pytest.approx((low.roll, low.yaw, low.pitch))


def test_the_stance_frame_round_trip_keeps_the_grasp():
    p = planner()
    state(p, 1.0)
    ctx = p.context
    stance = ctx.stance()
    there = ctx.in_stance(GRASP, stance)
    assert np.linalg.norm(there.position - GRASP.position) > 0.1  # another frame
    back = ctx.from_stance(there, GRASP, stance)
    assert back.position == pytest.approx(GRASP.position, abs=1e-12)
    assert ctx.in_stance(GRASP, None) is GRASP and ctx.from_stance(there, GRASP, None) is there


def test_measured_joints_keep_finite_values_and_see_a_stalled_arm():
    joints = MeasuredJoints(stall_window=0.2)
    assert joints.arm is None and not joints.stalled(0.005)
    arm = list(names.ARM_JOINTS)
    joints.add(arm, [*HOME[:4], math.nan], 0.0)
    assert joints.arm is None  # the NaN joint is not known
    for k in range(20):  # still: stalled once watched for a whole window
        joints.add(arm, HOME.tolist(), 0.02 * k)
    assert joints.stalled(0.005) and not joints.stalled(0.0)
    joints.add(arm, (HOME + 0.01).tolist(), 0.4)
    assert not joints.stalled(0.005)
    assert joints.legs is None


def test_the_shared_motions_hold_rise_and_stand():
    p = planner()
    ctx = p.context
    assert hold_trajectories(ctx) == (None, None)  # no arm state
    assert rise(ctx, 0.1, 1.0, 0.0) == (None, "no arm joint state")
    state(p, 2.0)
    arm, legs = hold_trajectories(ctx)
    assert arm.positions == pytest.approx(HOME[None, :]) and arm.start_time == 2.0
    assert legs is None  # no squat under way
    up, why = rise(ctx, 0.1, 1.0, 2.0)
    assert why == "" and len(up.positions) == 10 and up.duration == pytest.approx(1.0)
    gained = p.kin.tool_point(up.positions[-1]) - p.kin.tool_point(HOME)
    assert gained == pytest.approx([0.0, 0.0, 0.1], abs=1e-3)
    assert stand_up(ctx, 2.0) is None  # standing already
