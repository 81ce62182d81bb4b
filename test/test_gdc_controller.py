"""GraspDetectionController without ROS: the shipped models on a rendered sim frame and
synthetic frames; each input's decision and the state it keeps (last grasp, d_min gate, the
frame waiting for its joint state, the counters /diagnostics reports)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from des_lgcnn_grasp.runtime.config import GdcNodeConfig
from des_lgcnn_grasp.runtime.controller import (
    CameraFrame,
    GraspDetectionController,
    JointStateVerdict,
    Outcome,
    TargetTypeChange,
)
from des_lgcnn_grasp.runtime.detector import Detector, DetectorConfig
from des_lgcnn_grasp.runtime.frame_sync import Stream
from des_lgcnn_grasp.runtime.inference import GraspPredictor
from des_lgcnn_grasp.runtime.pipeline import GdcPipeline
from quadruped_grasp import names
from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.robot_model import RobotModel, resolve_model_path
from quadruped_grasp.ros.image_conversion import ImageConversionError
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.wire import FrameRejection, Phase


@pytest.fixture(scope="module")
def nets():
    cfg = GdcNodeConfig()
    detector = Detector.from_files(
        resolve_model_path(cfg.detector_model),
        resolve_model_path(cfg.detector_classes),
        DetectorConfig(num_threads=1),
    )
    return detector, GraspPredictor(resolve_model_path(cfg.grasp_model), threads=1), RobotModel()


def controller(nets, **params) -> GraspDetectionController:
    """A controller over the shipped nets; ``params`` replace GdcNodeConfig's fields, those
    named ``pipeline_*`` GdcConfig's."""
    detector, predictor, robot = nets
    pipe = {k[len("pipeline_") :]: v for k, v in params.items() if k.startswith("pipeline_")}
    node = {k: v for k, v in params.items() if not k.startswith("pipeline_")}
    cfg = GdcNodeConfig()
    cfg = dataclasses.replace(cfg, pipeline=dataclasses.replace(cfg.pipeline, **pipe), **node)
    pipeline = GdcPipeline(detector, predictor, robot, cfg.pipeline)
    return GraspDetectionController(pipeline, cfg, detector.names)


@pytest.fixture(scope="module")
def sim_frame(static_scene_frame):
    """A rendered wrist-camera frame with the bag in view and the joints it was taken at."""
    f, js = static_scene_frame
    return f, list(js.names), list(js.position)


def frame(rgb, depth, k: PinholeIntrinsics, t: float, info_size=None) -> CameraFrame:
    h, w = depth.shape
    return CameraFrame(
        t,
        (rgb.shape[1], rgb.shape[0]),
        (w, h),
        info_size or (k.width, k.height),
        lambda: (rgb, depth, k),
    )


def sim_camera_frame(sim_frame, t: float) -> CameraFrame:
    f, _, _ = sim_frame
    return frame(f.rgb, f.depth_m, PinholeIntrinsics(f.fx, f.fy, f.cx, f.cy, 640, 480), t)


def blank(t: float) -> CameraFrame:
    k = PinholeIntrinsics(50.0, 50.0, 31.5, 23.5, 64, 48)
    return frame(np.full((48, 64, 3), 90, np.uint8), np.full((48, 64), 0.8, np.float32), k, t)


def stand(c: GraspDetectionController, t: float, joint_names=None, positions=None):
    pose = standing_joint_positions()
    return c.on_joint_state(t, joint_names or list(pose), positions or list(pose.values()), [])


def test_a_seen_bag_gives_a_grasp_and_the_next_frame_tracks_it(nets, sim_frame):
    c = controller(nets)
    _, jn, jp = sim_frame
    c.on_joint_state(1.0, jn, jp, [])
    first = c.process(sim_camera_frame(sim_frame, 1.0))
    assert first.outcome is Outcome.GRASP, (first.reason, first.message)
    assert first.grasp.grasp_pose.is_finite() and first.rgb is not None
    assert np.array_equal(c.last_grasp_point, first.grasp.point_arm_base)
    assert c.last_stage_ms == first.grasp.stage_ms and c.counters["grasps"] == 1
    # the next frame within track_max_age: the previous grasp steers it (tracking)
    seen = []
    grasp = c.pipeline.grasp
    c.pipeline.grasp = lambda s, previous_point=None: (
        seen.append(previous_point) or grasp(s, previous_point)
    )
    c.on_joint_state(1.1, jn, jp, [])
    assert c.process(sim_camera_frame(sim_frame, 1.1)).outcome is Outcome.GRASP
    for t in (1.4, 1.7):
        c.on_joint_state(t, jn, jp, [])
    assert c.process(sim_camera_frame(sim_frame, 1.7)).outcome is Outcome.GRASP  # 0.6 s later
    assert len(seen) == 2 and np.array_equal(seen[0], first.grasp.point_arm_base)
    assert seen[1] is None  # the last grasp older than track_max_age: not steered
    assert c.counters["frames"] == 3 and c.counters["grasps"] == 3


