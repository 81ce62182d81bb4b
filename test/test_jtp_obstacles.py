"""Walking round what is not a bag (jtp_planner/obstacles.py, issue 33): the memory of the
other classes gdc reports, and the collision monitor between the walk law and cmd_vel. The
case it was built for: in clear seed 7 the robot turned in place next to the toolbox after a
place, and the torso swept over it (pushed 7-17 cm in three of four real-time runs)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rclpy
from hypothesis import given, settings
from hypothesis import strategies as st
from std_msgs.msg import String
from vision_msgs.msg import Detection3D, Detection3DArray, ObjectHypothesisWithPose

from jtp_planner.obstacles import (
    CANDIDATES,
    MIN_RADIUS_M,
    RECHECK_S,
    STEER_HYSTERESIS,
    Obstacle,
    ObstacleAvoidance,
    ObstacleConfig,
    ObstacleMemory,
    crawl_scaled,
    robot_footprint,
    sweep_clearance,
)
from jtp_planner.targets import BagMemory, RobotPose
from jtp_planner.walk_to import WalkToConfig, walk_command
from quadruped_grasp import names
from quadruped_grasp.crawl_command import LIMITS
from quadruped_grasp.robot_model import mjcf_geom, robot_mjcf_path

# clear seed 7 in real time at 5d785ea, t = 110 s: the robot at the drop box after the first
# place, the toolbox (0.4 x 0.2 m) 0.9 m to its left; it then turned clockwise in place to the
# next bag, to the east, and pushed the toolbox 17 cm
AFTER_PLACE = RobotPose(-0.56, 0.565, 2.39)
TOOLBOX = Obstacle(0, np.array([-1.261, 0.002]), 0.2)
NEXT_BAG = np.array([1.517, 0.345])  # odom: the next bag (supply_bag_2)


def clearance(robot: RobotPose, obstacles, margin: float = 0.0) -> float:
    """The footprint's (grown by ``margin``) distance to the nearest obstacle now."""
    half = tuple(h + margin for h in robot_footprint())
    return float(sweep_clearance(np.zeros(3), robot, obstacles, 1.0, half)[0, 1])


def walk(avoid: bool, robot: RobotPose, obstacles, goal, seconds: float = 400.0):
    """The walk law to ``goal`` (odom) through the monitor (``avoid``) or not, the base moving
    as the crawl executes each command (its scaling of combined commands), at 5 Hz; the
    least clearance of the bare footprint on the way and where it ended."""
    monitor = ObstacleAvoidance(ObstacleConfig(avoid_obstacles=avoid))
    config = WalkToConfig()
    least, dt, t = math.inf, 0.2, 0.0
    while t < seconds:
        cmd, arrived = walk_command(config, robot.to_base(goal))
        if arrived:
            break
        sent = monitor.command(cmd, robot, obstacles, t)
        v = crawl_scaled(sent / LIMITS, LIMITS)[0]
        c, s = math.cos(robot.yaw), math.sin(robot.yaw)
        robot = RobotPose(
            robot.x + (c * v[0] - s * v[1]) * dt,
            robot.y + (s * v[0] + c * v[1]) * dt,
            robot.yaw + v[2] * dt,
        )
        least = min(least, clearance(robot, obstacles))
        t += dt
    return least, robot, monitor, t


def test_the_footprint_is_the_torso_and_the_feet_of_the_description():
    path = str(robot_mjcf_path())
    torso = [float(v) for v in mjcf_geom(path, "torso")["size"].split()]
    half_x, half_y = robot_footprint()
    assert half_x >= torso[0] and half_y >= torso[1]
    assert half_y > 0.3  # the feet stand 0.3 m to the side, wider than the torso
    assert half_x < 0.8 and half_y < 0.4


