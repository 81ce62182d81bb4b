"""The bag memory and the choice of the next bag (jtp_planner.targets, issue 33), and the
detections placed in odom (jtp_planner.camera_in_odom): without ROS, property-based where the
claim is about any layout."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from jtp_planner.camera_in_odom import CameraInOdom
from jtp_planner.targets import BagMemory, BagState, ChoicePolicy, RobotPose, TargetsConfig
from quadruped_grasp import names
from quadruped_grasp.standing import standing_joint_positions

ORIGIN = RobotPose(0.0, 0.0, 0.0)


def separated_layouts(min_gap: float = 0.6):
    """2-5 bag positions on a 4 x 4 m floor, at least ``min_gap`` apart."""

    def far_apart(points):
        return all(
            math.dist(a, b) >= min_gap for i, a in enumerate(points) for b in points[i + 1 :]
        )

    point = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
    return st.lists(point, min_size=2, max_size=5).filter(far_apart)


@settings(max_examples=60, deadline=None)
@given(
    layout=separated_layouts(),
    noise=st.lists(st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05)), min_size=25),
    order=st.randoms(use_true_random=False),
)
def test_repeated_noisy_sightings_of_separated_bags_stay_one_bag_each(layout, noise, order):
    memory = BagMemory()
    truth = [np.array([x, y, 0.1]) for x, y in layout]
    ids_of: dict[int, set[int]] = {i: set() for i in range(len(truth))}
    k = 0
    for frame in range(5):
        seen = list(range(len(truth)))
        order.shuffle(seen)
        seen = seen[: 1 + frame % len(truth)]  # some frames show only some of the bags
        points = []
        for i in seen:
            dx, dy = noise[k % len(noise)]
            k += 1
            points.append(truth[i] + [dx, dy, 0.0])
        for i, bag_id in zip(seen, memory.observe(float(frame), points), strict=True):
            ids_of[i].add(bag_id)
    assert all(len(ids) == 1 for ids in ids_of.values()), ids_of
    assert len(memory.bags) == len(truth) == memory.bags_left
    for i, ids in ids_of.items():
        bag = memory.get(next(iter(ids)))
        assert np.linalg.norm(bag.position[:2] - truth[i][:2]) <= 0.05 * math.sqrt(2) + 1e-9


@settings(max_examples=40, deadline=None)
@given(
    heading=st.floats(-math.pi, math.pi),
    step=st.floats(0.005, 0.03),
    sightings=st.integers(10, 60),
)
def test_a_bag_seen_while_the_odometry_drifts_stays_one_bag(heading, step, sightings):
    """The odometry drifts ``step`` m per sighting in one direction (up to 1.8 m in all): the
    bag stays one, and its remembered place keeps within the radius of the newest sighting
    (with the plain mean of the sightings it lagged and the bag was remembered twice)."""
    memory = BagMemory()
    drift = step * np.array([math.cos(heading), math.sin(heading), 0.0])
    start = np.array([1.2, 0.3, 0.1])
    ids = {memory.observe(float(k), [start + k * drift])[0] for k in range(sightings)}
    assert len(ids) == 1 and len(memory.bags) == 1
    newest = start + (sightings - 1) * drift
    lag = np.linalg.norm(memory.bags[0].position[:2] - newest[:2])
    gain = memory.config.position_gain
    assert lag <= step * (1 - gain) / gain + 1e-9  # the steady lag of the weighted mean
    assert lag < memory.config.association_radius


@settings(max_examples=60, deadline=None)
@given(layout=separated_layouts())
def test_nearest_first_takes_the_nearest_bag_and_failures_move_on_to_the_next(layout):
    config = TargetsConfig(choice_policy=ChoicePolicy.NEAREST, max_failed_attempts=2)
    memory = BagMemory(config)
    memory.observe(0.0, [(x, y, 0.1) for x, y in layout])
    by_distance = sorted(memory.bags, key=lambda b: (math.hypot(*b.position[:2]), b.id))
    chosen = memory.next_target(ORIGIN, 0.0)
    assert chosen.id == by_distance[0].id
    memory.failed(chosen.id)
    assert memory.next_target(ORIGIN, 0.0).id == chosen.id  # one failure: tried again
    memory.failed(chosen.id)  # the second: skipped for another
    assert memory.get(chosen.id).state is BagState.SKIPPED
    second = memory.next_target(ORIGIN, 0.0)
    assert second.id == by_distance[1].id
    memory.picked(second.id)
    assert memory.bags_left == len(layout) - 2
    left = [b.id for b in by_distance[2:]]
    assert (memory.next_target(ORIGIN, 0.0) or None) == (memory.get(left[0]) if left else None)


def test_the_cost_prefers_a_bag_reachable_standing_and_one_seen_consistently():
    memory = BagMemory()  # cost policy
    side = (1.0 * math.cos(0.9), 1.0 * math.sin(0.9), 0.1)  # 1 m away, 0.9 rad off: a walk
    ahead = (1.3, 0.0, 0.1)  # farther, reachable without stepping (walk_to.should_walk)
    side_id, ahead_id = memory.observe(0.0, [side, ahead])
    assert not memory.reachable_standing(memory.get(side_id), ORIGIN)
    assert memory.reachable_standing(memory.get(ahead_id), ORIGIN)
    assert memory.next_target(ORIGIN, 0.0).id == ahead_id
    memory.config = TargetsConfig(choice_policy=ChoicePolicy.NEAREST)
    assert memory.next_target(ORIGIN, 0.0).id == side_id  # the baseline takes the nearer one
    # visibility: of two bags at the same distance, the one seen in every frame
    memory = BagMemory()
    left, right = (1.0, 0.3, 0.1), (1.0, -0.3, 0.1)
    memory.observe(0.0, [left, right])
    for t in (0.5, 1.0, 1.5):  # frames that show both places find only the right one
        memory.observe(t, [right], in_view=lambda p: True)
    left_bag, right_bag = memory.bags
    assert left_bag.misses == 3 and left_bag.state is BagState.LOST
    memory = BagMemory()
    memory.observe(0.0, [left, right])
    memory.observe(1.0, [right], in_view=lambda p: True)  # one miss: still a candidate
    assert memory.bags[0].state is BagState.SEEN
    assert memory.next_target(ORIGIN, 1.0).id == memory.bags[1].id


def test_a_lost_bag_seen_again_where_it_was_is_the_same_bag_with_its_misses_and_a_gone_one_is_not():
    """A bag the detector finds only now and then: dropped after its misses, and seen again
    near its place it is the same bag (its id, its misses in its cost), not a new one each
    time; a bag carried off and not placed (``gone``) seen there again is a new bag."""
    memory = BagMemory(TargetsConfig(drop_after_misses=3))
    flicker, steady = (1.0, 0.3, 0.1), (1.6, -0.3, 0.1)
    ids = set()
    for cycle in range(4):
        t = 10.0 * cycle
        ids.add(memory.observe(t, [flicker, steady])[0])
        for k in range(3):  # three frames that should show it and do not
            memory.observe(t + 1 + k, [steady], in_view=lambda p: True)
        assert memory.get(next(iter(ids))).state is BagState.LOST
    assert len(ids) == 1 and len(memory.bags) == 2
    bag = memory.get(next(iter(ids)))
    assert bag.missed_total == 12 and bag.sightings == 4
    memory.observe(50.0, [flicker, steady])
    assert bag.state is BagState.SEEN
    # its misses stay in its cost: more than the same bag never missed
    unmissed = dataclasses.replace(bag, missed_total=0)
    assert memory.cost(bag, ORIGIN, 50.0) > memory.cost(unmissed, ORIGIN, 50.0)
    bag.state = BagState.GONE
    (new_id,) = memory.observe(51.0, [flicker])
    assert new_id != bag.id and memory.get(new_id).state is BagState.SEEN


@settings(max_examples=40, deadline=None)
@given(misses=st.integers(0, 6), in_view=st.booleans())
def test_a_bag_is_dropped_only_after_frames_in_a_row_that_should_have_shown_it(misses, in_view):
    memory = BagMemory(TargetsConfig(drop_after_misses=3))
    (bag_id,) = memory.observe(0.0, [(1.0, 0.0, 0.1)])
    for k in range(misses):
        memory.observe(1.0 + k, [], in_view=lambda p: in_view)
    lost = in_view and misses >= 3
    assert (memory.get(bag_id).state is BagState.LOST) == lost
    assert memory.bags_left == (0 if lost else 1)
    # a bag not re-observed within confirm_within is not chosen (re-observation first)
    stale = 1.0 + misses + memory.config.confirm_within + 0.1
    assert memory.next_target(ORIGIN, stale) is None


def test_re_detection_resets_the_misses():
    memory = BagMemory(TargetsConfig(drop_after_misses=2))
    (bag_id,) = memory.observe(0.0, [(1.0, 0.0, 0.1)])
    for t in range(1, 8):
        shown = [(1.02, 0.01, 0.1)] if t % 2 == 0 else []
        memory.observe(float(t), shown, in_view=lambda p: True)
    assert memory.get(bag_id).state is BagState.SEEN and memory.get(bag_id).sightings == 4


def test_detections_are_placed_in_odom_and_back_and_the_view_test_agrees():
    camera = CameraInOdom()
    pose = standing_joint_positions()
    camera.add_joints(1.0, list(pose), list(pose.values()))
    yaw = 0.4
    quat = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    camera.add_odom(1.0, (2.0, -1.0, 0.6), quat)
    odom_T_opt = camera.odom_T_optical(1.0, names.CAMERA_OPTICAL_FRAME)
    assert odom_T_opt is not None
    (ahead,) = camera.place(odom_T_opt, [(0.0, 0.0, 1.2)])  # on the optical axis, 1.2 m out
    visible = camera.in_view(odom_T_opt)
    assert visible(ahead)
    behind = np.asarray(odom_T_opt.act(np.array([0.0, 0.0, -1.0])))
    aside = np.asarray(odom_T_opt.act(np.array([2.0, 0.0, 1.0])))  # far outside the image
    assert not visible(behind) and not visible(aside)
    # a bag held in the jaw, 0.25 m from the camera, is not one more bag on the floor
    assert camera.place(odom_T_opt, [(0.0, 0.05, 0.25)]) == []
    # back in arm_base_link: the same point as eq. 12's FK gives from the optical frame
    from quadruped_grasp.robot_model import RobotModel

    robot = camera.robot
    q = robot.q_from_joints(pose)
    mount = camera.frames.mount(names.CAMERA_OPTICAL_FRAME)
    arm_T_opt = robot.relative_pose(q, names.ARM_BASE_FRAME, mount.parent) * mount.parent_T_frame
    np.testing.assert_allclose(camera.to_arm_base(ahead), arm_T_opt.act(np.array([0, 0, 1.2])))
    assert isinstance(robot, RobotModel)
    heading = camera.robot_pose()
    assert math.isclose(heading.yaw, yaw, abs_tol=1e-9) and (heading.x, heading.y) == (2.0, -1.0)
    # no odometry near the stamp: not placed
    assert camera.odom_T_optical(5.0, names.CAMERA_OPTICAL_FRAME) is None
