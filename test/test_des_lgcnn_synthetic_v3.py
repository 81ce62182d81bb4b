"""The hard synthetic preset ("v3"): catalogue, clutter labels and their surface checks, stereo
depth, the loader's depth option, and both presets' images staying as they were made."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from des_lgcnn_grasp.cli import build_parser, main
from des_lgcnn_grasp.datasets import JacquardDataset, open_dataset
from des_lgcnn_grasp.datasets.base import read_depth_tiff
from des_lgcnn_grasp.datasets.labels import antipodal_grasps, check_grasps_on_surface
from des_lgcnn_grasp.datasets.shapes import (
    CATALOGUE_SEED,
    FAMILIES,
    HARD_FAMILIES,
    build_catalogue,
    build_hard_catalogue,
    hard_catalogue_seed,
    heldout_families,
)
from des_lgcnn_grasp.datasets.synthetic import SyntheticConfig, generate
from des_lgcnn_grasp.grasp import format_jacquard_grasps
from des_lgcnn_grasp.train import _identity

PX_PER_M = 400.0  # 1 px = 2.5 mm

# The v2 preset's two images of generate(SyntheticConfig(n=2, seed=11, image_size=48)), as the
# generator made them before the hard preset was added, as a fingerprint that holds on any
# machine of this kind: MuJoCo renders in software (llvmpipe), whose last bits may differ with
# the CPU's vector units, so a hash of the pixels would test this CPU, not the generator. Per
# image: grasp count, mean grasp (x, y, angle deg, w, h), mean B, G, R and depth min/mean/max.
V2_FINGERPRINT = {
    "00001_ball-000": (115, (25.727, 23.498, -3.913, 19.608, 11.41), (100.25, 143.36, 93.0),
                       (0.33093, 0.43651, 0.48922)),
    "00000_capsule-002": (65, (22.365, 23.277, -18.231, 12.119, 6.84), (57.93, 104.91, 75.69),
                          (0.60072, 0.67725, 0.74053)),
}  # fmt: skip


# The hard preset's two images of generate(SyntheticConfig(n=2, seed=11, image_size=48,
# preset="hard")) as the generator made them before its scenes were built with
# datasets/scene.py, in the same fingerprint, plus the stereo depth's valid fraction and the
# number of objects in the scene.
HARD_FINGERPRINT = {
    "00001_cross-011": (131, (31.245, 28.088, -15.038, 17.519, 8.14), (54.01, 59.23, 78.84),
                        (0.52938, 0.6458, 0.83136), 0.911, 2),
    "00000_dumbbell-008": (72, (23.154, 30.753, 21.736, 13.43, 7.883), (126.63, 45.2, 120.26),
                           (0.50478, 0.66248, 0.84344), 0.907, 4),
}  # fmt: skip


def _assert_close(stem, got, expected) -> None:
    """One image's fingerprint against the recorded one, within a pixel of silhouette."""
    count, grasp, bgr, depth = expected
    n, g, c, d = got
    assert abs(n - count) <= max(2, 0.05 * count), (stem, n)
    assert np.allclose(g[:2], grasp[:2], atol=0.5) and abs(g[2] - grasp[2]) <= 2.0, (stem, g)
    assert np.allclose(g[3:], grasp[3:], atol=0.5), (stem, g)
    assert np.allclose(c, bgr, atol=1.0), (stem, c)  # grey levels
    assert np.allclose(d, depth, atol=1e-3), (stem, d)  # metres


def _fingerprint(out: Path) -> dict:
    got = {}
    for f in sorted(out.glob("*/*_grasps.txt")):
        p = str(f)[: -len("grasps.txt")]
        g = np.array(
            [[float(v) for v in line.split(";")] for line in f.read_text().strip().splitlines()]
        )
        rgb = cv2.imread(p + "RGB.png", cv2.IMREAD_COLOR).reshape(-1, 3).mean(axis=0)
        depth = cv2.imread(p + "perfect_depth.tiff", cv2.IMREAD_UNCHANGED)
        stem = f.name[: -len("_grasps.txt")]
        got[stem] = (len(g), g.mean(axis=0), rgb, (depth.min(), depth.mean(), depth.max()))
    return got


