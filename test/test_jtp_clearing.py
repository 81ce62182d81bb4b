"""Clearing bags as a task a user drives (issue 33): the ROS-free task (jtp_planner.clearing)
and, through live nodes, jtp/clear/start, jtp/clear/abort and jtp/clear/status, and jtp's
choice steering gdc's target (gdc/selection) with several bags in view."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_helpers import active, spin_until
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from test_gdc_detections import K, SquareDetector, expected_points, scene
from trajectory_msgs.msg import JointTrajectory
from vision_msgs.msg import Detection3D, Detection3DArray, ObjectHypothesisWithPose

from des_lgcnn_grasp.gdc_node import GdcNode
from jtp_planner.clearing import (
    BAG_LAYER_M,
    DROP_SLOTS,
    SEEN_BAG_HEIGHT,
    SLOT_LAYERS,
    Clearing,
    ClearingConfig,
    ClearingState,
    Decision,
)
from jtp_planner.jtp_node import JtpNode
from jtp_planner.targets import BagState, ChoicePolicy, TargetsConfig
from quadruped_grasp import names
from quadruped_grasp.ros.camera_info import camera_info_msg
from quadruped_grasp.ros.image_conversion import numpy_to_image
from quadruped_grasp.ros.qos import LATCHED
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.wire import Phase, RejectionKind
from quadruped_grasp.world_model import (
    DROP_BOX_HALF_SIZE,
    DROP_BOX_WALL_M,
    MAX_CLEAR_BAGS,
    target_half_size,
)

OPTICAL = names.CAMERA_OPTICAL_FRAME
# gdc's frame: the bigger bag (gdc's best score) is the farther one, a distractor beside them
TWO_BAGS = ((6, 28, 12, 0.9, "supply_bag"), (40, 4, 14, 1.3, "supply_bag"), (24, 30, 8, 1.0, "box"))


def standing_task(config: TargetsConfig | None = None, search_time: float = 0.0) -> Clearing:
    """A task whose robot stands at the odom origin, facing +x (the joint and odometry
    history: the 2 s up to 3 s); no search unless ``search_time``."""
    task = Clearing(config or TargetsConfig(), clearing=ClearingConfig(search_time=search_time))
    stand_until(task, 0.0, 3.0)
    return task


def stand_until(task: Clearing, start: float, until: float) -> None:
    """The robot stood on from ``start`` to ``until`` (joint states and odometry)."""
    pose = standing_joint_positions()
    for t in np.arange(start, until + 0.01, 0.1):
        task.camera.add_joints(float(t), list(pose), list(pose.values()))
        task.camera.add_odom(float(t), (0.0, 0.0, 0.6), (0.0, 0.0, 0.0, 1.0))


def seen_from_camera(task: Clearing, stamp: float, bags_odom) -> list[np.ndarray]:
    """Where gdc's optical frame sees points of odom."""
    inverse = task.camera.odom_T_optical(stamp, OPTICAL).inverse()
    return [np.asarray(inverse.act(np.asarray(p, dtype=float))) for p in bags_odom]


# in view of the standing camera (the test below checks it), 0.3 m apart and more
NEAR, FAR = (1.05, 0.12, 0.05), (1.35, -0.2, 0.05)


def test_start_picks_by_the_choice_counts_the_outcome_and_moves_on_after_two_failures():
    task = standing_task(TargetsConfig(choice_policy=ChoicePolicy.NEAREST))
    assert task.start(0.0).stop and task.state is ClearingState.NO_BAG  # nothing seen yet
    visible = task.camera.in_view(task.camera.odom_T_optical(1.5, OPTICAL))
    assert visible(np.array(NEAR)) and visible(np.array(FAR))
    task.on_detections(1.5, OPTICAL, seen_from_camera(task, 1.5, [FAR, NEAR]))
    near, far = sorted(task.memory.bags, key=lambda b: b.position[0])
    np.testing.assert_allclose(near.position, NEAR, atol=1e-9)
    first = task.start(1.0)
    assert first.grasp and task.target is near and task.state is ClearingState.PICKING
    np.testing.assert_allclose(task.selection(), task.camera.to_arm_base(NEAR, SEEN_BAG_HEIGHT))
    assert not task.start(1.0).grasp  # one pick at a time
    # the first failure tries the same bag again, the second another
    assert task.on_phase(Phase.FAILED, 2.0).grasp and task.target is near
    assert task.on_phase(Phase.FAILED, 3.0).grasp and task.target is far
    assert near.state is BagState.SKIPPED
    status = task.status(Phase.APPROACH)
    assert status["target"] == str(far.id) and status["bags_left"] == "1"
    assert status["skipped"] == "1" and status["mode"] == "clearing"
    assert task.on_phase(Phase.DONE, 4.0).message.startswith(f"bag {far.id} picked")
    assert far.state is BagState.PICKED and task.state is ClearingState.CARRYING
    assert task.selection() is None and task.status(Phase.DONE)["bags_left"] == "0"
    # the first slot, the robot at the odom origin
    first = (-1.4 + DROP_SLOTS[0][0], 1.4 + DROP_SLOTS[0][1], 0.0, DROP_SLOTS[0][3])
    np.testing.assert_allclose(task.drop_box(), first, atol=1e-12)
    assert not task.start(4.0).grasp  # carrying: one bag at a time
    done = task.on_phase(Phase.PLACED, 5.0)  # in the box: the next, and none is left
    assert done.stop and "no bag left" in done.message and task.state is ClearingState.NO_BAG
    assert task.status(Phase.PLACED)["placed"] == "1" and task.drop_box() is None


def test_a_chosen_bag_not_re_detected_where_it_should_be_is_dropped_for_another():
    task = standing_task()
    task.on_detections(1.5, OPTICAL, seen_from_camera(task, 1.5, [NEAR, FAR]))
    task.start(1.5)
    chosen = task.target
    other = FAR if chosen.position[0] < 1.2 else NEAR
    decisions = [
        task.on_detections(t, OPTICAL, seen_from_camera(task, t, [other])) for t in (2.0, 2.5, 3.0)
    ]
    assert chosen.state is BagState.LOST
    assert decisions[-1].grasp and task.target is not chosen
    np.testing.assert_allclose(task.target.position, other, atol=1e-9)
    assert task.abort().stop and task.state is ClearingState.ABORTED
    assert task.status(Phase.IDLE)["state"] == "aborted" and task.selection() is None
    assert not task.abort().stop  # nothing left to abort