def test_the_turn_after_a_place_goes_round_the_toolbox_and_still_reaches_the_next_bag():
    """Without the monitor the turn in place sweeps the torso over the toolbox; with it the
    robot steps off while turning, keeps the margin, and walks on to the bag."""
    assert clearance(AFTER_PLACE, [TOOLBOX]) > 0.0  # it stands clear of it now
    bare_least, _, _, _ = walk(False, AFTER_PLACE, [TOOLBOX], NEXT_BAG)
    assert bare_least < 0.0  # the turn hits it (pushed, in MuJoCo)
    least, end, monitor, t = walk(True, AFTER_PLACE, [TOOLBOX], NEXT_BAG)
    assert least >= 0.5 * ObstacleConfig().obstacle_margin, least
    assert monitor.steered > 0 and monitor.let_through == 0
    _, arrived = walk_command(WalkToConfig(), end.to_base(NEXT_BAG))
    assert arrived, (end, t)


def test_a_clear_walk_is_sent_unchanged():
    monitor = ObstacleAvoidance()
    cmd = np.array([0.05, 0.0, 0.01])
    far = Obstacle(1, np.array([5.0, 5.0]), 0.3)
    for obstacles in ([], [far]):
        np.testing.assert_array_equal(monitor.command(cmd, AFTER_PLACE, obstacles, 0.0), cmd)
    np.testing.assert_array_equal(monitor.command(cmd, None, [TOOLBOX], 0.0), cmd)  # no odom
    assert monitor.steered == 0 and monitor.note == ""
    off = ObstacleAvoidance(ObstacleConfig(avoid_obstacles=False))  # the baseline
    turn = np.array([0.0, 0.0, -0.045])
    np.testing.assert_array_equal(off.command(turn, AFTER_PLACE, [TOOLBOX], 0.0), turn)


obstacle = st.builds(
    lambda x, y, r: Obstacle(0, np.array([x, y]), r),
    st.floats(-2.5, 2.5),
    st.floats(-2.5, 2.5),
    st.floats(MIN_RADIUS_M, 0.4),
)


@settings(max_examples=60, deadline=None)
@given(
    obstacles=st.lists(obstacle, min_size=1, max_size=3),
    unit=st.tuples(*(st.floats(-1.0, 1.0) for _ in range(3))),
    yaw=st.floats(-math.pi, math.pi),
)
def test_any_command_sent_keeps_its_sweep_off_every_obstacle(obstacles, unit, yaw):
    """Whatever the walk asks and wherever the obstacles are (all clear of the grown footprint
    now), what is sent is a stop or a command whose motion over the horizon stays clear."""
    robot = RobotPose(0.0, 0.0, yaw)
    config = ObstacleConfig()
    half = tuple(h + config.obstacle_margin for h in robot_footprint())
    obstacles = [o for o in obstacles if clearance(robot, [o], config.obstacle_margin) > 0.0]
    cmd = np.asarray(unit) * LIMITS
    monitor = ObstacleAvoidance(config)
    sent = monitor.command(cmd, robot, obstacles, 0.0)
    if not np.any(sent):
        assert monitor.stopped == 1 or not np.any(cmd)
        return
    v = crawl_scaled(sent / LIMITS, LIMITS)
    least = sweep_clearance(v, robot, obstacles, config.obstacle_horizon, half)[0, 0]
    assert least >= 0.0 or not obstacles


def test_a_robot_boxed_in_stands_then_lets_the_walk_through_after_blocked_timeout():
    robot = RobotPose(0.0, 0.0, 0.0)
    half = tuple(h + ObstacleConfig().obstacle_margin for h in robot_footprint())
    ring = [
        Obstacle(k, np.array([x, y]), 0.1)
        for k, (x, y) in enumerate(
            (sx * (half[0] + 0.12), sy * (half[1] + 0.12))
            for sx in (-1.0, 0.0, 1.0)
            for sy in (-1.0, 0.0, 1.0)
            if sx or sy
        )
    ]
    monitor = ObstacleAvoidance(ObstacleConfig(blocked_timeout=30.0))
    cmd = np.array([0.05, 0.0, 0.0])
    assert not np.any(monitor.command(cmd, robot, ring, 10.0))
    assert "standing" in monitor.note and monitor.stopped == 1
    assert not np.any(monitor.command(cmd, robot, ring, 39.0))
    np.testing.assert_array_equal(monitor.command(cmd, robot, ring, 40.0), cmd)
    assert monitor.let_through == 1 and "blocked_timeout" in monitor.note
    # a clear command again resets the wait
    assert np.array_equal(monitor.command(cmd, robot, [], 41.0), cmd)
    assert monitor.blocked_since is None