def test_the_images_frame_id_places_the_grasp_and_an_unknown_or_unaligned_one_is_refused(
    nets, sim_frame
):
    """The colour frame's pose comes from its frame_id: realsense-ros's depth optical frame
    (the colour's pose in the sim) gives the same grasp; a frame_id the robot description does
    not give as an optical frame, or a depth in another frame than the colour, is a counted
    rejection before any inference."""
    _, jn, jp = sim_frame
    poses = []
    for optical in (names.CAMERA_OPTICAL_FRAME, names.DEPTH_OPTICAL_FRAME):
        c = controller(nets)
        c.on_joint_state(1.0, jn, jp, [])
        f = dataclasses.replace(sim_camera_frame(sim_frame, 1.0), frame_ids=(optical,) * 3)
        r = c.process(f)
        assert r.outcome is Outcome.GRASP, (r.reason, r.message)
        poses.append(r.grasp.grasp_pose)
    assert poses[0] == poses[1]
    c = controller(nets)
    c.on_joint_state(1.0, jn, jp, [])
    c.pipeline.detector = None  # any inference would raise: the checks come first
    cases = {
        ("map",) * 3: FrameRejection.UNKNOWN_FRAME,
        (names.CAMERA_FRAME,) * 3: FrameRejection.UNKNOWN_FRAME,  # REP-103 body frame
        (names.CAMERA_OPTICAL_FRAME, names.DEPTH_OPTICAL_FRAME, names.CAMERA_OPTICAL_FRAME): (
            FrameRejection.FRAME_MISMATCH
        ),
        (names.CAMERA_OPTICAL_FRAME, names.CAMERA_OPTICAL_FRAME, ""): (
            FrameRejection.FRAME_MISMATCH
        ),
    }
    for frame_ids, reason in cases.items():
        f = dataclasses.replace(sim_camera_frame(sim_frame, 1.0), frame_ids=frame_ids)
        r = c.process(f)
        assert r.outcome is Outcome.REJECTED and r.reason == reason, (frame_ids, r.message)
    assert c.counters[FrameRejection.UNKNOWN_FRAME] == 2
    assert c.counters[FrameRejection.FRAME_MISMATCH] == 2 and c.counters["grasps"] == 0


def test_a_target_seen_without_a_grasp_gives_its_point_not_an_exception(nets, sim_frame):
    """The bag found, the grasp refused (here: a border margin wider than the image): the
    result is the target point, with the reason it gave no grasp; both are counted."""
    c = controller(nets, pipeline_border_margin_px=1000.0)
    _, jn, jp = sim_frame
    c.on_joint_state(1.0, jn, jp, [])
    r = c.process(sim_camera_frame(sim_frame, 1.0))
    assert r.outcome is Outcome.TARGET_POINT and r.reason == "truncated"
    assert r.grasp is None and np.all(np.isfinite(r.target_point))
    assert 0.3 < np.linalg.norm(r.target_point) < 2.0  # in front of the arm
    assert c.counters["target_points"] == 1 and c.counters["truncated"] == 1
    assert c.last_grasp_point is None and c.counters["grasps"] == 0


def test_within_d_min_of_the_last_grasp_frames_are_gated_until_the_planner_is_idle(nets, sim_frame):
    c = controller(nets, d_min=3.0)  # every tool position is within d_min of the grasp
    _, jn, jp = sim_frame
    c.on_joint_state(1.0, jn, jp, [])
    assert c.process(sim_camera_frame(sim_frame, 1.0)).outcome is Outcome.GRASP
    c.on_joint_state(1.1, jn, jp, [])
    gated = c.process(sim_camera_frame(sim_frame, 1.1))
    assert gated.outcome is Outcome.GATED and gated.gate_change.stopped
    assert c.detection_stopped and c.counters["skipped_within_d_min"] == 1
    assert c.process(sim_camera_frame(sim_frame, 1.1)).gate_change is None  # no new change
    assert not c.on_planner_phase(Phase.IDLE.value)  # the first idle heard: nothing to open
    assert not c.on_planner_phase(Phase.APPROACH.value)
    assert c.on_planner_phase(Phase.IDLE.value)  # back to idle from a grasp: the gate opens
    assert not c.detection_stopped and c.last_grasp_point is None
    assert c.counters["planner_idle_resets"] == 1
    c.on_joint_state(1.2, jn, jp, [])
    assert c.process(sim_camera_frame(sim_frame, 1.2)).outcome is Outcome.GRASP