def test_a_bag_the_detector_finds_now_and_then_is_not_chosen_and_dropped_again_and_again():
    """The only bag left, found one frame in four (clear seed 7: chosen and dropped every
    second, the search turn and the walk to it taking turns, until the robot fell). Dropped
    once, one sighting no longer makes it the target: two in a row do, and dropped again
    while chosen (its second failed attempt) it is skipped."""
    task = standing_task(search_time=100.0)
    assert task.start(1.0).stop and task.state is ClearingState.SEARCHING
    choices, t = 0, 1.5

    def frame(shown: bool) -> None:
        nonlocal choices, t
        t += 0.5
        stand_until(task, t - 0.4, t + 0.1)
        d = task.on_detections(t, OPTICAL, seen_from_camera(task, t, [NEAR] if shown else []))
        choices += int(d.grasp)

    for _ in range(6):  # seen once, then three frames that should show it do not
        for shown in (True, False, False, False):
            frame(shown)
    (bag,) = task.memory.bags
    assert choices == 1 and bag.failed_attempts == 1 and task.state is ClearingState.SEARCHING
    for shown in (True, True):  # two in a row: chosen again
        frame(shown)
    assert choices == 2 and task.target is bag
    for shown in (False, False, False):  # and dropped again: skipped
        frame(shown)
    assert bag.state is BagState.SKIPPED and task.state is ClearingState.SEARCHING
    for _ in range(4):
        for shown in (True, True, False):
            frame(shown)
    assert choices == 2 and task.status(Phase.IDLE)["skipped"] == "1"


def test_with_no_bag_to_choose_the_robot_turns_in_place_to_search_then_gives_up():
    task = standing_task(search_time=20.0)
    first = task.start(1.0)  # nothing seen yet: a search, the planner not armed
    assert first.stop and not first.grasp and task.state is ClearingState.SEARCHING
    np.testing.assert_allclose(task.search_velocity(), (0.0, 0.0, task.clearing.search_rate))
    assert task.status(Phase.IDLE)["state"] == "searching"
    assert task.start(2.0).message == "already searching for bags"
    assert task.tick(20.9) == Decision()  # still searching
    found = task.on_detections(2.5, OPTICAL, seen_from_camera(task, 2.5, [FAR]))
    assert found.grasp and task.state is ClearingState.PICKING, found.message
    assert task.search_velocity() is None
    np.testing.assert_allclose(task.target.position, FAR, atol=1e-9)
    # the bag picked and placed, none left: a new search of its own length, then the end
    task.on_phase(Phase.DONE, 10.0)
    again = task.on_phase(Phase.PLACED, 30.0)
    assert again.stop and task.state is ClearingState.SEARCHING and task.search_since == 30.0
    assert task.tick(49.0) == Decision()
    end = task.tick(50.0)
    assert end.stop and task.state is ClearingState.NO_BAG and task.search_velocity() is None
    assert "no bag left" in end.message
    # and an operator's abort stops a search
    task.start(60.0)
    assert task.state is ClearingState.SEARCHING
    assert task.abort().stop and task.state is ClearingState.ABORTED


def test_a_start_before_the_first_joint_state_is_refused_not_a_search_ended_at_once():
    """In real time jtp/clear/start came with odometry but before jtp's first joint state: the
    search began at -inf and its first tick ended clearing ("searched 25 s ... no bag left"
    0.7 s after the start)."""
    task = standing_task(search_time=25.0)
    refused = task.start(-math.inf)
    assert refused.stop and not refused.grasp and "no joint state yet" in refused.message
    assert task.state is not ClearingState.SEARCHING and task.started is None
    assert task.start(3.0).stop and task.state is ClearingState.SEARCHING
    assert task.tick(3.1) == Decision() and task.state is ClearingState.SEARCHING
    task.search_since = -math.inf  # however it got there, a search lasts search_time from now
    assert task.tick(4.0) == Decision() and task.tick(28.9) == Decision()
    assert task.tick(29.0).stop and task.state is ClearingState.NO_BAG


def test_the_bag_being_grasped_is_not_dropped_for_a_missed_detection():
    """Close up gdc's whole-frame search may miss the bag the jaw is closing on: while the
    planner grasps it the memory counts no misses (in MuJoCo clear seed 7 two bags were dropped
    mid-approach that way); walking to it, the misses count."""
    task = standing_task()
    task.on_detections(1.5, OPTICAL, seen_from_camera(task, 1.5, [NEAR, FAR]))
    task.start(1.5)
    chosen = task.target
    other = FAR if chosen.position[0] < 1.2 else NEAR
    task.on_phase(Phase.APPROACH, 1.6)
    for t in (2.0, 2.5, 3.0):
        task.on_detections(t, OPTICAL, seen_from_camera(task, t, [other]))
    assert chosen.state is BagState.SEEN and chosen.misses == 0 and task.target is chosen
    task.on_phase(Phase.WALK, 3.0)  # a walk again (a retreat that walks): misses count
    stand_until(task, 3.0, 4.5)
    for t in (3.5, 4.0, 4.5):
        task.on_detections(t, OPTICAL, seen_from_camera(task, t, [other]))
    assert chosen.state is BagState.LOST and task.target is not chosen


def test_a_lost_target_falls_back_on_the_remembered_bags():
    """The chosen bag lost while no other was seen within confirm_within: the choice takes a
    remembered one (its place is where the robot walks to see it again), not 'nothing left'."""
    task = standing_task(TargetsConfig(confirm_within=0.4))
    behind = (-1.2, 0.4, 0.05)  # seen earlier, out of the standing camera's view
    assert not task.camera.in_view(task.camera.odom_T_optical(1.5, OPTICAL))(np.array(behind))
    task.memory.observe(0.5, [behind])
    task.on_detections(1.5, OPTICAL, seen_from_camera(task, 1.5, [NEAR]))
    task.start(1.5)
    np.testing.assert_allclose(task.target.position, NEAR, atol=1e-9)
    decisions = [task.on_detections(t, OPTICAL, []) for t in (2.0, 2.5, 3.0)]
    chosen = next(d for d in decisions if d.grasp or d.stop)
    assert chosen.grasp and task.state is ClearingState.PICKING, chosen.message
    np.testing.assert_allclose(task.target.position, behind, atol=1e-9)
    assert task.look_at(3.0 + task.walk.target_timeout + 0.1) is not None  # walk to see it


