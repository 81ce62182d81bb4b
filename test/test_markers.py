"""The simulator's RViz markers (sim/markers) are the scene: one state's markers, projected with
the project's camera model, land on the geoms they stand for in the rendered wrist image
(segmentation), the robot's links and the world's target and ground alike (a point may land
on another geom of the same body where two overlap)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from quadruped_grasp.frames import WRIST_CAMERA_R_OPTICAL
from sim_bridge.markers import SceneMarkers, marker_array, surface_points
from sim_bridge.simulation import SimConfig, Simulation

# an arm pose whose wrist camera looks back at the robot (half the image is its own links)
LOOKING_BACK = {
    "arm_joint_1": -1.5,
    "arm_joint_2": 1.71,
    "arm_joint_3": -2.02,
    "arm_joint_4": -1.65,
    "arm_joint_5": -1.31,
}


@pytest.fixture(scope="module")
def sim():
    s = Simulation(SimConfig())
    for _ in range(40):
        s.step_control()
    return s


def _visible_hits(sim: Simulation, rng) -> dict[tuple[str, int], tuple[int, int]]:
    """Per marker (ns, geom): (surface points visible in the image, of those on its geom)."""
    m, d = sim.model, sim.data
    mujoco.mj_kinematics(m, d)
    mujoco.mj_camlight(m, d)
    markers = SceneMarkers(m)
    shapes = markers.shapes(d)
    cfg = sim.config
    renderer = mujoco.Renderer(m, cfg.camera_height, cfg.camera_width)
    renderer.update_scene(d, camera="wrist_camera")
    renderer.enable_depth_rendering()
    depth = renderer.render().copy()
    renderer.disable_depth_rendering()
    renderer.enable_segmentation_rendering()
    seg = renderer.render()[..., 0].copy()
    renderer.close()
    # the camera in base_link, from the simulator's camera pose: the markers' frame
    base_p, base_r = d.xpos[markers.base], d.xmat[markers.base].reshape(3, 3)
    cam_p, cam_r = sim.camera_pose()
    optical_r = base_r.T @ cam_r @ WRIST_CAMERA_R_OPTICAL
    optical_p = base_r.T @ (cam_p - base_p)
    k = sim.intrinsics()
    hits: dict[tuple[str, int], list[int]] = {}
    for shape in shapes:
        p = (surface_points(shape, 600, rng) - optical_p) @ optical_r  # in the optical frame
        p = p[p[:, 2] > 0.05]
        uv = np.rint(k.project(p)).astype(int)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < cfg.camera_width) & (uv[:, 1] >= 0)
        inside &= uv[:, 1] < cfg.camera_height
        p, uv = p[inside], uv[inside]
        seen = np.abs(depth[uv[:, 1], uv[:, 0]] - p[:, 2]) < 0.004  # on the visible surface
        # on its geom, or on one of the same body where two overlap (a shank and its foot)
        hit = seg[uv[seen, 1], uv[seen, 0]]
        on = (hit >= 0) & (m.geom_bodyid[np.maximum(hit, 0)] == m.geom_bodyid[shape.geom])
        h = hits.setdefault((shape.ns, shape.geom), [0, 0])
        h[0] += int(seen.sum())
        h[1] += int(on.sum())
    return {key: tuple(v) for key, v in hits.items()}


def _check(hits, ns: str, min_markers: int):
    seen = {key: h for key, h in hits.items() if key[0] == ns and h[0] >= 20}
    assert len(seen) >= min_markers, hits
    for key, (visible, on) in seen.items():
        assert on >= 0.9 * visible, f"marker {key}: {on} of {visible} visible points on its geom"


def test_markers_land_on_the_world_in_the_wrist_image(sim):
    hits = _visible_hits(sim, np.random.default_rng(0))
    _check(hits, "world", 2)  # the ground and the target bag


def test_markers_land_on_the_robot_in_the_wrist_image(sim):
    m = sim.model
    saved = sim.data.qpos.copy()
    try:
        for joint, value in LOOKING_BACK.items():
            sim.data.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)]] = (
                value
            )
        hits = _visible_hits(sim, np.random.default_rng(1))
    finally:
        sim.data.qpos[:] = saved
        mujoco.mj_kinematics(m, sim.data)
    _check(hits, "robot", 4)


def test_a_displaced_marker_misses(sim):
    """The check can fail: markers 5 cm off their geoms do not land on them."""
    import sim_bridge.markers as mk

    real = mk.SceneMarkers.shapes

    def shifted(self, data):
        return [
            mk.MarkerShape(**{**s.__dict__, "position": s.position + [0.0, 0.05, 0.0]})
            for s in real(self, data)
        ]

    mk.SceneMarkers.shapes = shifted
    try:
        hits = _visible_hits(sim, np.random.default_rng(0))
    finally:
        mk.SceneMarkers.shapes = real
    with pytest.raises(AssertionError):
        _check(hits, "world", 2)


def test_marker_array_carries_every_shape_in_base_link(sim):
    shapes = SceneMarkers(sim.model).shapes(sim.data)
    from builtin_interfaces.msg import Time

    msg = marker_array(shapes, stamp=Time())
    assert len(msg.markers) == len(shapes) and {m.ns for m in msg.markers} == {"robot", "world"}
    assert all(m.header.frame_id == "base_link" for m in msg.markers)
    assert len({(m.ns, m.id) for m in msg.markers}) == len(shapes)


def test_the_shipped_rviz_config_shows_the_graph_topics():
    from pathlib import Path

    import yaml

    from quadruped_grasp import names

    cfg = yaml.safe_load(
        (Path(__file__).parents[1] / "config" / "quadruped_grasp.rviz").read_text()
    )
    manager = cfg["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == names.BASE_FRAME
    topics = {d["Topic"]["Value"] for d in manager["Displays"] if "Topic" in d}
    topics |= {
        d["Description Topic"]["Value"] for d in manager["Displays"] if "Description Topic" in d
    }
    assert {
        names.SIM_MARKERS,
        names.JTP_MARKERS,
        names.JTP_PLANNED_PATH,
        names.COLOR_IMAGE,
        names.ROBOT_DESCRIPTION,
    } <= topics