def test_bad_frames_are_rejected_with_their_reason(nets):
    c = controller(nets)
    r = c.process(blank(1.0))
    assert r.outcome is Outcome.REJECTED and r.reason == "no_joint_state"
    stand(c, 1.0)
    k = PinholeIntrinsics(50.0, 50.0, 31.5, 23.5, 64, 48)
    rgb, depth = np.full((48, 64, 3), 90, np.uint8), np.full((48, 64), 0.8, np.float32)
    size = c.process(frame(rgb, depth, k, 1.0, info_size=(80, 60)))
    assert size.reason == "size_mismatch" and "CameraInfo 80x60" in size.message

    def unreadable():
        raise ImageConversionError("mono16 is not a colour encoding")

    bad = c.process(dataclasses.replace(blank(1.0), read=unreadable))
    assert bad.reason == "bad_image" and "mono16" in bad.message
    no_depth = frame(rgb, np.full((48, 64), np.nan, np.float32), k, 1.0)
    assert c.process(no_depth).reason == "no_depth"
    assert c.process(blank(1.0)).reason == "no_target"
    assert {k: c.counters[k] for k in ("no_joint_state", "size_mismatch", "bad_image")} == {
        "no_joint_state": 1,
        "size_mismatch": 1,
        "bad_image": 1,
    }
    assert c.counters["frames"] == 5 and c.counters["grasps"] == 0


def test_a_frame_waits_for_the_joint_state_of_its_stamp(nets):
    c = controller(nets)
    assert c.on_image(Stream.COLOR, 1.0, "c1") == [] and c.on_image(Stream.DEPTH, 1.0, "d1") == []
    (due,) = c.on_image(Stream.INFO, 1.0, "i1")  # no joint state at all: due now (rejected)
    assert (due.stamp, due.color, due.depth, due.info) == (1.0, "c1", "d1", "i1")
    stand(c, 1.0)
    for stream in Stream:
        waiting = c.on_image(stream, 1.05, stream.value)
    assert waiting == []  # the newest state (1.0 s) is older than the frame: it waits
    (placed,) = stand(c, 1.1).due  # a state after its stamp: placed by interpolation
    assert placed.stamp == 1.05
    for stream in Stream:
        c.on_image(stream, 1.2, stream.value)
    for stream in Stream:
        newer = c.on_image(stream, 1.3, stream.value)
    assert [f.stamp for f in newer] == [1.2]  # a newer frame sends the waiting one on
    c.drop_waiting()  # after an unexpected error: the frame at 1.3 s is gone
    assert stand(c, 1.4).due == []
    for stream in Stream:
        due = c.on_image(stream, 3.0, stream.value)
    assert [f.stamp for f in due] == [3.0]  # the states stopped 1.6 s before: not waited for


def test_joint_states_rejected_old_and_reset(nets):
    c = controller(nets)
    pose = standing_joint_positions()
    jn, jp = list(pose), list(pose.values())
    assert stand(c, 5.0).verdict is JointStateVerdict.ACCEPTED and c.has_joint_state
    dup = c.on_joint_state(5.1, [*jn, "arm_joint_2"], [*jp, 1.5], [])
    assert dup.verdict is JointStateVerdict.REJECTED and "arm_joint_2" in dup.detail
    nan = list(jp)
    nan[jn.index("arm_joint_2")] = float("nan")
    assert c.on_joint_state(5.1, jn, nan, []).verdict is JointStateVerdict.REJECTED
    assert c.counters["rejected_joint_states"] == 2 and len(c.history) == 1
    assert stand(c, 1.0).verdict is JointStateVerdict.OLD and c.counters["old_joint_states"] == 1
    c.last_grasp_point = np.zeros(3)
    c.gate.stopped = True
    c.on_image(Stream.COLOR, 0.5, "c")  # a colour image waiting for its depth
    assert len(c.frames) == 1
    verdicts = [stand(c, t).verdict for t in (1.01, 1.02)]  # the 2nd and 3rd old stamps: reset
    assert verdicts == [JointStateVerdict.OLD, JointStateVerdict.RESET]
    assert c.counters["time_resets"] == 1 and c.history.latest[0] == pytest.approx(1.02)
    assert c.last_grasp_point is None and not c.detection_stopped and len(c.frames) == 0


def test_target_types_are_bounded_to_the_detector_classes(nets):
    with pytest.raises(ValueError, match="not a detector class"):
        controller(nets, pipeline_target_type="banana")
    c = controller(nets)
    assert c.on_target_type("supply_bag") is TargetTypeChange.SAME
    assert c.on_target_type("x" * 1000) is TargetTypeChange.REJECTED
    assert c.target_type == "supply_bag" and c.counters["rejected_target_types"] == 1
    other = next(n for n in c.classes if n != "supply_bag")
    c.last_grasp_point = np.zeros(3)
    assert c.on_target_type(other) is TargetTypeChange.CHANGED
    assert c.target_type == other and c.last_grasp_point is None


def test_the_report_counts_since_the_previous_one_and_the_frame_rate_in_camera_time(nets):
    c = controller(nets)
    first = c.report()
    assert first.frame_rate_hz is None and first.before == first.counters
    for t in (1.0, 1.5):
        c.process(blank(t))
    second = c.report()
    assert second.before["frames"] == 0 and second.counters["frames"] == 2
    assert second.frame_rate_hz is None  # no frame stamp at the previous report
    for t in (2.0, 2.5, 3.0, 3.5):
        c.process(blank(t))
    third = c.report()
    assert third.frame_rate_hz == pytest.approx(4 / 2.0)  # 4 frames in 1.5 -> 3.5 s
    assert third.before == second.counters
