"""Synthetic grasp dataset in Jacquard format, rendered with MuJoCo.

Each image shows one catalogue object (:mod:`.shapes`) resting on a table, seen from above by a
pinhole camera: random yaw, colours, textures (flat, checker, dots, noise, stripes, the supply
bag's camouflage), table appearance, 1-3 directional lights, camera height (0.35-0.8 m above the
table), tilt (0-35 deg, the wrist camera sees the target 8-32 deg off vertical), roll, aim offset and field of view (the object spans 35-75 % of the
image, like a detection crop). Outputs per image, in ``DIR/<object>/``: ``<i>_<object>_RGB.png``,
``_perfect_depth.tiff`` (float32 metres along the optical axis), ``_mask.png``, ``_grasps.txt``
(labels from :func:`.labels.antipodal_grasps` on the rendered silhouette, jaw and opening sizes
converted at the object's median depth) and ``_camera.json`` (intrinsics and pose).
``DIR/dataset.json`` records the generator settings and the held-out objects.

Image ``i`` depends only on (seed, i): its object comes from a seeded balanced permutation of the
catalogue and all its random choices from ``default_rng((seed, i))``.

This is the ``v2`` preset. ``preset="hard"`` (:mod:`.synthetic_hard`, generator version 3)
renders cluttered scenes from the hard catalogue with whole families held out, per-object labels
checked against the rendered surface, and D435-like stereo depth beside the perfect depth.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from quadruped_grasp.camera import focal_length_px

from ..grasp import format_jacquard_grasps
from .labels import GripperSpec, LabelConfig, antipodal_grasps
from .shapes import (
    CATALOGUE_SEED,
    ObjectSpec,
    build_catalogue,
    build_hard_catalogue,
    hard_catalogue_seed,
    heldout_families,
)
from .synthetic_hard import GENERATOR_VERSION_HARD, HardSceneConfig, render_hard_image, write_hard

OBJECT_TEXTURES = ("flat", "checker", "dots", "camo", "noise", "stripes")
TABLE_TEXTURES = ("flat", "checker", "wood", "noise")
CAMO_PNG = Path(__file__).resolve().parents[2] / "models" / "robot" / "textures" / "camo.png"
GENERATOR_VERSION = 2  # 2: tilt 0-35 deg (1: 0-20 deg); the hard preset is version 3
PRESETS = ("v2", "hard")
HARD_CHUNK = 8  # images per worker task in the hard preset


@dataclass(frozen=True)
class SyntheticConfig:
    """Generator settings (all recorded in dataset.json)."""

    n: int = 100
    seed: int = 0
    image_size: int = 192
    camera_height_m: tuple[float, float] = (0.35, 0.8)
    min_clearance_m: float = 0.2
    tilt_deg: tuple[float, float] = (0.0, 35.0)
    fill_fraction: tuple[float, float] = (0.35, 0.75)
    catalogue_seed: int | None = None  # None: CATALOGUE_SEED (v2) or from seed (hard)
    gripper: GripperSpec = field(default_factory=GripperSpec)
    labels: LabelConfig = field(default_factory=LabelConfig)
    max_attempts: int = 10
    preset: str = "v2"
    hard: HardSceneConfig = field(default_factory=HardSceneConfig)  # the hard preset only


def resolve_catalogue_seed(cfg: SyntheticConfig) -> int:
    if cfg.catalogue_seed is not None:
        return int(cfg.catalogue_seed)
    return CATALOGUE_SEED if cfg.preset == "v2" else hard_catalogue_seed(cfg.seed)


def _png(img_rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img_rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def _smooth_noise(rng: np.random.Generator, size: int, scales=(4, 8, 16)) -> np.ndarray:
    field_ = np.zeros((size, size), np.float32)
    for i, s in enumerate(scales):
        coarse = rng.normal(size=(s, s)).astype(np.float32)
        field_ += cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC) / (2**i)
    field_ -= field_.min()
    return field_ / max(float(field_.max()), 1e-6)


def _two_tone(rng: np.random.Generator, t: np.ndarray) -> np.ndarray:
    a, b = rng.uniform(0.15, 1.0, 3), rng.uniform(0.15, 1.0, 3)
    img = (a[None, None] * (1 - t[..., None]) + b[None, None] * t[..., None]) * 255
    return np.clip(img, 0, 255).astype(np.uint8)


def _camo(rng: np.random.Generator, size: int = 128) -> np.ndarray:
    if CAMO_PNG.is_file():
        img = cv2.imread(str(CAMO_PNG), cv2.IMREAD_COLOR)
        if img is not None:
            return np.ascontiguousarray(img[:, :, ::-1])
    palette = np.array([[74, 83, 51], [107, 112, 66], [56, 48, 36], [30, 36, 28]], np.uint8)
    t = _smooth_noise(rng, size)
    return palette[np.digitize(t, np.quantile(t, [0.35, 0.6, 0.82]))]


def _stripes(rng: np.random.Generator, size: int = 128) -> np.ndarray:
    y = np.linspace(0, 1, size, dtype=np.float32)[:, None]
    t = 0.5 + 0.5 * np.sin(2 * np.pi * rng.uniform(3, 10) * y + 3 * _smooth_noise(rng, size))
    return _two_tone(rng, t)


def _scene_xml(
    spec: ObjectSpec, size: int, rng: np.random.Generator
) -> tuple[str, dict[str, bytes]]:
    """MJCF of table + object + lights + camera, and the in-memory texture files it uses."""
    assets = {
        "camo.png": _png(_camo(rng)),
        "o_noise.png": _png(_two_tone(rng, _smooth_noise(rng, 128))),
        "o_stripes.png": _png(_stripes(rng)),
        "t_wood.png": _png(_stripes(rng, 256)),
        "t_noise.png": _png(_two_tone(rng, _smooth_noise(rng, 256, (8, 16, 32)))),
    }

    def rgb() -> str:
        return " ".join(f"{v:.3f}" for v in rng.uniform(0.1, 1.0, 3))

    tex = [
        f'<texture name="o_checker" type="2d" builtin="checker" rgb1="{rgb()}" rgb2="{rgb()}" width="64" height="64"/>',
        f'<texture name="o_dots" type="2d" builtin="flat" mark="random" random="0.1" rgb1="{rgb()}" markrgb="{rgb()}" width="128" height="128"/>',
        '<texture name="o_camo" type="2d" file="camo.png"/>',
        '<texture name="o_noise" type="2d" file="o_noise.png"/>',
        '<texture name="o_stripes" type="2d" file="o_stripes.png"/>',
        f'<texture name="t_checker" type="2d" builtin="checker" rgb1="{rgb()}" rgb2="{rgb()}" width="128" height="128"/>',
        '<texture name="t_wood" type="2d" file="t_wood.png"/>',
        '<texture name="t_noise" type="2d" file="t_noise.png"/>',
    ]
    mats = []
    for g in (0, 1):
        for t in OBJECT_TEXTURES:
            texattr = "" if t == "flat" else f' texture="o_{t}" texuniform="true" texrepeat="8 8"'
            mats.append(f'<material name="g{g}_{t}"{texattr}/>')
    for t in TABLE_TEXTURES:
        texattr = "" if t == "flat" else f' texture="t_{t}" texrepeat="6 6"'
        mats.append(f'<material name="t_{t}"{texattr}/>')
    geoms = []
    for i, p in enumerate(spec.parts):
        size_s = " ".join(f"{v:.5f}" for v in p.size)
        pos_s = " ".join(f"{v:.5f}" for v in p.pos)
        eul_s = " ".join(f"{v:.5f}" for v in p.euler)
        geoms.append(
            f'<geom name="part{i}" type="{p.kind}" size="{size_s}" pos="{pos_s}" euler="{eul_s}" '
            f'material="g{p.group}_flat"/>'
        )
    xml = f"""<mujoco model="synthetic_grasp_scene">
  <compiler angle="radian"/>
  <statistic extent="1" center="0 0 0"/>
  <visual>
    <global offwidth="{size}" offheight="{size}"/>
    <quality shadowsize="1024"/>
    <map znear="0.01" zfar="20"/>
  </visual>
  <asset>
    {"".join(tex)}
    {"".join(mats)}
  </asset>
  <worldbody>
    <light name="l0" directional="true" castshadow="true" pos="0 0 3" dir="0 0 -1"/>
    <light name="l1" directional="true" castshadow="false" pos="0 0 3" dir="0 0 -1"/>
    <light name="l2" directional="true" castshadow="false" pos="0 0 3" dir="0 0 -1"/>
    <geom name="table" type="plane" size="4 4 0.1" material="t_flat"/>
    <body name="object">
      {"".join(geoms)}
    </body>
    <camera name="cam" pos="0 0 1" fovy="45"/>
  </worldbody>
