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
from quadruped_grasp.leg_kinematics import current_hip_height, feet_in_base, legs_for_feet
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


# the legs' tracking error under a load: the front knees bend more, a hind hip less
SAG = {"lf_kfe": 0.02, "rf_kfe": 0.025, "lh_hfe": -0.015, "rh_haa": 0.01}


def test_stand_ups_onto_sagging_legs_go_to_the_standing_pose_and_do_not_drift():
    """Each stand-up measured legs that sag off its last goal. Onto the measured feet, the sag
    became the next reference and the next stand-up took it in again: the feet drifted pick
    after pick (clear seed 7: a hip at its limit in a turn, every walk aborted). Feet near
    their standing places now stand up onto the standing pose itself, every time."""
    p = planner()
    ctx = p.context
    stand_feet = feet_in_base(p.legs, STAND)
    lean = ctx.whole_body.legs_at(ctx.whole_body.stance(STAND), [0.04, 0.0, -0.05, 0.0, 0.06, 0.0])
    measured = {j: lean[j] + SAG.get(j, 0.0) for j in names.LEG_JOINTS}
    for i in range(8):
        state(p, 2.0 + i, legs=measured)
        legs = stand_up(ctx, 2.0 + i)
        assert legs is not None and tuple(legs.joint_names) == names.LEG_JOINTS
        goal = dict(zip(names.LEG_JOINTS, legs.positions[-1], strict=True))
        assert goal == pytest.approx({j: STAND[j] for j in names.LEG_JOINTS}, abs=1e-9)
        measured = {j: goal[j] + SAG.get(j, 0.0) for j in names.LEG_JOINTS}
    feet = feet_in_base(p.legs, goal)
    assert max(np.linalg.norm(feet[k] - stand_feet[k]) for k in stand_feet) < 1e-6


def test_a_foot_planted_far_from_its_standing_place_stands_up_over_where_it_is():
    """A foot 8 cm off its standing place (an aborted step) is where it is: the stand-up keeps
    it there (no trajectory drags it over the floor)."""
    p = planner()
    ctx = p.context
    feet = feet_in_base(p.legs, STAND)
    feet["lf"] = feet["lf"] + np.array([0.08, 0.0, 0.0])
    off = legs_for_feet(p.legs, feet)
    lean = ctx.whole_body.legs_at(ctx.whole_body.stance(off), [0.03, 0.0, -0.04, 0.0, 0.0, 0.0])
    state(p, 2.0, legs=lean)
    legs = stand_up(ctx, 2.0)
    goal = feet_in_base(p.legs, dict(zip(names.LEG_JOINTS, legs.positions[-1], strict=True)))
    for a in feet:  # the same feet (their distances), under a torso at the stand over them
        for b in feet:
            assert np.linalg.norm(goal[a] - goal[b]) == pytest.approx(
                np.linalg.norm(feet[a] - feet[b]), abs=2e-3
            )
