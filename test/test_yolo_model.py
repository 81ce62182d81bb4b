"""YOLOv5-architecture model: output layout, decode semantics, sizes and checkpoints."""

from __future__ import annotations

import pytest
import torch

from des_lgcnn_grasp.yolo.model import (
    DEFAULT_ANCHORS,
    STRIDES,
    YoloConfig,
    YoloV5,
    load_checkpoint,
    save_checkpoint,
)


def _model(nc: int = 3, size: int = 64, variant: str = "n") -> YoloV5:
    torch.manual_seed(0)
    return YoloV5(YoloConfig(num_classes=nc, variant=variant, input_size=size))


def test_eval_output_is_yolov5_export_layout():
    model = _model(nc=3, size=96).eval()
    with torch.no_grad():
        out = model(torch.rand(2, 3, 96, 96))
    n = 3 * sum((96 // s) ** 2 for s in STRIDES)
    assert out.shape == (2, n, 5 + 3)
    assert model.config.num_predictions == n
    # objectness and class scores are probabilities (post-sigmoid), wh positive pixels
    assert torch.all((out[..., 4:] >= 0) & (out[..., 4:] <= 1))
    assert torch.all(out[..., 2:4] > 0)


def test_training_output_is_raw_per_level_maps():
    model = _model(nc=2, size=64).train()
    raw = model(torch.rand(1, 3, 64, 64))
    assert [tuple(r.shape) for r in raw] == [(1, 3, 64 // s, 64 // s, 7) for s in STRIDES]


def test_decode_places_boxes_at_cell_centres_with_anchor_sizes():
    """Zero logits -> sigmoid 0.5 -> centre of the cell, wh = anchor (YOLOv5's decode)."""
    model = _model(nc=2, size=64).eval()
    for conv in model.detect.m:
        torch.nn.init.zeros_(conv.weight)
        torch.nn.init.zeros_(conv.bias)
    with torch.no_grad():
        out = model(torch.rand(1, 3, 64, 64))[0]
    # First level (stride 8, 8x8 cells): rows are anchor-major, then y, then x.
    cells = 64 // 8
    first = out[: 3 * cells * cells].view(3, cells, cells, 7)
    assert first[0, 0, 0, :2].tolist() == [4.0, 4.0]  # centre of cell (0, 0)
    assert first[1, 2, 5, :2].tolist() == [5 * 8 + 4.0, 2 * 8 + 4.0]
    assert first[2, 0, 0, 2:4].tolist() == list(map(float, DEFAULT_ANCHORS[0][2]))
    assert torch.allclose(out[:, 4:], torch.full_like(out[:, 4:], 0.5))
    last = out[-1]  # last anchor of stride 32, bottom-right cell
    assert last[:4].tolist() == [32 + 16.0, 32 + 16.0, *map(float, DEFAULT_ANCHORS[2][2])]


def test_width_multiplier_grows_the_model():
    n = sum(p.numel() for p in _model(variant="n").parameters())
    s = sum(p.numel() for p in _model(variant="s").parameters())
    assert 3.5 * n < s < 4.5 * n  # twice the width -> about four times the weights


def test_checkpoint_round_trip_weights_only(tmp_path):
    model = _model(nc=4, size=64).eval()
    path = tmp_path / "m.pt"
    save_checkpoint(path, model, {"seed": 7})
    payload = torch.load(path, weights_only=True)
    assert payload["config"]["num_classes"] == 4
    loaded, extra = load_checkpoint(path)
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        assert torch.equal(model(x), loaded(x))
    assert extra == {"seed": 7}


def test_bad_configs_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="multiple of 32"):
        YoloConfig(num_classes=2, input_size=100)
    with pytest.raises(ValueError, match="variant"):
        YoloConfig(num_classes=2, variant="x9")
    with pytest.raises(ValueError, match="names"):
        YoloConfig(num_classes=2, names=("a",))
    bogus = tmp_path / "bogus.pt"
    torch.save({"state_dict": {}}, bogus)
    with pytest.raises(ValueError, match="not a"):
        load_checkpoint(bogus)
