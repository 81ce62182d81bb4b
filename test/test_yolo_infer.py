"""Detector API: IoU/NMS hand cases, letterbox geometry, ONNX export and foreign ONNX models."""

from __future__ import annotations

import json
import warnings

import numpy as np
import onnx
import pytest
import torch
from torch import nn

from des_lgcnn_grasp.runtime.detector import (
    Detector,
    DetectorConfig,
    box_iou,
    letterbox,
    nms,
    postprocess,
    read_names,
)
from des_lgcnn_grasp.yolo.export import compare_with_torch, export_model
from des_lgcnn_grasp.yolo.model import YoloConfig, YoloV5, save_checkpoint


def test_box_iou_hand_cases():
    a = np.array([[0, 0, 10, 10]])
    b = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30], [2, 2, 4, 4], [0, 0, 0, 0]])
    np.testing.assert_allclose(box_iou(a, b)[0], [1.0, 50 / 150, 0.0, 4 / 100, 0.0])


def test_nms_keeps_the_best_of_each_overlapping_group():
    boxes = np.array(
        [[0, 0, 10, 10], [1, 0, 11, 10], [20, 20, 30, 30], [0, 0, 10, 10.5], [5, 0, 15, 10]],
        dtype=float,
    )
    scores = np.array([0.9, 0.8, 0.7, 0.95, 0.6])
    # Box 3 wins; 0 and 1 overlap it > 0.45; 4 overlaps box 3 by 1/3 -> kept; 2 is apart.
    assert nms(boxes, scores, 0.45).tolist() == [3, 2, 4]
    assert nms(boxes, scores, 0.45, max_keep=2).tolist() == [3, 2]
    assert nms(np.zeros((0, 4)), np.zeros(0), 0.5).tolist() == []


def test_postprocess_is_class_aware_and_uses_obj_times_cls():
    # Two identical boxes of different classes survive; a duplicate of the same class does not.
    pred = np.array(
        [
            [50, 50, 20, 20, 0.9, 0.9, 0.1],  # class 0, score 0.81
            [51, 50, 20, 20, 0.8, 0.9, 0.1],  # class 0 duplicate, 0.72 -> suppressed
            [50, 50, 20, 20, 0.9, 0.1, 0.8],  # class 1, 0.72 -> kept (other class)
            [10, 10, 4, 4, 0.3, 0.5, 0.5],  # score 0.15 < 0.25 -> dropped
        ],
        dtype=np.float32,
    )
    det = postprocess(pred, conf_threshold=0.25, iou_threshold=0.45)
    np.testing.assert_allclose(det[:, 4], [0.81, 0.72], rtol=1e-6)
    assert det[:, 5].tolist() == [0, 1]
    np.testing.assert_allclose(det[0, :4], [40, 40, 60, 60])


def test_letterbox_round_trip_of_box_coordinates():
    img = np.zeros((480, 640, 3), np.uint8)
    boxed, lb = letterbox(img, 320)
    assert boxed.shape == (320, 320, 3) and lb.scale == 0.5 and (lb.pad_x, lb.pad_y) == (0, 40)
    assert np.all(boxed[:40] == 114) and np.all(boxed[280:] == 114)
    boxes = np.array([[100.0, 50.0, 300.0, 400.0], [0, 0, 640, 480]])
    np.testing.assert_allclose(lb.to_input(boxes)[1], [0, 40, 320, 280])
    np.testing.assert_allclose(lb.to_original(lb.to_input(boxes), 640, 480), boxes)
    tall, lb2 = letterbox(np.zeros((300, 100, 3), np.uint8), (64, 96))
    assert tall.shape == (64, 96, 3) and lb2.pad_y == 0 and lb2.pad_x > 0
    np.testing.assert_allclose(
        lb2.to_original(lb2.to_input(boxes[:1] / 5), 100, 300), boxes[:1] / 5
    )


def _tiny_trained_like_model(size: int = 64, nc: int = 3) -> YoloV5:
    torch.manual_seed(0)
    return YoloV5(YoloConfig(num_classes=nc, input_size=size, names=("a", "b", "c")[:nc])).eval()


