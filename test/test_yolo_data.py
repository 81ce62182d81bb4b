"""Sim-rendered detection data: segmentation boxes, projection cross-check, occlusion, files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from des_lgcnn_grasp.yolo.data import (
    BAG_HALF_SIZE,
    CLASS_NAMES,
    SceneConfig,
    SceneGenerator,
    boxes_from_segmentation,
    look_rotation,
    read_yolo_labels,
    write_dataset,
)

SMALL = SceneConfig(width=160, height=120)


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
