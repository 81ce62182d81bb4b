"""mAP@0.5 on hand-built predictions: perfect, missed, false positives, duplicates."""

from __future__ import annotations

import numpy as np
import pytest

from des_lgcnn_grasp.yolo.evaluate import average_precision, mean_average_precision

NAMES = ("supply_bag", "ball", "crate")


def _gt():
    """Two images: bag + ball in the first, two bags in the second."""
    return [
        (np.array([0, 1]), np.array([[10, 10, 50, 40], [100, 100, 120, 120]], float)),
        (np.array([0, 0]), np.array([[0, 0, 30, 30], [60, 60, 100, 90]], float)),
    ]


def _det(rows):
    return np.array(rows, dtype=float).reshape(-1, 6)


def _perfect():
    return [
        _det([[10, 10, 50, 40, 0.9, 0], [100, 100, 120, 120, 0.8, 1]]),
        _det([[0, 0, 30, 30, 0.7, 0], [60, 60, 100, 90, 0.6, 0]]),
    ]


@pytest.mark.parametrize("interpolation", ["all", "101"])
def test_perfect_predictions_give_one(interpolation):
    r = mean_average_precision(_perfect(), _gt(), NAMES, interpolation=interpolation)
    assert r.mean_ap == pytest.approx(1.0)
    assert r.per_class == {"supply_bag": pytest.approx(1.0), "ball": pytest.approx(1.0)}
    assert r.n_ground_truth == {"supply_bag": 3, "ball": 1}  # crate has none: not averaged
    assert r.top1_hit_rate == {"supply_bag": 1.0, "ball": 1.0}


def test_missed_object_lowers_ap():
    dets = _perfect()
    dets[1] = dets[1][:1]  # second image: one of its two bags is not detected
    r = mean_average_precision(dets, _gt(), NAMES)
    assert r.per_class["supply_bag"] == pytest.approx(2 / 3)  # precision 1 up to recall 2/3
    assert r.mean_ap == pytest.approx((2 / 3 + 1) / 2)
    r101 = mean_average_precision(dets, _gt(), NAMES, interpolation="101")
    assert r101.per_class["supply_bag"] == pytest.approx(67 / 101)  # recall points 0 .. 0.66


def test_false_positive_above_a_true_positive_lowers_ap():
    dets = _perfect()
    dets[0] = np.vstack((dets[0], _det([[200, 200, 240, 240, 0.95, 1]])))  # no ball there
    r = mean_average_precision(dets, _gt(), NAMES)
    assert r.per_class["ball"] == pytest.approx(0.5)  # the ball is found at precision 1/2
    assert r.per_class["supply_bag"] == pytest.approx(1.0)
    # The GDC would crop the wrong (higher-scoring) ball box in that image.
    assert r.top1_hit_rate == {"supply_bag": 1.0, "ball": 0.0}
    assert mean_average_precision(dets, _gt(), NAMES, operating_conf=0.96).top1_hit_rate == {
        "supply_bag": 0.0,
        "ball": 0.0,
    }


def test_low_iou_wrong_class_and_duplicates_are_not_matches():
    gt = [(np.array([0]), np.array([[0, 0, 10, 10]], float))]
    shifted = [_det([[6, 0, 16, 10, 0.9, 0]])]  # IoU 4/16 < 0.5
    assert mean_average_precision(shifted, gt, NAMES).mean_ap == 0.0
    wrong_class = [_det([[0, 0, 10, 10, 0.9, 2]])]
    assert mean_average_precision(wrong_class, gt, NAMES).per_class["supply_bag"] == 0.0
    duplicate = [_det([[0, 0, 10, 10, 0.9, 0], [0, 0, 10, 10, 0.8, 0]])]
    assert mean_average_precision(duplicate, gt, NAMES).mean_ap == pytest.approx(1.0)
    duplicate_first = [_det([[0, 0, 10, 10, 0.9, 0], [0, 0, 10, 10, 0.95, 0]])]
    assert mean_average_precision(duplicate_first, gt, NAMES).mean_ap == pytest.approx(1.0)


def test_average_precision_envelope():
    # PR points: (0.5, 1.0), (0.5, 0.5), (1.0, 2/3): all-point area = 0.5 * 1 + 0.5 * 2/3.
    recall, precision = np.array([0.5, 0.5, 1.0]), np.array([1.0, 0.5, 2 / 3])
    assert average_precision(recall, precision, "all") == pytest.approx(0.5 + 1 / 3)
    with pytest.raises(ValueError, match="interpolation"):
        average_precision(recall, precision, "11")
    with pytest.raises(ValueError, match="one detection array"):
        mean_average_precision([], _gt(), NAMES)