def test_gdc_s_poses_of_the_chosen_bag_hold_off_the_look_until_they_stop():
    """The chosen bag unseen by the memory (its detection not matched to it) while gdc sends
    gated poses of it: no look (its point would shadow gdc's poses); the poses stopped for
    target_timeout: the look again. A new choice forgets the reports."""
    task = standing_task(TargetsConfig(confirm_within=0.4))
    task.on_detections(1.0, OPTICAL, seen_from_camera(task, 1.0, [FAR]))
    assert task.start(1.0).grasp
    timeout = task.walk.target_timeout
    assert task.look_at(1.0 + timeout + 0.1) is not None
    task.report(1.0 + timeout)  # gdc's pose, stamped before the tick that handles it
    assert task.look_at(1.0 + timeout + 0.1) is None
    assert task.look_at(1.0 + 2 * timeout - 0.01) is None
    assert task.look_at(1.0 + 2 * timeout + 0.01) is not None
    task.report(math.nan)  # not a stamp: nothing
    assert task.look_at(1.0 + 2 * timeout + 0.01) is not None
    task.report(5.0)
    task.abort()
    task.report(9.0)  # not picking: not kept
    assert task.reported == 5.0
    stand_until(task, 3.1, 10.0)
    task.on_detections(10.0, OPTICAL, seen_from_camera(task, 10.0, [FAR]))
    assert task.start(10.0).grasp and task.reported == -math.inf


def test_a_chosen_bag_unseen_for_unseen_limit_is_a_failed_attempt_and_the_next_is_chosen():
    """Whatever keeps the chosen bag from view (a look that cannot see it), after unseen_limit
    of joint-state time with neither a sighting nor a gdc pose of it the robot moves on: a
    failed attempt (the second skips the bag). Not while the planner grasps it."""
    task = Clearing(
        TargetsConfig(confirm_within=0.4),
        clearing=ClearingConfig(search_time=0.0, unseen_limit=20.0),
    )
    stand_until(task, 0.0, 3.0)
    task.on_detections(1.0, OPTICAL, seen_from_camera(task, 1.0, [NEAR, FAR]))
    assert task.start(1.0).grasp
    first = task.target
    assert task.tick(20.9) == Decision()  # within the limit
    task.report(15.0)  # gdc's pose of it: seen then
    assert task.tick(34.0) == Decision()
    task.on_phase(Phase.APPROACH, 34.0)  # grasping: no limit
    assert task.grasping and task.tick(80.0) == Decision()
    task.on_phase(Phase.FAILED, 80.0, RejectionKind.UNREACHABLE)  # a failed pick: chosen again
    assert first.failed_attempts == 1
    again = task.target
    moved_on = task.tick(80.0 + 20.1)
    assert moved_on.grasp and "unseen for 20 s" in moved_on.message, moved_on
    assert again.failed_attempts >= 1 and task.state is ClearingState.PICKING
    assert task.chosen_at == 100.1
    task.tick(5.0)  # time went back (a reset): counted from then
    assert task.chosen_at == 5.0 and task.tick(24.0) == Decision()


def test_out_of_view_says_when_a_look_must_move_the_camera():
    """The remembered place on the floor under the robot: in the standing camera's view (a
    bag 1 m ahead) or not (0.7 m ahead, below the image; behind the robot)."""
    for place, hidden in (((1.05, 0.12, 0.05), False), ((0.7, 0.2, 0.05), True)):
        task = standing_task(TargetsConfig(confirm_within=5.0))
        task.memory.observe(1.0, [place])
        assert task.start(1.0).grasp
        assert task.out_of_view(2.0) is hidden, place
        task.target.position = np.array([*place[:2], -0.9])  # the odometry drifted in height
        assert task.out_of_view(2.0) is hidden, place
    task.abort()
    assert not task.out_of_view(2.0)  # nothing chosen


def test_one_start_clears_every_bag_carrying_each_to_the_box_with_a_drop_and_a_time_limit():
    """After a place the next bag is chosen from the memory even when not seen recently (the
    robot at the box faces away), and its remembered place is where to look; a bag dropped
    while carried is forgotten (a drop), bags seen in the box are not remembered, and no pick
    starts after clear_time_limit."""
    from jtp_planner.clearing import ClearingConfig

    task = Clearing(
        TargetsConfig(),
        clearing=ClearingConfig(
            drop_box_x=1.3, drop_box_y=0.75, clear_time_limit=100.0, search_time=0.0
        ),
    )
    stand_until(task, 0.0, 3.0)
    in_box = (1.35, 0.7, 0.05)
    task.on_detections(1.5, OPTICAL, seen_from_camera(task, 1.5, [NEAR, FAR, in_box]))
    assert len(task.memory.bags) == 2  # the one in the box is not remembered
    first = task.start(1.5)
    assert first.grasp and task.started == 1.5
    a = task.target
    assert task.look_at(1.5) is None  # just seen
    for angle, phase in ((0.1, Phase.APPROACH), (0.9, Phase.APPROACH), (0.1, Phase.WALK)):
        task.count_view(phase, angle, half_fov=0.5)  # jtp's ticks: approach ones only
    assert task.status(Phase.APPROACH)["approach_ticks"] == "2"
    assert task.status(Phase.APPROACH)["approach_in_view"] == "1"
    task.on_phase(Phase.DONE, 20.0)
    assert task.state is ClearingState.CARRYING and task.picks == 1
    task.on_detections(2.0, OPTICAL, seen_from_camera(task, 2.0, [(0.9, -0.4, 0.05)]))
    assert len(task.memory.bags) == 2  # carrying: the camera sees the held bag, not the floor
    slot = (1.3 + DROP_SLOTS[0][0], 0.75 + DROP_SLOTS[0][1], 0.0, DROP_SLOTS[0][3])
    np.testing.assert_allclose(task.drop_box(), slot, atol=1e-12)
    nxt = task.on_phase(Phase.PLACED, 40.0)  # 38 s after the last sighting: remembered
    assert nxt.grasp and task.target is not a and task.placed == 1
    b = task.target
    np.testing.assert_allclose(
        task.look_at(40.0), task.camera.to_arm_base(b.position, SEEN_BAG_HEIGHT)
    )
    status = task.status(Phase.APPROACH, bag_mass=0.98)
    assert status["placed"] == "1" and status["bag_mass_kg"] == "0.98"
    task.on_phase(Phase.DONE, 60.0)
    dropped = task.on_phase(Phase.FAILED, 70.0, RejectionKind.TARGET_LOST)  # the bag fell
    assert task.drops == 1 and task.place_failures == 0 and b.state is BagState.GONE
    assert dropped.stop and task.state is ClearingState.NO_BAG  # nothing left to choose
    # seen again where it fell: a new bag, picked; after the time limit no new pick
    stand_until(task, 3.1, 89.0)
    task.on_detections(89.0, OPTICAL, seen_from_camera(task, 89.0, [FAR]))
    assert task.start(90.0).grasp and task.target.id not in (a.id, b.id)
    task.on_phase(Phase.DONE, 150.0)
    up = task.on_phase(Phase.PLACED, 200.0)
    assert up.stop and task.state is ClearingState.TIME_UP and task.placed == 2
    assert task.status(Phase.PLACED)["drops"] == "1"
    assert task.status(Phase.PLACED)["place_failures"] == "0"
    assert task.drop_box() is None and task.look_at(200.0) is None