def test_v2_preset_images_are_unchanged(tmp_path):
    summary = generate(SyntheticConfig(n=2, seed=11, image_size=48), tmp_path, progress=False)
    got = _fingerprint(tmp_path)
    assert got.keys() == V2_FINGERPRINT.keys()
    for stem, expected in V2_FINGERPRINT.items():
        _assert_close(stem, got[stem], expected)
    assert summary["generator_version"] == 2 and summary["preset"] == "v2"
    assert summary["catalogue_seed"] == CATALOGUE_SEED
    assert not list(tmp_path.glob("*/*_stereo_depth.tiff"))


def test_hard_preset_images_are_unchanged(tmp_path):
    cfg = SyntheticConfig(n=2, seed=11, image_size=48, preset="hard")
    generate(cfg, tmp_path, progress=False)
    got = _fingerprint(tmp_path)
    assert got.keys() == HARD_FINGERPRINT.keys()
    for stem, (*expected, valid, n_objects) in HARD_FINGERPRINT.items():
        _assert_close(stem, got[stem], expected)
        stereo = cv2.imread(
            str(tmp_path / stem.split("_", 1)[1] / f"{stem}_stereo_depth.tiff"),
            cv2.IMREAD_UNCHANGED,
        )
        assert abs((stereo > 0).mean() - valid) <= 0.01, stem
        camera = json.loads((tmp_path / stem.split("_", 1)[1] / f"{stem}_camera.json").read_text())
        assert len(camera["objects"]) == n_objects


def test_hard_catalogue_adds_families_and_holds_out_whole_ones():
    v2 = build_catalogue()
    assert {s.family for s in v2.values()} == set(FAMILIES)  # v2's catalogue is untouched
    assert len(FAMILIES) + len(HARD_FAMILIES) == 21
    seed = hard_catalogue_seed(3)
    assert seed != hard_catalogue_seed(4)
    hard = build_hard_catalogue(seed)
    assert hard == build_hard_catalogue(seed)
    families = {s.family for s in hard.values()}
    assert families == set(FAMILIES) | set(HARD_FAMILIES)
    held = heldout_families(seed)
    assert len(held) >= 3 and held == heldout_families(seed)
    for fam in families:  # whole families: every instance or none
        assert {s.heldout for s in hard.values() if s.family == fam} == {fam in held}
    # the v2 families' shapes are the same for the same catalogue seed
    assert all(hard[o].parts == s.parts for o, s in build_catalogue(seed).items())


def _two_objects(neighbour_depth: float, size: int = 96):
    """A 5 cm box (depth 0.55 m) on a table (0.6 m) with a neighbour touching its right side."""
    mask = np.zeros((size, size), bool)
    mask[38:58, 30:50] = True
    depth = np.full((size, size), 0.6, np.float32)
    depth[mask] = 0.55
    depth[34:62, 50:70] = neighbour_depth
    return mask, depth


GRASP_ACROSS_X = np.array([[39.5, 47.5, 0.0, 20 + 8, 28.0]])  # W 20 px + 2 x 1 cm clearance


def test_finger_on_a_taller_neighbour_is_dropped():
    mask, depth = _two_objects(0.50)  # the neighbour is 5 cm nearer the camera than the box
    assert not check_grasps_on_surface(GRASP_ACROSS_X, mask, depth, PX_PER_M)[0]
    # closing along y the fingers land on the table: kept with a jaw narrower than the box,
    # dropped with the 70 mm jaw (28 px), whose corners reach over the neighbour
    along_y = np.array([[39.5, 47.5, np.pi / 2, 28.0, 16.0]])
    assert check_grasps_on_surface(along_y, mask, depth, PX_PER_M)[0]
    along_y[0, 4] = 28.0
    assert not check_grasps_on_surface(along_y, mask, depth, PX_PER_M)[0]


