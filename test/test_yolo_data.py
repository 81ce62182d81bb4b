"""Sim-rendered detection data: segmentation boxes, projection cross-check, occlusion, files,
the props' slots, and the images staying as they were made."""

from __future__ import annotations

import math
import re

import cv2
import mujoco
import numpy as np
import pytest

from des_lgcnn_grasp.datasets.scene import MjcfScene, look_rotation
from des_lgcnn_grasp.yolo.data import (
    CLASS_NAMES,
    SceneConfig,
    SceneGenerator,
    boxes_from_segmentation,
    read_yolo_labels,
    write_dataset,
)
from des_lgcnn_grasp.yolo.props import BAG_HALF_SIZE, CLUTTER, PARK, PropBuilder

SMALL = SceneConfig(width=160, height=120)

# write_dataset(n=3, seed=5, config=SMALL)'s labels (class, box x1 y1 x2 y2 in pixels) and mean
# B, G, R per image, as the generator made them before its scenes were built with
# datasets/scene.py. Software rendering's last bits differ between CPUs: a box edge may move by a
# pixel, and a box near the 80-pixel visibility limit may come or go.
YOLO_FINGERPRINT = [
    ([(2, 0, 0, 42, 31), (4, 0, 15, 24, 53), (5, 111, 5, 160, 80)], (78.59, 91.87, 101.25)),
    ([(0, 124, 31, 139, 45), (1, 103, 37, 151, 68), (2, 58, 41, 83, 59), (4, 91, 71, 108, 88),
      (4, 38, 32, 51, 44), (5, 43, 65, 88, 113)], (80.61, 81.35, 82.74)),
    ([(0, 79, 45, 94, 67), (3, 21, 40, 36, 56), (3, 68, 1, 74, 22), (3, 76, 97, 85, 108),
      (4, 113, 34, 130, 51), (4, 142, 29, 160, 44), (4, 40, 58, 60, 77), (5, 127, 69, 160, 117)],
     (85.65, 96.67, 102.59)),
]  # fmt: skip


def test_boxes_from_segmentation_hand_case():
    # geoms 0, 1 -> instance 0; geom 2 -> instance 1; geom 3 -> not an object (ground)
    ids = np.full((6, 8), 3)
    ids[1:4, 2:6] = 0
    ids[2, 5] = 1
    ids[2:3, 3:5] = 2  # instance 1 occludes the middle of instance 0 (box unchanged)
    ids[5, 7] = -1
    boxes, counts = boxes_from_segmentation(ids, np.array([0, 0, 1, -1]), 3)
    np.testing.assert_array_equal(boxes[0], [2, 1, 6, 4])  # pixel edges: x2 = last col + 1
    np.testing.assert_array_equal(boxes[1], [3, 2, 5, 3])
    assert counts.tolist() == [10, 2, 0] and np.all(np.isnan(boxes[2]))


@pytest.fixture(scope="module")
def generator():
    gen = SceneGenerator(SMALL, seed=0)
    yield gen
    gen.close()


def _bag_scene(gen: SceneGenerator, height: float = 0.8):
    gen.park_all()
    bag = gen.instance_index("supply_bag0")
    yaw = 0.3
    gen.place(bag, (0.0, 0.0, BAG_HALF_SIZE[2]), (math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)))
    gen.set_camera(np.array([0.0, 0.0, height]), look_rotation(np.array([0, 0, -1.0]), 0.2, 0))
    return bag


def test_label_matches_the_projected_ground_truth_box(generator):
    bag = _bag_scene(generator)
    scene = generator.render()
    assert scene.instance_names == ("supply_bag0",)
    assert scene.class_ids.tolist() == [CLASS_NAMES.index("supply_bag")]
    projected = generator.projected_box(bag)
    np.testing.assert_allclose(scene.boxes_xyxy[0], projected, atol=1.5)
    # The bag is 0.25 m long at ~0.74 m: ~f * 0.25 / 0.74 px across at the least.
    f = generator.intrinsics()[0]
    x1, y1, x2, y2 = scene.boxes_xyxy[0]
    assert math.hypot(x2 - x1, y2 - y1) > f * 0.25 / 0.74


def test_occluded_part_is_not_in_the_label(generator):
    _bag_scene(generator)
    full = generator.render()
    ball = generator.instance_index("ball0")
    m, geoms = generator.model, generator._inst_geoms[ball]
    saved = m.geom_size[geoms].copy(), m.geom_rbound[geoms].copy()
    scale = 0.06 / m.geom_size[geoms[0], 0]  # a 6 cm ball ...
    m.geom_size[geoms] *= scale
    m.geom_rbound[geoms] *= scale
    try:  # ... hovering between the camera and the bag's +x end
        end = np.array([math.cos(0.3), math.sin(0.3), 0]) * BAG_HALF_SIZE[0] + [0, 0, 0.06]
        cam = np.array([0, 0, 0.8])
        generator.place(ball, cam + (end - cam) * (0.35 / 0.74))
        occluded = generator.render()
    finally:
        m.geom_size[geoms], m.geom_rbound[geoms] = saved
    assert "ball0" in occluded.instance_names
    bag_idx = occluded.instance_names.index("supply_bag0")
    assert occluded.visible_px[bag_idx] < 0.85 * full.visible_px[0]
    before, after = full.boxes_xyxy[0], occluded.boxes_xyxy[bag_idx]
    assert np.all(after[:2] >= before[:2]) and np.all(after[2:] <= before[2:])
    shrink = np.sum(after[:2] - before[:2]) + np.sum(before[2:] - after[2:])
    assert shrink > 5  # the hidden end no longer counts


