"""grasp_eval.world_views: the detector's domain check on the simulator's own world."""

from __future__ import annotations

import numpy as np

from des_lgcnn_grasp.yolo.data import SceneConfig
from grasp_eval.world_views import DISTRACTOR_CLASSES, render_world_views


def test_views_label_every_visible_body_with_its_class_distractors_included():
    cfg = SceneConfig(width=160, height=120)
    seen: dict[str, set[int]] = {}
    for scene in render_world_views(6, 3, cfg, distractors=4):
        assert len(scene.class_ids) == len(scene.instance_names) == len(scene.boxes_xyxy)
        assert np.isfinite(scene.boxes_xyxy).all()
        for name, cls in zip(scene.instance_names, scene.class_ids, strict=True):
            seen.setdefault(str(name), set()).add(int(cls))
    assert seen["target_bag"] == {0}
    distractors = {n: c for n, c in seen.items() if n.startswith("distractor_")}
    assert distractors  # behind the bag, in view of a camera looking at it
    for name, classes in distractors.items():
        assert classes == {DISTRACTOR_CLASSES[name]}
    plain = [set(s.instance_names) for s in render_world_views(3, 3, cfg)]
    assert all(not any(n.startswith("distractor_") for n in names) for names in plain)
