"""The drop box fitted to depth points (des_lgcnn_grasp/runtime/drop_box.py): synthetic walls
seen from one side and from above, bags inside it, a view of one wall only, and a frame
rendered by MuJoCo with the box where the odometry does not expect it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from des_lgcnn_grasp.runtime.drop_box import (
    DropBoxFit,
    DropBoxFitConfig,
    depth_points,
    fit_drop_box,
)
from grasp_eval.clearing_bench import render_box_in_front
from quadruped_grasp.world_model import DROP_BOX_HALF_SIZE, DROP_BOX_WALL_M

HX, HY, HZ = DROP_BOX_HALF_SIZE
FLOOR_Z = -0.65  # arm_base_link's floor, about


def wall_points(centre_xy, yaw, walls=("px", "nx", "py", "ny"), n=400, seed=0) -> np.ndarray:
    """Points on the named walls' faces and rims (arm_base_link), 3 mm of noise."""
    rng = np.random.default_rng(seed)
    out = []
    for wall in walls:
        along = rng.uniform(-1.0, 1.0, n)
        height = rng.uniform(0.0, 2.0 * HZ, n)
        face = rng.choice([-1.0, 1.0], n) * DROP_BOX_WALL_M  # outer or inner face
        if wall in ("px", "nx"):
            sign = 1.0 if wall == "px" else -1.0
            q = np.stack([sign * (HX - DROP_BOX_WALL_M) + face, along * HY], axis=1)
        else:
            sign = 1.0 if wall == "py" else -1.0
            q = np.stack([along * HX, sign * (HY - DROP_BOX_WALL_M) + face], axis=1)
        out.append(np.column_stack([q, height]))
    pts = np.vstack(out)
    c, s = math.cos(yaw), math.sin(yaw)
    xy = pts[:, :2] @ np.array([[c, s], [-s, c]]) + np.asarray(centre_xy)
    world = np.column_stack([xy, FLOOR_Z + pts[:, 2]])
    return world + rng.normal(0.0, 0.003, world.shape)


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.12, -0.08), (-0.15, 0.15), (0.05, 0.18)])
def test_the_fit_finds_the_box_from_a_hint_up_to_a_wall_s_width_off(offset):
    truth, yaw = np.array([1.1, 0.2]), 0.4
    pts = wall_points(truth, yaw)
    hint = np.array([truth[0] - offset[0], truth[1] - offset[1], FLOOR_Z])
    fit = fit_drop_box(pts, hint, yaw)
    assert isinstance(fit, DropBoxFit), fit
    assert np.linalg.norm(fit.centre[:2] - truth) < 0.01
    assert fit.moved_m == pytest.approx(math.hypot(*offset), abs=0.01)
    assert fit.rms_m < 0.02 and fit.centre[2] == FLOOR_Z


def test_bags_in_the_box_and_the_floor_do_not_pull_the_fit():
    truth, yaw = np.array([0.9, -0.1]), -0.2
    rng = np.random.default_rng(1)
    bags = np.column_stack(  # bag tops inside, at the walls' upper half (a second layer)
        [
            truth[0] + rng.uniform(-0.15, 0.15, 600),
            truth[1] + rng.uniform(-0.1, 0.1, 600),
            FLOOR_Z + rng.uniform(0.13, 0.22, 600),
        ]
    )
    floor = np.column_stack(
        [rng.uniform(0.3, 1.6, 3000), rng.uniform(-0.8, 0.8, 3000), np.full(3000, FLOOR_Z)]
    )
    pts = np.vstack([wall_points(truth, yaw, walls=("nx", "py", "ny")), bags, floor])
    fit = fit_drop_box(pts, np.array([0.8, 0.0, FLOOR_Z]), yaw)
    assert isinstance(fit, DropBoxFit), fit
    assert np.linalg.norm(fit.centre[:2] - truth) < 0.015


def held_bag_points(tool, n=3000, seed=2) -> np.ndarray:
    """The bag in the jaw seen from the wrist camera above it: a dense 0.25 x 0.15 m block
    hanging under the tool point, its faces at the walls' height."""
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [
            tool[0] + rng.uniform(-0.125, 0.125, n),
            tool[1] + rng.uniform(-0.075, 0.075, n),
            tool[2] - rng.uniform(0.0, 0.12, n),
        ]
    )


