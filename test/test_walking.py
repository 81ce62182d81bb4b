"""Walking (issue 18, item 2): the crawl driven through the leg PID controller in MuJoCo, from a
velocity command, as leg_controller_node does (the node's wiring: test_walking_node.py).

Bounds stated by the issue: 1 m straight within 10 cm and 5 deg, a 90 deg turn in place within
10 deg, standing still on a zero command; never falling: the torso between 0.55 and 0.68 m and
roll and pitch under 10 deg all along. The odometry (legs + IMU orientation, never ground truth)
is checked against the ground truth and its error printed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from walk_helpers import WalkLoop

from leg_joint_controller.walking import WalkConfig, Walker, drive
from quadruped_grasp import names
from quadruped_grasp.leg_kinematics import default_leg_geometry, feet_in_base, legs_for_feet
from quadruped_grasp.robot_model import standing_com_xy, standing_joint_positions

HEIGHT_BOUNDS = (0.55, 0.68)  # m, the torso (nominal 0.62)
TILT_BOUND = math.radians(10.0)


def _never_fell(rec) -> None:
    assert HEIGHT_BOUNDS[0] < rec.min_height and rec.max_height < HEIGHT_BOUNDS[1], rec
    assert rec.worst_roll < TILT_BOUND and rec.worst_pitch < TILT_BOUND, rec
    assert not rec.refused and not rec.walking_at_end, rec


def test_one_metre_straight_within_10_cm_and_5_deg():
    w = WalkLoop()
    speed = w.walker.config.crawl.max_speed
    rec = w.run([(1.0 / speed, (speed, 0.0, 0.0))])
    _never_fell(rec)
    err = float(np.linalg.norm(rec.moved - [1.0, 0.0]))
    odo = float(np.linalg.norm(rec.odometry - rec.moved))
    print(f"1 m: moved {rec.moved.round(3)}, error {err * 100:.1f} cm, yaw "
          f"{math.degrees(rec.yaw):.1f} deg; odometry off by {odo * 100:.1f} cm")  # fmt: skip
    assert err < 0.10 and abs(rec.yaw) < math.radians(5.0)
    assert rec.steps >= 12  # it walked: about 4 steps a 6 s cycle
    assert odo < 0.05  # the legs' odometry within 5 cm of the ground truth over 1 m


def test_a_90_degree_turn_in_place_within_10_deg():
    w = WalkLoop()
    rate = w.walker.config.crawl.max_yaw_rate
    rec = w.run([(math.pi / 2 / rate, (0.0, 0.0, rate))])
    _never_fell(rec)
    print(f"turn: {math.degrees(rec.yaw):.1f} deg, base moved {rec.moved.round(3)} m, odometry "
          f"yaw {math.degrees(rec.odometry_yaw):.1f} deg, position {rec.odometry.round(3)}")  # fmt: skip
    assert abs(rec.yaw - math.pi / 2) < math.radians(10.0)
    assert np.linalg.norm(rec.moved) < 0.15  # in place: the base origin stays within 15 cm


def test_a_zero_command_stands_still():
    w = WalkLoop()
    rec = w.run([(3.0, (0.0, 0.0, 0.0))])
    _never_fell(rec)
    assert rec.steps == 0 and np.linalg.norm(rec.moved) < 1e-3 and abs(rec.yaw) < 1e-3


# --- the Walker without physics ---------------------------------------------------------------
@pytest.fixture
def walker():
    return Walker(default_leg_geometry(), standing_com_xy(), WalkConfig(cmd_timeout=0.5))


def _start(walker, t=0.0):
    walker.start(standing_joint_positions())
    return walker.update(t)


def test_a_command_older_than_the_timeout_stops_the_gait(walker):
    walker.command(0.05, 0.0, 0.0, now=0.0)
    assert walker.wants_to_walk()
    _start(walker)
    t = 0.0
    while t < 0.49:  # in force for the timeout
        t += 0.005
        walker.update(t)
    assert walker.counters.command_timeouts == 0 and walker.gait.moving
    walker.update(t + 0.01)  # no new command: zero
    assert walker.counters.command_timeouts == 1 and not walker.gait.moving
    for _ in range(4000):  # the gait stands (finishes its step, squares up, centres)
        t += 0.005
        if walker.update(t) is None:
            break
    assert not walker.walking and walker.stance == frozenset(names.LEGS)


def test_a_bad_command_is_rejected_and_changes_nothing(walker):
    walker.command(0.05, 0.0, 0.0, now=0.0)
    assert walker.command(float("nan"), 0.0, 0.0, now=0.1) is not None
    assert walker.counters.rejected_commands == 1 and walker.cmd[0] == 0.05


def test_time_going_back_stops_walking_at_once(walker):
    walker.command(0.05, 0.0, 0.0, now=1.0)
    _start(walker, 1.0)
    walker.update(1.5)
    assert walker.update(0.2) is None and not walker.walking
    assert walker.counters.aborted == 1 and not np.any(walker.cmd)


def test_the_gait_ends_in_the_stance_it_started_from(walker):
    """After a walk, the feet are back on their nominal places under the body: a squat (jtp)
    can take the legs on from there."""
    pose = standing_joint_positions()
    walker.command(0.05, 0.02, 0.03, now=0.0)
    walker.start(pose)
    t, out = 0.0, None
    for _ in range(round(8.0 / 0.005)):
        t += 0.005
        walker.command(0.05, 0.02, 0.03, now=t)
        out = walker.update(t) or out
    walker.command(0.0, 0.0, 0.0, now=t)
    for _ in range(4000):
        t += 0.005
        walker.command(0.0, 0.0, 0.0, now=t)
        step = walker.update(t)
        if step is None:
            break
        out = step
    assert not walker.walking
    joints, stance = out
    geom = default_leg_geometry()
    start, end = feet_in_base(geom, pose), feet_in_base(geom, joints)
    assert all(np.linalg.norm(end[leg] - start[leg]) < 0.012 for leg in names.LEGS)
    legs_for_feet(geom, end)  # reachable


def test_an_aborted_walk_gives_the_weight_back_to_all_four_feet():
    """Time going back mid-swing aborts the gait: the stance feed-forward must not stay on the
    three feet of that moment (before this, it did, until the next walk)."""
    w = WalkLoop()
    w.walker.command(0.05, 0.0, 0.0, now=w.loop.time)
    for _ in range(round(1.2 / 0.005)):  # into the first swing
        w.walker.command(0.05, 0.0, 0.0, now=w.loop.time)
        w.step()
    assert len(w.loop.leg.feedforward.stance) == 3
    step = drive(w.walker, w.loop.leg, 0.0)  # a reset
    assert step.ended == "aborted" and w.loop.leg.feedforward.stance == frozenset(names.LEGS)
