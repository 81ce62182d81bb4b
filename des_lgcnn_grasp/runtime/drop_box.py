"""Where the drop box really is, from one depth image (issue 33, "Place and carry").

A clearing run releases each bag over the box's place as the legs' odometry has it, and that
drifts (0.1-0.2 m late in a 15-minute MuJoCo episode: a bag landed beside the box). The planner
sends gdc where it expects the box (``gdc/drop_box_hint``: a pose in arm_base_link on the floor,
its yaw the box's x axis) while it places a bag, when the box fills the wrist camera's view.
gdc fits the box's known walls to the depth image and reports the box it measured with the
frame's detections (class ``drop_box``); the planner corrects its box by it.

The fit (:func:`fit_drop_box`) takes the depth points at the height of the walls' upper half
near the expected place and moves a rectangle of the box's size, its yaw held, so that the
points lie on its walls: first the offset of a grid around the hint with the most points on a
wall, then least squares of each point's distance to the nearest wall's middle (a few
Gauss-Newton steps), the points farther than ``inlier_m`` from every wall dropped (bags in the
box, the floor's noise). The points round the tool (the jaw and the bag it holds over the box)
are left out first: in real time (clear seed 7) without that the estimate crept 0.46 m
towards the robot. It needs points on two perpendicular walls, else the box
could slide along the one wall it sees, and it is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.world_model import DROP_BOX_HALF_SIZE, DROP_BOX_WALL_M


@dataclass(frozen=True)
class DropBoxFitConfig:
    half_size: tuple[float, float, float] = DROP_BOX_HALF_SIZE  # outer, m (x, y, height / 2)
    wall: float = DROP_BOX_WALL_M  # m, half a wall's thickness
    window_m: float = 0.35  # m: points this far beyond the expected box's walls are ignored
    inlier_m: float = 0.03  # m: a point this near a wall's middle belongs to it
    stride: int = 4  # every stride-th pixel along both image axes
    min_wall_points: int = 25  # inliers on each of two perpendicular walls, at least
    search_m: float = 0.25  # m: the coarse search's reach from the hint, each way
    # the jaw and the bag it holds (0.25 x 0.15 m): the points this near the tool point
    # horizontally, from this far below it to a little above, are the robot's, not the box's
    tool_radius_m: float = 0.16
    tool_below_m: float = 0.25
    grid_m: float = 0.025  # m: its step
    iterations: int = 8


@dataclass(frozen=True)
class DropBoxFit:
    """The box measured: its centre on the floor and its yaw (arm_base_link), how far the fit
    moved it from the hint, and its support."""

    centre: np.ndarray  # (x, y, floor z), arm_base_link
    yaw: float  # rad, the box's x axis in arm_base_link (the hint's)
    moved_m: float  # horizontal distance from the hint's centre
    inliers: int
    rms_m: float


def depth_points(
    depth_m: np.ndarray, intrinsics: PinholeIntrinsics, arm_T_opt, stride: int
) -> np.ndarray:
    """Every ``stride``-th pixel's point with a finite positive depth, in arm_base_link (N, 3)."""
    z = depth_m[::stride, ::stride].astype(float)
    v, u = np.mgrid[0 : depth_m.shape[0] : stride, 0 : depth_m.shape[1] : stride]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(z) & (z > 0.0)
    z, u, v = z[ok], u[ok], v[ok]
    k = intrinsics
    opt = np.stack([(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z], axis=1)
    return opt @ np.asarray(arm_T_opt.rotation).T + np.asarray(arm_T_opt.translation)


def _wall_residuals(q: np.ndarray, mid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each point's (box frame, 2-D) signed distance to the nearest wall's middle line and
    that distance's gradient with respect to the box's centre (box frame)."""
    ax, ay = np.abs(q[:, 0]) - mid[0], np.abs(q[:, 1]) - mid[1]
    on_x = np.abs(ax) < np.abs(ay)  # nearer a wall across x (its normal along x)
    r = np.where(on_x, ax, ay)
    grad = np.zeros_like(q)
    grad[on_x, 0] = -np.sign(q[on_x, 0])
    grad[~on_x, 1] = -np.sign(q[~on_x, 1])
    return r, grad


def _coarse_centre(q: np.ndarray, mid: np.ndarray, cfg: DropBoxFitConfig) -> np.ndarray:
    """The grid offset (``search_m`` each way, ``grid_m`` apart) with the most points within
    ``inlier_m`` of a wall: the start of the least squares, which from a hint off by much of
    the box's half width can slide a wall onto the wrong one."""
    steps = np.arange(-cfg.search_m, cfg.search_m + 1e-9, cfg.grid_m)
    grid = np.stack(np.meshgrid(steps, steps, indexing="ij"), axis=-1).reshape(-1, 2)
    sample = q[:: max(1, len(q) // 2000)]
    shifted = sample[None, :, :] - grid[:, None, :]  # (grid, points, 2)
    ax = np.abs(np.abs(shifted[..., 0]) - mid[0])
    ay = np.abs(np.abs(shifted[..., 1]) - mid[1])
    on = np.minimum(ax, ay) < cfg.inlier_m
    # a point counts on a wall only within the wall's length (its ends one inlier beyond)
    along_x = np.abs(shifted[..., 1]) < mid[1] + cfg.inlier_m
    along_y = np.abs(shifted[..., 0]) < mid[0] + cfg.inlier_m
    score = (on & np.where(ax < ay, along_x, along_y)).sum(axis=1)
    best = np.flatnonzero(score == score.max())
    return grid[best[np.argmin(np.hypot(*grid[best].T))]]  # ties: the nearest the hint


def fit_drop_box(
    points_arm: np.ndarray,
    hint_centre: np.ndarray,
    hint_yaw: float,
    config: DropBoxFitConfig | None = None,
    tool: np.ndarray | None = None,
) -> DropBoxFit | str:
    """The box fitted to ``points_arm`` (arm_base_link) from the expected ``hint_centre`` (on
    the floor) and ``hint_yaw``; ``tool``: the tool point then (arm_base_link), whose jaw and
    bag are left out; a string says why there is none."""
    cfg = config or DropBoxFitConfig()
    hx, hy, hz = cfg.half_size
    hint = np.asarray(hint_centre, dtype=float)
    if hint.shape != (3,) or not np.all(np.isfinite(hint)) or not math.isfinite(hint_yaw):
        return "the hint is not a finite pose"
    c, s = math.cos(hint_yaw), math.sin(hint_yaw)
    rot = np.array([[c, -s], [s, c]])  # box frame -> arm_base_link (horizontal)
    pts = np.asarray(points_arm, dtype=float).reshape(-1, 3)
    if tool is not None and np.all(np.isfinite(tool)):
        t = np.asarray(tool, dtype=float)
        held = (np.hypot(*(pts[:, :2] - t[:2]).T) < cfg.tool_radius_m) & (
            pts[:, 2] > t[2] - cfg.tool_below_m
        )
        pts = pts[~held]
    height = pts[:, 2] - hint[2]
    band = (height > hz) & (height < 2.0 * hz + cfg.inlier_m)  # the walls' upper half
    q = (pts[band, :2] - hint[:2]) @ rot  # box frame, about the hinted centre
    near = (np.abs(q[:, 0]) < hx + cfg.window_m) & (np.abs(q[:, 1]) < hy + cfg.window_m)
    q = q[near]
    mid = np.array([hx - cfg.wall, hy - cfg.wall])
    if len(q) < 2 * cfg.min_wall_points:
        return f"{len(q)} depth points at the walls' height near the expected box"
    centre = _coarse_centre(q, mid, cfg)  # box frame, relative to the hint
    for k in range(cfg.iterations):
        r, grad = _wall_residuals(q - centre, mid)
        # from the coarse centre (a grid step off at most) the points within 5 cm of a wall,
        # then the inliers
        tolerance = max(cfg.inlier_m, 0.05 * 0.5**k)
        keep = np.abs(r) < tolerance
        if keep.sum() < 2 * cfg.min_wall_points:
            return f"{int(keep.sum())} depth points near the box's walls"
        step, *_ = np.linalg.lstsq(grad[keep], -r[keep], rcond=None)
        centre = centre + np.clip(step, -0.1, 0.1)
    r, grad = _wall_residuals(q - centre, mid)
    keep = np.abs(r) < cfg.inlier_m
    across_x = int((keep & (grad[:, 0] != 0)).sum())
    across_y = int((keep & (grad[:, 1] != 0)).sum())
    if min(across_x, across_y) < cfg.min_wall_points:
        return (
            f"the walls seen do not fix the box ({across_x} points on its x walls, "
            f"{across_y} on its y walls; min_wall_points {cfg.min_wall_points})"
        )
    offset = rot @ centre
    return DropBoxFit(
        centre=np.array([hint[0] + offset[0], hint[1] + offset[1], hint[2]]),
        yaw=float(hint_yaw),
        moved_m=float(np.hypot(*offset)),
        inliers=int(keep.sum()),
        rms_m=float(np.sqrt(np.mean(r[keep] ** 2))),
    )
