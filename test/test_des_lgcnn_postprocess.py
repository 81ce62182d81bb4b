"""Maps -> grasps (eq. 8-10) and targets <- rectangles, on planted grasps."""

from __future__ import annotations

import numpy as np
import pytest

from des_lgcnn_grasp.encoding import draw_grasp_maps, inpaint_depth, network_input, normalise_depth
from des_lgcnn_grasp.runtime.postprocess import (
    GraspMaps,
    PostprocessConfig,
    best_grasp,
    depth_at,
    metres_to_pixels,
    pixels_to_metres,
    process_maps,
    top_k_grasps,
)

SCALE = 64.0


@pytest.mark.parametrize("theta_deg", [-89.0, -45.0, 0.0, 30.0, 60.0, 89.5])
def test_planted_grasp_is_recovered(theta_deg):
    planted = np.array([40.0, 25.0, np.deg2rad(theta_deg), 30.0, 12.0])
    maps = process_maps(*draw_grasp_maps(planted[None], (64, 64), SCALE), width_scale_px=SCALE)
    g = best_grasp(maps)
    assert abs(g.u - planted[0]) <= 1.5 and abs(g.v - planted[1]) <= 1.5
    diff = abs((g.theta - planted[2] + np.pi / 2) % np.pi - np.pi / 2)
    assert diff < np.deg2rad(2.0)
    assert g.w == pytest.approx(planted[3], rel=0.1)
    assert g.h == pytest.approx(0.5 * g.w)  # jaw_ratio default


def test_angle_uses_atan2_of_sin_over_cos():
    # Eq. 9 corrected: theta = 0.5 * atan2(sin 2θ, cos 2θ), correct in all quadrants.
    theta = np.deg2rad(70.0)
    ones = np.ones((8, 8), np.float32)
    maps = process_maps(ones, np.cos(2 * theta) * ones, np.sin(2 * theta) * ones, 0.5 * ones, SCALE)
    np.testing.assert_allclose(maps.angle, theta, atol=1e-5)
    np.testing.assert_allclose(maps.width_px, 32.0, atol=1e-4)


def test_top_k_finds_two_separate_peaks_best_first():
    rects = np.array([[15.0, 15.0, 0.0, 18.0, 9.0], [48.0, 45.0, 1.0, 24.0, 12.0]])
    q, c, s, w = draw_grasp_maps(rects, (64, 64), SCALE)
    q[40:50, 40:56] *= 2.0  # make the second grasp the better one
    maps = process_maps(q, c, s, w, SCALE)
    grasps = top_k_grasps(maps, 5, PostprocessConfig(peak_min_distance=8))
    assert len(grasps) == 2
    assert grasps[0].quality > grasps[1].quality
    assert abs(grasps[0].u - 48) <= 3 and abs(grasps[1].u - 15) <= 3
    with pytest.raises(ValueError):
        top_k_grasps(maps, 0)


def test_targets_mark_centre_third_only():
    rect = np.array([[32.0, 32.0, 0.0, 30.0, 10.0]])
    q, c, s, w = draw_grasp_maps(rect, (64, 64), SCALE)
    assert q[32, 32] == 1 and q[32, 32 + 4] == 1 and q[32, 32 + 8] == 0
    assert c[32, 32] == pytest.approx(1.0) and s[32, 32] == pytest.approx(0.0)
    assert w[32, 32] == pytest.approx(30.0 / SCALE)
    assert q[0, 0] == 0 and c[0, 0] == 0 and w[0, 0] == 0


def test_overlapping_targets_keep_the_narrowest_grasp_in_any_label_order():
    # A box graspable both ways: across its short side (angle 0, 20 px) and its long side
    # (angle pi/2, 34 px). The centre must carry the short-side grasp whichever comes first.
    narrow = [32.0, 32.0, 0.0, 20.0, 12.0]
    wide = [32.0, 32.0, np.pi / 2, 34.0, 12.0]
    for rects in (np.array([narrow, wide]), np.array([wide, narrow])):
        q, c, s, w = draw_grasp_maps(rects, (64, 64), SCALE)
        assert c[32, 32] == pytest.approx(1.0) and s[32, 32] == pytest.approx(0.0, abs=1e-6)
        assert w[32, 32] == pytest.approx(20.0 / SCALE)


def test_metric_width_conversion_round_trip():
    w_m = pixels_to_metres(100.0, 0.0, 0.5, 500.0, 400.0)
    assert w_m == pytest.approx(0.1)
    assert pixels_to_metres(100.0, np.pi / 2, 0.5, 500.0, 400.0) == pytest.approx(0.125)
    assert metres_to_pixels(w_m, 0.0, 0.5, 500.0, 400.0) == pytest.approx(100.0)
    with pytest.raises(ValueError):
        pixels_to_metres(1.0, 0.0, 1.0, 0.0, 1.0)


def test_depth_helpers():
    depth = np.full((16, 16), 0.6, np.float32)
    depth[4:8, 4:8] = np.nan
    filled, valid = inpaint_depth(depth)
    assert np.isfinite(filled).all() and not valid[5, 5]
    assert filled[5, 5] == pytest.approx(0.6, abs=1e-3)
    assert np.isnan(depth_at(depth, 5, 5, radius=1))  # no valid pixel in the window
    assert depth_at(depth, 12, 12) == pytest.approx(0.6)
    norm = normalise_depth(depth + 3.0)  # camera height does not matter
    np.testing.assert_allclose(norm, normalise_depth(depth), atol=1e-5)
    with pytest.raises(ValueError, match="no valid pixel"):
        inpaint_depth(np.full((4, 4), np.nan, np.float32))


def test_network_input_channels_and_errors():
    rgb = np.zeros((8, 8, 3), np.uint8)
    depth = np.ones((8, 8), np.float32)
    assert network_input(rgb, depth, "rgbd").shape == (4, 8, 8)
    assert network_input(None, depth, "d").shape == (1, 8, 8)
    assert network_input(rgb, None, "rgb").shape == (3, 8, 8)
    with pytest.raises(ValueError, match="needs a depth"):
        network_input(rgb, None, "rgbd")
    with pytest.raises(ValueError, match="sizes differ"):
        network_input(rgb, np.ones((4, 4), np.float32), "rgbd")
    with pytest.raises(ValueError, match="uint8"):
        network_input(rgb.astype(np.float32), depth, "rgb")


def test_process_maps_rejects_mismatched_shapes():
    with pytest.raises(ValueError):
        process_maps(np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 5)), np.zeros((4, 4)), SCALE)
    assert isinstance(process_maps(*(np.zeros((4, 4)),) * 4, SCALE), GraspMaps)
