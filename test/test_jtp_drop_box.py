"""The drop box measured by the camera (issue 33): jtp's estimate in odom
(jtp_planner/drop_box_estimate.py), the clearing task's use of it (the release's slot, the bags
in the box, the hint gdc gets), gdc's report of a fit as a detection and jtp reading it back,
and through live nodes: a box among the detections is no bag, and the hint goes out while a
bag is placed."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from geometry_msgs.msg import PoseStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.parameter import Parameter
from ros_helpers import active, spin_until
from std_msgs.msg import Header
from test_jtp_clearing import (
    NEAR,
    OPTICAL,
    LiveClearing,
    _detections_msg,
    seen_from_camera,
    stand_until,
)

from des_lgcnn_grasp.gdc_node import drop_box_detection
from des_lgcnn_grasp.runtime.controller import FrameResult, Outcome
from des_lgcnn_grasp.runtime.drop_box import DropBoxFit
from jtp_planner.clearing import DROP_SLOTS, Clearing, ClearingConfig, ClearingState
from jtp_planner.drop_box_estimate import DropBoxEstimate
from jtp_planner.jtp_node import JtpNode
from jtp_planner.targets import TargetsConfig
from quadruped_grasp import names
from quadruped_grasp.wire import Phase

TRUE_BOX = np.array([-1.25, 1.3])  # where the box is: 0.18 m from its documented place


def test_the_estimate_moves_towards_measurements_and_refuses_others():
    est = DropBoxEstimate(np.array([-1.4, 1.4]), 0.0)
    np.testing.assert_allclose(est.centre(), (-1.4, 1.4))
    assert est.observe((*TRUE_BOX, 0.0), 0.02).startswith("held")  # 0.18 m off: one fit
    for _ in range(7):
        assert est.observe((*TRUE_BOX, 0.0), 0.02) is None
    np.testing.assert_allclose(est.centre(), TRUE_BOX, atol=0.002)
    assert est.sightings == 8
    assert "from the documented box" in est.observe((0.0, 0.0, 0.0), 0.0)  # 2 m off
    assert "from the documented box" in est.observe((*TRUE_BOX, 0.0), 0.8)  # turned
    assert est.observe((np.nan, 1.0, 0.0), 0.0) == "not finite"
    assert est.observe((*TRUE_BOX, 0.0), math.pi) is None  # a box turned half round is itself
    assert est.refused == 3
    np.testing.assert_allclose(est.centre(), TRUE_BOX, atol=0.002)


def test_one_wrong_fit_never_moves_the_estimate_two_that_agree_do():
    """The fits of one place ranged over 0.36 m in lockstep (clear seed 7): a fit far from the
    estimate waits for a second that agrees with it (the odometry drifted) and is dropped
    otherwise."""
    est = DropBoxEstimate(np.array([-1.4, 1.4]), 0.0)
    est.observe((-1.4, 1.4, 0.0), 0.0)
    wrong = (-1.04, 1.42, 0.0)  # 0.36 m off, between good fits
    assert est.observe(wrong, 0.0).startswith("held: 0.36 m")
    assert est.observe((-1.41, 1.40, 0.0), 0.0) is None  # agrees with the estimate
    np.testing.assert_allclose(est.centre(), (-1.4, 1.4), atol=0.01)
    assert est.pending is None and est.held == 1
    for k in range(4):  # wrong fits that disagree with one another: none taken
        est.observe((-1.4 + 0.12 * (-1) ** k, 1.4 + 0.1 * k, 0.0), 0.0)
    np.testing.assert_allclose(est.centre(), (-1.4, 1.4), atol=0.01)
    drifted = np.array([-1.2, 1.5])  # the odometry drifted 0.22 m since the last place
    assert est.observe((*drifted, 0.0), 0.0) is not None  # held
    assert est.observe((*(drifted + 0.02), 0.0), 0.0) is None  # agrees: the box is there
    np.testing.assert_allclose(est.centre(), drifted + 0.01, atol=1e-9)
    assert est.held == 6 and est.sightings == 4


def box_in_optical(task, stamp: float, centre_xy, yaw: float):
    """The box's centre (on the floor) and axes as gdc reports them, in the optical frame."""
    odom_T_opt = task.camera.odom_T_optical(stamp, OPTICAL)
    centre = odom_T_opt.actInv(np.array([*centre_xy, 0.0]))
    rz = pin.rpy.rpyToMatrix(0.0, 0.0, yaw)
    quat = pin.Quaternion(np.asarray(odom_T_opt.rotation).T @ rz).coeffs()
    return tuple(centre), tuple(quat)


