"""The GDC pipeline with the shipped models on rendered sim frames (ground truth from MuJoCo)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from des_lgcnn_grasp.runtime.config import GdcNodeConfig
from des_lgcnn_grasp.runtime.detector import Detector, DetectorConfig
from des_lgcnn_grasp.runtime.inference import GraspPredictor
from des_lgcnn_grasp.runtime.pipeline import GdcPipeline, GdcRejected
from grasp_eval.gdc_eval import evaluate
from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.params import build_config, load_parameters_file
from quadruped_grasp.robot_model import resolve_model_path
from quadruped_grasp.ros.camera_info import camera_info_msg
from sim_bridge.simulation import SimConfig, Simulation


@pytest.fixture(scope="module")
def pipeline() -> GdcPipeline:
    detector = Detector.from_files(
        resolve_model_path("nets/yolo_supply.onnx"),
        resolve_model_path("nets/yolo_classes.txt"),
        DetectorConfig(num_threads=1),
    )
    return GdcPipeline(
        detector, GraspPredictor(resolve_model_path("nets/des_lgcnn_rgbd.pt"), threads=1)
    )


def test_the_bag_is_found_and_located_on_50_randomised_sim_frames(pipeline):
    """Issue targets: detection recall >= 95 %, median position error to the grasp region < 2 cm."""
    summary = evaluate(pipeline, n=51, seed=5000)
    assert summary.n == 51
    assert summary.recall >= 0.95, [s.reason for s in summary.samples if not s.detected]
    assert summary.position_error_median_m < 0.02


@pytest.fixture(scope="module")
def frame(static_scene_frame):
    f, js = static_scene_frame
    return f, dict(zip(js.names, js.position, strict=True))


def test_a_bag_cut_by_the_image_border_is_rejected_not_guessed(pipeline, frame):
    f, joints = frame
    k = PinholeIntrinsics(f.fx, f.fy, f.cx, f.cy, 640, 480)
    box = pipeline.select(pipeline.detector.detect(f.rgb), "supply_bag").box_xyxy
    shift = int(box[0] + (box[2] - box[0]) / 2)  # move the bag half out of the left edge
    rgb = np.roll(f.rgb, -shift, axis=1)
    rgb[:, -shift:] = 0
    depth = np.roll(f.depth_m, -shift, axis=1)
    depth[:, -shift:] = np.nan
    with pytest.raises(GdcRejected) as err:
        pipeline.process(rgb, depth, k, joints)
    assert err.value.reason in ("truncated", "no_target")


def test_no_target_no_depth_and_bad_images_are_rejected_with_reasons(pipeline, frame):
    f, joints = frame
    k = PinholeIntrinsics(f.fx, f.fy, f.cx, f.cy, 640, 480)
    blank = np.full_like(f.rgb, 80)
    cases = {
        "no_target": (blank, f.depth_m, joints),
        "no_depth": (f.rgb, np.full_like(f.depth_m, np.nan), joints),
        "bad_image": (f.rgb[:, :, 0], f.depth_m, joints),
        "no_joint_state": (f.rgb, f.depth_m, {}),
    }
    for reason, (rgb, depth, js) in cases.items():
        with pytest.raises(GdcRejected) as err:
            pipeline.process(rgb, depth, k, js)
        assert err.value.reason == reason, (reason, str(err.value))
    result = pipeline.process(f.rgb, f.depth_m, k, joints)  # and the good frame works
    assert result.grasp_pose.is_finite() and set(result.stage_ms) == {
        "detect",
        "crop",
        "cnn",
        "decode",
        "transform",
    }


def test_gdc_poses_are_good_wherever_gdc_publishes(pipeline):
    """Along the JTP's approach, with the D435 depth model the closed loop sees, the poses GDC
    publishes (beyond its configured d_min) have a median error < 5 cm in every distance bin,
    < 3 cm across the bag (the jaw's closing direction; 300 mm of stroke). Since the approach
    ends at a pre-grasp pose above the bag (issue 33) the camera looks down on it from 0.25-0.30
    m, where gdc's spot slides along the bag: 4.7 cm there (3.7 along, 1.1 across; it was < 4.5
    cm on the paper's diagonal approach). Closer than d_min the
    grasp slides > 4 cm along the bag (the reason for the value; 4.6 cm on the descent from the
    pre-grasp pose, > 5 cm on the diagonal approach). With perfect depth the same
    frames gave < 4 cm and < 2 cm (results/gdc_approach_perfect_depth.json): the stereo shadow
    beside the bag moves the net's grasp across it by up to 0.7 cm at 0.3-0.4 m."""
    from grasp_eval.gdc_eval import evaluate_approach

    flat = load_parameters_file(Path(__file__).parents[1] / "config" / "gdc.yaml", "gdc")
    flat.pop("use_sim_time", None)
    d_min = build_config(GdcNodeConfig, flat).stop_distance  # where gdc stops detecting
    bins = evaluate_approach(pipeline, n=12, seed=500)  # as results/gdc_approach.json
    published = [b for b in bins if b["d_m"][0] >= d_min and b["detected"]]
    assert published and sum(b["detected"] for b in published) >= 40
    for b in published:
        assert b["error_median_m"] < 0.05, b
        assert b["axis_error_median_m"][1] < 0.03, b
    inside = [b for b in bins if b["d_m"][1] <= d_min and b["detected"]]
    assert inside and max(b["axis_error_median_m"][0] for b in inside) > 0.04


def test_tracking_keeps_the_previous_grasp_spot_while_it_stays_nearly_as_good(pipeline, frame):
    """A second quality peak 20 px away: without a previous grasp (or when the second peak is
    too weak) eq. 8's best pixel wins; with the previous grasp at the second spot, that spot is
    kept. Flipping between such spots reads downstream as target motion."""
    import dataclasses

    from des_lgcnn_grasp.runtime.inference import Prediction

    f, joints = frame
    k = PinholeIntrinsics(f.fx, f.fy, f.cx, f.cy, 640, 480)
    decode = pipeline.predictor.decode

    def with_second_peak(ratio, only_second=False):
        def fake(raw, depth=None, fx=None, fy=None, k=1, weight=None):
            pred = decode(raw, depth, fx, fy, k=1, weight=weight)
            best = pred.grasps[0]
            u = best.grasp.u + (20 if best.grasp.u < 64 else -20)
            g = dataclasses.replace(best.grasp, u=u, quality=ratio * best.grasp.quality)
            second = dataclasses.replace(best, grasp=g)
            return Prediction(pred.maps, [second] if only_second else [best, second][:k])

        return fake

    try:
        pipeline.predictor.decode = with_second_peak(0.9)
        free = pipeline.process(f.rgb, f.depth_m, k, joints)
        pipeline.config = dataclasses.replace(pipeline.config, track_candidates=1)
        other = pipeline.process(
            f.rgb, f.depth_m, k, joints, previous_point=free.point_arm_base + [0.0, 0.3, 0.0]
        )
        assert np.allclose(other.point_arm_base, free.point_arm_base)  # tracking off: best
        pipeline.config = dataclasses.replace(pipeline.config, track_candidates=5)
        pipeline.predictor.decode = with_second_peak(0.9, only_second=True)
        second = pipeline.process(f.rgb, f.depth_m, k, joints)  # where that spot lands
        assert np.linalg.norm(second.point_arm_base - free.point_arm_base) > 0.02
        pipeline.predictor.decode = with_second_peak(0.9)
        kept = pipeline.process(f.rgb, f.depth_m, k, joints, previous_point=second.point_arm_base)
        assert np.allclose(kept.point_arm_base, second.point_arm_base)
        back = pipeline.process(f.rgb, f.depth_m, k, joints, previous_point=free.point_arm_base)
        assert np.allclose(back.point_arm_base, free.point_arm_base)
        pipeline.predictor.decode = with_second_peak(0.5)  # below track_quality_ratio 0.7
        weak = pipeline.process(f.rgb, f.depth_m, k, joints, previous_point=second.point_arm_base)
        assert np.allclose(weak.point_arm_base, free.point_arm_base)
    finally:
        pipeline.predictor.decode = decode
        pipeline.config = dataclasses.replace(pipeline.config, track_candidates=5)


def test_a_byteswapped_depth_image_or_absurd_intrinsics_never_give_a_pose(pipeline, frame):
    """Attack case 6: a 16UC1 depth flagged big-endian with its bytes not swapped gave a pose
    2.9 m below the arm base; CameraInfo with fx = fy = 1e-9 one ~1e10 m away."""
    from quadruped_grasp.ros.image_conversion import depth_to_metres, numpy_to_image

    f, joints = frame
    k = PinholeIntrinsics(f.fx, f.fy, f.cx, f.cy, 640, 480)
    mm = np.nan_to_num(np.round(f.depth_m * 1000.0), nan=0.0).astype(np.uint16)
    good = pipeline.process(f.rgb, depth_to_metres(numpy_to_image(mm, "16UC1")), k, joints)
    swapped = numpy_to_image(mm, "16UC1", is_bigendian=True)  # honest big-endian bytes
    same = pipeline.process(f.rgb, depth_to_metres(swapped), k, joints)
    np.testing.assert_allclose(same.point_arm_base, good.point_arm_base, atol=1e-9)
    lying = numpy_to_image(mm, "16UC1")
    lying.is_bigendian = 1  # little-endian bytes flagged big-endian: every value misread
    with pytest.raises(GdcRejected) as err:
        pipeline.process(f.rgb, depth_to_metres(lying), k, joints)
    assert err.value.reason == "no_depth" and "valid depth on" in str(err.value)
    # and were the box's depth plausible, the reach check is the last guard (below)
    info = camera_info_msg(k)
    info.k[0] = info.k[4] = 1e-9
    with pytest.raises(ValueError, match="field of view"):
        PinholeIntrinsics.from_camera_info(info)


def test_a_grasp_point_outside_the_frustum_depth_range_or_reach_is_refused(pipeline):
    k = PinholeIntrinsics(500.0, 500.0, 319.5, 239.5, 640, 480)
    pipeline.check_plausible(np.array([0.0, 0.0, 0.8]), np.array([0.7, 0.0, -0.3]), k)  # fine
    for p_opt, p_arm, fragment in (
        ([0.0, 0.0, 0.8], [0.0, 0.0, -2.9], "beyond its reach"),
        ([0.0, 0.0, 9.0], [0.7, 0.0, -0.3], "depth"),
        ([5.0, 0.0, 0.8], [0.7, 0.0, -0.3], "outside the 640x480 image"),
        ([0.0, np.nan, 0.8], [0.7, 0.0, -0.3], "not finite"),
    ):
        with pytest.raises(GdcRejected, match=fragment) as err:
            pipeline.check_plausible(np.array(p_opt), np.array(p_arm), k)
        assert err.value.reason == "implausible_pose"
    assert 1.5 < pipeline.max_grasp_distance < 2.5  # the arm's 1.6 m links + the margin


def test_a_far_bag_gives_a_target_point_and_the_zoomed_centre_finds_it(pipeline):
    """Issue 18: the bag on the ground 2.0-3.0 m from the robot, the camera gazing at it. Beyond
    the arm's reach no grasp pose, but a target point within 12 cm of the bag's top centre
    (nearer, with the pose); at 2.75-3 m only the enlarged centre crop (far_zoom) finds it."""
    import dataclasses
    import math

    from grasp_eval.ground_truth import pose_se3
    from jtp_planner.gaze import gaze_joints
    from jtp_planner.kinematics import ArmKinematics
    from quadruped_grasp import names
    from quadruped_grasp.standing import standing_joint_positions
    from sim_bridge.simulation import WorldLayout

    kin = ArmKinematics(pipeline.robot)
    no_zoom = GdcPipeline(
        pipeline.detector,
        pipeline.predictor,
        pipeline.robot,
        dataclasses.replace(pipeline.config, far_zoom=1.0),
    )
    sim = Simulation(SimConfig(), seed=3)
    found_far_only_zoomed = 0
    try:
        for d, b in ((2.0, 0.0), (2.5, 30.0), (2.75, 0.0), (3.0, -20.0)):
            x, y = d * math.cos(math.radians(b)), d * math.sin(math.radians(b))
            theta, _ = gaze_joints(kin, (x - 0.5, y, 0.06 - 0.72))
            joints = standing_joint_positions()
            joints.update(dict(zip(names.ARM_JOINTS, theta, strict=True)))
            sim.reset(WorldLayout(target_xyz_yaw=(x, y, 0.06, 0.4), joint_positions=joints))
            f = sim.render_camera()
            js = dict(zip(sim.joint_state().names, sim.joint_state().position, strict=True))
            base, target = (pose_se3(*p) for p in (sim.base_pose(), sim.target_pose()))
            q = pipeline.robot.q_from_joints(js)
            arm_base = base * pipeline.robot.relative_pose(
                q, names.BASE_FRAME, names.ARM_BASE_FRAME
            )
            top = arm_base.actInv(target.translation + np.array([0.0, 0.0, 0.06]))
            seen = pipeline.find(f.rgb, f.depth_m, f.intrinsics, js)
            point = seen.target_point
            assert point is not None and np.linalg.norm(point - top) < 0.12, (d, point, top)
            try:  # within the arm's reach + margin (2 m) a grasp pose, beyond it a rejection
                assert pipeline.grasp(seen).target_point_arm is point
                assert d < 2.5
            except GdcRejected as exc:
                assert d >= 2.5 and exc.reason == "implausible_pose", (d, exc.reason)
            try:
                no_zoom.find(f.rgb, f.depth_m, f.intrinsics, js)
            except GdcRejected as exc:
                assert exc.reason == "no_target"
                found_far_only_zoomed += d >= 2.75
    finally:
        sim.close()
    assert found_far_only_zoomed >= 1
