"""Walking (issue 18, item 2): the crawl driven through the leg PID controller in MuJoCo, from a
velocity command, as leg_controller_node does (the node's wiring: test_controller_nodes.py).

Bounds stated by the issue: 1 m straight within 10 cm and 5 deg, a 90 deg turn in place within
10 deg, standing still on a zero command; never falling: the torso between 0.55 and 0.68 m and
roll and pitch under 10 deg all along. The odometry (legs + IMU orientation, never ground truth)
is checked against the ground truth and its error printed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from grasp_eval.closed_loop import Delays, WalkLoop
from leg_joint_controller.walking import WalkConfig, Walker, drive
from quadruped_grasp import names
from quadruped_grasp.leg_kinematics import (
    LegIKError,
    default_leg_geometry,
    feet_in_base,
    legs_for_feet,
)
from quadruped_grasp.standing import standing_com_xy, standing_joint_positions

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
    print(
        f"1 m: moved {rec.moved.round(3)}, error {err * 100:.1f} cm, yaw "
        f"{math.degrees(rec.yaw):.1f} deg; odometry off by {odo * 100:.1f} cm"
    )
    assert err < 0.10 and abs(rec.yaw) < math.radians(5.0)
    assert rec.steps >= 12  # it walked: about 4 steps a 6 s cycle
    assert odo < 0.05  # the legs' odometry within 5 cm of the ground truth over 1 m


def test_a_90_degree_turn_in_place_within_10_deg():
    w = WalkLoop()
    rate = w.walker.config.crawl.max_yaw_rate
    rec = w.run([(math.pi / 2 / rate, (0.0, 0.0, rate))])
    _never_fell(rec)
    print(
        f"turn: {math.degrees(rec.yaw):.1f} deg, base moved {rec.moved.round(3)} m, odometry "
        f"yaw {math.degrees(rec.odometry_yaw):.1f} deg, position {rec.odometry.round(3)}"
    )
    assert abs(rec.yaw - math.pi / 2) < math.radians(10.0)
    assert np.linalg.norm(rec.moved) < 0.15  # in place: the base origin stays within 15 cm


def test_a_zero_command_stands_still():
    w = WalkLoop()
    rec = w.run([(3.0, (0.0, 0.0, 0.0))])
    _never_fell(rec)
    assert rec.steps == 0 and np.linalg.norm(rec.moved) < 1e-3 and abs(rec.yaw) < 1e-3


@pytest.mark.parametrize("first_s", [2.0, 4.0])
def test_a_turn_reversed_at_once_does_not_outrun_a_joint_or_tip_the_body(first_s):
    """Clear seed 7, after a place: the walk to the next bag turned one way, the bag was
    dropped and the next one lay behind, and the turn reversed at once. Without the gait's
    ramp, in MuJoCo: a knee's reference outran its velocity limit (refused, the walk aborted)
    after 4 s, 5 deg of roll after 2 s, and in the episode a fall (roll 30 deg)."""
    w = WalkLoop()
    rec = w.run([(first_s, (0.0, 0.0, 0.045)), (12.0, (0.0, 0.0, -0.045))])
    _never_fell(rec)
    assert rec.refused == "" and w.walker.counters.aborted == 0
    assert rec.worst_roll < math.radians(3.0), math.degrees(rec.worst_roll)


@pytest.mark.parametrize(
    "cmd, seconds",
    [((0.0, 0.0, 0.045), 25.0), ((0.055, 0.0, 0.0), 20.0)],
    ids=["turn-in-place", "straight"],
)
def test_a_real_time_loop_delay_keeps_the_commanded_speed_upright_on_the_drives(cmd, seconds):
    """Each command applied 5-50 ms (jittered) after its state, as in a real-time loop on a
    loaded machine (test_controller_closed_loop's Delays). The drives close the joint loop (the
    drive interface), so the gait keeps the commanded speed (it was halved for the effort
    interface, where the controller closes the loop over the delay and the crawl rolled over
    towards the lifted leg) and walks on upright, nearly as far as planned."""
    w = WalkLoop(delays=Delays(0.005, 0.05, seed=1))
    rec = w.run([(seconds, cmd)])
    _never_fell(rec)
    assert w.walker.counters.slowed == 0 and w.walker.speed_scale == 1.0
    print(
        f"delayed {cmd}: moved {rec.moved.round(3)} m, yaw {math.degrees(rec.yaw):.1f} deg, "
        f"roll <= {math.degrees(rec.worst_roll):.1f} deg"
    )
    planned = max(cmd) * seconds
    if cmd[2]:
        assert rec.yaw > 0.7 * planned  # 65 of the 64 deg planned
    else:
        assert rec.moved[0] > 0.8 * planned  # 1.08 m of the 1.1 m planned


@pytest.mark.parametrize(
    "cmd, goal",
    [
        ((0.055, 0.0, 0.0), 1.0),
        # the turn with the delay: slow (make test-all); the turn itself is in the fast suite
        pytest.param((0.0, 0.0, 0.045), math.pi / 2, marks=pytest.mark.slow),
    ],
    ids=["1-m-straight", "90-deg-turn"],
)
def test_the_drive_interface_walks_upright_with_50_to_250_ms_of_loop_delay(cmd, goal):
    """Issue 29: every command applied 50-250 ms (jittered) after its state, what a machine 3x
    slower per core measured in real time. The drives close the joint loop themselves (the
    drive interface): at the commanded speed it walks the metre (and turns the quarter turn)
    upright. (The effort interface rolls over at this delay: the drive bench,
    grasp_eval.drive_bench, measures both.) With the height from the feet down
    (LegOdometry's height_from_feet) the odometry's height stays within 1 cm of the base's:
    integrated, the feet set down while still descending raised it 14 cm over the metre."""
    w = WalkLoop(delays=Delays(0.05, 0.25, seed=1), odometry_height_from_feet=True)
    rec = w.run([(goal / max(cmd), cmd)])
    _never_fell(rec)
    assert w.walker.speed_scale == 1.0
    print(
        f"drive, 50-250 ms, {cmd}: moved {rec.moved.round(3)} m, yaw "
        f"{math.degrees(rec.yaw):.1f} deg, roll <= {math.degrees(rec.worst_roll):.1f} deg, "
        f"odometry height off by <= {rec.odometry_height_error * 100:.1f} cm"
    )
    assert rec.odometry_height_error < 0.01
    if cmd[2]:
        assert rec.yaw > 0.8 * goal and np.linalg.norm(rec.moved) < 0.4
    else:
        assert rec.moved[0] > 0.8 * goal and abs(rec.moved[1]) < 0.1


def test_the_gait_speed_follows_the_loop_delay_with_the_effort_interface_only():
    assert WalkConfig().speed_scale(0.2) == 1.0  # the drives close the loop: as commanded
    assert WalkConfig().speed_scale(float("nan")) == 1.0
    c = WalkConfig(drives_close_loop=False)
    assert c.speed_scale(0.0) == 1.0 and c.speed_scale(c.slow_delay_start) == 1.0
    assert c.speed_scale(0.0125) == pytest.approx(0.75) and c.speed_scale(0.2) == c.slow_scale
    with pytest.raises(ValueError):
        WalkConfig(slow_delay_start=0.03)
    with pytest.raises(ValueError):
        WalkConfig(slow_scale=0.0)
    w = Walker(default_leg_geometry(), (0.0, 0.0), c)
    w.command(0.05, 0.0, 0.04, now=0.0)
    w.start(standing_joint_positions())
    w.set_loop_delay(0.05)  # a delayed loop: the gait gets half the command
    np.testing.assert_allclose(w.gait.cmd, [0.025, 0.0, 0.02])
    w.command(0.04, 0.0, 0.0, now=0.1)
    np.testing.assert_allclose(w.gait.cmd, [0.02, 0.0, 0.0])
    w.set_loop_delay(0.0)  # lockstep: the command as sent
    np.testing.assert_allclose(w.gait.cmd, [0.04, 0.0, 0.0])
    w.set_loop_delay(float("nan"))  # no estimate to trust: the slow speed
    assert w.speed_scale == c.slow_scale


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
    three feet of that moment until the next walk."""
    w = WalkLoop()
    w.walker.command(0.05, 0.0, 0.0, now=w.loop.time)
    for _ in range(round(1.2 / 0.005)):  # into the first swing
        w.walker.command(0.05, 0.0, 0.0, now=w.loop.time)
        w.step()
    assert len(w.loop.leg.feedforward.stance) == 3
    step = drive(w.walker, w.loop.leg, 0.0)  # a reset
    assert step.ended == "aborted" and w.loop.leg.feedforward.stance == frozenset(names.LEGS)
    assert step.reason == "time went back (a reset)"  # the node logs it


def test_a_foot_out_of_reach_aborts_the_walk_and_says_why(walker, monkeypatch):
    walker.command(0.05, 0.0, 0.0, now=1.0)
    _start(walker, 1.0)

    def unreachable(feet):
        raise LegIKError("lf: 0.71 m from the hip, the leg reaches 0.70")

    monkeypatch.setattr(walker.gait, "joints", unreachable)
    assert walker.update(1.1) is None and not walker.walking
    assert walker.abort_reason == (
        "a foot out of the leg's reach: lf: 0.71 m from the hip, the leg reaches 0.70"
    )
