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
checked against the rendered surface, and D435-like stereo depth beside the perfect depth. Both
build their scenes with :mod:`.scene`; :func:`generate` writes either preset's images.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from quadruped_grasp.camera import focal_length_px

from ..grasp import format_jacquard_grasps
from .labels import GripperSpec, LabelConfig, antipodal_grasps
from .scene import (
    OBJECT_TEXTURES,
    TABLE_TEXTURES,
    MjcfScene,
    add_parts,
    add_surface_textures,
    camera_quat,
    headless_gl,
    light_direction,
    render_views,
)
from .shapes import (
    CATALOGUE_SEED,
    ObjectSpec,
    build_catalogue,
    build_hard_catalogue,
    hard_catalogue_seed,
    heldout_families,
)
from .synthetic_hard import GENERATOR_VERSION_HARD, HardSceneConfig, render_hard_image
from .textures import hsv_rgba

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


def _scene_xml(
    spec: ObjectSpec, size: int, rng: np.random.Generator
) -> tuple[str, dict[str, bytes]]:
    """MJCF of table + object + lights + camera, and the in-memory texture files it uses; the
    materials, lights and camera are randomised per image in the compiled model."""
    scene = MjcfScene(
        "synthetic_grasp_scene", size, size, shadow_size=1024, zfar="20", radians=True
    )
    assets = add_surface_textures(scene, rng)
    for g in (0, 1):
        for t in OBJECT_TEXTURES:
            tex = (
                {}
                if t == "flat"
                else {"texture": f"o_{t}", "texuniform": "true", "texrepeat": "8 8"}
            )
            scene.material(f"g{g}_{t}", **tex)
    for t in TABLE_TEXTURES:
        scene.material(
            f"t_{t}", **({} if t == "flat" else {"texture": f"t_{t}", "texrepeat": "6 6"})
        )
    for i in range(3):
        scene.light(
            f"l{i}",
            directional="true",
            castshadow="true" if i == 0 else "false",
            pos="0 0 3",
            dir="0 0 -1",
        )
    scene.geom("table", type="plane", size="4 4 0.1", material="t_flat")
    add_parts(scene, scene.body("object"), spec.parts, "part{j}", "g{group}_flat")
    scene.camera("cam", pos="0 0 1", fovy="45")
    return scene.xml(), assets


class _ObjectRenderer:
    """One MuJoCo model and renderer per object, re-randomised for each of its images."""

    def __init__(self, spec: ObjectSpec, cfg: SyntheticConfig, rng: np.random.Generator) -> None:
        headless_gl()
        import mujoco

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
            m.mat_rgba[mat] = hsv_rgba(rng, v=(0.75, 1.0)) if t == "camo" else hsv_rgba(rng)
            m.mat_specular[mat] = rng.uniform(0.0, 0.5)
            m.mat_shininess[mat] = rng.uniform(0.0, 0.8)
            m.mat_texrepeat[mat] = rng.uniform(2, 12, 2)
        for geom, part in zip(self.parts, spec.parts, strict=True):
            m.geom_matid[geom] = self.mat[f"g{part.group}_{tex0 if part.group == 0 else tex1}"]
        ttex = TABLE_TEXTURES[rng.integers(len(TABLE_TEXTURES))]
        m.geom_matid[self.table] = self.mat[f"t_{ttex}"]
        m.mat_rgba[self.mat[f"t_{ttex}"]] = hsv_rgba(rng, s=(0.0, 0.6), v=(0.3, 0.95))
        m.mat_texrepeat[self.mat[f"t_{ttex}"]] = rng.uniform(2, 10, 2)
        # Lighting.
        n_lights = int(rng.integers(1, 4))
        for i in range(3):
            elev, azim = rng.uniform(np.deg2rad(35), np.pi / 2), rng.uniform(-np.pi, np.pi)
            m.light_dir[i] = light_direction(elev, azim)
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
        m.cam_quat[self.cam] = camera_quat(aim - pos, rng.uniform(-np.pi, np.pi))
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
        rgb, depth, geom_ids = render_views(self.renderer, self.model, self.data, "cam")
        return rgb, depth, np.isin(geom_ids, self.parts)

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


def write_sample(out: Path, index: int, spec: ObjectSpec, result: dict) -> None:
    """Image ``index``'s files in ``out/<object>/``; the hard preset's ``result`` adds the
    stereo depth (``stereo_mm``) and the instance map (``instances``)."""
    folder = out / spec.object_id
    folder.mkdir(parents=True, exist_ok=True)
    prefix = folder / f"{index:05d}_{spec.object_id}_"
    cv2.imwrite(f"{prefix}RGB.png", cv2.cvtColor(result["rgb"], cv2.COLOR_RGB2BGR))
    cv2.imwrite(f"{prefix}perfect_depth.tiff", result["depth"])
    if "stereo_mm" in result:
        cv2.imwrite(f"{prefix}stereo_depth.tiff", result["stereo_mm"])
    cv2.imwrite(f"{prefix}mask.png", result["mask"].astype(np.uint8) * 255)
    if "instances" in result:
        cv2.imwrite(f"{prefix}instances.png", result["instances"])
    Path(f"{prefix}grasps.txt").write_text(format_jacquard_grasps(result["grasps"]))
    camera = dict(result["camera"], object=spec.object_id, family=spec.family, heldout=spec.heldout)
    Path(f"{prefix}camera.json").write_text(json.dumps(camera, indent=1))


def _render_group(args: tuple[SyntheticConfig, str, str, list[int]]) -> tuple[int, int]:
    """Render all images of one object (a worker task); returns (count, grasps written)."""
    cfg, out, object_id, indices = args
    catalogue = build_catalogue(cfg.catalogue_seed)
    spec = catalogue[object_id]
    obj_index = sorted(catalogue).index(object_id)
    renderer = _ObjectRenderer(spec, cfg, np.random.default_rng((cfg.seed, 1_000_003, obj_index)))
    n_grasps = 0
    try:
        for i in indices:
            result = renderer.render_image(np.random.default_rng((cfg.seed, i)))
            write_sample(Path(out), i, spec, result)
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
        write_sample(Path(out), i, spec, result)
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
