"""The one MJCF writer of the synthetic data, and how its scenes are posed and rendered.

:class:`MjcfScene` writes a MuJoCo model from code: the header (off-screen size, shadow map,
clip planes, headlight), assets (textures, materials), lights, the table or ground, the objects
and the camera, each element in the order it is added (the order fixes the model's ids). The
grasp datasets' presets (v2 in :mod:`.synthetic`, hard in :mod:`.synthetic_hard`) and the
detector's data (:mod:`des_lgcnn_grasp.yolo.data`) build their scenes with it, pose the camera
with :func:`camera_quat` or :func:`look_rotation` and render with :func:`render_views`.

mujoco is imported inside the functions that need it, after :func:`headless_gl`: MuJoCo picks
its OpenGL backend when it is first imported.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

from .textures import camo, png, smooth_noise, stripes, two_tone

if TYPE_CHECKING:
    import mujoco

    from .shapes import Part

OBJECT_TEXTURES = ("flat", "checker", "dots", "camo", "noise", "stripes")
TABLE_TEXTURES = ("flat", "checker", "wood", "noise")


def headless_gl() -> None:
    """Render headless (EGL) unless the environment chose a backend.

    MuJoCo reads ``MUJOCO_GL`` once, when it is first imported, and PyOpenGL reads
    ``PYOPENGL_PLATFORM`` when it is first imported, so this must run before either: every
    function here that renders calls it before importing mujoco.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])


def fmt(values, spec: str = "") -> str:
    """An MJCF vector attribute: the values formatted by ``spec``, separated by spaces."""
    return " ".join(format(float(v), spec) for v in np.atleast_1d(values))


class MjcfScene:
    """An MJCF model under construction; attribute values are written with ``str``.

    Elements keep the order they are added in, within their parent; MuJoCo numbers the
    elements of a kind (lights, textures, a body's geoms) in that order.
    """

    def __init__(
        self,
        model: str,
        width: int,
        height: int,
        *,
        shadow_size: int,
        zfar: str,
        znear: str = "0.01",
        extent: str = "1",
        center: str = "0 0 0",
        radians: bool = False,
    ) -> None:
        self.root = ET.Element("mujoco", model=model)
        if radians:
            ET.SubElement(self.root, "compiler", angle="radian")
        ET.SubElement(self.root, "statistic", extent=extent, center=center)
        self.visual = ET.SubElement(self.root, "visual")
        ET.SubElement(self.visual, "global", offwidth=str(width), offheight=str(height))
        ET.SubElement(self.visual, "quality", shadowsize=str(shadow_size))
        ET.SubElement(self.visual, "map", znear=znear, zfar=zfar)
        self.assets = ET.SubElement(self.root, "asset")
        self.world = ET.SubElement(self.root, "worldbody")

    @staticmethod
    def add(parent: ET.Element, tag: str, **attrs: object) -> ET.Element:
        """Append a ``tag`` element to ``parent`` (a body, the asset list, the world)."""
        return ET.SubElement(parent, tag, {k: str(v) for k, v in attrs.items()})

    def headlight(self, **attrs: object) -> ET.Element:
        return self.add(self.visual, "headlight", **attrs)

    def texture(self, name: str, **attrs: object) -> ET.Element:
        return self.add(self.assets, "texture", name=name, **attrs)

    def material(self, name: str, **attrs: object) -> ET.Element:
        return self.add(self.assets, "material", name=name, **attrs)

    def light(self, name: str, **attrs: object) -> ET.Element:
        return self.add(self.world, "light", name=name, **attrs)

    def camera(self, name: str, **attrs: object) -> ET.Element:
        return self.add(self.world, "camera", name=name, **attrs)

    def body(self, name: str, parent: ET.Element | None = None, **attrs: object) -> ET.Element:
        return self.add(self.world if parent is None else parent, "body", name=name, **attrs)

    def geom(self, name: str, parent: ET.Element | None = None, **attrs: object) -> ET.Element:
        return self.add(self.world if parent is None else parent, "geom", name=name, **attrs)

    def xml(self) -> str:
        return ET.tostring(self.root, encoding="unicode")


def add_parts(
    scene: MjcfScene, body: ET.Element, parts: Iterable[Part], name: str, material: str
) -> None:
    """A catalogue object's parts as geoms of ``body``; ``name`` and ``material`` are format
    strings of the part's index ``j`` and colour group ``group``."""
    for j, p in enumerate(parts):
        scene.geom(
            name.format(j=j),
            body,
            type=p.kind,
            size=fmt(p.size, ".5f"),
            pos=fmt(p.pos, ".5f"),
            euler=fmt(p.euler, ".5f"),
            material=material.format(group=p.group),
        )