def footprint(u: float, v: float, axis: float) -> np.ndarray:
    """The corners of a supply bag's footprint (0.25 x 0.15 m) centred at (u, v), its long
    axis along ``axis``."""
    half = np.array(target_half_size()[:2])
    c, s = math.cos(axis), math.sin(axis)
    corners = np.array([(1, 1), (1, -1), (-1, -1), (-1, 1)]) * half
    return corners @ np.array([[c, s], [-s, c]]) + (u, v)


def test_the_drop_slots_fit_every_bag_of_a_clear_world_below_the_rim():
    """The slots as the bags lie in the box: every footprint inside the walls by 3 cm, the
    bags of one layer apart, each bag of the upper layer over bags of the floor, and each of
    the clear world's bags with its centre below the walls' top (the record's in-the-box
    test, ``grasp_eval.clearing_record.in_drop_box``); the fifth slot on a third layer failed
    this by construction."""
    inner = np.array(DROP_BOX_HALF_SIZE[:2]) - 2 * DROP_BOX_WALL_M
    half_height = target_half_size()[2]
    shapes = [(footprint(u, v, axis), layer) for u, v, layer, axis in DROP_SLOTS]
    for corners, _ in shapes:
        assert np.all(np.abs(corners) <= inner - 0.03), corners
    for k in range(MAX_CLEAR_BAGS):
        layer = DROP_SLOTS[k % len(DROP_SLOTS)][2]
        centre_z = 2 * DROP_BOX_WALL_M + half_height + layer * BAG_LAYER_M
        assert centre_z < 2 * DROP_BOX_HALF_SIZE[2], (k, centre_z)
    for i, (a, la) in enumerate(shapes):
        for b, lb in shapes[i + 1 :]:
            if la == lb:  # separated along one of the two rectangles' axes
                axes = [a[1] - a[0], a[3] - a[0], b[1] - b[0], b[3] - b[0]]
                assert any(
                    (a @ n).max() < (b @ n).min() or (b @ n).max() < (a @ n).min() for n in axes
                ), (a, b)
    floor = [corners for corners, layer in shapes if layer == 0]
    for u, v, layer, _ in DROP_SLOTS:
        if layer == 1:  # its centre over a bag of the floor (or between two side by side)
            lo = np.min([c.min(axis=0) for c in floor if c[:, 0].min() <= u <= c[:, 0].max()], 0)
            hi = np.max([c.max(axis=0) for c in floor if c[:, 0].min() <= u <= c[:, 0].max()], 0)
            assert np.all(lo <= (u, v)) and np.all((u, v) <= hi), (u, v)


def test_each_bag_goes_to_the_next_slot_of_the_drop_box():
    """The slots in turn, the upper layer released one layer higher, then the slots again
    higher; they turn with the box's heading and are given in base_link as the robot stands,
    the bag's long axis too (modulo pi)."""
    task = standing_task()
    task.state = ClearingState.CARRYING
    rows = []
    for k in range(len(DROP_SLOTS) + 1):
        task.placed = k
        rows.append(task.drop_slot())
    offsets = [(round(p[0] + 1.4, 3), round(p[1] - 1.4, 3)) for p, _, _ in rows]
    assert offsets == [(u, v) for u, v, _, _ in DROP_SLOTS] + [DROP_SLOTS[0][:2]]
    lifts = [layer * BAG_LAYER_M for _, _, layer, _ in DROP_SLOTS] + [SLOT_LAYERS * BAG_LAYER_M]
    assert [lift for _, lift, _ in rows] == pytest.approx(lifts)
    assert [axis for _, _, axis in rows] == pytest.approx([s[3] for s in DROP_SLOTS] + [0.0])
    turned = Clearing(clearing=ClearingConfig(drop_box_yaw=math.pi / 2))
    turned.placed = 2
    point, _, axis = turned.drop_slot()
    np.testing.assert_allclose(point, (-1.4 - DROP_SLOTS[2][1], 1.4 + DROP_SLOTS[2][0]), atol=1e-9)
    assert axis == pytest.approx(math.pi / 2 + DROP_SLOTS[2][3])
    task.placed = 2  # in base_link: the robot at the odom origin facing +x
    slot = (-1.4 + DROP_SLOTS[2][0], 1.4 + DROP_SLOTS[2][1], 0.0, -math.pi / 2)
    np.testing.assert_allclose(task.drop_box(), slot, atol=1e-12)


def test_a_carry_that_fails_with_the_bag_held_is_a_place_failure_not_a_drop():
    """The box out of the arm's reach fails the carry (``unreachable``) with the bag still in
    the jaw: counted as a place failure, the bag forgotten as after a drop (seen again, a new
    one), and the next bag chosen."""
    task = standing_task()
    task.on_detections(1.5, OPTICAL, seen_from_camera(task, 1.5, [NEAR, FAR]))
    assert task.start(1.5).grasp
    a = task.target
    task.on_phase(Phase.DONE, 20.0)
    assert task.state is ClearingState.CARRYING
    nxt = task.on_phase(Phase.FAILED, 40.0, RejectionKind.UNREACHABLE)
    assert task.place_failures == 1 and task.drops == 0 and a.state is BagState.GONE
    assert nxt.grasp and task.target is not a and "held" in nxt.message
    status = task.status(Phase.APPROACH)
    assert status["place_failures"] == "1" and status["drops"] == "0"


