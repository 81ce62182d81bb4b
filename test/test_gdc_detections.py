"""gdc reports every object of a frame (issue 33): the whole frame's detections, the target
type's first, each with its class, located from the depth in the optical frame, on gdc/detections (vision_msgs/Detection3DArray);
a selected point (gdc/selection, the planner's chosen bag) makes the detection nearest it the
target. Frames with several bags and a distractor, through the controller and the live node."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, PoseStamped
from ros_helpers import spin_until
from scipy import ndimage
from std_msgs.msg import Header
from test_gdc_node import _frame, gdc  # noqa: F401 (gdc: the live node's fixture)
from vision_msgs.msg import Detection3DArray

from des_lgcnn_grasp.runtime.config import GdcNodeConfig
from des_lgcnn_grasp.runtime.controller import CameraFrame, GraspDetectionController, Outcome
from des_lgcnn_grasp.runtime.detector import Detection
from des_lgcnn_grasp.runtime.inference import GraspPredictor
from des_lgcnn_grasp.runtime.pipeline import GdcPipeline
from quadruped_grasp import names
from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.robot_model import RobotModel, resolve_model_path
from quadruped_grasp.standing import standing_joint_positions

K = PinholeIntrinsics(50.0, 50.0, 31.5, 23.5, 64, 48)
# (x, y, side, depth m, class): two bags and a distractor of another class
SCENE = ((6, 8, 12, 0.9, "supply_bag"), (40, 26, 14, 1.3, "supply_bag"), (24, 30, 8, 1.0, "box"))


class SquareDetector:
    """Every bright square of an image as one box: red ones are bags, green ones boxes (another
    class), scored by their size; counts its calls."""

    names = ("supply_bag", "box")
    input_shape = (64, 64)
    backend = "squares"

    def __init__(self):
        self.calls = 0

    def detect(self, rgb):
        self.calls += 1
        found = []
        for channel, (class_id, name) in ((0, (0, "supply_bag")), (1, (1, "box"))):
            labels, _ = ndimage.label(rgb[..., channel] > 128)
            for ys, xs in ndimage.find_objects(labels):
                box = (float(xs.start), float(ys.start), float(xs.stop), float(ys.stop))
                found.append(
                    Detection(box, min(0.99, 0.5 + 0.02 * (xs.stop - xs.start)), class_id, name)
                )
        return found


def scene(objects=SCENE):
    """The colour and depth images of ``objects`` on a floor 1.6 m away."""
    rgb = np.zeros((48, 64, 3), np.uint8)
    depth = np.full((48, 64), 1.6, np.float32)
    for x, y, side, z, kind in objects:
        rgb[y : y + side, x : x + side, 0 if kind == "supply_bag" else 1] = 255
        depth[y : y + side, x : x + side] = z
    return rgb, depth


def expected_points(objects=SCENE):
    """Each bag's box centre back-projected at its depth (the optical frame)."""
    return [
        K.backproject(x + side / 2, y + side / 2, z)
        for x, y, side, z, kind in objects
        if kind == "supply_bag"
    ]


@pytest.fixture(scope="module")
def predictor():
    return GraspPredictor(resolve_model_path(GdcNodeConfig().grasp_model), threads=1)


def square_controller(predictor) -> GraspDetectionController:
    cfg = GdcNodeConfig()
    pipeline = GdcPipeline(SquareDetector(), predictor, RobotModel(), cfg.pipeline)
    return GraspDetectionController(pipeline, cfg, SquareDetector.names)


def camera_frame(rgb, depth, t: float) -> CameraFrame:
    return CameraFrame(t, (64, 48), (64, 48), (64, 48), lambda: (rgb, depth, K))


def stand(c: GraspDetectionController, t: float) -> None:
    pose = standing_joint_positions()
    c.on_joint_state(t, list(pose), list(pose.values()), [])


def sorted_points(seen) -> np.ndarray:
    return np.array(sorted(tuple(o.point_optical) for o in seen))


def bags_of(seen) -> list:
    return [o for o in seen if o.detection.class_name == "supply_bag"]


