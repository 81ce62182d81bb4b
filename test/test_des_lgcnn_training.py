"""Training lowers the loss, resumes exactly; evaluation, inference API and CLI end to end."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from des_lgcnn_grasp.datasets import JacquardDataset
from des_lgcnn_grasp.datasets.synthetic import SyntheticConfig, generate
from des_lgcnn_grasp.evaluate import evaluate
from des_lgcnn_grasp.networks import load_checkpoint
from des_lgcnn_grasp.runtime.inference import GraspPredictor, crop_for_network
from des_lgcnn_grasp.train import TrainConfig, train

SIZE = 64


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("grasp_data")
    generate(SyntheticConfig(n=12, seed=21, image_size=SIZE), out, progress=False)
    return out


def _cfg(**kw):
    base = dict(
        input_size=SIZE,
        schedule_scale=0.02,
        batch_size=4,
        val_images=4,
        threads=1,
        max_train_images=4,
    )
    base.update(kw)
    return TrainConfig(**base)


def test_tiny_training_run_lowers_the_loss(data, tmp_path):
    # Four images, no augmentation, Adam: the loss must fall well below its start.
    summary = train(
        _cfg(optimizer="adam", lr=3e-3, augment=False, schedule_scale=0.04),
        data,
        tmp_path,
        progress=False,
    )
    losses = [h["loss"] for h in summary["history"]]
    assert len(losses) == 16
    assert losses[-1] < 0.6 * losses[0]
    model, payload = load_checkpoint(tmp_path / "model.pt")
    assert model.config.input_size == SIZE and "train_config" in payload


def test_resume_reproduces_the_uninterrupted_run(data, tmp_path):
    cfg = _cfg(schedule_scale=0.01)  # 4 epochs of one step each
    ref = train(cfg, data, tmp_path / "ref", progress=False)
    assert len(ref["history"]) == 4
    stopped = train(_cfg(schedule_scale=0.01, max_steps=2), data, tmp_path / "run", progress=False)
    assert len(stopped["history"]) == 2
    resumed = train(cfg, data, tmp_path / "run", resume=True, progress=False)
    np.testing.assert_allclose(
        [h["loss"] for h in resumed["history"]], [h["loss"] for h in ref["history"]], rtol=1e-5
    )
    with pytest.raises(ValueError, match="different training configuration"):
        train(
            _cfg(schedule_scale=0.01, lr=0.5), data, tmp_path / "run", resume=True, progress=False
        )
    with pytest.raises(FileNotFoundError):
        train(cfg, data, tmp_path / "none", resume=True, progress=False)


def test_evaluate_and_predictor_backends_agree(data, tmp_path):
    train(_cfg(max_steps=3), data, tmp_path, progress=False)
    model, _ = load_checkpoint(tmp_path / "model.pt")
    ds = JacquardDataset(data, SIZE)
    splits = ds.splits()
    res = evaluate(model, ds, splits.train, "iw")
    assert res.n == len(splits.train) and 0 <= res.accuracy <= 1
    s = ds.sample(0, "rgbd")
    onnx = GraspPredictor(tmp_path / "model.pt", backend="onnx")
    pt = GraspPredictor(tmp_path / "model.pt", backend="torch")
    assert onnx.backend == "onnx" and pt.backend == "torch"
    a = onnx.predict(s.rgb, s.depth, s.fx, s.fy, k=3)
    b = pt.predict(s.rgb, s.depth, s.fx, s.fy, k=3)
    np.testing.assert_allclose(a.maps.quality, b.maps.quality, atol=1e-4)
    ga, gb = a.grasps[0], b.grasps[0]
    assert (ga.grasp.u, ga.grasp.v) == (gb.grasp.u, gb.grasp.v)
    assert ga.width_m == pytest.approx(gb.width_m, rel=1e-3) and ga.width_m > 0
    assert ga.depth_m == pytest.approx(float(np.median(s.depth)), rel=0.5)
    with pytest.raises(ValueError, match="network input size"):
        pt.predict(np.zeros((32, 32, 3), np.uint8), np.ones((32, 32), np.float32))
    # Missing depth zeroes the quality where a grasp's depth window holds no valid pixel; a
    # stereo camera's speckle (isolated missing pixels) does not.
    from des_lgcnn_grasp.runtime.postprocess import DEPTH_WINDOW_RADIUS as r

    hole = s.depth.copy()
    hole[:, : SIZE // 2] = np.nan
    hole[::4, SIZE // 2 + r + 1 :: 4] = np.nan
    q = pt.predict(s.rgb, hole).maps.quality
    full = pt.predict(s.rgb, s.depth).maps.quality
    assert (q[:, : SIZE // 2 - r] == 0).all()
    assert (q[:, SIZE // 2 - r :] > 0).mean() == pytest.approx(
        (full[:, SIZE // 2 - r :] > 0).mean()
    )


def test_crop_for_network_round_trip():
    rgb = np.zeros((120, 160, 3), np.uint8)
    depth = np.full((120, 160), 0.8, np.float32)
    crop = crop_for_network(rgb, depth, (70, 40, 100, 60), fx=200.0, fy=200.0, size=64, fill=0.5)
    assert crop.rgb.shape == (64, 64, 3) and crop.depth.shape == (64, 64)
    s = 64 / 60.0
    assert crop.fx == pytest.approx(200 * s)
    from des_lgcnn_grasp.grasp import Grasp

    g = crop.to_image(Grasp(31.5, 31.5, 0.3, 10.0, 5.0))
    assert (g.u, g.v) == pytest.approx((85.0, 50.0))
    assert g.w == pytest.approx(10.0 / s) and g.theta == 0.3
    with pytest.raises(ValueError):
        crop_for_network(rgb, depth, (10, 10, 10, 20), 1.0, 1.0, 64)


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "des_lgcnn_grasp.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_cli_eval_bench_and_errors(data, tmp_path):
    train(_cfg(max_steps=2), data, tmp_path / "run", progress=False)
    out = tmp_path / "eval.json"
    r = _cli(
        "eval",
        "--weights",
        str(tmp_path / "run" / "model.pt"),
        "--data",
        str(data),
        "--split",
        "ow",
        "--json",
        str(out),
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    result = json.loads(out.read_text())
    assert {"model", "modality", "split", "n", "accuracy"} <= set(result)
    assert result["split"] == "ow" and result["n"] > 0
    bench = tmp_path / "bench.json"
    r = _cli(
        "bench",
        "--networks",
        "des_lgcnn",
        "ggcnn2",
        "--modalities",
        "d",
        "--input-size",
        "64",
        "--runs",
        "4",
        "--rounds",
        "2",
        "--warmup",
        "1",
        "--json",
        str(bench),
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    rows = json.loads(bench.read_text())["networks"]
    assert [row["name"] for row in rows] == ["des_lgcnn", "ggcnn2"]
    for row in rows:
        assert {
            "name",
            "modality",
            "input_size",
            "params",
            "gflops",
            "torch_ms_median",
            "onnx_ms_median",
        } <= set(row)
        assert row["onnx_matches_torch"] and row["runs"] == 4
    r = _cli(
        "eval", "--weights", str(tmp_path / "missing.pt"), "--data", str(data), "--split", "iw"
    )
    assert r.returncode == 2 and "no checkpoint" in r.stderr


def test_results_table_from_json(tmp_path):
    from des_lgcnn_grasp.report import collect, markdown

    for split, acc in (("iw", 0.95), ("ow", 0.9)):
        e = {"model": "des_lgcnn", "modality": "rgbd", "split": split, "n": 100, "accuracy": acc}
        (tmp_path / f"eval_des_lgcnn_rgbd_{split}.json").write_text(json.dumps(e))
    bench = {
        "networks": [
            {
                "name": "des_lgcnn",
                "modality": "rgbd",
                "input_size": 128,
                "params": 5,
                "gflops": 0.8,
                "onnx_ms_median": 4.0,
                "torch_ms_median": 9.0,
            }
        ]
    }
    (tmp_path / "bench.json").write_text(json.dumps(bench))
    text = markdown(collect(tmp_path, tmp_path / "bench.json"))
    assert (
        "| DES-LGCNN RGBD | project | 128 | 95.0 (n=100) | 90.0 (n=100) | 5 | 0.800 | 4.00 | 9.00 |"
        in text
    )
    # a current eval file: intervals, the strict row and a paired test against DES-LGCNN
    for name, hits in (("des_lgcnn", [1] * 9 + [0]), ("depth_rule", [1] * 3 + [0] * 7)):
        e = {
            "model": name,
            "modality": "rgbd" if name == "des_lgcnn" else "d",
            "split": "iw",
            "n": 10,
            "accuracy": sum(hits) / 10,
            "accuracy_ci95": [0.1, 0.9],
            "accuracy_strict": 0.1,
            "protocol": "ggcnn",
            "indices": list(range(10)),
            "per_sample": hits,
        }
        (tmp_path / f"eval_{name}_ggcnn_iw.json").write_text(json.dumps(e))
    text = markdown(collect(tmp_path, None))
    assert "| non-learned depth rule D | ggcnn |" in text and "[10.0, 90.0]; strict 10.0" in text
    assert "| ggcnn | IW | DES-LGCNN RGBD vs non-learned depth rule D | 10 | 0.0312 |" in text
    # a second DES-LGCNN RGB-D, labelled (trained on another set): its own row, the reference
    e = {
        "model": "des_lgcnn",
        "modality": "rgbd",
        "split": "iw",
        "n": 10,
        "accuracy": 0.3,
        "accuracy_ci95": [0.1, 0.6],
        "accuracy_strict": 0.1,
        "protocol": "ggcnn",
        "indices": list(range(10)),
        "per_sample": [1] * 3 + [0] * 7,
        "label": "v3",
    }
    (tmp_path / "eval_des_lgcnn_v3_ggcnn_iw.json").write_text(json.dumps(e))
    rows = collect(tmp_path, None)
    text = markdown(rows, reference_label="v3")
    assert "| DES-LGCNN RGBD (v3) | ggcnn |" in text and "| DES-LGCNN RGBD | ggcnn |" in text
    assert "| ggcnn | IW | DES-LGCNN RGBD (v3) vs non-learned depth rule D | 10 | 1 |" in text
    assert "| ggcnn | IW | DES-LGCNN RGBD (v3) vs DES-LGCNN RGBD | 10 | 0.0312 |" in text
    (tmp_path / "eval_bad.json").write_text("{}")
    with pytest.raises(ValueError, match="missing"):
        collect(tmp_path, None)


def test_cosine_schedule_best_checkpoint_and_patience(data, tmp_path):
    # Six epochs of one step: the lr anneals; the kept model is the best-scored epoch.
    cfg = _cfg(max_epochs=6, schedule="cosine", keep="best", lr=3e-3, optimizer="adam")
    summary = train(cfg, data, tmp_path / "run", progress=False)
    hist = summary["history"]
    lrs = [h["lr"] for h in hist]
    assert len(hist) == 6 and lrs[0] == pytest.approx(3e-3)
    assert all(b < a for a, b in zip(lrs, lrs[1:], strict=False))
    best = max(hist, key=lambda h: (h["iw_val_accuracy"], -h["epoch"]))
    assert summary["best_epoch"] == best["epoch"]
    _, payload = load_checkpoint(tmp_path / "run" / "model.pt")
    assert payload["epoch"] + 1 == best["epoch"]
    _, payload = load_checkpoint(tmp_path / "run" / "best.pt")
    assert payload["epoch"] + 1 == best["epoch"]


def test_patience_stops_the_run_and_a_resumed_run_stops_alike(data, tmp_path, monkeypatch):
    import des_lgcnn_grasp.train as train_mod

    # A validation score that never improves after epoch 1: patience 2 stops after epoch 3.
    class Flat:
        accuracy = 0.5

    monkeypatch.setattr(train_mod, "evaluate", lambda *a, **k: Flat())
    cfg = _cfg(max_epochs=8, patience=2, keep="best")
    full = train(cfg, data, tmp_path / "full", progress=False)
    assert [h["epoch"] for h in full["history"]] == [1, 2, 3]
    assert full["stopped_early"] and full["best_epoch"] == 1
    train(_cfg(max_epochs=8, patience=2, keep="best", max_steps=2), data, tmp_path / "r")
    resumed = train(cfg, data, tmp_path / "r", resume=True, progress=False)
    assert [h["epoch"] for h in resumed["history"]] == [1, 2, 3]


def test_bad_schedule_options_are_refused():
    with pytest.raises(ValueError, match="schedule"):
        TrainConfig(schedule="linear")
    with pytest.raises(ValueError, match="keep"):
        TrainConfig(keep="first")
    with pytest.raises(ValueError, match="validation"):
        TrainConfig(keep="best", val_images=0)