def test_poses_farther_than_the_gate_from_the_chosen_bag_are_another_bag_s():
    task = standing_task()
    task.on_detections(1.5, OPTICAL, seen_from_camera(task, 1.5, [NEAR, FAR]))
    assert task.off_target(np.array([0.7, 0.0, -0.3])) is None  # nothing chosen: no gate
    assert task.start(1.5).grasp and task.target is not None
    chosen = task.selection()
    radius = task.memory.config.pose_gate_radius
    assert task.off_target(chosen + [0.8 * radius, 0.0, 0.2]) is None
    why = task.off_target(chosen + [0.0, 1.2 * radius, 0.0])
    assert why is not None and f"bag {task.target.id}" in why
    assert task.off_target(np.array([np.nan, 0.0, 0.0])) is None  # the planner rejects it
    off = standing_task(TargetsConfig(pose_gate_radius=0.0))
    off.on_detections(1.5, OPTICAL, seen_from_camera(off, 1.5, [NEAR]))
    assert off.start(1.5).grasp and off.off_target(off.selection() + [5.0, 0, 0]) is None


def test_detections_are_placed_at_the_joint_state_after_them_in_stamp_order():
    """The memory changes only at a joint state's tick: queued detections are placed at the
    first state stamped after them once the odometry of their stamp has come, in stamp order,
    so two arrival orders give the same memory (lockstep's determinism)."""
    frames = [(1.5, [NEAR]), (1.6, [FAR]), (1.7, [NEAR, FAR])]
    memories = []
    for order in (frames, frames[::-1]):
        task = Clearing(TargetsConfig())
        stand_until(task, 0.0, 1.55)
        for stamp, bags in order:
            task.queue_detections(stamp, OPTICAL, seen_from_camera(standing_task(), stamp, bags))
        assert task.apply_due(1.5) == [] and not task.memory.bags  # none stamped before
        task.apply_due(1.58)  # 1.5 (its odometry came); 1.6: no odometry yet, it waits
        assert [b.sightings for b in task.memory.bags] == [1] and len(task.queued) == 2
        stand_until(task, 1.6, 3.0)
        task.apply_due(1.72)
        assert not task.queued
        memories.append([(b.id, tuple(b.position), b.sightings) for b in task.memory.bags])
    assert memories[0] == memories[1] and len(memories[0]) == 2
    late = Clearing(TargetsConfig())
    late.queue_detections(9.0, OPTICAL, [])  # from before a reset (time went back)
    late.apply_due(1.0)
    assert not late.queued


# --- through live nodes --------------------------------------------------------------------
def _state_msg(t: float) -> JointState:
    pose = standing_joint_positions()
    msg = JointState()
    msg.header.stamp = rclpy.time.Time(seconds=t).to_msg()
    msg.name = list(names.ALL_JOINTS)
    msg.position = [pose[j] for j in names.ALL_JOINTS]
    return msg


def _odom_msg(t: float) -> Odometry:
    msg = Odometry()
    msg.header.stamp = rclpy.time.Time(seconds=t).to_msg()
    msg.header.frame_id, msg.child_frame_id = names.ODOM_FRAME, names.BASE_FRAME
    msg.pose.pose.position.z = 0.6
    msg.pose.pose.orientation.w = 1.0
    return msg


def _detections_msg(t: float, points) -> Detection3DArray:
    msg = Detection3DArray()
    msg.header.stamp = rclpy.time.Time(seconds=t).to_msg()
    msg.header.frame_id = OPTICAL
    for p in points:
        det = Detection3D()
        hyp = ObjectHypothesisWithPose()
        hyp.hypothesis.class_id, hyp.hypothesis.score = "supply_bag", 0.9
        hyp.pose.pose.position.x, hyp.pose.pose.position.y, hyp.pose.pose.position.z = map(float, p)
        det.results.append(hyp)
        msg.detections.append(det)
    return msg


def _status(msg: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.values}


def requested_jtp(context) -> JtpNode:
    """An active jtp that grasps only on request, choosing the nearest bag (the baseline)."""
    overrides = [Parameter("auto_start", value=False), Parameter("choice_policy", value="nearest")]
    return active(JtpNode(context=context, parameter_overrides=overrides))


