"""Issue 16 item 6: `des_lgcnn train` and `eval` end to end on a Cornell-format and a
Jacquard-format folder laid out as the real datasets are (no camera.json, no dataset.json), the
commands README gives. The images hold a box lying on a table, labelled across its short side:
the non-learned depth rule, run by the same evaluator, must find every one (the loaders'
geometry, the crop and the scorer agree end to end); a short training run must produce a
checkpoint that the evaluator scores on the split the loader made."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from des_lgcnn_grasp.cli import main
from des_lgcnn_grasp.grasp import format_jacquard_grasps, rectangle_corners

H, W = 96, 128


def scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rgb, depth m, label [u, v, theta, opening, jaw]): a 40 x 16 px box, 5 cm above a table
    at 0.7 m, at a random spot and angle."""
    u, v = rng.uniform(44, 84), rng.uniform(36, 60)
    theta = rng.uniform(-np.pi / 2, np.pi / 2)  # the box's long axis
    box = cv2.boxPoints(((u, v), (40, 16), np.rad2deg(theta))).astype(np.int32)
    depth = np.full((H, W), 0.7, np.float32)
    cv2.fillPoly(depth, [box], 0.65)
    rgb = np.full((H, W, 3), 120, np.uint8)
    cv2.fillPoly(rgb, [box], (200, 60, 30))
    # closing across the short side: the jaw closes at theta + 90 deg, opening 16 px + margin
    closing = np.arctan2(np.sin(theta + np.pi / 2), np.cos(theta + np.pi / 2))
    closing = (closing + np.pi / 2) % np.pi - np.pi / 2
    return rgb, depth, np.array([u, v, closing, 22.0, 10.0])


def write_cornell(root: Path, n: int) -> None:
    """pcdNNNNr.png, pcdNNNNcpos.txt (4 corners a rectangle) and the point cloud pcdNNNN.txt
    (x y z rgb index, z in mm) as the Cornell grasping dataset ships them."""
    rng = np.random.default_rng(1)
    folder = root / "01"
    folder.mkdir(parents=True)
    for i in range(n):
        rgb, depth, label = scene(rng)
        stem = folder / f"pcd{100 + i:04d}"
        cv2.imwrite(f"{stem}r.png", rgb[:, :, ::-1])
        corners = rectangle_corners(label)[0]
        Path(f"{stem}cpos.txt").write_text("".join(f"{x:.2f} {y:.2f}\n" for x, y in corners))
        rows = ["# .PCD v.7 - Point Cloud Data file format", "FIELDS x y z rgb index"]
        rows += [f"POINTS {H * W}", "DATA ascii"]
        rows += [f"0 0 {1000 * depth.flat[k]:.1f} 0 {k}" for k in range(H * W)]
        Path(f"{stem}.txt").write_text("\n".join(rows) + "\n")


def write_jacquard(root: Path, n: int) -> None:
    """<object>/<i>_<object>_{RGB.png, perfect_depth.tiff, grasps.txt}, Jacquard's layout."""
    rng = np.random.default_rng(2)
    for i in range(n):
        rgb, depth, label = scene(rng)
        obj = f"{i % 5:02d}a7f3"
        folder = root / obj
        folder.mkdir(parents=True, exist_ok=True)
        prefix = folder / f"{i}_{obj}_"
        cv2.imwrite(f"{prefix}RGB.png", rgb[:, :, ::-1])
        cv2.imwrite(f"{prefix}perfect_depth.tiff", depth)
        Path(f"{prefix}grasps.txt").write_text(format_jacquard_grasps(label[None]))


def run(*args: str) -> dict:
    """``des_lgcnn ARGS --quiet`` in this process (the CLI's own entry point, its JSON back)."""
    threads = torch.get_num_threads()  # eval sets torch's threads: leave the process as it was
    try:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "out.json"
            assert main([*args, "--quiet", "--json", str(out)]) == 0
            return json.loads(out.read_text())
    finally:
        torch.set_num_threads(threads)


@pytest.mark.parametrize("fmt", ["cornell", "jacquard"])
def test_train_and_eval_end_to_end_on_the_real_layouts(fmt, tmp_path):
    data = tmp_path / fmt
    (write_cornell if fmt == "cornell" else write_jacquard)(data, 10)
    depth_rule = ("--baseline", "depth-rule", "--data", str(data), "--input-size", "64")
    rule = run("eval", *depth_rule, "--split", "iw")
    assert rule["n"] == 2 and rule["correct"] == 2, rule  # 20 % of 10 images
    steps = ("--max-steps", "3", "--batch-size", "2", "--val-images", "2")
    train = run(
        "train", "--data", str(data), "--out", str(tmp_path / "run"), "--input-size", "64", *steps
    )
    assert (tmp_path / "run" / "model.pt").is_file(), train
    assert train["train_images"] + train["iw_val_images"] + train["ow_val_images"] == 10
    weights = str(tmp_path / "run" / "model.pt")
    net = run("eval", "--weights", weights, "--data", str(data), "--split", "iw")
    assert net["n"] == 2 and net["model"] == "des_lgcnn"
    if fmt == "jacquard":  # object ids from the file names: an object-wise split exists
        ow = run("eval", *depth_rule, "--split", "ow")
        assert ow["n"] == 2 and ow["correct"] == 2  # one of the 5 objects, 2 images