def test_every_object_of_a_frame_is_reported_with_its_position_and_class_bags_first(predictor):
    """The bags first, then the distractor with its class (the planner walks round it);
    with ``report_other_classes`` off, the bags alone."""
    c = square_controller(predictor)
    stand(c, 1.0)
    result = c.process(camera_frame(*scene(), 1.0))
    assert result.outcome is not Outcome.GATED and result.seen is not None
    kinds = [o.detection.class_name for o in result.seen]
    assert kinds == ["supply_bag", "supply_bag", "box"]
    np.testing.assert_allclose(
        sorted_points(bags_of(result.seen)), sorted(map(tuple, expected_points()))
    )
    big = max(bags_of(result.seen), key=lambda o: o.point_optical[2])  # the 14 px bag at 1.3 m
    np.testing.assert_allclose(big.size_m, (14 * 1.3 / 50.0, 14 * 1.3 / 50.0))
    x, y, side, z, _ = SCENE[2]
    np.testing.assert_allclose(
        result.seen[2].point_optical, K.backproject(x + side / 2, y + side / 2, z)
    )
    np.testing.assert_allclose(result.seen[2].size_m, (side * z / 50.0, side * z / 50.0))
    # a frame with no bag says so: no bag in the report, not none; the distractor still there
    stand(c, 1.1)
    empty = c.process(camera_frame(*scene(SCENE[2:]), 1.1))
    assert empty.outcome is Outcome.REJECTED and bags_of(empty.seen) == []
    assert [o.detection.class_name for o in empty.seen] == ["box"]
    cfg = GdcNodeConfig()
    only = dataclasses.replace(cfg.pipeline, report_other_classes=False)
    c = GraspDetectionController(
        GdcPipeline(SquareDetector(), c.pipeline.predictor, RobotModel(), only),
        cfg,
        SquareDetector.names,
    )
    stand(c, 1.0)
    assert {o.detection.class_name for o in c.process(camera_frame(*scene(), 1.0)).seen} == {
        "supply_bag"
    }


def test_a_box_spanning_two_bags_is_not_reported_as_a_third(predictor):
    """The detector's NMS can keep a low-scored box round two bags side by side (seen on the
    clear world's frames): its centre is neither bag, so it is not reported."""
    c = square_controller(predictor)
    merged = Detection((4.0, 6.0, 56.0, 42.0), 0.3, 0, "supply_bag")
    detect = c.pipeline.detector.detect
    c.pipeline.detector.detect = lambda rgb: [*detect(rgb), merged]
    stand(c, 1.0)
    result = c.process(camera_frame(*scene(), 1.0))
    np.testing.assert_allclose(
        sorted_points(bags_of(result.seen)), sorted(map(tuple, expected_points()))
    )
    # alone (one bag inside it), such a box is a bag of its own
    c.pipeline.detector.detect = lambda rgb: [*detect(rgb)[:1], merged]
    stand(c, 1.1)
    assert len(bags_of(c.process(camera_frame(*scene(), 1.1)).seen)) == 2


def test_the_selection_makes_the_nearest_bag_the_target_and_another_bag_is_not_taken(predictor):
    c = square_controller(predictor)
    pipeline = c.pipeline
    arm_T_opt = pipeline.arm_T_optical(standing_joint_positions())
    bags = [np.asarray(arm_T_opt.act(p)) for p in expected_points()]
    targets = []
    for k, chosen in enumerate((0, 1, 0)):
        assert c.on_selection(bags[chosen] + [0.05, -0.04, 0.0])  # another bag each time
        stand(c, 1.0 + 0.1 * k)
        result = c.process(camera_frame(*scene(), 1.0 + 0.1 * k))
        assert result.outcome in (Outcome.GRASP, Outcome.TARGET_POINT), result.message
        where = result.grasp.target_point_arm if result.grasp else result.target_point
        targets.append(int(np.argmin([np.linalg.norm(where[:2] - b[:2]) for b in bags])))
    assert targets == [0, 1, 0]
    # a selection where no bag lies: no target, and no other bag taken instead
    assert c.on_selection(bags[0] + [0.0, 1.0, 0.0])
    stand(c, 1.5)
    missing = c.process(camera_frame(*scene(), 1.5))
    assert missing.outcome is Outcome.REJECTED and missing.reason == "no_target"
    assert len(bags_of(missing.seen)) == 2  # the bags are still reported
    # a small move of the selection is the same bag (the last grasp kept); a non-finite point
    # (bad input) clears it
    assert not c.on_selection(bags[0] + [0.0, 1.0, 0.0] + 0.05)
    assert c.on_selection((np.nan, 0.0, 0.0)) and c.selection is None