def test_dataset_files_are_yolo_format_and_seeded(tmp_path):
    a = write_dataset(tmp_path / "a", 4, seed=5, config=SMALL, progress=False)
    b = write_dataset(tmp_path / "b", 4, seed=5, config=SMALL, progress=False)
    c = write_dataset(tmp_path / "c", 4, seed=6, config=SMALL, progress=False)
    assert (tmp_path / "a" / "classes.txt").read_text().split() == list(CLASS_NAMES)
    assert a["instances_per_class"] == b["instances_per_class"]

    def all_labels(d: str) -> str:
        return "".join(p.read_text() for p in sorted((tmp_path / d / "labels").glob("*.txt")))

    assert all_labels("a") == all_labels("b")
    assert all_labels("a") != all_labels("c") and sum(c["instances_per_class"].values()) > 0
    n_boxes = 0
    for i in range(4):
        cls, boxes = read_yolo_labels(tmp_path / "a" / "labels" / f"{i:06d}.txt", 160, 120)
        n_boxes += len(cls)
        assert np.all((cls >= 0) & (cls < len(CLASS_NAMES)))
        assert np.all(boxes >= -1e-3) and np.all(boxes[:, [0, 2]] <= 160 + 1e-3)
        assert np.all(boxes[:, 2] > boxes[:, 0]) and np.all(boxes[:, 3] > boxes[:, 1])
    assert n_boxes > 0
    assert (tmp_path / "a" / "images" / "000003.png").stat().st_size > 1000


def test_bad_scene_config_is_rejected():
    with pytest.raises(ValueError, match="pitch"):
        SceneConfig(pitch_deg=(10, 120))
    with pytest.raises(ValueError, match="bag_counts"):
        SceneConfig(bag_counts=(0.5, 0.2, 0.2))
    with pytest.raises(ValueError, match="unknown slot kind"):
        SceneGenerator(SceneConfig(slots={"chair": 1}), seed=0)


def test_dataset_images_are_unchanged(tmp_path):
    write_dataset(tmp_path, 3, seed=5, config=SMALL, progress=False)
    for i, (labels, bgr) in enumerate(YOLO_FINGERPRINT):
        cls, boxes = read_yolo_labels(tmp_path / "labels" / f"{i:06d}.txt", 160, 120)
        assert abs(len(cls) - len(labels)) <= 1, i
        for c, *box in labels:
            x1, y1, x2, y2 = box
            if (x2 - x1) * (y2 - y1) < 300:  # may fall under the visibility limit
                continue
            same = (cls == c) & np.all(np.abs(boxes - box) <= 2.0, axis=1)
            assert same.any(), (i, c, box)
        img = cv2.imread(str(tmp_path / "images" / f"{i:06d}.png"))
        assert np.allclose(img.reshape(-1, 3).mean(0), bgr, atol=1.0), i


def test_props_fill_their_slots_with_parked_bodies():
    scene = MjcfScene("t", 32, 32, shadow_size=64, zfar="10")
    for name in ("camo", "plastic", "matte"):
        scene.material(name)
    slots = {"toolbox": 1, "bottle": 2, "ball": 2, "crate": 1, "clutter": 3}
    instances = PropBuilder(scene, np.random.default_rng(4)).add_all(2, slots)
    kinds = [re.sub(r"\d+$", "", inst.name) for inst in instances]
    assert kinds == ["supply_bag"] * 2 + ["sorting_box"] + [
        k for k, n in slots.items() for _ in range(n)
    ]
    for kind, inst in zip(kinds, instances, strict=True):
        assert inst.class_id == (CLUTTER if kind == "clutter" else CLASS_NAMES.index(kind))
        assert inst.rest_z > 0 and inst.top_z > 0 and inst.radius > 0
        assert set(inst.accent_geoms) <= set(inst.geoms)
    m = mujoco.MjModel.from_xml_string(scene.xml())
    assert m.nmocap == len(instances)
    for inst in instances:
        body = m.body(inst.name)
        assert body.mocapid[0] >= 0 and np.allclose(body.pos, PARK)
        assert {m.geom(g).bodyid[0] for g in inst.geoms} == {body.id}
        assert all(m.geom(g).contype[0] == 0 and m.geom(g).conaffinity[0] == 0 for g in inst.geoms)
    # the same rng gives the same sizes
    again = MjcfScene("t", 32, 32, shadow_size=64, zfar="10")
    for name in ("camo", "plastic", "matte"):
        again.material(name)
    assert PropBuilder(again, np.random.default_rng(4)).add_all(2, slots) == instances
    assert again.xml() == scene.xml()
