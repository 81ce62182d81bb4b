"""Cornell and Jacquard loaders on small files written here in those formats; transforms,
augmentation (training only) and splits."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from des_lgcnn_grasp.datasets import (
    AugmentConfig,
    CornellDataset,
    GraspView,
    JacquardDataset,
    make_splits,
    open_dataset,
)
from des_lgcnn_grasp.datasets.base import transform_grasps
from des_lgcnn_grasp.datasets.cornell import depth_from_pcd
from des_lgcnn_grasp.grasp import format_jacquard_grasps, rectangle_corners


def _write_cornell(folder, number, with_tiff, shape=(48, 64)):
    """One Cornell image: RGB png, cpos rectangles, and a point cloud or a depth tiff."""
    folder.mkdir(parents=True, exist_ok=True)
    h, w = shape
    stem = folder / f"pcd{number:04d}"
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[10:30, 20:40] = (200, 50, 10)
    cv2.imwrite(f"{stem}r.png", rgb[:, :, ::-1])
    # Rectangle: opening 20 px along +u from (20, 20), jaw 8 px; then a NaN rectangle.
    Path(f"{stem}cpos.txt").write_text("20 20\n40 20\n40 28\n20 28\nNaN 3\n4 5\n6 7\n8 9\n")
    if with_tiff:
        cv2.imwrite(f"{stem}d.tiff", np.full((h, w), 0.7, np.float32))
    else:
        lines = [
            "# .PCD v.7 - Point Cloud Data file format",
            "FIELDS x y z rgb index",
            f"POINTS {h * w - 1}",
            "DATA ascii",
        ]
        for idx in range(1, h * w):  # pixel 0 has no point
            lines.append(f"0 0 {600 + idx % 7} 0 {idx}")
        Path(f"{stem}.txt").write_text("\n".join(lines) + "\n")
    return stem


def test_cornell_loader_parses_and_builds_depth_from_point_cloud(tmp_path):
    _write_cornell(tmp_path / "01", 100, with_tiff=False)
    _write_cornell(tmp_path / "01", 101, with_tiff=True)
    ds = CornellDataset(tmp_path, output_size=32, crop_px=40)
    assert len(ds) == 2 and ds.name(0) == "pcd0100"
    grasps = ds.load_grasps(0)
    np.testing.assert_allclose(grasps, [[30.0, 24.0, 0.0, 20.0, 8.0]])
    depth = ds.load_depth(0)
    assert depth.shape == (48, 64)
    assert np.isnan(depth[0, 0]) and depth[0, 1] == pytest.approx(0.601)
    assert (tmp_path / "01" / "pcd0100d.tiff").is_file()  # converted once, cached
    s = ds.sample(0, "rgbd")
    assert s.rgb.shape == (32, 32, 3) and s.depth.shape == (32, 32)
    assert np.isfinite(s.depth).all()  # the missing pixel was inpainted
    # 40 px crop -> 32 px: rectangle scaled by 0.8.
    np.testing.assert_allclose(s.grasps[0, 3:], [16.0, 6.4], rtol=1e-6)
    assert ds.object_ids() is None
    with pytest.raises(ValueError, match="object ids unknown"):
        ds.splits().get("ow")


def test_cornell_object_map_and_errors(tmp_path):
    _write_cornell(tmp_path, 5, with_tiff=True)
    (tmp_path / "objects.txt").write_text("# image object\n5 mug\n")
    ds = CornellDataset(tmp_path, 32, object_map=tmp_path / "objects.txt")
    assert ds.object_ids() == ["mug"]
    (tmp_path / "bad.txt").write_text("6 cup\n")
    with pytest.raises(ValueError, match="no object id"):
        CornellDataset(tmp_path, 32, object_map=tmp_path / "bad.txt")
    (tmp_path / "pcd0005d.tiff").unlink()
    with pytest.raises(FileNotFoundError, match="neither"):
        CornellDataset(tmp_path, 32)
    with pytest.raises(FileNotFoundError):
        CornellDataset(tmp_path / "empty", 32)


def test_pcd_parser_rejects_binary(tmp_path):
    (tmp_path / "x.txt").write_text("FIELDS x y z rgb index\nDATA binary\n")
    with pytest.raises(ValueError, match="ASCII"):
        depth_from_pcd(tmp_path / "x.txt")


def _write_jacquard(root, obj, index, rects, size=40, depth_value=0.5):
    folder = root / obj
    folder.mkdir(parents=True, exist_ok=True)
    prefix = folder / f"{index}_{obj}_"
    rgb = np.full((size, size, 3), 90, np.uint8)
    cv2.imwrite(f"{prefix}RGB.png", rgb)
    cv2.imwrite(f"{prefix}perfect_depth.tiff", np.full((size, size), depth_value, np.float32))
    (folder / f"{index}_{obj}_grasps.txt").write_text(format_jacquard_grasps(np.asarray(rects)))


def test_jacquard_loader_parses_fixture(tmp_path):
    _write_jacquard(tmp_path, "a1b2", 0, [[20, 10, np.deg2rad(30), 16, 6]])
    _write_jacquard(tmp_path, "c3d4", 1, [[5, 5, 0, 8, 4], [30, 30, np.deg2rad(-60), 10, 4]])
    ds = open_dataset(tmp_path, 20)
    assert isinstance(ds, JacquardDataset) and len(ds) == 2
    assert ds.object_ids() == ["a1b2", "c3d4"]
    np.testing.assert_allclose(ds.load_grasps(0), [[20, 10, np.deg2rad(30), 16, 6]], atol=1e-3)
    assert ds.load_depth(1).dtype == np.float32
    s = ds.sample(1, "d")
    assert s.rgb is None and s.depth.shape == (20, 20)
    # 40 -> 20 px: centres follow the pixel-centre convention ((x + 0.5) * s - 0.5).
    np.testing.assert_allclose(
        s.grasps[:, 0], [(5 + 0.5) * 0.5 - 0.5, (30 + 0.5) * 0.5 - 0.5], atol=1e-3
    )
    np.testing.assert_allclose(s.grasps[:, 3], [4, 5], atol=1e-3)


def test_jacquard_missing_files_raise(tmp_path):
    _write_jacquard(tmp_path, "obj", 0, [[5, 5, 0, 8, 4]])
    (tmp_path / "obj" / "0_obj_RGB.png").unlink()
    with pytest.raises(FileNotFoundError, match="RGB.png"):
        JacquardDataset(tmp_path, 20)
    with pytest.raises(FileNotFoundError):
        open_dataset(tmp_path / "nothing", 20)


def test_transform_moves_rectangles_with_the_image():
    """Warping an image of a drawn rectangle equals drawing the transformed rectangle."""
    rect = np.array([[30.0, 26.0, 0.5, 36.0, 14.0]])
    img = np.zeros((64, 64), np.float32)
    cv2.fillConvexPoly(
        img, np.round(rectangle_corners(rect)[0] * 16).astype(np.int32), 1.0, shift=4
    )
    a = np.pi / 2
    m = np.array(
        [[0.8 * np.cos(a), -0.8 * np.sin(a), 40.0], [0.8 * np.sin(a), 0.8 * np.cos(a), 3.0]]
    )
    warped = cv2.warpAffine(img, m, (64, 64), flags=cv2.INTER_NEAREST)
    moved = transform_grasps(rect, m)
    drawn = np.zeros_like(img)
    cv2.fillConvexPoly(
        drawn, np.round(rectangle_corners(moved)[0] * 16).astype(np.int32), 1.0, shift=4
    )
    inter = np.logical_and(warped > 0, drawn > 0).sum()
    union = np.logical_or(warped > 0, drawn > 0).sum()
    assert inter / union > 0.85  # a wrong rotation or offset gives ~0
    assert moved[0, 3] == pytest.approx(36 * 0.8) and moved[0, 2] == pytest.approx(0.5 + a - np.pi)


def test_augmentation_only_on_training_views(tmp_path):
    rects = [[12, 20, np.deg2rad(20), 14, 6]]
    for i in range(3):
        _write_jacquard(tmp_path, f"o{i}", i, rects)
    ds = JacquardDataset(tmp_path, 32)
    val = GraspView(ds, [0, 1, 2], "rgbd", 32.0, augment=None)
    train = GraspView(ds, [0, 1, 2], "rgbd", 32.0, augment=AugmentConfig(), seed=3)
    v0 = val[0]
    val.set_epoch(5)
    v1 = val[0]
    assert all(torch.equal(a, b) for a, b in zip(v0[1], v1[1], strict=True))
    seen = set()
    for epoch in range(6):
        train.set_epoch(epoch)
        seen.add(train[0][1][0].numpy().tobytes())
    assert len(seen) > 1  # training targets change with the epoch's augmentation
    train.set_epoch(2)
    a = train[0][1][0]
    assert torch.equal(a, train[0][1][0])  # but are repeatable for a given (seed, epoch, index)
    x, targets = val[0]
    assert x.shape == (4, 32, 32) and all(t.shape == (1, 32, 32) for t in targets)


def test_splits_are_disjoint_and_hold_out_objects():
    ids = [f"obj{i % 10}" for i in range(100)]
    s = make_splits(ids, seed=1)
    assert not set(s.train) & set(s.iw_val) and not set(s.train) & set(s.ow_val)
    assert not set(s.iw_val) & set(s.ow_val)
    assert sorted(s.train + s.iw_val + s.ow_val) == list(range(100))
    held = {ids[i] for i in s.ow_val}
    assert len(held) == 2 and not held & {ids[i] for i in s.train}
    assert len(s.iw_val) == 16  # 20 % of the 80 images of the other objects
    fixed = make_splits(ids, seed=1, heldout_objects={"obj3"})
    assert {ids[i] for i in fixed.ow_val} == {"obj3"}
    assert make_splits(ids, seed=1).train == s.train  # seeded
    with pytest.raises(ValueError):
        s.get("test")


def test_dataset_json_fixes_heldout_objects(tmp_path):
    for i in range(5):
        _write_jacquard(tmp_path, f"o{i}", i, [[12, 20, 0.0, 14, 6]])
    (tmp_path / "dataset.json").write_text(json.dumps({"heldout_objects": ["o4"]}))
    s = JacquardDataset(tmp_path, 32).splits()
    assert s.ow_val == [4]


def test_strong_downscale_keeps_geometry():
    """A 512 px image shrunk to 32 px (area pre-shrink + warp) keeps a bright square in place."""
    from des_lgcnn_grasp.datasets.base import _affine, warp_image

    img = np.zeros((512, 512), np.float32)
    img[128:256, 256:384] = 1.0  # centre (319.5, 191.5) in (u, v)
    m = _affine((255.5, 255.5), 512.0, 32, 0, 1.0)
    small = warp_image(img, m, 32)
    vs, us = np.nonzero(small > 0.5)
    centre = np.array([[319.5, 191.5]]) @ m[:, :2].T + m[:, 2]
    assert abs(us.mean() - centre[0, 0]) < 0.6 and abs(vs.mean() - centre[0, 1]) < 0.6
    assert small.sum() == pytest.approx(img.sum() / 256, rel=0.05)
