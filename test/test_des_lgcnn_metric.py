"""The rectangle metric and the grasp file formats, on hand-built cases."""

from __future__ import annotations

import numpy as np
import pytest

from des_lgcnn_grasp.grasp import (
    angle_difference,
    format_jacquard_grasps,
    is_correct,
    max_iou,
    parse_cornell_grasps,
    parse_jacquard_grasps,
    rectangle_corners,
    rectangle_iou,
    rectangles_from_corners,
)

GT = np.array([50.0, 40.0, 0.3, 30.0, 12.0])


def test_identical_rectangle_is_correct():
    assert rectangle_iou(GT, GT) == pytest.approx(1.0)
    assert is_correct(GT, GT[None])


def test_31_degrees_off_is_wrong_29_is_right():
    for deg, ok in ((31.0, False), (29.0, True)):
        pred = GT.copy()
        pred[2] += np.deg2rad(deg)
        assert is_correct(pred, GT[None]) is ok, deg


def test_iou_0_2_is_wrong_and_0_3_right():
    # Two 10 x 10 squares shifted along the opening: IoU = o / (200 - o), o = 10 * (10 - dx).
    base = np.array([0.0, 0.0, 0.0, 10.0, 10.0])
    for target, ok in ((0.2, False), (0.3, True)):
        overlap = 200 * target / (1 + target)
        dx = 10 - overlap / 10
        pred = base + np.array([dx, 0, 0, 0, 0])
        assert rectangle_iou(pred, base) == pytest.approx(target, abs=1e-9)
        assert is_correct(pred, base[None]) is ok


def test_angle_wraps_at_plus_minus_90_degrees():
    gt = np.array([20.0, 20.0, np.deg2rad(-89.0), 20.0, 10.0])
    pred = gt.copy()
    pred[2] = np.deg2rad(89.0)
    assert angle_difference(pred[2], gt[2]) == pytest.approx(np.deg2rad(2.0))
    assert is_correct(pred, gt[None])


def test_exact_iou_of_rotated_squares():
    # A unit square and the same square turned 45 deg: intersection is a regular octagon.
    a = np.array([0.0, 0.0, 0.0, 1.0, 1.0])
    b = np.array([0.0, 0.0, np.pi / 4, 1.0, 1.0])
    octagon = 2 * (np.sqrt(2) - 1)  # area of the octagon for a unit square
    assert rectangle_iou(a, b) == pytest.approx(octagon / (2 - octagon), rel=1e-9)
    # Disjoint rectangles.
    assert rectangle_iou(a, a + np.array([5, 0, 0, 0, 0])) == 0.0


def test_best_of_several_ground_truths_counts():
    far = np.array([200.0, 200.0, 0.3, 30.0, 12.0])
    assert is_correct(GT, np.stack([far, GT]))
    assert not is_correct(GT, far[None])
    assert max_iou(GT, np.zeros((0, 5))) == 0.0


def test_corners_round_trip():
    rects = np.array([[10.0, 20.0, 0.4, 30.0, 8.0], [5.0, 5.0, -1.2, 12.0, 3.0]])
    back = rectangles_from_corners(rectangle_corners(rects))
    np.testing.assert_allclose(back, rects, atol=1e-9)


def test_jacquard_lines_round_trip_and_errors():
    text = "10.5;20.0;-45.0;30.0;12.0\n100;50;90;15;5\n"
    rects = parse_jacquard_grasps(text)
    assert rects.shape == (2, 5)
    assert rects[0, 2] == pytest.approx(np.deg2rad(-45.0))
    assert rects[1, 2] == pytest.approx(-np.pi / 2)  # 90 deg wraps to -90 deg
    again = parse_jacquard_grasps(format_jacquard_grasps(rects))
    np.testing.assert_allclose(again, rects, atol=1e-3)
    with pytest.raises(ValueError, match="x;y;theta;w;h"):
        parse_jacquard_grasps("1;2;3\n")
    with pytest.raises(ValueError, match="non-numeric"):
        parse_jacquard_grasps("1;2;a;4;5\n")
    with pytest.raises(ValueError, match="invalid"):
        parse_jacquard_grasps("1;2;3;-4;5\n")


def test_cornell_corners_parse_skips_nan_rectangles():
    # First edge along +u (the opening, 40 px), second edge the jaw (10 px).
    good = "10 20\n50 20\n50 30\n10 30\n"
    bad = "NaN 1\n2 3\n4 5\n6 7\n"
    rects = parse_cornell_grasps(good + bad)
    assert rects.shape == (1, 5)
    np.testing.assert_allclose(rects[0], [30.0, 25.0, 0.0, 40.0, 10.0])
    with pytest.raises(ValueError, match="multiple of 4"):
        parse_cornell_grasps("1 2\n3 4\n")
    with pytest.raises(ValueError, match="non-numeric"):
        parse_cornell_grasps("a b\n1 2\n3 4\n5 6\n")
