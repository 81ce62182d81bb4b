"""DES-LGCNN and baselines: shapes, gradients, architecture rules, checkpoints, ONNX."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from des_lgcnn_grasp.networks import (
    DESLGCNN,
    REGISTRY,
    ModelConfig,
    Up,
    build_model,
    count_parameters,
    load_checkpoint,
    save_checkpoint,
    up_cost_ratio,
)

SIZE = 64


def _model(name: str, modality: str = "rgbd", size: int = SIZE):
    torch.manual_seed(0)
    return build_model(ModelConfig(name, modality, size, float(size)))


@pytest.mark.parametrize("name", sorted(REGISTRY))
@pytest.mark.parametrize("modality,channels", [("d", 1), ("rgb", 3), ("rgbd", 4)])
def test_output_shapes_per_modality(name, modality, channels):
    model = _model(name, modality).eval()
    out = model(torch.randn(2, channels, SIZE, SIZE))
    assert len(out) == 4
    for o in out:
        assert o.shape == (2, 1, SIZE, SIZE)


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_gradients_reach_every_parameter(name):
    model = _model(name).train()
    x = torch.randn(2, 4, SIZE, SIZE)
    targets = tuple(torch.rand(2, 1, SIZE, SIZE) for _ in range(4))
    loss, parts = model.compute_loss(x, targets)
    loss.backward()
    assert set(parts) == {"quality", "cos2theta", "sin2theta", "width"}
    for pname, p in model.named_parameters():
        assert p.grad is not None, pname
        assert torch.isfinite(p.grad).all(), pname
    assert sum(float(p.grad.abs().sum()) for p in model.parameters()) > 0


def test_loss_is_sum_of_four_mse():
    preds = tuple(torch.full((1, 1, 4, 4), float(i)) for i in range(4))
    targets = tuple(torch.zeros(1, 1, 4, 4) for _ in range(4))
    loss, parts = DESLGCNN.loss_from_outputs(preds, targets)
    assert float(loss) == pytest.approx(0 + 1 + 4 + 9)
    assert parts["width"] == pytest.approx(9.0)


def test_des_lgcnn_uses_nearest_upsampling_and_no_transposed_conv():
    model = _model("des_lgcnn")
    assert not any(isinstance(m, nn.ConvTranspose2d) for m in model.modules())
    ups = [m for m in model.modules() if isinstance(m, Up)]
    assert len(ups) == 3
    assert all(u.up.mode == "nearest" for u in ups)
    assert sum(type(m).__name__ == "DenseBlock" for m in model.modules()) >= 1
    downs = [m for m in model.modules() if type(m).__name__ == "Down"]
    assert all(isinstance(d.pool, nn.MaxPool2d) for d in downs)
    assert all(sum(isinstance(c, nn.Conv2d) for c in d.modules()) == 2 for d in downs)


def test_up_modules_satisfy_eq6():
    """Eq. 6 < 1 for every UP module of the default configuration."""
    model = _model("des_lgcnn", size=128)
    side = 128 // model.downsample
    c_in = model.up[0].conv[0].in_channels
    for up in model.up:
        c_out = up.conv[0].out_channels
        assert up_cost_ratio(side, c_in, c_out) < 1
        side, c_in = 2 * side, c_out


def test_des_lgcnn_is_lighter_than_grconvnet():
    assert count_parameters(_model("des_lgcnn")) < count_parameters(_model("grconvnet")) / 4


@pytest.mark.parametrize(
    "config,match",
    [
        (ModelConfig("nope", "rgbd", 64, 64.0), "unknown network"),
        (ModelConfig("des_lgcnn", "ir", 64, 64.0), "unknown modality"),
        (ModelConfig("des_lgcnn", "rgbd", 60, 60.0), "multiple of 8"),
        (ModelConfig("des_lgcnn", "rgbd", 64, 64.0, {"bogus": 1}), "unknown DES-LGCNN options"),
    ],
)
def test_bad_configs_raise(config, match):
    with pytest.raises(ValueError, match=match):
        build_model(config)


def test_wrong_input_channels_raise():
    with pytest.raises(ValueError, match="expects"):
        _model("des_lgcnn", "d")(torch.randn(1, 4, SIZE, SIZE))


def test_checkpoint_round_trip_weights_only(tmp_path):
    model = _model("ggcnn2", "d").eval()
    path = tmp_path / "m.pt"
    save_checkpoint(path, model, {"note": "x"})
    raw = torch.load(path, weights_only=True)  # must not need pickled code
    assert raw["config"]["name"] == "ggcnn2" and raw["note"] == "x"
    loaded, _ = load_checkpoint(path)
    x = torch.randn(1, 1, SIZE, SIZE)
    for a, b in zip(model(x), loaded(x), strict=True):
        assert torch.equal(a, b)


def test_load_checkpoint_rejects_other_files(tmp_path):
    path = tmp_path / "other.pt"
    torch.save({"state_dict": {}}, path)
    with pytest.raises(ValueError, match="not a"):
        load_checkpoint(path)
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")


@pytest.mark.parametrize("name", ["des_lgcnn", "ggcnn2"])
def test_onnx_export_matches_torch(tmp_path, name):
    from des_lgcnn_grasp.export import config_from_onnx, export_onnx

    model = _model(name, "rgbd").eval()
    info = export_onnx(model, tmp_path / "m.onnx")
    assert info["max_abs_diff"] <= 1e-4
    assert config_from_onnx((tmp_path / "m.onnx").read_bytes()) == model.config