def test_the_memory_confirms_an_obstacle_and_leaves_out_bags_and_the_drop_box():
    memory = ObstacleMemory(ObstacleConfig(obstacle_confirm=2))
    bags = BagMemory()
    for t in (0.0, 0.1, 0.2):
        bags.observe(t, [(1.0, 1.0, 0.1)])
    toolbox, crate_at_bag, at_box = (0.5, -1.0, 0.1), (1.05, 1.0, 0.1), (-1.4, 1.3, 0.1)
    memory.observe(1.0, [toolbox, crate_at_bag, at_box], [(0.4, 0.2)] * 3)
    keep_off = [(np.array([-1.4, 1.4]), 0.47)]
    assert memory.obstacles(bags, keep_off) == []  # seen once: not yet
    memory.observe(2.0, [toolbox, crate_at_bag, at_box], [(0.3, 0.1)] * 3)
    (only,) = memory.obstacles(bags, keep_off)
    np.testing.assert_allclose(only.xy, toolbox[:2])
    assert only.radius == 0.2  # the largest half extent measured
    # seen more often than the bag beside it (a toolbox the detector also called a bag): an
    # obstacle
    for t in (2.5, 2.6):
        memory.observe(t, [crate_at_bag], [(0.3, 0.1)])
    assert len(memory.obstacles(bags, keep_off)) == 2
    # frames that should show them and do not, obstacle_forget_misses in a row: forgotten (a
    # bag's drop_after_misses would forget a distractor found one frame in three)
    forget = ObstacleConfig().obstacle_forget_misses
    assert forget > BagMemory().config.drop_after_misses
    for k in range(forget - 1):
        memory.observe(3.0 + k, [], [], in_view=lambda p: True)
    assert len(memory.obstacles(bags, keep_off)) == 2
    memory.observe(3.0 + forget, [], [], in_view=lambda p: True)
    assert memory.obstacles(bags, keep_off) == []
    # a detection spanning several objects (over 1 m) keeps the least radius
    wide = ObstacleMemory()
    for t in (1.0, 2.0):
        wide.observe(t, [(3.0, 0.0, 0.1)], [(1.4, 0.3)])
    assert wide.obstacles(BagMemory())[0].radius == MIN_RADIUS_M


def _objects_msg(t: float, objects) -> Detection3DArray:
    """gdc/detections with ``objects``: (point in the optical frame, class, extents m)."""
    msg = Detection3DArray()
    msg.header.stamp = rclpy.time.Time(seconds=t).to_msg()
    msg.header.frame_id = names.CAMERA_OPTICAL_FRAME
    for point, kind, (sx, sy) in objects:
        det = Detection3D()
        hyp = ObjectHypothesisWithPose()
        hyp.hypothesis.class_id, hyp.hypothesis.score = kind, 0.8
        position = hyp.pose.pose.position
        position.x, position.y, position.z = (float(v) for v in point)
        det.results.append(hyp)
        det.bbox.size.x, det.bbox.size.y = float(sx), float(sy)
        msg.detections.append(det)
    return msg