</mujoco>"""
    return xml, assets


def _hsv_rgba(rng: np.random.Generator, s=(0.15, 1.0), v=(0.2, 1.0)) -> np.ndarray:
    hsv = np.array(
        [[[rng.uniform(0, 180), rng.uniform(*s) * 255, rng.uniform(*v) * 255]]], np.uint8
    )
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0].astype(float) / 255
    return np.array([*rgb, 1.0])


def _camera_quat(forward: np.ndarray, roll: float) -> np.ndarray:
    """MuJoCo camera quaternion (w, x, y, z) looking along ``forward`` (camera -Z)."""
    import mujoco

    z = -forward / np.linalg.norm(forward)
    x0 = np.cross([0.0, 0.0, 1.0], z)
    if np.linalg.norm(x0) < 1e-6:
        x0 = np.array([1.0, 0.0, 0.0])
    x0 /= np.linalg.norm(x0)
    y0 = np.cross(z, x0)
    x = np.cos(roll) * x0 + np.sin(roll) * y0
    y = np.cross(z, x)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x, y, z]).reshape(-1))
    return quat


class _ObjectRenderer:
    """One MuJoCo model and renderer per object, re-randomised for each of its images."""

    def __init__(self, spec: ObjectSpec, cfg: SyntheticConfig, rng: np.random.Generator) -> None:
        import mujoco

        self.mj = mujoco
        self.spec = spec
        self.cfg = cfg
        xml, assets = _scene_xml(spec, cfg.image_size, rng)
        self.model = mujoco.MjModel.from_xml_string(xml, assets)
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, cfg.image_size, cfg.image_size)
        m = self.model
        name = lambda kind, n: mujoco.mj_name2id(m, kind, n)  # noqa: E731
        self.body = name(mujoco.mjtObj.mjOBJ_BODY, "object")
        self.cam = name(mujoco.mjtObj.mjOBJ_CAMERA, "cam")
        self.table = name(mujoco.mjtObj.mjOBJ_GEOM, "table")
        self.parts = [name(mujoco.mjtObj.mjOBJ_GEOM, f"part{i}") for i in range(len(spec.parts))]
        self.mat = {
            n: name(mujoco.mjtObj.mjOBJ_MATERIAL, n)
            for n in [f"g{g}_{t}" for g in (0, 1) for t in OBJECT_TEXTURES]
            + [f"t_{t}" for t in TABLE_TEXTURES]
        }

    def close(self) -> None:
        self.renderer.close()

    def _randomise(self, rng: np.random.Generator) -> dict:
        m, cfg, spec = self.model, self.cfg, self.spec
        yaw = rng.uniform(-np.pi, np.pi)
        m.body_quat[self.body] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        # Appearance.
        tex0 = OBJECT_TEXTURES[rng.integers(len(OBJECT_TEXTURES))]
        tex1 = tex0 if rng.random() < 0.6 else OBJECT_TEXTURES[rng.integers(len(OBJECT_TEXTURES))]
        for g, t in ((0, tex0), (1, tex1)):
            mat = self.mat[f"g{g}_{t}"]
            m.mat_rgba[mat] = _hsv_rgba(rng, v=(0.75, 1.0)) if t == "camo" else _hsv_rgba(rng)
            m.mat_specular[mat] = rng.uniform(0.0, 0.5)
            m.mat_shininess[mat] = rng.uniform(0.0, 0.8)
            m.mat_texrepeat[mat] = rng.uniform(2, 12, 2)
        for geom, part in zip(self.parts, spec.parts, strict=True):
            m.geom_matid[geom] = self.mat[f"g{part.group}_{tex0 if part.group == 0 else tex1}"]
        ttex = TABLE_TEXTURES[rng.integers(len(TABLE_TEXTURES))]
        m.geom_matid[self.table] = self.mat[f"t_{ttex}"]
        m.mat_rgba[self.mat[f"t_{ttex}"]] = _hsv_rgba(rng, s=(0.0, 0.6), v=(0.3, 0.95))
        m.mat_texrepeat[self.mat[f"t_{ttex}"]] = rng.uniform(2, 10, 2)
        # Lighting.
        n_lights = int(rng.integers(1, 4))
        for i in range(3):
            elev, azim = rng.uniform(np.deg2rad(35), np.pi / 2), rng.uniform(-np.pi, np.pi)
            m.light_dir[i] = -np.array(
                [np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)]
            )
            m.light_diffuse[i] = rng.uniform(0.25, 0.8) * np.ones(3) * rng.uniform(0.85, 1.0, 3)
            m.light_active[i] = i < n_lights
        m.vis.headlight.ambient = rng.uniform(0.1, 0.4) * np.ones(3)
        m.vis.headlight.diffuse = rng.uniform(0.1, 0.4) * np.ones(3)
        # Camera: aim near the object, height above the table, tilt, roll, field of view.
        r_xy, top = spec.radius_xy, spec.height
        aim = np.array([*(rng.uniform(-0.15, 0.15, 2) * r_xy), 0.5 * top])
        lo = max(cfg.camera_height_m[0], top + cfg.min_clearance_m)
        height = rng.uniform(lo, max(lo, cfg.camera_height_m[1]))
        tilt = np.deg2rad(rng.uniform(*cfg.tilt_deg))
        azim = rng.uniform(-np.pi, np.pi)
        dist = (height - aim[2]) / np.cos(tilt)
        pos = aim + dist * np.array(
            [np.sin(tilt) * np.cos(azim), np.sin(tilt) * np.sin(azim), np.cos(tilt)]
        )
        fill = rng.uniform(*cfg.fill_fraction)
        depth_top = dist - (top - aim[2]) / np.cos(tilt)
        fovy = float(
            np.clip(
                2 * np.arctan(r_xy / (max(depth_top, 0.05) * fill)), np.deg2rad(8), np.deg2rad(100)
            )
        )
        m.cam_pos[self.cam] = pos
        m.cam_quat[self.cam] = _camera_quat(aim - pos, rng.uniform(-np.pi, np.pi))
        m.cam_fovy[self.cam] = np.rad2deg(fovy)
        return {
            "object_yaw_rad": float(yaw),
            "textures": [tex0, tex1],
            "table_texture": ttex,
            "lights": n_lights,
            "camera_height_m": float(height),
            "tilt_deg": float(np.rad2deg(tilt)),
            "fovy_deg": float(np.rad2deg(fovy)),
            "camera_pos": pos.tolist(),
            "camera_quat_wxyz": m.cam_quat[self.cam].tolist(),
        }

    def _render(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        mj, r = self.mj, self.renderer
        mj.mj_forward(self.model, self.data)
        r.update_scene(self.data, camera="cam")
        rgb = r.render().copy()
        r.enable_depth_rendering()
        r.update_scene(self.data, camera="cam")
        depth = r.render().astype(np.float32)
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        r.update_scene(self.data, camera="cam")
        seg = r.render()
        r.disable_segmentation_rendering()
        mask = (seg[..., 1] == int(mj.mjtObj.mjOBJ_GEOM)) & np.isin(seg[..., 0], self.parts)
        return rgb, depth, mask

    def render_image(self, rng: np.random.Generator) -> dict:
        """Render until the object is fully in view and has at least one grasp."""
        cfg = self.cfg
        s = cfg.image_size
        for attempt in range(cfg.max_attempts):
            params = self._randomise(rng)
            rgb, depth, mask = self._render()
            if mask.sum() < 100:
                continue
            border = np.concatenate(
                [mask[:2].ravel(), mask[-2:].ravel(), mask[:, :2].ravel(), mask[:, -2:].ravel()]
            )
            if border.any():
                continue
            f = focal_length_px(params["fovy_deg"], s)
            z_obj = float(np.median(depth[mask]))
            grasps = antipodal_grasps(mask, f / z_obj, cfg.gripper, cfg.labels, rng)
            if len(grasps) == 0:
                continue
            params.update(
                fx=float(f),
                fy=float(f),
                cx=(s - 1) / 2,
                cy=(s - 1) / 2,
                width=s,
                height=s,
                object_depth_m=z_obj,
                attempts=attempt + 1,
            )
            return {"rgb": rgb, "depth": depth, "mask": mask, "grasps": grasps, "camera": params}
        raise RuntimeError(
            f"{self.spec.object_id}: no valid view with a grasp in {cfg.max_attempts} attempts"
        )


def image_objects(cfg: SyntheticConfig, catalogue: dict[str, ObjectSpec]) -> list[str]:
    """Object of each image: balanced, seeded permutations of the catalogue."""
    ids = sorted(catalogue)
    rng = np.random.default_rng((cfg.seed, 7))
    out: list[str] = []
    while len(out) < cfg.n:
        out.extend(ids[j] for j in rng.permutation(len(ids)))
    return out[: cfg.n]


def _write(out: Path, index: int, spec: ObjectSpec, result: dict) -> None:
    folder = out / spec.object_id
    folder.mkdir(parents=True, exist_ok=True)
    prefix = folder / f"{index:05d}_{spec.object_id}_"
    cv2.imwrite(f"{prefix}RGB.png", cv2.cvtColor(result["rgb"], cv2.COLOR_RGB2BGR))
    cv2.imwrite(f"{prefix}perfect_depth.tiff", result["depth"])
    cv2.imwrite(f"{prefix}mask.png", result["mask"].astype(np.uint8) * 255)
    Path(f"{prefix}grasps.txt").write_text(format_jacquard_grasps(result["grasps"]))
    camera = dict(result["camera"], object=spec.object_id, family=spec.family, heldout=spec.heldout)
    Path(f"{prefix}camera.json").write_text(json.dumps(camera, indent=1))


def _render_group(args: tuple[SyntheticConfig, str, str, list[int]]) -> tuple[int, int]:
    """Render all images of one object (a worker task); returns (count, grasps written)."""
    cfg, out, object_id, indices = args
    os.environ.setdefault("MUJOCO_GL", "egl")
    catalogue = build_catalogue(cfg.catalogue_seed)
    spec = catalogue[object_id]
    obj_index = sorted(catalogue).index(object_id)
    renderer = _ObjectRenderer(spec, cfg, np.random.default_rng((cfg.seed, 1_000_003, obj_index)))
    n_grasps = 0
    try:
        for i in indices:
            result = renderer.render_image(np.random.default_rng((cfg.seed, i)))
            _write(Path(out), i, spec, result)
            n_grasps += len(result["grasps"])
    finally:
        renderer.close()
    return len(indices), n_grasps


def _run_tasks(render, tasks: list, n: int, workers: int, progress: bool) -> tuple[int, float]:
    """Run the render tasks (each returns (images, grasps)) here or in ``workers`` processes;
    (grasps written, wall seconds)."""
    from tqdm import tqdm

    t0 = time.perf_counter()
    total_grasps = 0
    bar = tqdm(total=n, desc="dataset", unit="img", disable=not progress)
    if workers <= 1:
        for task in tasks:
            count, g = render(task)
            total_grasps += g
            bar.update(count)
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            for count, g in pool.imap_unordered(render, tasks):
                total_grasps += g
                bar.update(count)
    bar.close()
    return total_grasps, time.perf_counter() - t0


def generate(
    cfg: SyntheticConfig, out: str | Path, workers: int = 1, progress: bool = True
) -> dict:
    """Write ``cfg.n`` images to ``out``; returns the summary also written to dataset.json."""
    if cfg.n < 1:
        raise ValueError("n must be >= 1")
    if cfg.image_size < 32:
        raise ValueError("image_size must be >= 32")
    out = Path(out)
    if out.exists() and any(out.glob("*/*_grasps.txt")):
        raise FileExistsError(f"{out} already holds a dataset; choose an empty folder")
    if cfg.preset not in PRESETS:
        raise ValueError(f"unknown preset '{cfg.preset}' (expected one of {', '.join(PRESETS)})")
    out.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("MUJOCO_GL", "egl")
    cfg = replace(cfg, catalogue_seed=resolve_catalogue_seed(cfg))
    if cfg.preset == "hard":
        return _generate_hard(cfg, out, workers, progress)

    catalogue = build_catalogue(cfg.catalogue_seed)
    objects = image_objects(cfg, catalogue)
    groups: dict[str, list[int]] = {}
    for i, oid in enumerate(objects):
        groups.setdefault(oid, []).append(i)
    tasks = [(cfg, str(out), oid, idx) for oid, idx in sorted(groups.items())]
    total_grasps, elapsed = _run_tasks(_render_group, tasks, cfg.n, workers, progress)
    summary = {
        "format": "jacquard",
        "generator": "des_lgcnn_grasp.datasets.synthetic",
        "generator_version": GENERATOR_VERSION,
        "config": {k: v for k, v in asdict(cfg).items() if k != "hard"},
        "images": cfg.n,
        "objects_used": len(groups),
        "grasps": total_grasps,
        "heldout_objects": sorted(o for o, s in catalogue.items() if s.heldout),
        "families": {o: s.family for o, s in catalogue.items()},
        "seconds": elapsed,
        "seconds_per_image": elapsed / cfg.n,
        "workers": workers,
        "preset": cfg.preset,
        "catalogue_seed": cfg.catalogue_seed,
    }
    (out / "dataset.json").write_text(json.dumps(summary, indent=1))
    return summary


def _render_hard_chunk(args: tuple[SyntheticConfig, str, list[tuple[int, str]]]) -> tuple[int, int]:
    """Render some images of the hard preset (a worker task); returns (count, grasps)."""
    cfg, out, jobs = args
    os.environ.setdefault("MUJOCO_GL", "egl")
    catalogue = build_hard_catalogue(cfg.catalogue_seed)
    pools = {
        flag: [catalogue[o] for o in sorted(catalogue) if catalogue[o].heldout == flag]
        for flag in (False, True)
    }
    n_grasps = 0
    for i, oid in jobs:
        spec = catalogue[oid]
        result = render_hard_image(
            cfg,
            spec,
            pools[spec.heldout],
            np.random.default_rng((cfg.seed, i)),
            np.random.default_rng((cfg.seed, i, 2)),
        )
        write_hard(Path(out), i, spec, result)
        n_grasps += len(result["grasps"])
    return len(jobs), n_grasps


def _generate_hard(cfg: SyntheticConfig, out: Path, workers: int, progress: bool) -> dict:

    catalogue = build_hard_catalogue(cfg.catalogue_seed)
    objects = image_objects(cfg, catalogue)
    jobs = list(enumerate(objects))
    tasks = [(cfg, str(out), jobs[k : k + HARD_CHUNK]) for k in range(0, len(jobs), HARD_CHUNK)]
    total_grasps, elapsed = _run_tasks(_render_hard_chunk, tasks, cfg.n, workers, progress)
    summary = {
        "format": "jacquard",
        "generator": "des_lgcnn_grasp.datasets.synthetic",
        "generator_version": GENERATOR_VERSION_HARD,
        "preset": cfg.preset,
        "catalogue_seed": cfg.catalogue_seed,
        "config": asdict(cfg),
        "images": cfg.n,
        "objects_used": len(set(objects)),
        "grasps": total_grasps,
        "depth": ["perfect", "stereo"],
        "heldout_families": heldout_families(cfg.catalogue_seed),
        "heldout_objects": sorted(o for o, s in catalogue.items() if s.heldout),
        "families": {o: s.family for o, s in catalogue.items()},
        "seconds": elapsed,
        "seconds_per_image": elapsed / cfg.n,
        "workers": workers,
    }
    (out / "dataset.json").write_text(json.dumps(summary, indent=1))
    return summary
