"""The synthetic data's one MJCF writer (datasets/scene.py), its camera and render helpers, the
texture images (datasets/textures.py) and the headless GL setup."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest

from des_lgcnn_grasp.datasets.scene import (
    OBJECT_TEXTURES,
    TABLE_TEXTURES,
    MjcfScene,
    add_parts,
    add_surface_textures,
    camera_quat,
    fmt,
    instance_map,
    light_direction,
    look_rotation,
    project_points,
    quat_from_rotation,
    render_views,
)
from des_lgcnn_grasp.datasets.shapes import Part
from des_lgcnn_grasp.datasets.textures import (
    camo,
    camo_texture_path,
    hsv_rgba,
    png,
    smooth_noise,
    stripes,
    two_tone,
)

REPO = Path(__file__).resolve().parents[1]


def _rotation(quat: np.ndarray) -> np.ndarray:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(quat, float))
    return rot.reshape(3, 3)


def test_fmt_writes_mjcf_vectors():
    assert fmt([1, 0.123456, -2.5], ".3f") == "1.000 0.123 -2.500"
    assert fmt(0.25) == "0.25"
    assert fmt(np.array([1 / 3, 2.0]), ".5g") == "0.33333 2"


def test_scene_keeps_the_order_and_the_settings_it_was_given():
    scene = MjcfScene(
        "t", 40, 30, shadow_size=512, zfar="7", znear="0.02", extent="3", radians=True
    )
    scene.headlight(ambient="0.2 0.2 0.2")
    scene.material("red", rgba="1 0 0 1")
    scene.light("b_light", directional="true", dir="0 0 -1")
    scene.light("a_light", directional="true", dir="0 1 -1")
    scene.geom("floor", type="plane", size="1 1 0.1")
    body = scene.body("thing", pos="0 0 0.1", euler="0 0 1.5707963267948966")
    scene.geom("z_part", body, type="box", size="0.1 0.1 0.1", material="red")
    scene.geom("a_part", body, type="sphere", size=0.05, pos=fmt([0, 0, 0.1]))
    scene.camera("cam", pos="0 0 1", fovy=50)
    m = mujoco.MjModel.from_xml_string(scene.xml())
    assert [m.light(i).name for i in range(m.nlight)] == ["b_light", "a_light"]
    assert [m.geom(i).name for i in range(m.ngeom)] == ["floor", "z_part", "a_part"]
    assert m.geom("z_part").matid == m.material("red").id
    assert (m.vis.global_.offwidth, m.vis.global_.offheight) == (40, 30)
    assert m.vis.quality.shadowsize == 512
    assert m.vis.map.znear == pytest.approx(0.02) and m.vis.map.zfar == pytest.approx(7)
    assert m.stat.extent == pytest.approx(3)
    np.testing.assert_allclose(m.vis.headlight.ambient, 0.2)
    assert m.cam_fovy[0] == pytest.approx(50)
    # radians: a quarter turn about z
    np.testing.assert_allclose(m.body("thing").quat, [math.sqrt(0.5), 0, 0, math.sqrt(0.5)])
    degrees = MjcfScene("t", 8, 8, shadow_size=64, zfar="5")
    degrees.body("thing", euler="0 0 90")
    m = mujoco.MjModel.from_xml_string(degrees.xml())
    np.testing.assert_allclose(m.body("thing").quat, [math.sqrt(0.5), 0, 0, math.sqrt(0.5)])


def test_add_parts_writes_a_catalogue_objects_geoms():
    scene = MjcfScene("t", 8, 8, shadow_size=64, zfar="5", radians=True)
    for name in ("m0", "m1"):
        scene.material(name)
    parts = (
        Part("box", (0.05, 0.02, 0.01), (0.0, 0.0, 0.01)),
        Part("cylinder", (0.01, 0.04), (0.03, 0.0, 0.02), (0.0, math.pi / 2, 0.0), group=1),
    )
    add_parts(scene, scene.body("obj"), parts, "obj_p{j}", "m{group}")
    m = mujoco.MjModel.from_xml_string(scene.xml())
    assert [m.geom(i).name for i in range(m.ngeom)] == ["obj_p0", "obj_p1"]
    assert [m.geom(i).matid[0] for i in range(2)] == [m.material("m0").id, m.material("m1").id]
    assert m.geom_type.tolist() == [mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER]
    np.testing.assert_allclose(m.geom_size[0], [0.05, 0.02, 0.01])
    np.testing.assert_allclose(m.geom_pos[1], [0.03, 0.0, 0.02])
    # lying along x: the cylinder's axis (its z) is turned onto the body's x
    rot = _rotation(m.geom_quat[1])
    np.testing.assert_allclose(np.abs(rot[:, 2]), [1, 0, 0], atol=1e-5)


def test_surface_textures_are_seeded_and_compile():
    def build(seed):
        scene = MjcfScene("t", 16, 16, shadow_size=64, zfar="5")
        assets = add_surface_textures(scene, np.random.default_rng(seed))
        return scene, assets

    (a, files_a), (b, files_b), (c, files_c) = build(1), build(1), build(2)
    assert a.xml() == b.xml() and files_a == files_b
    assert a.xml() != c.xml() and files_a["o_noise.png"] != files_c["o_noise.png"]
    m = mujoco.MjModel.from_xml_string(a.xml(), files_a)
    names = {m.texture(i).name for i in range(m.ntex)}
    assert names == {f"o_{t}" for t in OBJECT_TEXTURES if t != "flat"} | {
        f"t_{t}" for t in TABLE_TEXTURES if t != "flat"
    }


@pytest.mark.parametrize("roll", [0.0, 0.7, -2.0])
def test_camera_quat_looks_along_forward(roll):
    rng = np.random.default_rng(3)
    for forward in [*rng.normal(size=(5, 3)), np.array([0.0, 0.0, -2.0])]:
        rot = _rotation(camera_quat(forward, roll))
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-9)
        np.testing.assert_allclose(-rot[:, 2], forward / np.linalg.norm(forward), atol=1e-9)
        level = _rotation(camera_quat(forward, 0.0))
        assert abs(level[2, 0]) < 1e-9  # unrolled, the image's x axis is level
        # roll turns the image about the optical axis
        assert rot[:, 0] @ level[:, 0] == pytest.approx(math.cos(roll), abs=1e-9)


def test_look_rotation_and_quat_from_rotation():
    forward = np.array([1.0, 1.0, -1.0])
    rot = look_rotation(forward, azimuth=math.pi / 4, roll=0.0)
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(-rot[:, 2], forward / np.linalg.norm(forward), atol=1e-12)
    np.testing.assert_allclose(rot[:, 0], [math.sqrt(0.5), -math.sqrt(0.5), 0], atol=1e-12)
    assert rot[2, 1] > 0  # the image's up points up
    down = look_rotation(np.array([0.0, 0.0, -1.0]), azimuth=0.0, roll=0.0)
    # right from the azimuth (0, -1, 0), up = right x forward (1, 0, 0), z backwards
    np.testing.assert_allclose(down, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(_rotation(quat_from_rotation(rot)), rot, atol=1e-9)


def test_light_direction():
    np.testing.assert_allclose(light_direction(math.pi / 2, 1.0), [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(light_direction(0.0, 0.0), [-1, 0, 0], atol=1e-12)
    d = light_direction(0.6, -2.0)
    assert np.linalg.norm(d) == pytest.approx(1.0) and d[2] == pytest.approx(-math.sin(0.6))


def test_project_points():
    pos, mat = np.array([0.0, 0.0, 1.0]), np.eye(3)  # looking down -z, y up
    uv = project_points(np.array([[0, 0, 0], [0.1, 0.2, 0.5]]), pos, mat, (100, 100, 20, 10))
    np.testing.assert_allclose(uv, [[20, 10], [20 + 100 * 0.1 / 0.5, 10 - 100 * 0.2 / 0.5]])
    with pytest.raises(ValueError, match="behind"):
        project_points(np.array([[0, 0, 2.0]]), pos, mat, (100, 100, 20, 10))


def test_render_views_gives_rgb_depth_and_geom_ids():
    scene = MjcfScene("t", 32, 32, shadow_size=64, zfar="10")
    scene.light("sun", directional="true", dir="0 0 -1")
    scene.geom("floor", type="plane", size="2 2 0.1", rgba="0.2 0.2 0.2 1")
    scene.geom("box", type="box", size="0.1 0.1 0.1", pos="0 0 0.1", rgba="1 0 0 1")
    scene.camera("cam", pos="0 0 1", fovy="60")  # looks down -z
    m = mujoco.MjModel.from_xml_string(scene.xml())
    d = mujoco.MjData(m)
    renderer = mujoco.Renderer(m, 32, 32)
    try:
        rgb, depth, ids = render_views(renderer, m, d, "cam")
        rgb2, no_depth, ids2 = render_views(renderer, m, d, m.camera("cam").id, depth=False)
    finally:
        renderer.close()
    assert rgb.shape == (32, 32, 3) and rgb.dtype == np.uint8 and depth.dtype == np.float32
    assert no_depth is None and np.array_equal(rgb, rgb2) and np.array_equal(ids, ids2)
    box, floor = m.geom("box").id, m.geom("floor").id
    assert ids[16, 16] == box and ids[0, 0] == floor
    assert depth[16, 16] == pytest.approx(0.8, abs=1e-3)  # the box's top, 0.2 m high
    assert depth[0, 0] == pytest.approx(1.0, abs=1e-3)  # along the optical axis, not the ray
    assert rgb[16, 16, 0] > 2 * rgb[16, 16, 1]  # red
    inst = instance_map(ids, np.array([-1 if g != box else 0 for g in range(m.ngeom)]))
    assert np.array_equal(inst == 0, ids == box) and set(np.unique(inst)) == {-1, 0}


def test_instance_map_hand_case():
    ids = np.array([[-1, 0, 1], [2, 2, -1]])
    np.testing.assert_array_equal(
        instance_map(ids, np.array([5, -1, 7])), [[-1, 5, -1], [7, 7, -1]]
    )


def test_texture_images():
    rng = np.random.default_rng(0)
    t = smooth_noise(rng, 64)
    assert t.shape == (64, 64) and t.min() == 0 and t.max() == pytest.approx(1)
    assert np.array_equal(t, smooth_noise(np.random.default_rng(0), 64))
    img = two_tone(rng, t)
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8 and len(np.unique(img[..., 0])) > 10
    s = stripes(rng, 32)
    assert s.shape == (32, 32, 3) and s.std() > 1
    decoded = cv2.imdecode(np.frombuffer(png(img), np.uint8), cv2.IMREAD_COLOR)
    assert np.array_equal(decoded[..., ::-1], img)  # the PNG holds the RGB image
    expected = cv2.imread(str(camo_texture_path()), cv2.IMREAD_COLOR)[..., ::-1]
    assert np.array_equal(camo(rng), expected)
    for _ in range(20):
        rgba = hsv_rgba(rng, s=(0.0, 0.0), v=(0.5, 0.5))  # grey at half value
        assert rgba[3] == 1.0 and np.allclose(rgba[:3], rgba[0]) and abs(rgba[0] - 0.5) < 0.01


_CHILD = """
import json, os, sys
import des_lgcnn_grasp.datasets.synthetic, des_lgcnn_grasp.yolo.data
before = {k: os.environ.get(k) for k in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
imported = "mujoco" in sys.modules
from des_lgcnn_grasp.datasets.scene import headless_gl
headless_gl()
after = {k: os.environ.get(k) for k in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
print(json.dumps({"before": before, "imported": imported, "after": after}))
"""


@pytest.mark.parametrize("chosen", [None, "osmesa"])
def test_importing_the_generators_leaves_the_gl_choice_to_headless_gl(chosen):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    if chosen:
        env["MUJOCO_GL"] = chosen
    out = subprocess.run(
        [sys.executable, "-c", _CHILD],
        env=env,
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout
    got = json.loads(out.strip().splitlines()[-1])
    assert got["before"] == {"MUJOCO_GL": chosen, "PYOPENGL_PLATFORM": None}
    assert not got["imported"]  # mujoco would fix its backend on import
    backend = chosen or "egl"
    assert got["after"] == {"MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