def test_finger_next_to_a_lower_object_is_kept():
    mask, depth = _two_objects(0.58)
    assert check_grasps_on_surface(GRASP_ACROSS_X, mask, depth, PX_PER_M)[0]
    rects = antipodal_grasps(mask, PX_PER_M)
    assert check_grasps_on_surface(rects, mask, depth, PX_PER_M).all()


def test_finger_outside_the_image_is_dropped():
    mask, depth = _two_objects(0.6)
    shifted = np.roll(mask, -28, axis=1)  # the box now touches the left border
    g = GRASP_ACROSS_X.copy()
    g[0, 0] -= 28
    assert not check_grasps_on_surface(g, shifted, np.where(shifted, 0.55, 0.6), PX_PER_M)[0]


def test_grasp_on_a_wedge_tip_is_dropped():
    tri = np.zeros((96, 96), np.uint8)
    cv2.fillConvexPoly(tri, np.array([[48, 10], [20, 80], [76, 80]], np.int32), 1)
    tri = tri.astype(bool)
    depth = np.where(tri, 0.55, 0.6).astype(np.float32)
    row = 25
    xs = np.nonzero(tri[row])[0]
    tip = np.array([[(xs[0] + xs[-1]) / 2, row, 0.0, xs[-1] - xs[0] + 1 + 8, 28.0]])
    assert not check_grasps_on_surface(tip, tri, depth, PX_PER_M)[0]
    # along the wedge's axis, onto its flat base and its tip, normals are within the cone
    rects = antipodal_grasps(tri, PX_PER_M)
    keep = check_grasps_on_surface(rects, tri, depth, PX_PER_M)
    assert 0 < keep.sum() < len(rects)


@pytest.fixture(scope="module")
def hard_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("hard")
    summary = generate(
        SyntheticConfig(n=3, seed=7, image_size=64, preset="hard"), out, progress=False
    )
    return out, summary


def test_hard_set_layout_and_metadata(hard_set):
    out, summary = hard_set
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["generator_version"] == 3 and meta["preset"] == "hard"
    assert meta["catalogue_seed"] == hard_catalogue_seed(7) == meta["config"]["catalogue_seed"]
    held = set(meta["heldout_families"])
    assert held == set(heldout_families(meta["catalogue_seed"]))
    assert set(meta["heldout_objects"]) == {o for o, f in meta["families"].items() if f in held}
    assert summary["grasps"] > 0
    for cam_file in sorted(out.glob("*/*_camera.json")):
        cam = json.loads(cam_file.read_text())
        prefix = str(cam_file)[: -len("camera.json")]
        stereo = cv2.imread(prefix + "stereo_depth.tiff", cv2.IMREAD_UNCHANGED)
        perfect = cv2.imread(prefix + "perfect_depth.tiff", cv2.IMREAD_UNCHANGED)
        assert stereo.dtype == np.uint16 and perfect.dtype == np.float32
        valid = stereo > 0
        assert 0.3 < valid.mean() < 1.0  # holes, shadows, speckle
        assert 1 <= len(cam["objects"]) <= 6 and cam["objects"][0]["object"] == cam["object"]
        # neighbours come from the target's side of the split; distractors get no labels
        for o in cam["objects"]:
            if o["graspable"]:
                assert o["heldout"] == cam["heldout"]
            else:
                assert o["grasps"] == 0
        inst = cv2.imread(prefix + "instances.png", cv2.IMREAD_GRAYSCALE)
        mask = cv2.imread(prefix + "mask.png", cv2.IMREAD_GRAYSCALE) > 0
        assert ((inst == 1) == mask).all()
        grasps = Path(prefix + "grasps.txt").read_text().strip().splitlines()
        assert len(grasps) == sum(o["grasps"] for o in cam["objects"]) > 0


