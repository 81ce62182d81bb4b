"""The detector's command line end to end on a tiny rendered set: dataset, train, export,
eval and bench write what they promise."""

from __future__ import annotations

import json

import numpy as np
import onnxruntime as ort

from des_lgcnn_grasp.yolo.cli import main
from des_lgcnn_grasp.yolo.data import CLASS_NAMES


def test_cli_pipeline(tmp_path, capsys):
    data = tmp_path / "data"
    common = ["--width", "160", "--height", "120", "--quiet"]
    assert main(["dataset", "--out", str(data), "--n", "6", "--seed", "3", *common]) == 0
    assert len(list((data / "images").glob("*.png"))) == 6
    run = tmp_path / "run"
    args = ["--data", str(data), "--val", str(data), "--out", str(run), "--imgsz", "64"]
    assert (
        main(["train", *args, "--epochs", "2", "--batch", "3", "--val-every", "1", "--quiet"]) == 0
    )
    summary = json.loads((run / "train_summary.json").read_text())
    assert summary["steps"] == 4 and len(summary["history"]) == 2
    assert (run / "last.pt").is_file() and (run / "best.pt").is_file()
    onnx_path, names = tmp_path / "d.onnx", tmp_path / "names.txt"
    pt = tmp_path / "d.pt"
    export = ["export", "--checkpoint", str(run / "last.pt"), "--onnx", str(onnx_path)]
    assert main([*export, "--names", str(names), "--copy-pt", str(pt)]) == 0
    assert pt.read_bytes() == (run / "last.pt").read_bytes()
    assert names.read_text().split() == list(CLASS_NAMES)
    out = ort.InferenceSession(str(onnx_path)).get_outputs()[0]
    assert out.shape == [1, 3 * (8 * 8 + 4 * 4 + 2 * 2), 5 + len(CLASS_NAMES)]
    report = tmp_path / "eval.json"
    base = ["--model", str(onnx_path), "--names", str(names)]
    assert main(["eval", *base, "--data", str(data), "--json", str(report)]) == 0
    result = json.loads(report.read_text())
    assert 0.0 <= result["mAP"] <= 1.0 and result["n_images"] == 6
    assert result["interpolation"] == "all" and result["data_seed"] == 3
    assert set(result["AP_per_class"]) == set(result["ground_truth_per_class"])
    bench = tmp_path / "bench.json"
    image = str(data / "images" / "000000.png")
    bench_args = ["--image", image, "--runs", "50", "--threads", "1", "--json", str(bench)]
    assert main(["bench", *base, *bench_args]) == 0
    timing = json.loads(bench.read_text())
    for key in ("onnxruntime@1", "torch@1"):
        assert timing[key]["runs"] == 50
        assert 0 < timing[key]["detect_ms_median"] <= timing[key]["detect_ms_p90"]
        assert np.isfinite(timing[key]["network_ms_median"])
    capsys.readouterr()