def test_onnx_export_matches_torch(tmp_path):
    model = _tiny_trained_like_model()
    path = export_model(model, tmp_path / "m.onnx", training={"seed": 3})
    assert compare_with_torch(model, path) <= 1e-4
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert json.loads(meta["training"]) == {"seed": 3} and meta["stride"] == "32"
    save_checkpoint(tmp_path / "m.pt", model)
    names = tmp_path / "names.txt"
    names.write_text("a\nb\nc\n")
    img = np.random.default_rng(1).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    cfg = DetectorConfig(conf_threshold=0.0, max_detections=20)
    onnx_det = Detector.from_files(path, names, cfg)
    torch_det = Detector.from_files(tmp_path / "m.pt", names, cfg)
    assert (onnx_det.backend, torch_det.backend) == ("onnxruntime", "torch")
    batch, _ = onnx_det.preprocess(img)
    np.testing.assert_allclose(onnx_det._backend(batch), torch_det._backend(batch), atol=1e-3)
    assert onnx_det.detect_array(img).shape == torch_det.detect_array(img).shape == (20, 6)
    # Names are also embedded as Ultralytics-style metadata.
    assert Detector.from_files(path).names == ["a", "b", "c"]


class _FakeUltralytics(nn.Module):
    """Stands in for an Ultralytics YOLOv5 export: [1, N, 5 + C], one confident box.

    The planted box is at input-pixel centre (32, 40), 16x8, class 1 of 2 — computed from the
    image so the graph keeps its input.
    """

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        n = 10
        base = images.mean() * 0.0
        rows = torch.zeros(1, n, 7) + base
        rows[0, :, 0:4] = torch.tensor([5.0, 5.0, 2.0, 2.0])
        rows[0, 3] = torch.tensor([32.0, 40.0, 16.0, 8.0, 0.9, 0.1, 0.95])
        return rows


def _export_fake(path, module: nn.Module, size=(64, 64)):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            (torch.zeros(1, 3, *size),),
            str(path),
            dynamo=False,
            opset_version=17,
            input_names=["images"],
            output_names=["output0"],
        )


def test_foreign_yolov5_layout_onnx_loads_with_a_names_file(tmp_path):
    path = tmp_path / "yolov5_export.onnx"
    _export_fake(path, _FakeUltralytics())
    names = tmp_path / "classes.txt"
    names.write_text("cat\n  dog \n\n")
    det = Detector.from_files(path, names)
    assert det.names == ["cat", "dog"] and det.input_shape == (64, 64)
    # 128x96 image -> scale 0.5, padded 8 px top/bottom: input (32, 40) -> original (64, 64).
    found = det.detect(np.zeros((96, 128, 3), np.uint8))
    assert len(found) == 1
    d = found[0]
    assert d.class_name == "dog" and d.class_id == 1 and d.score == pytest.approx(0.855)
    np.testing.assert_allclose(d.box_xyxy, [48, 56, 80, 72])
    assert det.best(np.zeros((96, 128, 3), np.uint8), "cat") is None
    with pytest.raises(KeyError, match="unknown class 'bird'"):
        det.best(np.zeros((96, 128, 3), np.uint8), "bird")


def test_class_count_mismatch_is_a_clear_error(tmp_path):
    path = tmp_path / "yolov5_export.onnx"
    _export_fake(path, _FakeUltralytics())
    names = tmp_path / "coco.txt"
    names.write_text("person\nbicycle\ncar\n")
    with pytest.raises(ValueError, match="predicts 2 classes but 3 class names"):
        Detector.from_files(path, names)


def test_output_without_yolov5_layout_is_rejected(tmp_path):
    class TwoD(nn.Module):
        def forward(self, images):
            return images.mean(dim=(2, 3))  # [1, 3]

    path = tmp_path / "classifier.onnx"
    _export_fake(path, TwoD())
    names = tmp_path / "n.txt"
    names.write_text("x\n")
    with pytest.raises(ValueError, match=r"\[1, N, 5 \+ classes\]"):
        Detector.from_files(path, names)


def test_bad_images_and_files_are_clear_errors(tmp_path):
    path = tmp_path / "m.onnx"
    _export_fake(path, _FakeUltralytics())
    names = tmp_path / "n.txt"
    names.write_text("cat\ndog\n")
    det = Detector.from_files(path, names)
    with pytest.raises(TypeError, match="uint8"):
        det.detect(np.zeros((48, 64, 3), np.float32))
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        det.detect(np.zeros((48, 64), np.uint8))
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        det.detect(np.zeros((48, 64, 4), np.uint8))
    with pytest.raises(FileNotFoundError):
        Detector.from_files(tmp_path / "missing.onnx", names)
    with pytest.raises(ValueError, match="no class-name file"):
        Detector.from_files(path)
    (tmp_path / "dup.txt").write_text("a\na\n")
    with pytest.raises(ValueError, match="duplicate"):
        read_names(tmp_path / "dup.txt")