@pytest.mark.ros
def test_the_live_node_remembers_other_classes_as_obstacles_and_steers_its_search_turn(
    rclpy_context,
):
    """Through jtp: gdc's detections of another class than the bags' are obstacles, not bags;
    with one beside the front corner the search's turn in place is steered (cmd_vel is not the
    bare turn, the status counts it); gdc/target_type makes another class the bags'."""
    from test_jtp_clearing import LiveClearing, requested_jtp, seen_from_camera, standing_task

    jtp = requested_jtp(rclpy_context)
    live = LiveClearing(rclpy_context, jtp)
    rate = jtp.clearing.clearing.search_rate
    # a bottle (radius 0.1 m) clear of the grown footprint now, in the sweep of the turn
    angle = math.copysign(math.radians(35.0), rate)
    bottle = (0.95 * math.cos(angle), 0.95 * math.sin(angle), 0.05)
    robot = RobotPose(0.0, 0.0, 0.0)
    obstacle = Obstacle(0, np.array(bottle[:2]), 0.1)
    margin = ObstacleConfig().obstacle_margin
    assert clearance(robot, [obstacle], margin) > 0.0
    half = tuple(h + margin for h in robot_footprint())
    turn = np.array([0.0, 0.0, rate])
    assert sweep_clearance(turn, robot, [obstacle], 10.0, half)[0, 0] < 0.0
    try:
        assert live.connected()
        for k in range(5):
            live.step(1.0 + 0.02 * k)
        (point,) = seen_from_camera(standing_task(), 1.5, [bottle])
        seen = jtp.clearing.obstacles.seen.bags
        for k, t in enumerate((1.08, 1.12)):
            live.pubs["detections"].publish(_objects_msg(t, [(point, "bottle", (0.2, 0.2))]))
            assert live.until(lambda: jtp.clearing.queued)
            for j in range(1, 4):  # placed at a joint state after it, its odometry come
                live.step(t + 0.01 * j)
            assert live.until(lambda k=k: len(seen) == 1 and seen[0].sightings == k + 1)
        assert not jtp.clearing.memory.bags  # not a bag
        (seen,) = jtp.clearing.obstacles_now()
        np.testing.assert_allclose(seen.xy, bottle[:2], atol=0.02)
        assert seen.radius == pytest.approx(0.1)
        reply = live.call("start")  # no bag: the search turns in place
        assert reply.success and jtp.clearing.state.value == "searching"
        t = 1.2
        while not live.got["cmd"] and t < 3.0:
            t += 0.1
            live.step(t)
        assert live.got["cmd"], "no cmd_vel while searching"
        sent = live.got["cmd"][-1]
        assert (sent.linear.x, sent.linear.y) != (0.0, 0.0) or sent.angular.z != rate
        assert live.until(lambda: int(live.status().get("walks_steered", "0")) > 0)
        # another class for the bags (gdc/target_type, as gdc takes it)
        types = live.probe.create_publisher(String, names.GDC_TARGET_TYPE, 10)
        assert live.until(lambda: types.get_subscription_count() > 0)
        types.publish(String(data="bottle"))
        assert live.until(lambda: jtp.bag_class == "bottle")
    finally:
        live.close()


def test_an_obstacle_the_footprint_already_overlaps_is_left_out_and_the_steer_is_kept():
    """In real time a misplaced obstacle 0.6 m inside the footprint held every turn at half
    speed, the side step flipping left and right: one the bare footprint overlaps is left out
    (counted), and a steered command is kept while it stays clear and within
    STEER_HYSTERESIS of the nearest (a farther one gives way to the nearest)."""
    monitor = ObstacleAvoidance()
    inside = Obstacle(5, np.array([AFTER_PLACE.x, AFTER_PLACE.y]), 0.1)  # under the torso
    turn = np.array([0.0, 0.0, -0.045])
    np.testing.assert_array_equal(monitor.command(turn, AFTER_PLACE, [inside], 0.0), turn)
    assert monitor.under == 1 and monitor.mode == ""
    # the toolbox case with it: steered round the toolbox alone
    robot = RobotPose(AFTER_PLACE.x, AFTER_PLACE.y, 1.6)  # turning after the place
    sent = monitor.command(turn, robot, [TOOLBOX, inside], 1.0)
    assert monitor.mode == "steer" and monitor.under == 1
    # a steer kept while clear and within STEER_HYSTERESIS of the nearest: the runner-up
    limits = LIMITS
    nominal = crawl_scaled(turn / limits)[0]
    half = tuple(h + ObstacleConfig().obstacle_margin for h in robot_footprint())
    options = crawl_scaled(CANDIDATES)
    sweep = sweep_clearance(options, robot, [TOOLBOX], ObstacleConfig().obstacle_horizon, half)
    clear = (sweep[:, 0] >= np.minimum(sweep[:, 1], 0.0)) & np.any(options != 0.0, axis=1)
    distance = np.linalg.norm((options - nominal) / limits, axis=1)
    order = np.flatnonzero(clear)[np.argsort(distance[clear])]
    np.testing.assert_allclose(sent, options[order[0]])
    near = [i for i in order[1:] if distance[i] <= distance[order[0]] + STEER_HYSTERESIS]
    far = [i for i in order[1:] if distance[i] > distance[order[0]] + STEER_HYSTERESIS]
    assert near and far
    for t, (runner_up, kept) in ((2.0, (near[0], True)), (3.0, (far[0], False))):
        monitor.mode, monitor.last_steer = "steer", options[runner_up].copy()
        again = monitor.command(turn, robot, [TOOLBOX], t)
        expected = options[runner_up] if kept else options[order[0]]
        np.testing.assert_allclose(again, expected)


