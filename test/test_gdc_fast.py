"""gdc's speed levers: the window around the last box (region_tracker), the int8 models, the
ONNX Runtime session options and the models gdc reports it loaded. Speed itself is measured
by ``grasp_eval.gdc_speed`` only; these check that each lever still does what it should."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

from des_lgcnn_grasp.runtime.config import GdcConfig, GdcNodeConfig
from des_lgcnn_grasp.runtime.detector import Detection, Detector, DetectorConfig, box_iou
from des_lgcnn_grasp.runtime.inference import GraspPredictor
from des_lgcnn_grasp.runtime.models import build_pipeline
from des_lgcnn_grasp.runtime.onnx_session import ort_session
from des_lgcnn_grasp.runtime.pipeline import GdcPipeline, GdcRejected
from des_lgcnn_grasp.runtime.region_tracker import RegionTracker, Window, window_around
from grasp_eval.gdc_speed import render_frames
from quadruped_grasp.robot_model import RobotModel, resolve_model_path

NETS = resolve_model_path("nets")
CLASSES = NETS / "yolo_classes.txt"


# --- the window ----------------------------------------------------------------------------
def test_the_window_is_centred_on_the_box_and_kept_inside_the_frame():
    w = window_around((300, 200, 340, 260), 320, 640, 480, 0.25)
    assert (w.x0, w.y0, w.side) == (160, 70, 320)
    corner = window_around((600, 440, 630, 470), 320, 640, 480, 0.25)
    assert (corner.x0, corner.y0) == (320, 160)  # moved inside, the box at its far corner


def test_no_window_when_the_box_with_its_margin_does_not_fit_or_the_frame_is_small():
    assert window_around((100, 100, 360, 200), 320, 640, 480, 0.25) is None  # 260 * 1.5 > 320
    assert window_around((100, 100, 360, 200), 320, 640, 480, 0.0) is not None
    assert window_around((10, 10, 50, 50), 320, 300, 480, 0.25) is None


def test_a_box_on_an_inner_window_edge_is_cut_one_on_the_frame_edge_is_not():
    inner = Window(100, 100, 320)
    det = Detection((0.5, 50, 40, 90), 0.9, 0, "bag")
    assert inner.cuts(det, 640, 480)
    assert not Window(0, 100, 320).cuts(det, 640, 480)
    assert not inner.cuts(dataclasses.replace(det, box_xyxy=(20, 50, 60, 90)), 640, 480)
    assert inner.to_frame(det).box_xyxy == (100.5, 150, 140, 190)
    rgb = np.arange(480 * 640 * 3, dtype=np.uint32).reshape(480, 640, 3)
    assert np.shares_memory(inner.crop(rgb), rgb) and inner.crop(rgb).shape == (320, 320, 3)


class SquareFinder:
    """A detector of the one bright square in an image; counts its calls and image sizes."""

    def __init__(self, input_size: int):
        self.input_shape = (input_size, input_size)
        self.calls: list[tuple[int, int]] = []

    def detect(self, rgb):
        self.calls.append(rgb.shape[:2])
        ys, xs = np.nonzero(rgb[..., 0] > 128)
        if not len(xs):
            return []
        box = (float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1))
        return [Detection(box, 0.9, 0, "bag")]


def square_frame(x: int, y: int, size: int = 60) -> np.ndarray:
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[y : y + size, x : x + size] = 255
    return rgb


def pipeline_with(full, region, redetect_every: int) -> GdcPipeline:
    config = dataclasses.replace(GdcConfig(target_type="bag"), redetect_every=redetect_every)
    return GdcPipeline(full, None, RobotModel(), config, region)


def test_a_moving_box_is_followed_in_the_window_and_the_frame_searched_at_the_fixed_rate():
    full, region = SquareFinder(320), SquareFinder(160)
    pipeline = pipeline_with(full, region, redetect_every=5)
    xs = [40 + 25 * k for k in range(22)]  # 6 px of the window per frame, to the frame edge
    for k, x in enumerate(xs):
        y = 100 + 8 * k
        det = pipeline.find_target(square_frame(x, y), "bag")
        assert det.box_xyxy == (x, y, x + 60, y + 60), k
    assert len(full.calls) == 5  # frames 0, 5, 10, 15, 20
    assert len(region.calls) == len(xs) - 5 and set(region.calls) == {(320, 320)}


def test_a_lost_target_sends_the_search_back_to_the_whole_frame():
    full, region = SquareFinder(320), SquareFinder(160)
    pipeline = pipeline_with(full, region, redetect_every=100)
    pipeline.find_target(square_frame(100, 100), "bag")
    jumped = pipeline.find_target(square_frame(500, 380), "bag")  # out of the window: a miss
    assert jumped.box_xyxy == (500, 380, 560, 440) and len(full.calls) == 2
    with pytest.raises(GdcRejected):
        pipeline.find_target(np.zeros((480, 640, 3), np.uint8), "bag")
    assert pipeline.region.box is None
    pipeline.find_target(square_frame(100, 100), "bag")
    pipeline.forget_target()
    pipeline.find_target(square_frame(110, 100), "bag")
    # the two squares, the empty frame whole and its zoomed centre, the square after the empty
    # frame and after forget_target: all searched whole
    assert len(full.calls) == 6 and len(region.calls) == 2  # the jump and the empty frame


def test_the_window_side_is_the_region_input_at_the_full_frames_scale():
    tracker = RegionTracker(SquareFinder(160), (320, 320))
    assert tracker.side(640, 480) == 320
    with pytest.raises(ValueError):
        RegionTracker(SquareFinder(160), (320, 320), redetect_every=0)


# --- the shipped models --------------------------------------------------------------------
@pytest.fixture(scope="module")
def frames():
    """Two placements, eight frames each, the arm sweeping (gdc_speed's frames)."""
    return [f for seq in render_frames(2, 8, 4242) for f in seq]


def detector(name: str) -> Detector:
    return Detector.from_files(NETS / name, CLASSES, DetectorConfig(num_threads=1))


# IoU with the float whole-frame detector's box, measured on these frames: int8 whole frame
# 0.86-0.99 (median 0.97); the window's detector 0.75-0.89 (median 0.82 in float, 0.84 in
# int8): it sees the bag without the letterbox's grey bands, and its boxes are a little
# different (gdc_speed: the grasp's position and roll errors are unchanged).
@pytest.mark.parametrize(
    ("fast", "least", "median"),
    [("yolo_supply_int8.onnx", 0.8, 0.93), ("yolo_supply_160_int8.onnx", 0.7, 0.8)],
)
def test_the_int8_detectors_find_the_float_detectors_box(frames, fast, least, median):
    ref = detector("yolo_supply.onnx")
    pipeline = GdcPipeline(ref, None, RobotModel())
    int8 = detector(fast)
    side = RegionTracker(int8, ref.input_shape).side(640, 480)
    ious = []
    for f in frames:
        box = pipeline.select(ref.detect(f["rgb"]), "supply_bag")
        window = window_around(box.box_xyxy, side, 640, 480, 0.0)
        if int8.input_shape == ref.input_shape:
            got = pipeline.select(int8.detect(f["rgb"]), "supply_bag")
        else:
            got = window.to_frame(pipeline.select(int8.detect(window.crop(f["rgb"])), "supply_bag"))
        ious.append(box_iou(np.array([box.box_xyxy]), np.array([got.box_xyxy]))[0, 0])
    assert min(ious) > least and np.median(ious) > median, np.round(ious, 2)


@pytest.mark.parametrize("net", ["des_lgcnn_rgbd", "v4/des_lgcnn_rgbd"])
def test_the_int8_grasp_network_agrees_with_the_float_one(frames, net):
    """Each int8 export (gdc's default is the v4 one since issue 31) against its float net."""
    ref = GraspPredictor(NETS / f"{net}.onnx", threads=1)
    int8 = GraspPredictor(NETS / f"{net}_int8.onnx", threads=1)
    assert int8.config == ref.config  # the export's metadata came along
    pipeline = GdcPipeline(detector("yolo_supply.onnx"), ref, RobotModel())
    moved = []
    for f in frames:
        crop = pipeline.process(f["rgb"], f["depth"], f["k"], f["joints"]).crop
        a, b = ref.raw_maps(crop.rgb, crop.depth), int8.raw_maps(crop.rgb, crop.depth)
        for x, y in zip(a, b, strict=True):
            assert np.abs(x - y).max() < 0.25 and np.abs(x - y).mean() < 0.03
        ga = ref.decode(a, crop.depth, crop.fx, crop.fy).grasps[0].grasp
        gb = int8.decode(b, crop.depth, crop.fx, crop.fy).grasps[0].grasp
        moved.append(np.hypot(ga.u - gb.u, ga.v - gb.v))
    assert np.median(moved) <= 3.0  # px of the 128 px crop


def test_the_fast_pipeline_loses_no_target_on_a_sweep_and_is_deterministic(frames):
    pipeline, _ = build_pipeline(GdcNodeConfig(threads=1))
    assert pipeline.region is not None  # the default searches the window
    old = GdcPipeline(detector("yolo_supply.onnx"), GraspPredictor(NETS / "des_lgcnn_rgbd.onnx"))

    def run(p):
        p.forget_target()
        out = []
        for f in frames:
            try:
                out.append(p.process(f["rgb"], f["depth"], f["k"], f["joints"]))
            except GdcRejected as exc:
                out.append(exc.reason)
        return out

    first, second, today = run(pipeline), run(pipeline), run(old)
    assert sum(not isinstance(r, str) for r in today) >= len(frames) - 2
    for a, b, ref in zip(first, second, today, strict=True):
        if isinstance(ref, str):
            continue
        assert not isinstance(a, str), a  # the target is not lost where today's found it
        assert np.array_equal(a.point_arm_base, b.point_arm_base)
        iou = box_iou(np.array([ref.detection.box_xyxy]), np.array([a.detection.box_xyxy]))
        assert iou[0, 0] > 0.7  # see the detectors' test above
        assert np.linalg.norm(ref.point_arm_base - a.point_arm_base) < 0.03


# --- session options and the loaded models -------------------------------------------------
def test_both_networks_run_with_the_threads_and_options_asked_for():
    data = (NETS / "des_lgcnn_rgbd_int8.onnx").read_bytes()
    opts = ort_session(data, 3).get_session_options()
    assert opts.intra_op_num_threads == 3 and opts.inter_op_num_threads == 1
    assert opts.graph_optimization_level == ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    assert opts.execution_mode == ort.ExecutionMode.ORT_SEQUENTIAL
    net = GraspPredictor(NETS / "des_lgcnn_rgbd.onnx", threads=2)
    assert net._session.get_session_options().intra_op_num_threads == 2
    det = Detector.from_files(
        NETS / "yolo_supply_int8.onnx", CLASSES, DetectorConfig(num_threads=2)
    )
    assert det._backend.session.get_session_options().intra_op_num_threads == 2


def test_the_pipeline_reports_the_files_it_loaded_and_today_s_stays_selectable():
    params = GdcNodeConfig(threads=1)
    pipeline, loaded = build_pipeline(params)
    roles = {m.role: m for m in loaded}
    assert set(roles) == {"detector_model", "detector_region_model", "grasp_model"}
    for m in loaded:
        digest = hashlib.sha256(resolve_model_path(m.path).read_bytes()).hexdigest()
        assert m.sha256 == digest and m.line().startswith(f"{m.path} sha256:{digest[:16]}")
    today = dataclasses.replace(
        params,
        detector_model="nets/yolo_supply.onnx",
        detector_region_model="",
        grasp_model="nets/des_lgcnn_rgbd.onnx",
    )
    old, loaded = build_pipeline(today)
    assert old.region is None and [m.role for m in loaded] == ["detector_model", "grasp_model"]


@pytest.mark.slow
def test_the_committed_fast_models_are_what_gdc_models_builds(tmp_path: Path):
    from grasp_eval.gdc_models import build

    made = build(tmp_path)["models"]
    for name, entry in made.items():
        assert entry["sha256"] == hashlib.sha256((NETS / name).read_bytes()).hexdigest(), name


def test_the_speed_bench_ends_on_gdc_s_defaults_and_reports_its_stages():
    """gdc_speed's last variant is what gdc loads by default; every variant gives its stage
    times, its accuracy and a ratio to today's from the same frames (speed itself is not
    checked here)."""
    from grasp_eval import gdc_speed

    shipped = gdc_speed.VARIANTS[-1]
    cfg = GdcNodeConfig()
    assert (shipped.detector_model, shipped.detector_region_model, shipped.grasp_model) == (
        cfg.detector_model,
        cfg.detector_region_model,
        cfg.grasp_model,
    )
    out = gdc_speed.measure(n_placements=1, frames=3, rounds=2, seed=1000, threads=1)
    assert out["frames"] == 3 and list(out["variants"]) == [v.name for v in gdc_speed.VARIANTS]
    for name, row in out["variants"].items():
        assert row["recall"] > 0, name
        assert {"detect", "crop", "cnn", "decode", "transform"} <= set(row["stage_ms_median"])
        assert sum(row["stage_ms_median"].values()) > 0 and row["ratio_to_today_median"] > 0
    assert out["variants"]["today"]["ratio_to_today_median"] == 1.0