def probe_beside(context, *nodes) -> tuple[Node, SingleThreadedExecutor]:
    """A probe node and one executor spinning it with ``nodes``."""
    probe = Node("probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    for n in (*nodes, probe):
        executor.add_node(n)
    return probe, executor


class LiveClearing:
    """A probe beside a live jtp: what it publishes (arm trajectories, the clearing status,
    gdc/selection, the phase, cmd_vel), publishers of its inputs and the clearing services."""

    def __init__(self, context, jtp: JtpNode):
        from geometry_msgs.msg import Twist

        self.jtp = jtp
        self.probe, self.executor = probe_beside(context, jtp)
        self.got: dict[str, list] = {k: [] for k in ("arm", "status", "selection", "phase", "cmd")}
        for msg_type, topic, key, qos in (
            (JointTrajectory, names.ARM_TRAJECTORY, "arm", 10),
            (DiagnosticStatus, names.JTP_CLEAR_STATUS, "status", LATCHED),
            (PointStamped, names.GDC_SELECTION, "selection", 10),
            (String, names.JTP_PHASE, "phase", LATCHED),
            (Twist, names.CMD_VEL, "cmd", 10),
        ):
            self.probe.create_subscription(msg_type, topic, self.got[key].append, qos)
        self.pubs = {
            k: self.probe.create_publisher(msg_type, topic, 10)
            for k, msg_type, topic in (
                ("state", JointState, names.JOINT_STATES),
                ("odom", Odometry, names.ODOM),
                ("detections", Detection3DArray, names.GDC_DETECTIONS),
                ("pose", PoseStamped, names.GDC_GRASP_POSE),
            )
        }
        self.clients = {
            k: self.probe.create_client(Trigger, name)
            for k, name in (("start", names.JTP_CLEAR_START), ("abort", names.JTP_CLEAR_ABORT))
        }

    def until(self, condition, timeout: float = 5.0) -> bool:
        return spin_until(self.probe, self.executor, condition, timeout)

    def connected(self) -> bool:
        return self.until(lambda: all(p.get_subscription_count() > 0 for p in self.pubs.values()))

    def call(self, kind: str) -> Trigger.Response:
        assert self.until(self.clients[kind].service_is_ready, 10)
        future = self.clients[kind].call_async(Trigger.Request())
        assert self.until(future.done, 10)
        return future.result()

    def step(self, t: float, state: JointState | None = None) -> None:
        """Odometry and a joint state at ``t`` (standing, unless ``state``), then a spin."""
        self.pubs["odom"].publish(_odom_msg(t))
        self.pubs["state"].publish(state or _state_msg(t))
        self.until(lambda: False, 0.05)

    def status(self) -> dict[str, str]:
        return _status(self.got["status"][-1]) if self.got["status"] else {}

    def see_two_bags(self, step) -> None:
        """gdc reports NEAR and FAR (stamped 1.08 s); jtp places them at the joint state after
        (``step``: publishes one at a time), not before."""
        jtp = self.jtp
        seen = seen_from_camera(standing_task(), 1.5, [NEAR, FAR])
        self.pubs["detections"].publish(_detections_msg(1.08, seen))
        assert self.until(lambda: jtp.clearing.queued)
        assert not jtp.clearing.memory.bags  # placed at the next joint state, not before
        step(1.09)
        assert self.until(lambda: len(jtp.clearing.memory.bags) == 2)

    def start_on_one_bag(self, place) -> float:
        """Connected, standing, gdc reports one bag at ``place`` (odom, stamped 1.08 s), then
        jtp/clear/start chooses it; the joint-state time to go on from."""
        assert self.connected()
        for k in range(5):
            self.step(1.0 + 0.02 * k)
        seen = seen_from_camera(standing_task(), 1.5, [place])
        self.pubs["detections"].publish(_detections_msg(1.08, seen))
        assert self.until(lambda: self.jtp.clearing.queued)
        self.step(1.09)
        assert self.until(lambda: len(self.jtp.clearing.memory.bags) == 1)
        assert self.call("start").success
        return 1.1

    def close(self) -> None:
        self.executor.shutdown()
        self.jtp.destroy_node()
        self.probe.destroy_node()


@pytest.mark.ros
def test_start_abort_and_status_through_the_live_node(rclpy_context):
    """auto_start false: jtp/clear/start chooses a remembered bag, sends it to gdc and arms the
    planner (a grasp pose is planned on); jtp/clear/abort holds the arm where it is and no
    pose is planned on until the next start; the status says each step."""
    jtp = requested_jtp(rclpy_context)
    live = LiveClearing(rclpy_context, jtp)
    probe, executor, got, pubs = live.probe, live.executor, live.got, live.pubs
    call, step = live.call, live.step

    from test_jtp_node import grasp_msg

    try:
        assert live.connected()
        for k in range(5):
            step(1.0 + 0.02 * k)
        r = call("start")  # no bag seen yet: the base turns in place to look for some
        assert r.success and "turning in place" in r.message, r.message
        assert spin_until(probe, executor, lambda: got["status"], 5)
        assert _status(got["status"][-1])["state"] == "searching"
        for k in range(5):
            step(1.1 + 0.02 * k)
        turn = jtp.node_config.clearing.search_rate
        assert spin_until(probe, executor, lambda: got["cmd"] and _twist(got["cmd"][-1])[2], 5)
        assert _twist(got["cmd"][-1]) == pytest.approx((0.0, 0.0, turn))
        r = call("abort")  # the operator stops the search: the base stops, the robot holds
        assert r.success and "search" in r.message, r.message
        step(1.3)
        assert spin_until(probe, executor, lambda: not any(_twist(got["cmd"][-1])), 5)
        assert _status(got["status"][-1])["state"] == "aborted"
        # an e-stop ends a search: its release does not start the base turning again
        assert call("start").success
        step(1.32)
        assert spin_until(probe, executor, lambda: _twist(got["cmd"][-1])[2] == turn, 5)
        jtp._on_estop(SetBool.Request(data=True), SetBool.Response())
        assert jtp.clearing.state is ClearingState.ABORTED
        jtp._on_estop(SetBool.Request(data=False), SetBool.Response())
        for k in range(3):
            step(1.34 + 0.02 * k)
        assert spin_until(probe, executor, lambda: not any(_twist(got["cmd"][-1])), 5)
        spin_until(probe, executor, lambda: False, 0.3)
        assert not any(_twist(got["cmd"][-1]))  # held still after the release
        live.see_two_bags(step)
        r = call("start")
        assert r.success, r.message
        assert spin_until(
            probe, executor, lambda: _status(got["status"][-1])["state"] == "picking", 5
        )
        status = _status(got["status"][-1])
        assert status["bags_left"] == "2" and status["policy"] == "nearest"
        target = np.array([float(v) for v in status["target_odom"].split()])
        np.testing.assert_allclose(target, NEAR, atol=1e-3)  # nearest first
        assert spin_until(probe, executor, lambda: got["selection"], 5)
        sel = got["selection"][-1]
        assert sel.header.frame_id == names.ARM_BASE_FRAME
        expected = jtp.clearing.camera.to_arm_base(NEAR, SEEN_BAG_HEIGHT)
        np.testing.assert_allclose([sel.point.x, sel.point.y, sel.point.z], expected, atol=1e-3)
        # armed: a pose for another bag (1 m to the side of the chosen one: gdc's pose from
        # before the selection reached it) is ignored, the chosen bag's is planned on
        step(1.1)
        ignored = jtp.planner.stats.ignored_poses
        pubs["pose"].publish(grasp_msg(0.75, 1.05, -0.35, stamp=1.1))
        assert spin_until(probe, executor, lambda: jtp.planner.stats.ignored_poses > ignored, 5)
        assert not got["arm"] and jtp.planner.phase is Phase.IDLE
        pubs["pose"].publish(grasp_msg(0.75, 0.05, -0.35, stamp=1.1))
        assert spin_until(probe, executor, lambda: len(got["arm"]) == 1, 10)
        assert spin_until(probe, executor, lambda: got["phase"][-1].data == "approach", 5)
        r = call("abort")
        assert r.success, r.message
        assert spin_until(probe, executor, lambda: len(got["arm"]) == 2, 10)
        assert len(got["arm"][-1].points) == 1  # held at the measured joints
        assert spin_until(
            probe, executor, lambda: _status(got["status"][-1])["state"] == "aborted", 5
        )
        assert got["status"][-1].level == DiagnosticStatus.WARN
        assert spin_until(probe, executor, lambda: got["selection"][-1].header.frame_id == "", 5)
        pubs["pose"].publish(grasp_msg(0.75, 0.05, -0.35, stamp=1.2))
        step(1.2)
        spin_until(probe, executor, lambda: False, 0.5)
        assert len(got["arm"]) == 2 and got["phase"][-1].data == "idle"  # held: no new grasp
        assert not call("abort").success
    finally:
        live.close()


@pytest.mark.ros
def test_jtp_s_choice_changes_gdc_s_target_with_several_bags_in_view(rclpy_context):
    """gdc (a square detector on a frame with two bags and a distractor) reports both bags;
    jtp remembers them in odom, and on jtp/clear/start chooses the nearest (the baseline
    policy), not gdc's best-scoring one: gdc's target becomes jtp's bag."""
    gdc = active(GdcNode(context=rclpy_context))
    gdc.controller.pipeline.detector = SquareDetector()
    gdc.controller.pipeline.region = None
    gdc.controller.classes = SquareDetector.names
    jtp = requested_jtp(rclpy_context)
    probe, executor = probe_beside(rclpy_context, gdc, jtp)
    targets: list = []
    probe.create_subscription(PoseStamped, names.GDC_GRASP_POSE, targets.append, 10)
    probe.create_subscription(PointStamped, names.GDC_TARGET_POINT, targets.append, 10)
    pubs = {
        "state": probe.create_publisher(JointState, names.JOINT_STATES, 10),
        "odom": probe.create_publisher(Odometry, names.ODOM, 10),
        "color": probe.create_publisher(Image, names.COLOR_IMAGE, qos_profile_sensor_data),
        "depth": probe.create_publisher(Image, names.DEPTH_IMAGE, qos_profile_sensor_data),
        "info": probe.create_publisher(
            CameraInfo, names.COLOR_CAMERA_INFO, qos_profile_sensor_data
        ),
    }
    start = probe.create_client(Trigger, names.JTP_CLEAR_START)
    rgb, depth = scene(TWO_BAGS)
    arm_T_opt = gdc.controller.pipeline.arm_T_optical(standing_joint_positions())
    bags = [np.asarray(arm_T_opt.act(p)) for p in expected_points(TWO_BAGS)]

    def frame(t: float) -> None:
        stamp = rclpy.time.Time(seconds=t).to_msg()
        pubs["odom"].publish(_odom_msg(t))
        pubs["state"].publish(_state_msg(t))
        pubs["depth"].publish(numpy_to_image(depth, "32FC1", frame_id=OPTICAL, stamp=stamp))
        info = camera_info_msg(K)
        info.header.stamp, info.header.frame_id = stamp, OPTICAL
        pubs["info"].publish(info)
        pubs["color"].publish(numpy_to_image(rgb, "rgb8", frame_id=OPTICAL, stamp=stamp))
        spin_until(probe, executor, lambda: False, 0.1)

    def target_bag() -> int:
        m = targets[-1]
        p = m.pose.position if isinstance(m, PoseStamped) else m.point
        return int(np.argmin([math.hypot(p.x - b[0], p.y - b[1]) for b in bags]))

    try:
        assert spin_until(
            probe, executor, lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 10
        )
        t = 1.0
        while not (targets and len(jtp.clearing.memory.bags) == 2) and t < 5.0:
            frame(t)
            t += 0.05
        assert targets and len(jtp.clearing.memory.bags) == 2, gdc.controller.counters
        best = target_bag()  # no selection: gdc's best-scoring bag
        nearest = int(np.argmin([math.hypot(b[0], b[1]) for b in bags]))
        assert best != nearest, "the scene must make the two policies differ"
        assert spin_until(probe, executor, start.service_is_ready, 10)
        future = start.call_async(Trigger.Request())
        assert spin_until(probe, executor, future.done, 10) and future.result().success
        assert spin_until(probe, executor, lambda: gdc.controller.selection is not None, 5)
        targets.clear()
        while not targets and t < 10.0:
            frame(t)
            t += 0.05
        assert targets and target_bag() == nearest
    finally:
        executor.shutdown()
        for n in (gdc, jtp, probe):
            n.destroy_node()


@pytest.mark.ros
def test_the_live_node_carries_a_lifted_bag_weighed_from_the_efforts_towards_the_box(
    rclpy_context,
):
    """Through the node: a clearing pick that reached ``done`` goes on to ``carry`` (no new
    start): the arm tucks, the bag's mass comes from the joint states' efforts (1 kg more at the
    tool than the description) into the status, and cmd_vel turns the robot towards the drop
    box (behind it, to the left); abort stops the base."""
    from test_jtp_phases_placing import efforts_of, loaded_model

    from quadruped_grasp.robot_model import ARM_HOME
    from quadruped_grasp.wire import PlannerEvent

    jtp = requested_jtp(rclpy_context)
    live = LiveClearing(rclpy_context, jtp)
    probe, executor, got, call = live.probe, live.executor, live.got, live.call
    joints = {**standing_joint_positions(), **ARM_HOME}
    tau = efforts_of(loaded_model(1.0), joints)

    def step(t: float) -> None:
        msg = _state_msg(t)
        msg.position = [joints.get(j, p) for j, p in zip(msg.name, msg.position, strict=True)]
        msg.effort = [tau.get(j, 0.0) for j in msg.name]
        live.step(t, msg)

    status = live.status
    try:
        assert live.connected()
        for k in range(5):
            step(1.0 + 0.02 * k)
        live.see_two_bags(step)
        assert call("start").success
        # the pick itself is the planner's (tested elsewhere): here it has just lifted the bag
        jtp._emit(jtp.planner.phases[Phase.DONE].enter(1.1, PlannerEvent.LIFTED, "lifted"))
        assert spin_until(probe, executor, lambda: status().get("state") == "carrying", 5)
        t = 1.1
        while not any(c.angular.z > 0.0 for c in got["cmd"]) and t < 12.0:
            t += 0.1
            step(t)
        assert got["phase"][-1].data == "carry" and len(got["arm"]) >= 1  # the tuck
        assert any(c.angular.z > 0.0 for c in got["cmd"]), "no turn towards the box"
        assert spin_until(probe, executor, lambda: status().get("bag_mass_kg"), 5)
        assert float(status()["bag_mass_kg"]) == pytest.approx(1.0, abs=0.05)
        assert status()["mode"] == "clearing" and status()["phase"] == "carry"
        assert 1.1 < float(status()["stamp"]) <= t + 1e-6  # jtp's joint-state time (6 digits)
        assert call("abort").success
        assert spin_until(probe, executor, lambda: not any(_twist(got["cmd"][-1])), 5)
        assert status()["state"] == "aborted"
    finally:
        live.close()


def _twist(msg) -> tuple[float, float, float]:
    return msg.linear.x, msg.linear.y, msg.angular.z


@pytest.mark.ros
@pytest.mark.ros
def test_a_start_with_odometry_before_any_joint_state_is_refused_through_the_live_node(
    rclpy_context,
):
    """Odometry but no joint state yet (a real-time start): jtp/clear/start says so and starts
    nothing; once joint states come the next start searches for the whole search_time."""
    jtp = requested_jtp(rclpy_context)
    live = LiveClearing(rclpy_context, jtp)
    try:
        assert live.connected()
        live.pubs["odom"].publish(_odom_msg(1.0))
        assert live.until(lambda: jtp.clearing.camera.robot_pose() is not None)
        r = live.call("start")
        assert not r.success and "no joint state yet" in r.message, r.message
        assert jtp.clearing.state is not ClearingState.SEARCHING
        for k in range(5):
            live.step(1.0 + 0.02 * k)
        r = live.call("start")
        assert r.success and "turning in place" in r.message, r.message
        for k in range(5):
            live.step(1.1 + 0.02 * k)
        assert jtp.clearing.state is ClearingState.SEARCHING  # not ended by its first tick
    finally:
        live.close()


def test_jtp_acks_the_detections_it_received_for_the_lockstep_barrier(rclpy_context):
    """With lockstep_ack, every gdc/detections gets a ``jtp:detections`` ack of its stamp
    (the bridge waits for it before time goes on), though the bags are placed only at the
    joint state after it."""
    from std_msgs.msg import Header

    overrides = [Parameter("auto_start", value=False), Parameter("lockstep_ack", value=True)]
    jtp = active(JtpNode(context=rclpy_context, parameter_overrides=overrides))
    probe, executor = probe_beside(rclpy_context, jtp)
    acks: list = []
    probe.create_subscription(Header, names.LOCKSTEP_ACK, acks.append, 10)
    pub = probe.create_publisher(Detection3DArray, names.GDC_DETECTIONS, 10)
    try:
        assert spin_until(probe, executor, lambda: pub.get_subscription_count() > 0, 10)
        pub.publish(_detections_msg(1.08, [(0.1, 0.0, 1.0)]))
        wanted = names.JTP_NODE + names.DETECTIONS_ACK_SUFFIX
        assert spin_until(probe, executor, lambda: any(a.frame_id == wanted for a in acks), 5)
        ack = next(a for a in acks if a.frame_id == wanted)
        assert stamp_of(ack) == pytest.approx(1.08) and len(jtp.clearing.queued) == 1
    finally:
        executor.shutdown()
        jtp.destroy_node()
        probe.destroy_node()


def stamp_of(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def test_a_bag_beyond_the_detect_range_counts_no_miss():
    """A bag 2.5 m down the optical axis is in the image but small for the detector (MuJoCo
    clear seed 7 lost bags 2.2 m away): not 'should have been seen'; at 1.5 m it is."""
    task = standing_task()
    odom_T_opt = task.camera.odom_T_optical(1.5, OPTICAL)
    near, far = (np.asarray(odom_T_opt.act(np.array([0.0, 0.0, d]))) for d in (1.5, 2.5))
    visible = task.camera.in_view(odom_T_opt)
    assert visible(near) and not visible(far)
    task.camera.detect_range = 3.0
    assert task.camera.in_view(odom_T_opt)(far)


def test_the_chosen_bag_is_sent_on_the_floor_whatever_the_odometry_height():
    """The legs' odometry drifts in height (0.4 m in a 10-minute MuJoCo clear episode): the
    chosen bag goes to gdc and the walk at the floor's height under the robot, not at its
    odom z (jtp's target gate refused it 0.42 m under the floor, and the robot stood still)."""
    task = standing_task()
    task.on_detections(1.5, OPTICAL, seen_from_camera(task, 1.5, [NEAR]))
    task.start(1.5)
    before = task.selection()
    for t in np.arange(3.1, 4.0, 0.1):  # the odometry now reads the base 0.4 m higher
        task.camera.add_odom(float(t), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0))
    np.testing.assert_allclose(task.selection(), before, atol=1e-9)
    floor = task.camera.base_T_arm_base.act(before)[2]
    assert floor == pytest.approx(-0.62 + SEEN_BAG_HEIGHT)


@pytest.mark.ros
def test_gdc_s_poses_beyond_the_walk_trigger_start_the_walk_after_a_look(rclpy_context):
    """The livelock of a real-time clear run: the chosen bag unseen for target_timeout, jtp
    looks at its remembered place (near: no walk), stamping the walk's target with the joint
    state's time; gdc's poses of the bag (0.35 m farther, odometry drift: beyond the walk
    trigger) come stamped before it. They must start the walk, not be dropped as older than
    the look's point for ever."""
    from test_jtp_node import grasp_msg

    jtp = requested_jtp(rclpy_context)
    live = LiveClearing(rclpy_context, jtp)
    try:
        t = live.start_on_one_bag(FAR)
        timeout = jtp.clearing.walk.target_timeout
        while t < 1.09 + timeout + 0.5:  # nothing seen: the look's points from here on
            live.step(t)
            t += 0.1
        assert jtp.planner.context.walk.target_stamp > 1.09 + timeout
        assert jtp.planner.phase is Phase.IDLE  # the remembered place is near: no walk
        drifted = np.array(FAR) + (0.35, 0.0, 0.0)
        x, y, z = jtp.clearing.camera.to_arm_base(drifted, SEEN_BAG_HEIGHT)
        for _ in range(6):  # gdc's poses, 0.35 s old when they come (older than each look)
            live.pubs["pose"].publish(grasp_msg(x, y, z, stamp=t - 0.35))
            live.step(t)
            t += 0.1
        assert live.until(lambda: jtp.planner.phase is Phase.WALK), jtp.planner.phase
    finally:
        live.close()


@pytest.mark.ros
def test_a_look_at_a_near_bag_outside_the_view_walks_to_it_gazing(rclpy_context):
    """The chosen bag remembered 0.7 m ahead (near: no walk trigger), below the standing
    camera's image, unseen for target_timeout: the look must move the camera (a forced walk,
    which turns to it and gazes). A real-time clear run stood 900 s in idle so, gdc saying
    "the selected bag not in view" and nothing moving."""
    jtp = requested_jtp(rclpy_context)
    live = LiveClearing(rclpy_context, jtp)
    try:
        t = live.start_on_one_bag((0.7, 0.2, 0.05))  # hidden below the image
        timeout = jtp.clearing.walk.target_timeout
        while t < 1.09 + timeout + 0.6 and jtp.planner.phase is Phase.IDLE:
            live.step(t)
            t += 0.1
        assert jtp.clearing.out_of_view(t - 0.1)
        assert live.until(lambda: jtp.planner.phase is Phase.WALK), jtp.planner.phase
    finally:
        live.close()