def test_an_unchanged_command_is_answered_again_within_recheck_s():
    """jtp sends the walk's command every 20 ms tick and a steer took 7 ms squeezed
    (clearing_bench): the same command with the same obstacles gets the last answer for
    RECHECK_S, then it is checked again."""
    monitor = ObstacleAvoidance()
    robot = RobotPose(AFTER_PLACE.x, AFTER_PLACE.y, 1.6)
    turn = np.array([0.0, 0.0, -0.045])
    first = monitor.command(turn, robot, [TOOLBOX], 10.0)
    assert monitor.mode == "steer"
    moved = RobotPose(robot.x + 1.0, robot.y, robot.yaw)  # far from the toolbox now
    np.testing.assert_array_equal(monitor.command(turn, moved, [TOOLBOX], 10.1), first)
    np.testing.assert_array_equal(monitor.command(turn, moved, [TOOLBOX], 10.01 + RECHECK_S), turn)
    other = np.array([0.0, 0.0, -0.04])  # another command: checked at once (steered)
    assert monitor.command(other, robot, [TOOLBOX], 10.3)[2] != other[2]


def test_steering_that_gets_nowhere_lets_the_walk_through_after_blocked_timeout():
    """A real-time carry turned left and right in place round an obstacle for 10 min, every
    steered command clear and none getting anywhere. Steered for blocked_timeout with the base
    within STEER_PROGRESS_M of where it began: the walk's own command goes through for
    blocked_timeout; then, the base having moved, the monitor steers again."""
    from jtp_planner.obstacles import STEER_PROGRESS_M

    robot = RobotPose(0.0, 0.0, 0.0)
    ahead = [Obstacle(0, np.array([1.0, 0.0]), 0.15)]
    monitor = ObstacleAvoidance(ObstacleConfig(blocked_timeout=30.0))
    cmd = np.array([0.05, 0.0, 0.0])
    steered = monitor.command(cmd, robot, ahead, 10.0)
    assert monitor.mode == "steer" and not np.array_equal(steered, cmd)
    for t in np.arange(10.5, 40.0, 0.5):  # standing where it was, steering
        monitor.command(cmd, robot, ahead, float(t))
        assert monitor.mode == "steer", t
    np.testing.assert_array_equal(monitor.command(cmd, robot, ahead, 40.1), cmd)
    assert monitor.mode == "through" and monitor.let_through == 1
    assert "blocked_timeout" in monitor.note
    np.testing.assert_array_equal(monitor.command(cmd, robot, ahead, 69.0), cmd)  # still
    moved = RobotPose(0.0, STEER_PROGRESS_M + 0.05, 0.0)  # it got somewhere meanwhile
    monitor.command(cmd, moved, ahead, 70.2)
    assert monitor.mode == "steer" and monitor.let_through == 1
    for t in np.arange(70.5, 100.0, 0.5):  # steering, and the base moving on: no let-through
        monitor.command(cmd, RobotPose(0.0, moved.y - 0.006 * (t - 70.0), 0.0), ahead, float(t))
    monitor.command(cmd, RobotPose(0.0, 0.0, 0.0), ahead, 100.5)
    assert monitor.mode == "steer" and monitor.let_through == 1
