"""Sim-rendered detection data: randomised MuJoCo scenes seen from a wrist-camera-like pose.

Each scene holds the camouflage supply bag, the wheeled sorting box, labelled distractors
(toolbox, bottle, ball, crate) and unlabelled clutter (:mod:`.props`) on a ground, built with
:class:`des_lgcnn_grasp.datasets.scene.MjcfScene`. Placement, sizes, colours, ground, lighting, shadows and the camera are randomised;
the camera is 0.4-1.2 m above its look-at point and looks down at 40-90 degrees, like the wrist
camera (640x480, the robot description's vertical fovy) while the arm approaches.

Boxes come from MuJoCo's segmentation render: every pixel carries the id of the geom it shows,
so a box is the extent of an object's *visible* pixels (occlusion and image-border truncation
are exact); objects with fewer than ``min_visible_px`` visible pixels are not labelled.

One MuJoCo model serves ``scenes_per_model`` images: objects are mocap bodies that are placed
(or parked out of view) per image, colours/lights are model fields changed per image; the model
is rebuilt with new object sizes between chunks. Output: ``images/*.png`` + ``labels/*.txt``
(YOLO format: ``class cx cy w h``, normalised) + ``classes.txt`` + ``dataset.json``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from quadruped_grasp.camera import PinholeIntrinsics, camera_fovy_deg

from ..datasets.scene import (
    MjcfScene,
    headless_gl,
    instance_map,
    look_rotation,
    project_points,
    quat_from_rotation,
    render_views,
)
from ..datasets.textures import camo_texture_path
from .props import BAG_HALF_SIZE, COLOURS, PARK, SORTING_BOX_TOP, Instance, PropBuilder

if TYPE_CHECKING:
    import mujoco

CLASS_NAMES: tuple[str, ...] = ("supply_bag", "sorting_box", "toolbox", "bottle", "ball", "crate")
# world.xml's bag and sorting box inherit sdu150_arm.xml's default geom rgba, which overrides
# the box's blue material and tints the camo texture: reproduced in the "world look" scenes.
WORLD_PROP_RGBA = np.array([0.35, 0.38, 0.33, 1.0])
GREY = np.array([0.5, 0.5, 0.5, 1.0])  # MuJoCo's default rgba: use the material's colour


@dataclass(frozen=True)
class SceneConfig:
    """Randomisation ranges; the defaults match the wrist camera and the scenarios."""

    width: int = 640
    height: int = 480
    fovy_deg: float = field(default_factory=camera_fovy_deg)  # the wrist camera's
    camera_height_m: tuple[float, float] = (0.4, 1.2)  # above the look-at point
    pitch_deg: tuple[float, float] = (40.0, 90.0)  # below the horizon
    roll_deg: float = 15.0  # +- about the optical axis
    look_at_target_prob: float = 0.75  # else a random point of the scene
    bag_counts: tuple[float, float, float] = (0.1, 0.8, 0.1)  # P(0), P(1), P(2) bags
    sorting_box_prob: float = 0.5
    bag_on_box_prob: float = 0.65  # as in the static / dts scenarios
    slots: dict[str, int] = field(
        default_factory=lambda: {"toolbox": 2, "bottle": 3, "ball": 3, "crate": 2, "clutter": 7}
    )
    scene_radius_m: float = 1.0
    shadow_prob: float = 0.5
    world_lighting_prob: float = 0.3  # world.xml's lights, ground and prop colours
    min_visible_px: int = 80
    scenes_per_model: int = 25

    def __post_init__(self) -> None:
        lo, hi = self.camera_height_m
        if not 0 < lo <= hi:
            raise ValueError("camera_height_m must be 0 < low <= high")
        if not 0 < self.pitch_deg[0] <= self.pitch_deg[1] <= 90:
            raise ValueError("pitch_deg must be within (0, 90]")
        if abs(sum(self.bag_counts) - 1.0) > 1e-6:
            raise ValueError("bag_counts must sum to 1")
        if self.width < 32 or self.height < 32:
            raise ValueError("image must be at least 32x32")


@dataclass
class Scene:
    """One rendered image with its labels and the camera that took it."""

    rgb: np.ndarray  # (H, W, 3) uint8
    boxes_xyxy: np.ndarray  # (K, 4) float pixels, visible extent
    class_ids: np.ndarray  # (K,) int
    visible_px: np.ndarray  # (K,) int
    instance_names: tuple[str, ...]
    camera_pos: np.ndarray  # (3,) world
    camera_mat: np.ndarray  # (3, 3) columns = camera x (right), y (up), z (backwards)
    intrinsics: tuple[float, float, float, float]  # fx, fy, cx, cy


def boxes_from_segmentation(
    geom_ids: np.ndarray, geom_instance: np.ndarray, n_instances: int
) -> tuple[np.ndarray, np.ndarray]:
    """Visible-pixel box (x1, y1, x2, y2; pixel edges) and pixel count of every instance.

    geom_ids: (H, W) geom id per pixel (-1 = none); geom_instance: instance index per geom
    (-1 = not an object). Boxes of instances with no visible pixel are NaN.
    """
    h, w = geom_ids.shape
    inst = instance_map(geom_ids, geom_instance)
    yy, xx = np.nonzero(inst >= 0)
    owner = inst[yy, xx]
    counts = np.bincount(owner, minlength=n_instances)[:n_instances]
    # Which columns / rows each instance occupies, then the first and last of them.
    cols = np.zeros((n_instances, w), dtype=bool)
    rows = np.zeros((n_instances, h), dtype=bool)
    cols[owner, xx] = True
    rows[owner, yy] = True
    x_min = np.where(cols, np.arange(w), w).min(1)
    x_max = np.where(cols, np.arange(w), -1).max(1)
    y_min = np.where(rows, np.arange(h), h).min(1)
    y_max = np.where(rows, np.arange(h), -1).max(1)
    boxes = np.full((n_instances, 4), np.nan)
    seen = counts > 0
    boxes[seen] = np.stack((x_min, y_min, x_max + 1, y_max + 1), 1)[seen].astype(float)
    return boxes, counts


_GROUND_TEXTURES = {  # MuJoCo's builtin textures of the grounds but the plain one
    "checker": {"builtin": "checker", "rgb1": "0.42 0.40 0.36", "rgb2": "0.36 0.34 0.31",
                "width": "512", "height": "512"},
    "gravel": {"builtin": "flat", "mark": "random", "random": "0.3", "rgb1": "0.5 0.5 0.48",
               "markrgb": "0.25 0.25 0.22", "width": "512", "height": "512"},
    "grass": {"builtin": "flat", "mark": "random", "random": "0.5", "rgb1": "0.3 0.42 0.2",
              "markrgb": "0.45 0.4 0.25", "width": "512", "height": "512"},
    "tiles": {"builtin": "checker", "mark": "edge", "rgb1": "0.6 0.6 0.6", "rgb2": "0.6 0.6 0.6",
              "markrgb": "0.3 0.3 0.3", "width": "256", "height": "256"},
    "gradient": {"builtin": "gradient", "rgb1": "0.5 0.45 0.4", "rgb2": "0.3 0.3 0.3",
                 "width": "256", "height": "256"},
}  # fmt: skip
_GROUND_REPEATS = {"checker": "60 60", "gravel": "20 20", "grass": "25 25", "tiles": "40 40",
                   "gradient": "8 8"}  # fmt: skip
_GROUNDS = (*_GROUND_TEXTURES, "plain")


def scene_model(
    config: SceneConfig, rng: np.random.Generator, camo_path: Path
) -> tuple[str, list[Instance]]:
    """MJCF of one chunk (ground materials, lights, camera and the object slots, sized from
    ``rng``) and its object slots."""
    # A fixed extent: parked bodies must not inflate it (the near plane is znear * extent).
    scene = MjcfScene(
        "yolo_scene",
        config.width,
        config.height,
        shadow_size=2048,
        zfar="50",
        extent="2",
        center="0 0 0.3",
    )
    scene.headlight(ambient="0.4 0.4 0.4", diffuse="0.6 0.6 0.6", specular="0.1 0.1 0.1")
    scene.texture("camo", type="2d", file=camo_path)
    scene.material("camo", texture="camo", texrepeat="1 1", texuniform="false", specular="0.05")
    scene.material("plastic", specular="0.5", shininess="0.5")
    scene.material("matte", specular="0.05", shininess="0.1")
    for name, attrs in _GROUND_TEXTURES.items():
        scene.texture(name, type="2d", **attrs)
    for name in _GROUNDS:
        tex = {"texture": name, "texrepeat": _GROUND_REPEATS[name]} if name != "plain" else {}
        scene.material(f"ground_{name}", **tex, reflectance="0")
    scene.light(
        "sun",
        pos="0 0 6",
        dir="0.2 0.1 -1",
        directional="true",
        castshadow="true",
        diffuse="0.7 0.7 0.7",
    )
    scene.light(
        "lamp",
        pos="1 1 3",
        dir="-0.3 -0.3 -1",
        castshadow="false",
        diffuse="0.3 0.3 0.3",
        cutoff="60",
    )
    scene.geom("ground", type="plane", size="30 30 0.1", material="ground_checker")
    scene.camera("cam", pos="0 0 1", fovy=config.fovy_deg)
    instances = PropBuilder(scene, rng).add_all(len(config.bag_counts) - 1, config.slots)
    return scene.xml(), instances


class SceneGenerator:
    """Iterates over randomised scenes; deterministic for a given seed and config.

    It renders headless (:func:`des_lgcnn_grasp.datasets.scene.headless_gl`) unless the
    environment chose another OpenGL backend before mujoco was first imported.
    """

    def __init__(self, config: SceneConfig | None = None, seed: int = 0):
        headless_gl()
        self.config = config or SceneConfig()
        self.rng = np.random.default_rng(seed)
        self._camo = camo_texture_path()
        self._model: mujoco.MjModel | None = None
        self._renderer: mujoco.Renderer | None = None
        self._left_in_chunk = 0
        self.build_model()

    # --- model -------------------------------------------------------------------------
    def build_model(self) -> None:
        """A new chunk: new object sizes, one compiled model and renderer."""
        import mujoco

        self.close()
        self.xml, self.instances = scene_model(self.config, self.rng, self._camo)
        m = mujoco.MjModel.from_xml_string(self.xml)
        self._model, self._data = m, mujoco.MjData(m)
        self._geom_instance = np.full(m.ngeom, -1, dtype=np.int64)
        self._inst_geoms: list[np.ndarray] = []
        self._inst_accents: list[np.ndarray] = []
        for k, inst in enumerate(self.instances):
            gids = np.array([m.geom(g).id for g in inst.geoms])
            self._geom_instance[gids] = k
            self._inst_geoms.append(gids)
            self._inst_accents.append(np.array([m.geom(g).id for g in inst.accent_geoms], int))
        self._mocap = np.array([m.body_mocapid[m.body(i.name).id] for i in self.instances])
        self._ground = m.geom("ground").id
        self._ground_mats = [m.material(f"ground_{n}").id for n in _GROUNDS]
        self._camo_mat = m.material("camo").id
        self._cam = m.camera("cam").id
        self._renderer = mujoco.Renderer(m, self.config.height, self.config.width)
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        self._left_in_chunk = self.config.scenes_per_model

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def model(self) -> mujoco.MjModel:
        assert self._model is not None
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        return self._data

    def intrinsics(self) -> tuple[float, float, float, float]:
        """fx, fy, cx, cy of the render (square pixels), as Simulation.intrinsics()."""
        c = self.config
        k = PinholeIntrinsics.from_vertical_fov(c.fovy_deg, c.width, c.height)
        return k.fx, k.fy, k.cx, k.cy

    # --- randomisation -----------------------------------------------------------------
    def _random_colour(self, scheme: str) -> np.ndarray:
        rng = self.rng
        if scheme in COLOURS:
            base = COLOURS[scheme][rng.integers(len(COLOURS[scheme]))]
            rgb = np.clip(base + rng.normal(0, 0.05, 3), 0.02, 1)
        else:
            hsv = np.array([[[rng.uniform(0, 180), rng.uniform(0, 255), rng.uniform(40, 255)]]])
            rgb = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)[0, 0] / 255.0
        return np.append(np.clip(rgb, 0.02, 0.99), 1.0)

    def _randomise_appearance(self) -> None:
        import mujoco

        m, rng = self.model, self.rng
        world_look = rng.random() < self.config.world_lighting_prob
        ground = 0 if world_look else int(rng.integers(len(self._ground_mats)))
        m.geom_matid[self._ground] = self._ground_mats[ground]
        tint = np.ones(3) if world_look else rng.uniform(0.5, 1.0) * rng.uniform(0.8, 1.0, 3)
        m.mat_rgba[self._ground_mats[ground]] = np.append(tint, 1)
        m.mat_rgba[self._camo_mat] = np.append(rng.uniform(0.75, 1.0) * rng.uniform(0.9, 1, 3), 1)
        for k, inst in enumerate(self.instances):
            if inst.colour == "camo":
                # Default rgba -> the (tinted) material colours the texture; in the world the
                # props inherit the robot file's default geom rgba, which tints it instead.
                props_rgba = WORLD_PROP_RGBA if world_look and inst.class_id == 0 else GREY
                m.geom_rgba[self._inst_geoms[k]] = props_rgba
                continue
            if world_look and inst.colour == "sorting_box":
                m.geom_rgba[self._inst_geoms[k]] = WORLD_PROP_RGBA
                m.geom_rgba[self._inst_accents[k]] = [0.1, 0.1, 0.1, 1]
                continue
            m.geom_rgba[self._inst_geoms[k]] = self._random_colour(inst.colour)
            if len(self._inst_accents[k]):
                m.geom_rgba[self._inst_accents[k]] = self._random_colour("random")
        m.light_active[1] = (not world_look) and rng.random() < 0.3
        m.light_pos[1] = [*rng.uniform(-2, 2, 2), rng.uniform(1.5, 4)]
        if world_look:  # world.xml's lights exactly
            m.vis.headlight.ambient[:], m.vis.headlight.diffuse[:] = 0.4, 0.6
            m.light_dir[0] = np.array([0.2, 0.1, -1.0]) / np.linalg.norm([0.2, 0.1, -1.0])
            m.light_diffuse[0], m.light_specular[0] = 0.7, 0.3
        else:  # headlight, sun direction and strength, an optional lamp
            m.vis.headlight.ambient[:] = rng.uniform(0.1, 0.5)
            m.vis.headlight.diffuse[:] = rng.uniform(0.2, 0.7)
            elevation, azimuth = (
                rng.uniform(math.radians(30), math.radians(90)),
                rng.uniform(0, 6.3),
            )
            m.light_dir[0] = [
                -math.cos(elevation) * math.cos(azimuth),
                -math.cos(elevation) * math.sin(azimuth),
                -math.sin(elevation),
            ]
            m.light_diffuse[0] = rng.uniform(0.3, 0.9) * rng.uniform(0.85, 1.0, 3)
            m.light_specular[0] = rng.uniform(0.0, 0.4)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = (
            rng.random() < self.config.shadow_prob
        )

    def _place_objects(self) -> np.ndarray:
        """Mocap poses for this scene; returns the camera's look-at point."""
        import mujoco

        cfg, rng, d = self.config, self.rng, self.data
        self.park_all()
        placed: list[tuple[np.ndarray, float]] = []  # (xy, radius) on the ground

        def free_spot(radius: float) -> np.ndarray | None:
            for _ in range(30):
                r = cfg.scene_radius_m * math.sqrt(rng.random())
                a = rng.uniform(0, 2 * math.pi)
                xy = np.array([r * math.cos(a), r * math.sin(a)])
                if all(np.linalg.norm(xy - q) > radius + rq + 0.02 for q, rq in placed):
                    placed.append((xy, radius))
                    return xy
            return None

        def put(k: int, xyz, yaw: float, lying: bool = False) -> None:
            qz = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
            if lying:  # roll 90 degrees about x, then yaw
                qx = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0])
                res = np.zeros(4)
                mujoco.mju_mulQuat(res, qz, qx)
                qz = res
            d.mocap_pos[self._mocap[k]] = xyz
            d.mocap_quat[self._mocap[k]] = qz

        by_class: dict[int, list[int]] = {}
        for k, inst in enumerate(self.instances):
            by_class.setdefault(inst.class_id, []).append(k)
        n_bags = int(rng.choice(len(cfg.bag_counts), p=cfg.bag_counts))
        bags = by_class.get(0, [])[:n_bags]
        box_on = rng.random() < cfg.sorting_box_prob
        look_points: list[np.ndarray] = []
        if box_on:
            k = by_class[1][0]
            xy = free_spot(self.instances[k].radius)
            if xy is not None:
                box_yaw = rng.uniform(0, 2 * math.pi)
                put(k, (*xy, self.instances[k].rest_z), box_yaw)
                if bags and rng.random() < cfg.bag_on_box_prob:  # the bag rides on the lid
                    kb = bags.pop(0)
                    lx, ly = rng.uniform(-0.12, 0.12), rng.uniform(-0.1, 0.1)
                    c, s = math.cos(box_yaw), math.sin(box_yaw)
                    pos = np.array(
                        [
                            xy[0] + c * lx - s * ly,
                            xy[1] + s * lx + c * ly,
                            SORTING_BOX_TOP + BAG_HALF_SIZE[2],
                        ]
                    )
                    put(kb, pos, box_yaw + rng.uniform(-0.6, 0.6))
                    look_points.append(pos)
        for kb in bags:
            xy = free_spot(self.instances[kb].radius)
            if xy is not None:
                pos = np.array([*xy, self.instances[kb].rest_z])
                put(kb, pos, rng.uniform(0, 2 * math.pi))
                look_points.append(pos)
        slot_kinds = [c for c in by_class if c not in (0, 1)]
        for cls in slot_kinds:
            slots = by_class[cls]
            n = int(rng.integers(0, len(slots) + 1))
            for k in rng.permutation(slots)[:n]:
                inst = self.instances[k]
                lying = inst.lying_z is not None and rng.random() < 0.5
                xy = free_spot(inst.radius)
                if xy is not None:
                    z = inst.lying_z if lying else inst.rest_z
                    put(int(k), (*xy, z), rng.uniform(0, 2 * math.pi), lying)
        if look_points and rng.random() < cfg.look_at_target_prob:
            target = look_points[rng.integers(len(look_points))].copy()
            target[:2] += rng.normal(0, 0.08, 2)
            return target
        r, a = 0.6 * math.sqrt(rng.random()), rng.uniform(0, 2 * math.pi)
        return np.array([r * math.cos(a), r * math.sin(a), rng.uniform(0.0, 0.3)])

    def _place_camera(self, look_at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cfg, rng = self.config, self.rng
        height = rng.uniform(*cfg.camera_height_m)
        pitch = math.radians(rng.uniform(*cfg.pitch_deg))
        azimuth = rng.uniform(0, 2 * math.pi)
        forward = np.array(
            [math.cos(pitch) * math.cos(azimuth), math.cos(pitch) * math.sin(azimuth), 0.0]
        )
        forward[2] = -math.sin(pitch)
        pos = look_at - forward * (height / math.sin(pitch))
        rot = look_rotation(forward, azimuth, math.radians(rng.uniform(-1, 1) * cfg.roll_deg))
        self.set_camera(pos, rot)
        return pos, rot

    # --- rendering ---------------------------------------------------------------------
    def render(self) -> Scene:
        """Render the current placement: RGB plus visible-pixel boxes of labelled objects."""
        d = self.data
        rgb, _, geom_ids = render_views(self._renderer, self.model, d, self._cam, depth=False)
        boxes, counts = boxes_from_segmentation(geom_ids, self._geom_instance, len(self.instances))
        cls = np.array([i.class_id for i in self.instances])
        keep = (cls >= 0) & (counts >= self.config.min_visible_px)
        keep &= np.nan_to_num(boxes[:, 2] - boxes[:, 0]) >= 3
        keep &= np.nan_to_num(boxes[:, 3] - boxes[:, 1]) >= 3
        return Scene(
            rgb=rgb,
            boxes_xyxy=boxes[keep],
            class_ids=cls[keep],
            visible_px=counts[keep],
            instance_names=tuple(i.name for i, k in zip(self.instances, keep, strict=True) if k),
            camera_pos=d.cam_xpos[self._cam].copy(),
            camera_mat=d.cam_xmat[self._cam].reshape(3, 3).copy(),
            intrinsics=self.intrinsics(),
        )

    def instance_index(self, name: str) -> int:
        return next(k for k, inst in enumerate(self.instances) if inst.name == name)

    def projected_box(self, k: int) -> np.ndarray:
        """Box of instance ``k`` from projecting its geoms' bounding-box corners (no occlusion).

        Exact for boxes seen whole, a slight over-estimate for curved geoms; in the same
        pixel-edge convention as the segmentation boxes (hence the +0.5). A cross-check.
        """
        import mujoco

        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T
        points = []
        for g in self._inst_geoms[k]:
            centre, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
            local = centre + signs * half
            points.append(d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T)
        uv = (
            project_points(
                np.concatenate(points),
                d.cam_xpos[self._cam],
                d.cam_xmat[self._cam].reshape(3, 3),
                self.intrinsics(),
            )
            + 0.5
        )
        return np.concatenate((uv.min(0), uv.max(0)))

    def set_camera(self, position: np.ndarray, rotation: np.ndarray) -> None:
        """Put the render camera at ``position`` with ``rotation`` (see :func:`look_rotation`)."""
        self.model.cam_pos[self._cam] = position
        self.model.cam_quat[self._cam] = quat_from_rotation(rotation)

    def place(self, k: int, position, quat_wxyz=(1.0, 0.0, 0.0, 0.0)) -> None:
        """Put instance ``k`` at a pose (world); PARK hides it."""
        self.data.mocap_pos[self._mocap[k]] = position
        self.data.mocap_quat[self._mocap[k]] = quat_wxyz

    def park_all(self) -> None:
        self.data.mocap_pos[:] = PARK
        self.data.mocap_quat[:] = [1, 0, 0, 0]

    def next_scene(self) -> Scene:
        if self._left_in_chunk <= 0:
            self.build_model()
        self._left_in_chunk -= 1
        self._randomise_appearance()
        look_at = self._place_objects()
        self._place_camera(look_at)
        return self.render()

    def __iter__(self) -> Iterator[Scene]:
        while True:
            yield self.next_scene()


def yolo_label_lines(scene: Scene) -> list[str]:
    """``class cx cy w h`` normalised to the image size (YOLO txt format)."""
    h, w = scene.rgb.shape[:2]
    lines = []
    for (x1, y1, x2, y2), c in zip(scene.boxes_xyxy, scene.class_ids, strict=True):
        cx, cy, bw, bh = (x1 + x2) / 2 / w, (y1 + y2) / 2 / h, (x2 - x1) / w, (y2 - y1) / h
        lines.append(f"{int(c)} {cx:.6f} {cy:.6f} {bw:.6f} {bh:.6f}")
    return lines


def read_yolo_labels(path: str | Path, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(class ids (K,), boxes xyxy pixels (K, 4)) from a YOLO txt file (missing = empty)."""
    p = Path(path)
    rows = np.loadtxt(p, ndmin=2) if p.is_file() and p.stat().st_size else np.zeros((0, 5))
    if rows.shape[1] != 5:
        raise ValueError(f"{p}: expected 5 columns (class cx cy w h), got {rows.shape[1]}")
    cx, cy, bw, bh = (
        rows[:, 1] * width,
        rows[:, 2] * height,
        rows[:, 3] * width,
        rows[:, 4] * height,
    )
    boxes = np.stack((cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2), 1)
    return rows[:, 0].astype(int), boxes


SceneSource = Callable[[int, int, SceneConfig], Iterator[Scene]]
"""``(n_images, seed, config) -> scenes``: where a dataset's images come from."""


def randomised_scenes(n_images: int, seed: int, config: SceneConfig) -> Iterator[Scene]:
    """The training distribution: :class:`SceneGenerator`'s randomised scenes."""
    gen = SceneGenerator(config, seed)
    try:
        for _ in range(n_images):
            yield gen.next_scene()
    finally:
        gen.close()


def write_dataset(
    out_dir: str | Path,
    n_images: int,
    seed: int,
    config: SceneConfig | None = None,
    progress: bool = True,
    scenes: SceneSource = randomised_scenes,
    source: str = "randomised scenes",
) -> dict:
    """Render ``n_images`` scenes from ``scenes`` into ``out_dir`` (images/, labels/); returns the
    summary, which names the ``source``. The harness passes views of the simulation's own world
    (``grasp_eval.world_views``) for the held-out check."""
    if n_images < 1:
        raise ValueError("n_images must be >= 1")
    out = Path(out_dir)
    (out / "images").mkdir(parents=True, exist_ok=True)
    (out / "labels").mkdir(parents=True, exist_ok=True)
    config = config or SceneConfig()
    rendered = scenes(n_images, seed, config)
    counts = np.zeros(len(CLASS_NAMES), dtype=int)
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_images, desc="render", unit="img")
    try:
        for i, scene in enumerate(rendered):
            cv2.imwrite(
                str(out / "images" / f"{i:06d}.png"),
                cv2.cvtColor(scene.rgb, cv2.COLOR_RGB2BGR),
                [cv2.IMWRITE_PNG_COMPRESSION, 1],
            )
            (out / "labels" / f"{i:06d}.txt").write_text(
                "".join(line + "\n" for line in yolo_label_lines(scene))
            )
            counts += np.bincount(scene.class_ids, minlength=len(CLASS_NAMES))
            if bar is not None:
                bar.update(1)
    finally:
        rendered.close()
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - t0
    (out / "classes.txt").write_text("".join(n + "\n" for n in CLASS_NAMES))
    summary = {
        "n_images": n_images,
        "seed": seed,
        "source": source,
        "classes": list(CLASS_NAMES),
        "instances_per_class": dict(zip(CLASS_NAMES, counts.tolist(), strict=True)),
        "seconds_per_image": elapsed / n_images,
        "config": asdict(config),
    }
    (out / "dataset.json").write_text(json.dumps(summary, indent=2))
    return summary


def list_dataset(root: str | Path) -> list[tuple[Path, Path]]:
    """(image, label) path pairs of a dataset folder written by :func:`write_dataset`."""
    root = Path(root)
    images = sorted((root / "images").glob("*.png"))
    if not images:
        raise FileNotFoundError(f"no images under {root / 'images'}")
    return [(p, root / "labels" / (p.stem + ".txt")) for p in images]
