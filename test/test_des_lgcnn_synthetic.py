"""Geometric grasp labels and the MuJoCo synthetic dataset generator."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from des_lgcnn_grasp.datasets import JacquardDataset
from des_lgcnn_grasp.datasets.labels import antipodal_grasps
from des_lgcnn_grasp.datasets.shapes import build_catalogue
from des_lgcnn_grasp.datasets.synthetic import SyntheticConfig, generate, image_objects
from des_lgcnn_grasp.grasp import angle_difference
from des_lgcnn_grasp.runtime.gripper import GripperSpec

PX_PER_M = 400.0  # 1 px = 2.5 mm


def _box_mask(w_px, h_px, angle_deg, size=192):
    mask = np.zeros((size, size), np.uint8)
    box = cv2.boxPoints(((size / 2, size / 2), (w_px, h_px), angle_deg))
    cv2.fillConvexPoly(mask, np.round(box).astype(np.int32), 1)
    return mask.astype(bool)


def test_box_grasps_close_across_its_faces():
    # 25 cm x 10 cm box turned 20 deg: grasps across the short side (theta = 20 - 90 deg)
    # and, since 25 cm + clearance fits the 30 cm gripper, along the long side (20 deg).
    rects = antipodal_grasps(_box_mask(100, 40, 20), PX_PER_M)
    assert len(rects) > 20
    across = angle_difference(rects[:, 2], np.deg2rad(-70)) < np.deg2rad(6)
    along = angle_difference(rects[:, 2], np.deg2rad(20)) < np.deg2rad(6)
    assert (across | along).mean() > 0.9
    assert across.sum() > along.sum() > 0
    clearance_px = 2 * GripperSpec().clearance_m * PX_PER_M
    np.testing.assert_allclose(np.median(rects[across, 3]), 40 + clearance_px, atol=3)
    assert np.allclose(rects[:, 4], GripperSpec().jaw_size_m * PX_PER_M)


def test_too_wide_for_the_gripper_gives_only_the_narrow_grasps():
    # 40 cm x 8 cm: the long side does not fit the 300 mm opening.
    rects = antipodal_grasps(_box_mask(160, 32, 0), PX_PER_M)
    assert len(rects) > 0
    assert rects[:, 3].max() <= GripperSpec().max_opening_m * PX_PER_M
    assert (angle_difference(rects[:, 2], np.pi / 2) < np.deg2rad(6)).all()


def test_disc_is_graspable_from_every_direction_through_its_centre():
    mask = np.zeros((128, 128), np.uint8)
    cv2.circle(mask, (64, 64), 24, 1, -1)
    rects = antipodal_grasps(mask.astype(bool), PX_PER_M)
    assert len(np.unique(np.round(np.rad2deg(rects[:, 2])))) == 36  # all angle bins
    assert (
        np.hypot(rects[:, 0] - 64, rects[:, 1] - 64).max()
        <= GripperSpec().jaw_size_m * PX_PER_M / 2 + 2
    )


def test_labels_reject_bad_input():
    assert antipodal_grasps(np.zeros((16, 16), bool), PX_PER_M).shape == (0, 5)
    with pytest.raises(ValueError):
        antipodal_grasps(np.zeros((4, 4, 3), bool), PX_PER_M)
    with pytest.raises(ValueError):
        antipodal_grasps(np.ones((4, 4), bool), 0.0)


def test_catalogue_is_fixed_and_holds_out_a_fifth():
    a, b = build_catalogue(), build_catalogue()
    assert a == b
    families = {s.family for s in a.values()}
    assert {
        "box",
        "cylinder",
        "bag",
        "hammer",
        "screwdriver",
        "wrench",
        "lshape",
        "mug",
    } <= families
    held = [s for s in a.values() if s.heldout]
    assert len(held) == len(a) // 5
    for fam in families:  # every family has held-out and training shapes
        flags = {s.heldout for s in a.values() if s.family == fam}
        assert flags == {True, False}
    objs = image_objects(SyntheticConfig(n=len(a) + 3, seed=4), a)
    assert set(objs[: len(a)]) == set(a)  # balanced: each object once per cycle


@pytest.fixture(scope="module")
def small_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("synthetic")
    summary = generate(SyntheticConfig(n=4, seed=5, image_size=64), out, progress=False)
    return out, summary


def test_generator_writes_jacquard_format(small_set):
    out, summary = small_set
    assert summary["images"] == 4 and summary["grasps"] > 0
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["config"]["seed"] == 5 and len(meta["heldout_objects"]) == 45
    ds = JacquardDataset(out, 64)
    assert len(ds) == 4
    for i in range(4):
        rgb, depth, grasps = ds.load_rgb(i), ds.load_depth(i), ds.load_grasps(i)
        assert rgb.shape == (64, 64, 3) and rgb.dtype == np.uint8
        assert depth.shape == (64, 64) and np.isfinite(depth).all() and (depth > 0.1).all()
        assert len(grasps) > 0
        assert ds.intrinsics(i)[0] > 0
        prefix = str(ds.grasp_files[i])[: -len("grasps.txt")]
        mask = cv2.imread(prefix + "mask.png", cv2.IMREAD_GRAYSCALE) > 0
        # The object is nearer the camera than the table around it.
        assert depth[mask].mean() < depth[~mask].mean()
        # Grasp centres lie on or next to the object.
        u, v = np.round(grasps[:, 0]).astype(int), np.round(grasps[:, 1]).astype(int)
        near = cv2.dilate(mask.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
        assert near[np.clip(v, 0, 63), np.clip(u, 0, 63)].mean() > 0.95
    assert ds.heldout_objects() == set(meta["heldout_objects"])


def test_generator_is_deterministic_and_refuses_to_overwrite(small_set, tmp_path):
    out, _ = small_set
    generate(SyntheticConfig(n=2, seed=5, image_size=64), tmp_path, progress=False)
    first = sorted(tmp_path.glob("*/*_grasps.txt"))
    assert len(first) == 2
    for f in first:
        assert f.read_text() == (out / f.parent.name / f.name).read_text()
    with pytest.raises(FileExistsError):
        generate(SyntheticConfig(n=1, seed=5, image_size=64), tmp_path, progress=False)
    with pytest.raises(ValueError):
        generate(SyntheticConfig(n=0), tmp_path / "x", progress=False)