def test_hard_set_is_deterministic(hard_set, tmp_path):
    out, _ = hard_set
    generate(SyntheticConfig(n=1, seed=7, image_size=64, preset="hard"), tmp_path, progress=False)
    (f,) = tmp_path.glob("*/*_grasps.txt")
    ref = out / f.parent.name / f.name
    assert f.read_text() == ref.read_text()
    a = cv2.imread(str(f).replace("grasps.txt", "stereo_depth.tiff"), cv2.IMREAD_UNCHANGED)
    b = cv2.imread(str(ref).replace("grasps.txt", "stereo_depth.tiff"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(a, b)


def test_loader_depth_sources(hard_set):
    out, _ = hard_set
    auto, stereo = JacquardDataset(out, 32), JacquardDataset(out, 32, depth="stereo")
    perfect = open_dataset(out, 32, depth="perfect")
    assert auto.depth_source == stereo.depth_source == "stereo"
    assert perfect.depth_source == "perfect"
    zs, zp = stereo.load_depth(0), perfect.load_depth(0)
    assert zs.dtype == np.float32 and np.isnan(zs).any() and np.isfinite(zp).all()
    ok = np.isfinite(zs)
    assert np.median(np.abs(zs[ok] - zp[ok])) < 0.02  # metres, a few pixels misregistered
    assert np.isfinite(stereo.sample(0, "d").depth).all()  # holes are inpainted
    with pytest.raises(ValueError):
        JacquardDataset(out, 32, depth="lidar")


def test_stereo_files_missing_and_uint16_reading(tmp_path):
    folder = tmp_path / "obj"
    folder.mkdir()
    cv2.imwrite(str(folder / "0_obj_RGB.png"), np.zeros((8, 8, 3), np.uint8))
    cv2.imwrite(str(folder / "0_obj_perfect_depth.tiff"), np.full((8, 8), 0.5, np.float32))
    (folder / "0_obj_grasps.txt").write_text(format_jacquard_grasps(np.array([[4, 4, 0, 4, 2]])))
    assert JacquardDataset(tmp_path, 8).depth_source == "perfect"
    with pytest.raises(FileNotFoundError, match="0_obj_stereo_depth.tiff"):
        JacquardDataset(tmp_path, 8, depth="stereo")
    mm = np.array([[0, 500], [1234, 65535]], np.uint16)
    cv2.imwrite(str(tmp_path / "s.tiff"), mm)
    z = read_depth_tiff(tmp_path / "s.tiff")
    assert z.dtype == np.float32 and np.isnan(z[0, 0])
    np.testing.assert_allclose(z[[0, 1, 1], [1, 0, 1]], [0.5, 1.234, 65.535], rtol=1e-6)
    with pytest.raises(ValueError, match="Cornell"):
        open_dataset(tmp_path, 8, kind="cornell", depth="stereo")


def test_cli_options(hard_set, tmp_path, capsys):
    p = build_parser()
    args = p.parse_args(["dataset", "--out", "x", "--n", "1", "--seed", "0"])
    assert args.preset == "hard" and args.catalogue_seed is None
    args = p.parse_args(["train", "--data", "d", "--out", "o", "--depth", "perfect"])
    assert args.depth == "perfect"
    # resuming a run written before the depth option existed still matches depth=auto
    assert _identity({"model": "m"}) == _identity({"model": "m", "depth": "auto"})
    out, _ = hard_set
    js = tmp_path / "eval.json"
    argv = ["eval", "--baseline", "depth-rule", "--data", str(out), "--split", "iw", "--fresh"]
    assert (
        main([*argv, "--input-size", "32", "--depth", "perfect", "--quiet", "--json", str(js)]) == 0
    )
    assert json.loads(js.read_text())["depth"] == "perfect"
    v2 = tmp_path / "v2"
    argv = ["dataset", "--out", str(v2), "--n", "1", "--seed", "1", "--image-size", "40"]
    assert main([*argv, "--preset", "v2", "--catalogue-seed", "5", "--quiet"]) == 0
    meta = json.loads((v2 / "dataset.json").read_text())
    assert meta["preset"] == "v2" and meta["catalogue_seed"] == 5
    assert meta["generator_version"] == 2