def measuring_task(measure: bool = True) -> Clearing:
    """A standing robot's clearing task that measures the drop box (``measure_drop_box``)."""
    task = Clearing(
        TargetsConfig(), clearing=ClearingConfig(search_time=0.0, measure_drop_box=measure)
    )
    stand_until(task, 0.0, 3.0)
    return task


def carrying_task(measure: bool = True):
    task = measuring_task(measure)
    task.on_detections(1.5, OPTICAL, seen_from_camera(task, 1.5, [NEAR]))
    assert task.start(1.5).grasp
    task.on_phase(Phase.DONE, 2.0)
    assert task.state is ClearingState.CARRYING
    return task


def test_the_box_the_camera_measures_moves_the_release_and_the_hint():
    task = carrying_task()
    slot_before = task.drop_slot()[0]
    np.testing.assert_allclose(slot_before, (-1.4 + DROP_SLOTS[0][0], 1.4 + DROP_SLOTS[0][1]))
    hint, yaw = task.drop_box_hint()
    np.testing.assert_allclose(hint, task.camera.to_arm_base((-1.4, 1.4, 0.0), above_floor=0.0))
    assert yaw == pytest.approx(0.0, abs=1e-9)  # the robot faces +x, as the box does
    for k in range(6):  # while the bag is carried (placed): the bag memory is not touched
        task.on_detections(2.0 + 0.1 * k, OPTICAL, [], [box_in_optical(task, 2.0, TRUE_BOX, 0.0)])
    assert task.box.sightings == 6 and len(task.memory.bags) == 1
    slot = task.drop_slot()[0]
    np.testing.assert_allclose(slot, TRUE_BOX + DROP_SLOTS[0][:2], atol=0.01)
    np.testing.assert_allclose(
        task.drop_box_hint()[0],
        task.camera.to_arm_base((*task.box.centre(), 0.0), above_floor=0.0),
    )
    assert task.in_box((*TRUE_BOX, 0.1)) and not task.in_box((-1.4, 1.85, 0.1))
    status = task.status(Phase.PLACE)
    assert status["drop_box_sightings"] == "6"
    offset = [float(v) for v in status["drop_box_offset"].split()]
    np.testing.assert_allclose(offset, TRUE_BOX - (-1.4, 1.4), atol=0.01)
    # not a rotation: refused, nothing moves
    task.on_detections(3.0, OPTICAL, [], [((0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0))])
    assert task.box.refused == 1 and task.box.sightings == 6
    assert task.status(Phase.PLACE)["drop_box_refused"] == "1"
    assert task.status(Phase.PLACE)["drop_box_held"] == "1"  # the first, 0.18 m off
    picking = measuring_task()
    assert picking.drop_box_hint() is None  # no bag carried: no hint
    off = carrying_task(measure=False)  # measure_drop_box off: no hint, the fits ignored
    assert off.drop_box_hint() is None
    off.on_detections(2.0, OPTICAL, [], [box_in_optical(off, 2.0, TRUE_BOX, 0.0)])
    assert off.box.sightings == 0
    np.testing.assert_allclose(off.drop_slot()[0], slot_before)


ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=60, deadline=None)
@given(
    centre=st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT),
    quat=st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT),
)
def test_any_box_pose_in_a_detection_leaves_a_finite_estimate_near_the_documented_box(centre, quat):
    """Whatever a drop_box detection carries (a legal Pose: NaN, inf, 1e308, a zero or a
    non-unit quaternion), the estimate stays finite and within max_offset of the box."""
    task = carrying_task()
    task.on_detections(2.0, OPTICAL, [], [(centre, quat)])
    c = task.box.centre()
    assert np.all(np.isfinite(c))
    assert np.hypot(*(c - task.box.documented)) <= task.box.max_offset + 1e-9
    assert task.box.sightings + task.box.refused == 1


