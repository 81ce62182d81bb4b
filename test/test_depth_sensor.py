"""The D435 depth model (quadruped_grasp.depth_sensor) and its use in sim_bridge's camera."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quadruped_grasp.depth_sensor import (
    StereoDepthModel,
    depth_edges,
    draw_misregistration,
    simulate_stereo_depth,
    stereo_shadow,
)

FX = 600.0
QUIET = StereoDepthModel(
    sigma_m=0.0, sigma_z2_m=0.0, edge_dropout=0.0, speckle_rate=0.0, holes=(0, 0)
)


def box_scene(z_far=1.0, z_near=0.6):
    z = np.full((120, 200), z_far, np.float32)
    z[40:80, 100:140] = z_near
    return z


def test_the_shadow_is_left_of_a_near_edge_and_as_wide_as_the_disparity_step():
    z = box_scene()
    hidden = stereo_shadow(z, FX, 0.05)
    width = FX * 0.05 * (1 / 0.6 - 1 / 1.0)  # 20 px
    row = hidden[60]
    cols = np.flatnonzero(row)
    assert cols.max() == 99 and abs(len(cols) - width) <= 1  # ends at the box's left edge
    assert not hidden[:40].any() and not hidden[80:].any()  # only beside the box
    assert not stereo_shadow(z, FX, 0.0).any()
    # a sloped plane (disparity changing slowly) casts no shadow
    slope = np.tile(np.linspace(0.5, 1.5, 200, dtype=np.float32), (10, 1))
    assert not stereo_shadow(slope, FX, 0.05).any()


def test_noise_grows_with_range_and_is_unbiased():
    rng = np.random.default_rng(1)
    m = dataclasses.replace(StereoDepthModel(), edge_dropout=0.0, speckle_rate=0.0, holes=(0, 0))
    for z0 in (0.5, 1.0, 2.0):
        z = np.full((200, 200), z0, np.float32)
        out = simulate_stereo_depth(z, FX, rng, model=m)
        expected = m.sigma_m + m.sigma_z2_m * z0**2
        assert np.nanstd(out) == pytest.approx(expected, rel=0.2), z0
        assert abs(np.nanmean(out) - z0) < 0.2 * expected
        mm = out[np.isfinite(out)].astype(np.float64) * 1000
        assert np.abs(mm - np.round(mm)).max() < 1e-3  # whole millimetres


def test_holes_on_dark_and_saturated_surfaces_at_edges_speckle_and_range():
    rng = np.random.default_rng(2)
    z = np.full((200, 200), 1.0, np.float32)
    rgb = np.full((200, 200, 3), 128, np.uint8)
    rgb[:100, :100] = 5  # black cloth
    rgb[100:, 100:] = 255  # a highlight
    m = dataclasses.replace(StereoDepthModel(), holes=(0, 0))
    out = simulate_stereo_depth(z, FX, rng, rgb, model=m)
    lost = np.isnan(out)
    assert lost[:100, :100].mean() == pytest.approx(m.dark_dropout, abs=0.05)
    assert lost[100:, 100:].mean() == pytest.approx(m.bright_dropout, abs=0.05)
    assert lost[:100, 100:].mean() == pytest.approx(m.speckle_rate, abs=0.003)
    near = simulate_stereo_depth(np.full((20, 20), 0.15, np.float32), FX, rng)
    assert np.isnan(near).all()  # closer than the D435's minimum range
    step = depth_edges(box_scene(), 0.03)
    assert step[60, 99] and step[60, 100] and not step[60, 50]


def test_misregistration_shifts_the_depth_against_the_colour():
    z = box_scene()
    base = simulate_stereo_depth(z, FX, np.random.default_rng(0), model=QUIET)
    moved = simulate_stereo_depth(
        z, FX, np.random.default_rng(0), model=QUIET, misregistration_px=(3, -2)
    )
    np.testing.assert_array_equal(moved[:-2, 3:], base[2:, :-3])
    assert np.isnan(moved[:, :3]).all() and np.isnan(moved[-2:]).all()
    offsets = [draw_misregistration(np.random.default_rng(s)) for s in range(50)]
    assert all(1 <= np.hypot(*o) <= 3.6 for o in offsets)


def test_deterministic_for_a_seed_and_bad_input_is_refused():
    z, rgb = box_scene(), np.zeros((120, 200, 3), np.uint8)
    a = simulate_stereo_depth(z, FX, np.random.default_rng(5), rgb)
    b = simulate_stereo_depth(z, FX, np.random.default_rng(5), rgb)
    c = simulate_stereo_depth(z, FX, np.random.default_rng(6), rgb)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c, equal_nan=True)
    with pytest.raises(ValueError, match="depth must be"):
        simulate_stereo_depth(np.zeros((2, 2, 2)), FX, np.random.default_rng(0))
    with pytest.raises(ValueError, match="fx"):
        simulate_stereo_depth(z, 0.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="differ in size"):
        simulate_stereo_depth(z, FX, np.random.default_rng(0), rgb[:10])
    with pytest.raises(ValueError, match="dropout"):
        StereoDepthModel(edge_dropout=1.5)


def test_the_simulated_camera_gives_d435_depth_by_default_seeded_by_sim_time():
    from sim_bridge.simulation import SimConfig, Simulation

    with pytest.raises(ValueError, match="depth_noise"):
        SimConfig(depth_noise="kinect")
    perfect_sim = Simulation(SimConfig(camera_width=320, camera_height=240, depth_noise="off"))
    try:
        perfect = perfect_sim.render_camera()
    finally:
        perfect_sim.close()
    frames = []
    for seed in (3, 3, 4):
        sim = Simulation(SimConfig(camera_width=320, camera_height=240), seed=seed)
        try:
            frames.append(sim.frame(sim.time, perfect.rgb.copy(), perfect.depth_m.copy()))
            later = sim.frame(sim.time + 0.05, perfect.rgb.copy(), perfect.depth_m.copy())
        finally:
            sim.close()
    noisy = frames[0].depth_m
    np.testing.assert_array_equal(noisy, frames[1].depth_m)  # same seed, same time
    assert not np.array_equal(noisy, frames[2].depth_m, equal_nan=True)  # another seed
    assert not np.array_equal(noisy, later.depth_m, equal_nan=True)  # another frame
    lost = np.isnan(noisy) & np.isfinite(perfect.depth_m)
    assert 0.005 < lost.mean() < 0.15
    both = np.isfinite(noisy) & np.isfinite(perfect.depth_m)
    # within the model's noise, sigma(z), but for edges the misregistration moves
    z = perfect.depth_m[both]
    sigma = sim.depth_model.sigma_m + sim.depth_model.sigma_z2_m * z**2
    assert np.median(np.abs(noisy[both] - z) / sigma) < 1.0  # a normal's is 0.67
    assert frames[0].depth_mm().dtype == np.uint16
