"""The non-learned baseline and the honest report (issue 16, item 3): a depth rule (table
plane, blob, minor axis) on the same evaluator as the nets, both protocols, the strict
criterion, Wilson intervals and the paired McNemar test."""

from __future__ import annotations

import numpy as np
import pytest

from des_lgcnn_grasp.datasets import JacquardDataset
from des_lgcnn_grasp.datasets.synthetic import SyntheticConfig, generate
from des_lgcnn_grasp.evaluate import EvalResult, evaluate_depth_rule
from des_lgcnn_grasp.grasp import angle_difference
from des_lgcnn_grasp.runtime.depth_rule import depth_rule_grasp, table_plane
from quadruped_grasp.stats import mcnemar_p

SIZE = 64


def test_the_rule_grasps_a_bar_across_its_short_side_on_a_tilted_table():
    v, u = np.mgrid[0:96, 0:96].astype(float)
    depth = 1.0 / (1.6 + 0.002 * u - 0.001 * v)  # a tilted table: inverse depth linear
    a, b, c = table_plane(depth)
    assert (a, b, c) == pytest.approx((0.002, -0.001, 1.6), abs=1e-9)
    # a bar 40 x 10 px, 3 cm high, its long side along a 30 deg line
    t = np.deg2rad(30.0)
    along = (u - 50) * np.cos(t) + (v - 40) * np.sin(t)
    across = -(u - 50) * np.sin(t) + (v - 40) * np.cos(t)
    bar = (np.abs(along) < 20) & (np.abs(across) < 5)
    depth[bar] -= 0.03
    g = depth_rule_grasp(depth)
    assert (g.u, g.v) == pytest.approx((50, 40), abs=1.0)
    assert angle_difference(g.theta, t + np.pi / 2) < np.deg2rad(3)  # across the bar
    assert 10 <= g.w <= 15  # its 10 px width and the margin
    flat = depth.copy()
    flat[bar] += 0.03
    assert depth_rule_grasp(flat) is None  # nothing stands out


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("rule_data")
    generate(SyntheticConfig(n=12, seed=23, image_size=SIZE), out, progress=False)
    return JacquardDataset(out, SIZE)


def test_the_rule_runs_on_the_evaluator_with_both_protocols(data):
    idx = list(range(len(data)))
    project = evaluate_depth_rule(data, idx, "all", "project").to_dict()
    ggcnn = evaluate_depth_rule(data, idx, "all", "ggcnn").to_dict()
    for r in (project, ggcnn):
        assert r["n"] == 12 and len(r["per_sample"]) == 12
        assert r["correct"] == sum(r["per_sample"]) and r["correct_strict"] <= r["correct"]
        lo, hi = r["accuracy_ci95"]
        assert lo <= r["accuracy"] <= hi
    # one object per image, perfect depth: the rule finds most of them (the set is easy)
    assert project["accuracy"] >= 0.5
    assert ggcnn["jaw"].startswith("half the opening")


def test_a_scored_result_counts_its_outcomes_over_its_images():
    r = EvalResult.scored(
        "m", "d", "iw", "ggcnn", [4, 7, 9], [True, False, True], [True] + [False] * 2
    )
    assert (r.model, r.modality, r.split, r.protocol) == ("m", "d", "iw", "ggcnn")
    assert (r.n, r.correct, r.indices) == (3, 2, (4, 7, 9))
    assert r.outcomes == (True, False, True) and r.outcomes_strict == (True, False, False)
    assert r.accuracy == pytest.approx(2 / 3)


def test_mcnemar_is_exact_and_paired():
    a = [True] * 10 + [False] * 10
    assert mcnemar_p(a, a) == 1.0
    # 10 discordant pairs, all one way: p = 2 / 2^10
    assert mcnemar_p([True] * 10, [False] * 10) == pytest.approx(2 / 1024)
    assert mcnemar_p([True, False, True], [False, True, True]) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        mcnemar_p([True], [True, False])