def test_gdc_s_detection_of_a_fit_reads_back_in_jtp_as_the_box_in_odom():
    """gdc reports the fit in the image's optical frame (its pose from the arm's joints), jtp
    places it in odom with its own camera model: one convention between the two nodes."""
    task = carrying_task()
    camera = task.camera
    odom_T_opt = camera.odom_T_optical(2.0, OPTICAL)
    odom_T_base = camera.odom_T_base(2.0)
    arm_T_opt = (odom_T_base * camera.base_T_arm_base).inverse() * odom_T_opt
    truth_arm = camera.to_arm_base((*TRUE_BOX, 0.0), above_floor=0.0)
    yaw = 0.1
    fit = DropBoxFit(centre=truth_arm, yaw=yaw, moved_m=0.1, inliers=300, rms_m=0.01)
    result = FrameResult(Outcome.REJECTED, drop_box=fit, arm_T_optical=arm_T_opt)

    det = drop_box_detection(result, Header())
    hyp = det.results[0]
    assert hyp.hypothesis.class_id == names.DROP_BOX_CLASS
    p, o = hyp.pose.pose.position, hyp.pose.pose.orientation
    for _ in range(10):
        task.on_detections(2.0, OPTICAL, [], [((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))])
    np.testing.assert_allclose(task.box.centre(), TRUE_BOX, atol=0.005)
    assert task.box.refused == 0


@pytest.mark.ros
def test_through_the_live_node_a_box_is_no_bag_and_the_hint_goes_out_while_placing(
    rclpy_context,
):
    from vision_msgs.msg import Detection3D, ObjectHypothesisWithPose

    overrides = [
        Parameter("auto_start", value=False),
        Parameter("choice_policy", value="nearest"),
        Parameter("measure_drop_box", value=True),
    ]
    jtp = active(JtpNode(context=rclpy_context, parameter_overrides=overrides))
    live = LiveClearing(rclpy_context, jtp)
    hints: list[PoseStamped] = []
    live.probe.create_subscription(PoseStamped, names.GDC_DROP_BOX_HINT, hints.append, 10)
    try:
        assert live.connected()
        for k in range(5):
            live.step(1.0 + 0.02 * k)
        task = jtp.clearing
        msg = _detections_msg(1.08, seen_from_camera(task, 1.08, [NEAR]))
        box = Detection3D()
        hyp = ObjectHypothesisWithPose()
        hyp.hypothesis.class_id = names.DROP_BOX_CLASS
        centre, quat = box_in_optical(task, 1.08, TRUE_BOX, 0.0)
        pose = hyp.pose.pose
        pose.position.x, pose.position.y, pose.position.z = centre
        pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = quat
        box.results.append(hyp)
        msg.detections.append(box)
        live.pubs["detections"].publish(msg)
        assert live.until(lambda: task.queued)
        live.step(1.1)
        assert live.until(lambda: task.box.held == 1)  # one fit 0.18 m off: held for a second
        assert len(task.memory.bags) == 1  # the box is not a bag
        assert live.call("start").success
        task.on_phase(Phase.DONE, 1.2)  # the bag lifted: carried to the box, then placed
        jtp.planner.phase = Phase.PLACE
        for k in range(3):
            live.step(1.2 + 0.1 * k)
        assert spin_until(live.probe, live.executor, lambda: hints, 5)
        hint = hints[-1]
        assert hint.header.frame_id == names.ARM_BASE_FRAME
        expected, _ = task.drop_box_hint()
        got = (hint.pose.position.x, hint.pose.position.y, hint.pose.position.z)
        np.testing.assert_allclose(got, expected, atol=1e-6)
        jtp.planner.phase = Phase.PLACED  # the place is over: the hint is cleared once
        live.step(1.6)
        assert spin_until(live.probe, live.executor, lambda: hints[-1].header.frame_id == "", 5)
    finally:
        live.close()