def test_the_bag_held_over_the_box_is_left_out_with_the_tool_point():
    """While the bag is placed, the jaw and the bag it holds hang above the box in the wrist
    camera's view, at the walls' height: given the tool point they are left out and the fit
    finds the box (in real time it crept 0.46 m towards the robot without that)."""
    truth, yaw = np.array([0.95, 0.0]), 0.0
    tool = np.array([truth[0] - 0.08, truth[1] + 0.02, FLOOR_Z + 0.3])
    walls = wall_points(truth, yaw, walls=("nx", "py", "ny"), n=150)
    pts = np.vstack([walls, held_bag_points(tool)])
    hint = np.array([truth[0] - 0.1, truth[1] + 0.05, FLOOR_Z])
    fit = fit_drop_box(pts, hint, yaw, tool=tool)
    assert isinstance(fit, DropBoxFit), fit
    assert np.linalg.norm(fit.centre[:2] - truth) < 0.015
    blind = fit_drop_box(pts, hint, yaw)  # the bag's faces taken for walls
    assert isinstance(blind, str) or np.linalg.norm(blind.centre[:2] - truth) > 0.05


def test_one_wall_alone_or_no_walls_give_no_box():
    truth = np.array([1.0, 0.0])
    one = wall_points(truth, 0.0, walls=("nx",))
    why = fit_drop_box(one, np.array([1.05, 0.05, FLOOR_Z]), 0.0)
    assert isinstance(why, str) and "do not fix the box" in why  # it could slide along it
    assert "depth points" in fit_drop_box(np.zeros((0, 3)), np.array([1.0, 0, FLOOR_Z]), 0.0)
    far = fit_drop_box(wall_points(truth, 0.0), np.array([3.0, 2.0, FLOOR_Z]), 0.0)
    assert isinstance(far, str)  # the box is not where the hint says: nothing near it
    assert fit_drop_box(one, np.array([np.nan, 0.0, FLOOR_Z]), 0.0) == (
        "the hint is not a finite pose"
    )


def test_a_mujoco_frame_of_the_box_where_the_odometry_does_not_expect_it():
    """The box where a drifted odometry would not expect it (0.12 m and 0.07 m off): the
    wrist camera's depth, D435 noise and all, fits it within 2 cm of where it stands."""
    frame, _, truth, floor, arm_T_opt = render_box_in_front()
    pts = depth_points(frame.depth_m, frame.intrinsics, arm_T_opt, DropBoxFitConfig().stride)
    hint = np.array([truth[0] - 0.12, truth[1] + 0.07, floor])
    fit = fit_drop_box(pts, hint, 0.3)
    assert isinstance(fit, DropBoxFit), fit
    assert np.linalg.norm(fit.centre[:2] - truth) < 0.02, (fit.centre, truth)


def test_gdc_fits_the_box_in_a_frame_only_with_the_planner_s_hint():
    """gdc's controller with the shipped nets: a frame with the hint gives the box (beside
    whatever the target search gave), one without it does not."""
    from des_lgcnn_grasp.runtime.config import GdcNodeConfig
    from des_lgcnn_grasp.runtime.controller import CameraFrame, GraspDetectionController
    from des_lgcnn_grasp.runtime.models import build_pipeline

    frame, state, truth, floor, _ = render_box_in_front()
    cfg = GdcNodeConfig()
    pipeline, _ = build_pipeline(cfg)
    c = GraspDetectionController(pipeline, cfg, pipeline.detector.names)
    c.on_joint_state(frame.time, list(state.names), list(state.position), [])
    k = frame.intrinsics
    size = (k.width, k.height)
    camera = CameraFrame(frame.time, size, size, size, lambda: (frame.rgb, frame.depth_m, k))
    assert c.process(camera).drop_box is None  # no hint: no box
    c.on_drop_box_hint((truth[0] + 0.1, truth[1] - 0.1, floor), 0.3)
    result = c.process(camera)
    assert result.drop_box is not None, c.drop_box_why
    assert np.linalg.norm(result.drop_box.centre[:2] - truth) < 0.02
    assert result.arm_T_optical is not None and c.counters["drop_box_fits"] == 1
    c.on_drop_box_hint((truth[0] + 1.5, truth[1], floor), 0.3)  # nothing there: why, said
    missed = c.process(camera)
    assert missed.drop_box is None and "depth points" in missed.drop_box_miss
    assert c.counters["drop_box_misses"] == 1
    c.on_drop_box_hint((np.nan, 0.0, floor), 0.3)  # not finite: cleared
    assert c.drop_box_hint is None and c.process(camera).drop_box is None