def test_frames_searched_only_around_the_tracked_bag_report_nothing(predictor):
    """With the region detector, the whole frame is searched every ``redetect_every`` frames:
    only those frames can say which bags are in view."""
    c = square_controller(predictor)
    window = SquareDetector()
    window.input_shape = (32, 32)  # a 32 px window of the 64 x 48 frame
    c.pipeline = GdcPipeline(
        SquareDetector(),
        predictor,
        RobotModel(),
        dataclasses.replace(c.params.pipeline, redetect_every=3),
        region_detector=window,
    )
    reported = []
    for k in range(6):
        stand(c, 1.0 + 0.1 * k)
        result = c.process(camera_frame(*scene(), 1.0 + 0.1 * k))
        reported.append(result.seen is not None)
    assert reported[0] and reported[3] and sum(reported) == 2, reported


@pytest.mark.ros
def test_the_live_node_publishes_every_object_and_follows_the_selection(gdc):  # noqa: F811
    node, probe, executor, pubs, poses = gdc  # test_gdc_node's: K's 64 x 48 frames
    node.controller.pipeline.detector = SquareDetector()
    node.controller.pipeline.region = None  # every frame searched whole
    node.controller.classes = SquareDetector.names
    selection_pub = probe.create_publisher(PointStamped, names.GDC_SELECTION, 10)
    got: dict[str, list] = {"detections": [], "target": poses}
    probe.create_subscription(Detection3DArray, names.GDC_DETECTIONS, got["detections"].append, 10)
    probe.create_subscription(PointStamped, names.GDC_TARGET_POINT, got["target"].append, 10)
    done: list = []
    probe.create_subscription(Header, names.GDC_FRAME_DONE, done.append, 10)
    arm_T_opt = node.controller.pipeline.arm_T_optical(standing_joint_positions())
    bags = [np.asarray(arm_T_opt.act(p)) for p in expected_points()]
    rgb, depth = scene()

    def target_of(msg) -> np.ndarray:
        p = msg.pose.position if isinstance(msg, PoseStamped) else msg.point
        return np.array([p.x, p.y])

    assert spin_until(probe, executor, lambda: selection_pub.get_subscription_count() > 0, 10)
    chosen_by_frame = []
    for k, chosen in enumerate((1, 0)):
        sel = PointStamped()
        sel.header.frame_id = names.ARM_BASE_FRAME
        sel.point.x, sel.point.y, sel.point.z = (float(v) for v in bags[chosen])
        selection_pub.publish(sel)
        assert spin_until(
            probe,
            executor,
            lambda c=chosen: (
                node.controller.selection is not None
                and np.allclose(node.controller.selection, bags[c])
            ),
            10,
        )
        got["target"].clear()
        for attempt in range(20):  # best effort: a lost image is sent again
            if got["target"]:
                break
            _frame(gdc, rgb, depth, t=1.0 + k + 0.01 * attempt)
            spin_until(probe, executor, lambda: bool(got["target"]), 1.0)
        assert got["target"], "no grasp pose or target point for the selected bag"
        where = target_of(got["target"][-1])
        chosen_by_frame.append(int(np.argmin([np.linalg.norm(where - b[:2]) for b in bags])))
    assert chosen_by_frame == [1, 0]
    assert got["detections"], "no gdc/detections"
    msg = got["detections"][-1]
    assert msg.header.frame_id == names.CAMERA_OPTICAL_FRAME
    kinds = [d.results[0].hypothesis.class_id for d in msg.detections]
    assert kinds == ["supply_bag", "supply_bag", "box"]  # the distractor too, with its class
    positions = [d.results[0].pose.pose.position for d in msg.detections[:2]]
    points = sorted((p.x, p.y, p.z) for p in positions)
    np.testing.assert_allclose(points, sorted(map(tuple, expected_points())), atol=1e-6)
    assert all(0.5 < d.results[0].hypothesis.score <= 1.0 for d in msg.detections)
    # the frame's frame_done says the detections went out (a lockstep bridge waits for jtp)
    stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in got["detections"]}
    assert spin_until(probe, executor, lambda: len(done) >= len(stamps), 5)
    flagged = {
        (m.stamp.sec, m.stamp.nanosec)
        for m in done
        if m.frame_id.endswith(names.FRAME_DONE_DETECTIONS)
    }
    assert stamps <= flagged
    selection_pub.publish(PointStamped())  # an empty frame_id: the selection cleared
    assert spin_until(probe, executor, lambda: node.controller.selection is None, 10)