def add_surface_textures(scene: MjcfScene, rng: np.random.Generator) -> dict[str, bytes]:
    """The grasp scenes' textures: ``o_<kind>`` for objects, ``t_<kind>`` for the table (the
    kinds of :data:`OBJECT_TEXTURES` and :data:`TABLE_TEXTURES` but flat); returns the PNG
    files they read, to pass to ``MjModel.from_xml_string``."""
    assets = {
        "camo.png": png(camo(rng)),
        "o_noise.png": png(two_tone(rng, smooth_noise(rng, 128))),
        "o_stripes.png": png(stripes(rng)),
        "t_wood.png": png(stripes(rng, 256)),
        "t_noise.png": png(two_tone(rng, smooth_noise(rng, 256, (8, 16, 32)))),
    }

    def rgb() -> str:
        return fmt(rng.uniform(0.1, 1.0, 3), ".3f")

    checker = {"type": "2d", "builtin": "checker"}
    scene.texture("o_checker", **checker, rgb1=rgb(), rgb2=rgb(), width=64, height=64)
    scene.texture(
        "o_dots",
        type="2d",
        builtin="flat",
        mark="random",
        random="0.1",
        rgb1=rgb(),
        markrgb=rgb(),
        width=128,
        height=128,
    )
    for name in ("o_camo", "o_noise", "o_stripes"):
        scene.texture(name, type="2d", file="camo.png" if name == "o_camo" else f"{name}.png")
    scene.texture("t_checker", **checker, rgb1=rgb(), rgb2=rgb(), width=128, height=128)
    for name in ("t_wood", "t_noise"):
        scene.texture(name, type="2d", file=f"{name}.png")
    return assets


def quat_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) of a rotation matrix."""
    headless_gl()
    import mujoco

    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(rotation, dtype=np.float64).reshape(-1))
    return quat


def camera_quat(forward: np.ndarray, roll: float) -> np.ndarray:
    """MuJoCo camera quaternion (w, x, y, z) looking along ``forward`` (camera -Z), rolled by
    ``roll`` from the right vector that is level with the world's xy plane."""
    z = -forward / np.linalg.norm(forward)
    x0 = np.cross([0.0, 0.0, 1.0], z)
    if np.linalg.norm(x0) < 1e-6:
        x0 = np.array([1.0, 0.0, 0.0])
    x0 /= np.linalg.norm(x0)
    y0 = np.cross(z, x0)
    x = np.cos(roll) * x0 + np.sin(roll) * y0
    y = np.cross(z, x)
    return quat_from_rotation(np.column_stack([x, y, z]))


def look_rotation(forward: np.ndarray, azimuth: float, roll: float) -> np.ndarray:
    """Camera rotation (columns x right, y up, z backwards) looking along ``forward``.

    The right vector comes from the azimuth, so looking straight down is well defined.
    """
    f = forward / np.linalg.norm(forward)
    right = np.array([math.sin(azimuth), -math.cos(azimuth), 0.0])
    right -= f * (right @ f)
    right /= np.linalg.norm(right)
    up = np.cross(right, f)
    c, s = math.cos(roll), math.sin(roll)
    right, up = c * right + s * up, -s * right + c * up
    return np.stack((right, up, -f), axis=1)


def light_direction(elevation: float, azimuth: float) -> np.ndarray:
    """Direction of a light ``elevation`` above the horizon at ``azimuth``, shining down."""
    return -np.array(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ]
    )


def project_points(
    points_world: np.ndarray,
    camera_pos: np.ndarray,
    camera_mat: np.ndarray,
    intrinsics: tuple[float, float, float, float],
) -> np.ndarray:
    """Pinhole projection (MuJoCo camera: looks along -z, y up) to (N, 2) pixel u, v."""
    fx, fy, cx, cy = intrinsics
    p = (np.asarray(points_world) - camera_pos) @ camera_mat  # camera-frame coordinates
    depth = -p[:, 2]
    if np.any(depth <= 1e-6):
        raise ValueError("a point lies behind the camera")
    return np.stack((cx + fx * p[:, 0] / depth, cy - fy * p[:, 1] / depth), axis=1)


def render_views(
    renderer: mujoco.Renderer,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    camera: int | str,
    depth: bool = True,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """RGB (H, W, 3) uint8, float32 depth (metres along the optical axis; None unless
    ``depth``) and the geom id of every pixel (-1: none) from ``camera`` after ``mj_forward``."""
    import mujoco

    mujoco.mj_forward(model, data)
    renderer.update_scene(data, camera=camera)
    rgb = renderer.render().copy()
    depth_m = None
    if depth:
        renderer.enable_depth_rendering()
        renderer.update_scene(data, camera=camera)
        depth_m = renderer.render().astype(np.float32)
        renderer.disable_depth_rendering()
    renderer.enable_segmentation_rendering()
    renderer.update_scene(data, camera=camera)
    seg = renderer.render()
    renderer.disable_segmentation_rendering()
    geom_ids = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
    return rgb, depth_m, geom_ids


def instance_map(geom_ids: np.ndarray, geom_instance: np.ndarray) -> np.ndarray:
    """The instance of every pixel (-1: none): ``geom_instance`` (per geom id, -1 for geoms of
    no instance) looked up at ``geom_ids`` (per pixel, -1: no geom)."""
    return np.where(geom_ids >= 0, geom_instance[np.clip(geom_ids, 0, None)], -1)
