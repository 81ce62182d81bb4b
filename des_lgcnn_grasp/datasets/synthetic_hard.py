"""The hard synthetic preset ("v3"): cluttered scenes, whole held-out families, stereo depth.

Each image shows 1-6 objects on a table: the image's target object (a seeded balanced
permutation of the hard catalogue, :func:`.shapes.build_hard_catalogue`) and neighbours drawn
from the same side of the object-wise split (so held-out families never appear in training
images), some of them distractors that cannot be grasped (boards wider than the 300 mm gripper,
paper-thin sheets) and get no labels. Objects are slid against each other until their
footprints touch (a small overlap is allowed), at random yaws. Sometimes a bin (four walls)
surrounds them, sometimes the table's edge and the floor below are in view, sometimes the table
is tilted 0-15 deg. The camera (0-45 deg off the table normal) aims near the target with an
offset, so the target is off-centre and may be cut by the image border.

Labels: :func:`.labels.antipodal_grasps` on every graspable object's visible mask (MuJoCo's
segmentation render), at that object's median depth, then :func:`.labels.check_grasps_on_surface`
(free space for both fingers, friction cone at both contacts); all go to the one ``_grasps.txt``.

Realism: RGB exposure (gain, gamma), Gaussian blur (0-1.2 px), Gaussian and shot noise; besides
the float32 ``_perfect_depth.tiff``, ``_stereo_depth.tiff`` is the RealSense D435 model's depth
(:func:`quadruped_grasp.depth_sensor.simulate_stereo_depth`) as uint16 millimetres, 0 = invalid,
with a per-image depth-to-colour misregistration. ``_mask.png`` is the target's visible mask and
``_instances.png`` the instance map (0 table/floor, k + 1 object k of ``camera.json``'s
``objects``, 255 bin walls).

Image ``i`` depends only on (seed, i): scene from ``default_rng((seed, i))``, stereo depth from
``default_rng((seed, i, 2))``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from quadruped_grasp.camera import focal_length_px
from quadruped_grasp.depth_sensor import draw_misregistration, simulate_stereo_depth

from .labels import SurfaceCheckConfig, antipodal_grasps, check_grasps_on_surface
from .shapes import ObjectSpec, Part, footprint_polygons

GENERATOR_VERSION_HARD = 3
GRID_M = 0.002  # placement grid cell
GRID_HALF_M = 1.0


@dataclass(frozen=True)
class HardSceneConfig:
    """Scene settings of the hard preset (recorded in dataset.json)."""

    objects: tuple[int, int] = (1, 6)  # objects per image, inclusive
    distractor_p: float = 0.25  # each non-target object is a distractor with this probability
    touch_p: float = 0.75  # slid against a placed object (else dropped at a free spot)
    max_overlap: float = 0.03  # footprint overlap allowed, fraction of the smaller footprint
    bin_p: float = 0.25
    table_edge_p: float = 0.3
    table_tilt_p: float = 0.35
    table_tilt_deg: tuple[float, float] = (0.0, 15.0)
    tilt_deg: tuple[float, float] = (0.0, 45.0)
    fill_fraction: tuple[float, float] = (0.2, 0.6)
    aim_offset: tuple[float, float] = (0.1, 0.8)  # x half the view width at the target
    min_visible_fraction: float = 0.003  # of the image, for the target and labelled objects
    gain: tuple[float, float] = (0.65, 1.35)
    gamma: tuple[float, float] = (0.75, 1.35)
    blur_px: tuple[float, float] = (0.0, 1.2)
    noise_sigma: tuple[float, float] = (0.5, 4.0)  # grey levels
    shot_noise: tuple[float, float] = (0.0, 0.3)  # variance per grey level
    surface: SurfaceCheckConfig = field(default_factory=SurfaceCheckConfig)


def _distractor(rng: np.random.Generator, k: int) -> ObjectSpec:
    if rng.random() < 0.5:  # a board wider than the gripper's opening in every direction
        a, b, c = rng.uniform(0.16, 0.24), rng.uniform(0.155, 0.2), rng.uniform(0.005, 0.05)
        return ObjectSpec(
            f"distractor-wide-{k}", "distractor", (Part("box", (a, b, c), (0, 0, c)),), False
        )
    a, b, c = rng.uniform(0.04, 0.12), rng.uniform(0.03, 0.1), rng.uniform(0.0004, 0.001)
    return ObjectSpec(
        f"distractor-sheet-{k}", "distractor", (Part("box", (a, b, c), (0, 0, c)),), False
    )


def _polys_world(spec: ObjectSpec, yaw: float, xy: np.ndarray) -> list[np.ndarray]:
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, s], [-s, c]])
    return [p @ rot + xy for p in footprint_polygons(spec)]


class _Occupancy:
    """Footprints on a table grid, to place objects touching but not interpenetrating."""

    def __init__(self) -> None:
        n = int(2 * GRID_HALF_M / GRID_M)
        self.grid = np.zeros((n, n), np.uint8)

    def _raster(self, polys: list[np.ndarray]):
        pix = [np.round((p + GRID_HALF_M) / GRID_M).astype(np.int32) for p in polys]
        allp = np.concatenate(pix)
        lo = np.maximum(allp.min(axis=0) - 1, 0)
        hi = np.minimum(allp.max(axis=0) + 2, self.grid.shape[0])
        if np.any(hi <= lo):
            return None
        local = np.zeros((hi[1] - lo[1], hi[0] - lo[0]), np.uint8)
        cv2.fillPoly(local, [p - lo for p in pix], 1)
        return lo, hi, local

    def overlap(self, polys) -> tuple[int, int]:
        r = self._raster(polys)
        if r is None:
            return 0, 0
        lo, hi, local = r
        window = self.grid[lo[1] : hi[1], lo[0] : hi[0]]
        return int((window & local).sum()), int(local.sum())

    def add(self, polys) -> None:
        r = self._raster(polys)
        if r is not None:
            lo, hi, local = r
            self.grid[lo[1] : hi[1], lo[0] : hi[0]] |= local


def _layout(specs: list[ObjectSpec], cfg: HardSceneConfig, rng: np.random.Generator) -> list:
    """(spec, yaw, xy) of the objects that could be placed; the first (target) at the origin."""
    occ = _Occupancy()
    placed: list[tuple[ObjectSpec, float, np.ndarray]] = []
    for spec in specs:
        yaw = float(rng.uniform(-np.pi, np.pi))
        if not placed:
            xy = np.zeros(2)
            occ.add(_polys_world(spec, yaw, xy))
            placed.append((spec, yaw, xy))
            continue
        ok_xy = None
        area_new = None
        for _ in range(12):
            phi = rng.uniform(-np.pi, np.pi)
            u = np.array([np.cos(phi), np.sin(phi)])
            if rng.random() < cfg.touch_p:
                anchor = placed[int(rng.integers(len(placed)))]
                far = anchor[2] + (anchor[0].radius_xy + spec.radius_xy + 0.01) * u
                steps = np.linspace(1.0, 0.0, 40)
                cand = None
                for t in steps:  # slide toward the anchor until the footprints touch
                    xy = anchor[2] + t * (far - anchor[2])
                    ov, area = occ.overlap(_polys_world(spec, yaw, xy))
                    area_new = area
                    if ov > cfg.max_overlap * max(area, 1):
                        break
                    cand = xy
                if cand is not None and np.linalg.norm(cand) < 0.45:
                    ok_xy = cand
                    break
            else:
                xy = rng.uniform(0.05, 0.35) * u
                ov, area_new = occ.overlap(_polys_world(spec, yaw, xy))
                if ov <= cfg.max_overlap * max(area_new, 1):
                    ok_xy = xy
                    break
        if ok_xy is not None:
            occ.add(_polys_world(spec, yaw, ok_xy))
            placed.append((spec, yaw, ok_xy))
    return placed


def _rgb_str(v) -> str:
    return " ".join(f"{x:.3f}" for x in v)


def _scene(
    placed: list, size: int, rng: np.random.Generator, cfg: HardSceneConfig
) -> tuple[str, dict[str, bytes], dict]:
    """MJCF of the scene, its texture assets and the scene parameters."""
    from .synthetic import (
        OBJECT_TEXTURES,
        TABLE_TEXTURES,
        _camo,
        _hsv_rgba,
        _png,
        _smooth_noise,
        _stripes,
        _two_tone,
    )

    assets = {
        "camo.png": _png(_camo(rng)),
        "o_noise.png": _png(_two_tone(rng, _smooth_noise(rng, 128))),
        "o_stripes.png": _png(_stripes(rng)),
        "t_wood.png": _png(_stripes(rng, 256)),
        "t_noise.png": _png(_two_tone(rng, _smooth_noise(rng, 256, (8, 16, 32)))),
    }
    rgb = lambda: _rgb_str(rng.uniform(0.1, 1.0, 3))  # noqa: E731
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

    def material(name: str, textures, prefix: str, repeat) -> tuple[str, str]:
        t = textures[int(rng.integers(len(textures)))]
        rgba = _hsv_rgba(rng, v=(0.75, 1.0)) if t == "camo" else _hsv_rgba(rng)
        texattr = "" if t == "flat" else f' texture="{prefix}{t}" texrepeat="{repeat}"'
        if prefix == "o_" and t != "flat":
            texattr += ' texuniform="true"'
        return (
            f'<material name="{name}" rgba="{_rgb_str(rgba)}" specular="{rng.uniform(0, 0.5):.3f}" '
            f'shininess="{rng.uniform(0, 0.8):.3f}"{texattr}/>',
            t,
        )

    mats, geoms, info_objects = [], [], []
    for k, (spec, yaw, xy) in enumerate(placed):
        tex_names = []
        for g in (0, 1):
            rep = f"{rng.uniform(2, 12):.2f} {rng.uniform(2, 12):.2f}"
            xml, t = material(f"o{k}_g{g}", OBJECT_TEXTURES, "o_", rep)
            mats.append(xml)
            tex_names.append(t)
        parts = []
        for j, p in enumerate(spec.parts):
            parts.append(
                f'<geom name="o{k}_p{j}" type="{p.kind}" size="{" ".join(f"{v:.5f}" for v in p.size)}" '
                f'pos="{" ".join(f"{v:.5f}" for v in p.pos)}" '
                f'euler="{" ".join(f"{v:.5f}" for v in p.euler)}" material="o{k}_g{p.group}"/>'
            )
        geoms.append(
            f'<body name="obj{k}" pos="{xy[0]:.5f} {xy[1]:.5f} 0" '
            f'euler="0 0 {yaw:.5f}">{"".join(parts)}</body>'
        )
        info_objects.append(
            {
                "object": spec.object_id,
                "family": spec.family,
                "graspable": spec.family != "distractor",
                "heldout": spec.heldout,
                "xy_m": [float(xy[0]), float(xy[1])],
                "yaw_rad": float(yaw),
                "textures": tex_names,
            }
        )
    table_mat, ttex = material(
        "table", TABLE_TEXTURES, "t_", f"{rng.uniform(2, 10):.2f} {rng.uniform(2, 10):.2f}"
    )
    floor_mat, _ = material("floor", TABLE_TEXTURES, "t_", "8 8")
    mats += [table_mat, floor_mat]

    # Footprint bounds (for the bin and the table edge).
    pts = np.concatenate([np.concatenate(_polys_world(s, y, xy)) for s, y, xy in placed])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    top = max(s.height for s, _, _ in placed)
    walls = []
    bin_info = None
    if rng.random() < cfg.bin_p:
        margin, wh, wt = rng.uniform(0.003, 0.03), rng.uniform(0.04, 0.12), 0.006
        blo, bhi = lo - margin - wt, hi + margin + wt
        cx, cy = (blo + bhi) / 2
        hx, hy = (bhi - blo) / 2
        xml, _ = material("bin", OBJECT_TEXTURES, "o_", "4 4")
        mats.append(xml)
        for name, pos, size_ in (
            ("w0", (cx, blo[1] + wt, wh), (hx, wt, wh)),
            ("w1", (cx, bhi[1] - wt, wh), (hx, wt, wh)),
            ("w2", (blo[0] + wt, cy, wh), (wt, hy, wh)),
            ("w3", (bhi[0] - wt, cy, wh), (wt, hy, wh)),
        ):
            walls.append(
                f'<geom name="bin_{name}" type="box" size="{_rgb_str(size_)}" '
                f'pos="{_rgb_str(pos)}" material="bin"/>'
            )
        top = max(top, 2 * wh)
        bin_info = {"wall_height_m": float(2 * wh), "margin_m": float(margin)}
    edge_info = None
    if rng.random() < cfg.table_edge_p:
        half = 0.8
        axis, sign = int(rng.integers(2)), float(rng.choice([-1.0, 1.0]))
        edge = (hi[axis] if sign > 0 else -lo[axis]) + rng.uniform(0.03, 0.25)
        centre = [0.0, 0.0]
        centre[axis] = sign * (edge - half)
        t_pos, t_half = (*centre, -0.02), (half, half, 0.02)
        edge_info = {"axis": "xy"[axis], "sign": sign, "distance_m": float(edge)}
    else:
        t_pos, t_half = (0.0, 0.0, -0.02), (1.5, 1.5, 0.02)
    tilt_info = 0.0
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    if rng.random() < cfg.table_tilt_p:
        tilt_info = float(rng.uniform(*cfg.table_tilt_deg))
        ax = rng.uniform(-np.pi, np.pi)
        half_a = np.deg2rad(tilt_info) / 2
        quat = np.array(
            [np.cos(half_a), np.sin(half_a) * np.cos(ax), np.sin(half_a) * np.sin(ax), 0.0]
        )
    n_lights = int(rng.integers(1, 4))
    lights = []
    for i in range(n_lights):
        elev, azim = rng.uniform(np.deg2rad(35), np.pi / 2), rng.uniform(-np.pi, np.pi)
        dir_ = -np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)])
        diff = rng.uniform(0.25, 0.8) * rng.uniform(0.85, 1.0, 3)
        lights.append(
            f'<light name="l{i}" directional="true" castshadow="{"true" if i == 0 else "false"}" '
            f'pos="0 0 3" dir="{_rgb_str(dir_)}" diffuse="{_rgb_str(diff)}"/>'
        )
    amb, hdif = rng.uniform(0.1, 0.4), rng.uniform(0.1, 0.4)
    xml = f"""<mujoco model="synthetic_grasp_clutter">
  <compiler angle="radian"/>
  <statistic extent="1" center="0 0 0"/>
  <visual>
    <global offwidth="{size}" offheight="{size}"/>
    <quality shadowsize="1024"/>
    <map znear="0.01" zfar="20"/>
    <headlight ambient="{amb:.3f} {amb:.3f} {amb:.3f}" diffuse="{hdif:.3f} {hdif:.3f} {hdif:.3f}"/>
  </visual>
  <asset>
    {"".join(tex)}
    {"".join(mats)}
  </asset>
  <worldbody>
    {"".join(lights)}
    <geom name="floor" type="plane" size="6 6 0.1" pos="0 0 -0.75" material="floor"/>
    <body name="table_frame" quat="{_rgb_str(quat)}">
      <geom name="table" type="box" size="{_rgb_str(t_half)}" pos="{_rgb_str(t_pos)}" material="table"/>
      {"".join(walls)}
      {"".join(geoms)}
    </body>
    <camera name="cam" pos="0 0 1" fovy="45"/>
  </worldbody>
</mujoco>"""
    info = {
        "objects": info_objects,
        "table_texture": ttex,
        "lights": n_lights,
        "bin": bin_info,
        "table_edge": edge_info,
        "table_tilt_deg": tilt_info,
        "table_quat_wxyz": quat.tolist(),
        "scene_top_m": float(top),
    }
    return xml, assets, info


def _post_rgb(rgb: np.ndarray, cfg: HardSceneConfig, rng: np.random.Generator):
    gain, gamma = rng.uniform(*cfg.gain), rng.uniform(*cfg.gamma)
    blur = rng.uniform(*cfg.blur_px)
    sigma, shot = rng.uniform(*cfg.noise_sigma), rng.uniform(*cfg.shot_noise)
    x = 255.0 * gain * (rgb.astype(np.float32) / 255.0) ** gamma
    if blur > 0.05:
        x = cv2.GaussianBlur(x, (0, 0), blur)
    x = np.clip(x, 0, 255)
    x = x + rng.standard_normal(x.shape, dtype=np.float32) * np.sqrt(sigma**2 + shot * x)
    out = np.clip(np.rint(x), 0, 255).astype(np.uint8)
    return out, {
        "gain": float(gain),
        "gamma": float(gamma),
        "blur_px": float(blur),
        "noise_sigma": float(sigma),
        "shot_noise": float(shot),
    }


def stereo_to_mm(depth_m: np.ndarray) -> np.ndarray:
    """Float metres (NaN invalid) to uint16 millimetres (0 invalid)."""
    mm = np.where(np.isfinite(depth_m), np.rint(depth_m * 1000.0), 0)
    return np.clip(mm, 0, 65535).astype(np.uint16)


def render_hard_image(
    cfg,
    target: ObjectSpec,
    pool: list[ObjectSpec],
    rng: np.random.Generator,
    stereo_rng: np.random.Generator,
) -> dict:
    """One cluttered view around ``target`` (neighbours from ``pool``); see the module docs."""
    import mujoco

    os.environ.setdefault("MUJOCO_GL", "egl")
    hc: HardSceneConfig = cfg.hard
    s = cfg.image_size
    min_px = max(40, int(hc.min_visible_fraction * s * s))
    for attempt in range(cfg.max_attempts):
        n_obj = int(rng.integers(hc.objects[0], hc.objects[1] + 1))
        specs = [target]
        for k in range(1, n_obj):
            if rng.random() < hc.distractor_p:
                specs.append(_distractor(rng, k))
            else:
                specs.append(pool[int(rng.integers(len(pool)))])
        placed = _layout(specs, hc, rng)
        xml, assets, info = _scene(placed, s, rng, hc)
        # Camera, in the table frame: aim near the target with an offset.
        t_spec, _, t_xy = placed[0]
        r_xy, t_top = t_spec.radius_xy, t_spec.height
        tilt = np.deg2rad(rng.uniform(*hc.tilt_deg))
        azim = rng.uniform(-np.pi, np.pi)
        lo = max(cfg.camera_height_m[0], info["scene_top_m"] + cfg.min_clearance_m)
        height = rng.uniform(lo, max(lo, cfg.camera_height_m[1]))
        centre = np.array([*t_xy, 0.5 * t_top])
        dist0 = (height - centre[2]) / np.cos(tilt)
        fill = rng.uniform(*hc.fill_fraction)
        depth_top = dist0 - (t_top - centre[2]) / np.cos(tilt)
        fovy = float(
            np.clip(
                2 * np.arctan(r_xy / (max(depth_top, 0.05) * fill)),
                np.deg2rad(15),
                np.deg2rad(100),
            )
        )
        phi = rng.uniform(-np.pi, np.pi)
        off = rng.uniform(*hc.aim_offset) * dist0 * np.tan(fovy / 2)
        aim = centre + off * np.array([np.cos(phi), np.sin(phi), 0.0])
        dist = (height - aim[2]) / np.cos(tilt)
        pos_t = aim + dist * np.array(
            [np.sin(tilt) * np.cos(azim), np.sin(tilt) * np.sin(azim), np.cos(tilt)]
        )
        model = mujoco.MjModel.from_xml_string(xml, assets)
        data = mujoco.MjData(model)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.asarray(info["table_quat_wxyz"], float))
        rot = rot.reshape(3, 3)
        from .synthetic import _camera_quat

        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "cam")
        pos_w = rot @ pos_t
        model.cam_pos[cam] = pos_w
        model.cam_quat[cam] = _camera_quat(rot @ (aim - pos_t), rng.uniform(-np.pi, np.pi))
        model.cam_fovy[cam] = np.rad2deg(fovy)
        geom_obj = np.full(model.ngeom + 1, -1, np.int32)
        for k, (spec, _, _) in enumerate(placed):
            for j in range(len(spec.parts)):
                geom_obj[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"o{k}_p{j}")] = k
        for w in range(4):
            gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"bin_w{w}")
            if gid >= 0:
                geom_obj[gid] = 254
        renderer = mujoco.Renderer(model, s, s)
        try:
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera="cam")
            rgb = renderer.render().copy()
            renderer.enable_depth_rendering()
            renderer.update_scene(data, camera="cam")
            depth = renderer.render().astype(np.float32)
            renderer.disable_depth_rendering()
            renderer.enable_segmentation_rendering()
            renderer.update_scene(data, camera="cam")
            seg = renderer.render()
        finally:
            renderer.close()
        is_geom = seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
        inst = np.where(is_geom, geom_obj[np.clip(seg[..., 0], 0, model.ngeom)], -1)
        target_mask = inst == 0
        if target_mask.sum() < min_px:
            continue
        f = focal_length_px(np.rad2deg(fovy), s)
        all_grasps = []
        for k, (spec, _, _) in enumerate(placed):
            m_k = inst == k
            n_px = int(m_k.sum())
            info["objects"][k]["visible_px"] = n_px
            info["objects"][k]["grasps"] = 0
            if spec.family == "distractor" or n_px < min_px:
                continue
            z_k = float(np.median(depth[m_k]))
            ppm = f / z_k
            rects = antipodal_grasps(m_k, ppm, cfg.gripper, cfg.labels, rng)
            if len(rects):
                rects = rects[
                    check_grasps_on_surface(rects, m_k, depth, ppm, cfg.gripper, hc.surface)
                ]
            info["objects"][k]["grasps"] = len(rects)
            info["objects"][k]["depth_m"] = z_k
            all_grasps.append(rects)
        grasps = np.concatenate(all_grasps) if all_grasps else np.zeros((0, 5))
        if len(grasps) == 0:
            continue
        rgb_out, exposure = _post_rgb(rgb, hc, rng)
        misreg = draw_misregistration(stereo_rng)
        stereo = simulate_stereo_depth(depth, f, stereo_rng, rgb_out, misregistration_px=misreg)
        instances = np.where(inst < 0, 0, np.where(inst >= 254, 255, inst + 1)).astype(np.uint8)
        info.update(
            exposure,
            object_depth_m=info["objects"][0].get("depth_m", float(np.median(depth[target_mask]))),
            camera_height_m=float(height),
            tilt_deg=float(np.rad2deg(tilt)),
            fovy_deg=float(np.rad2deg(fovy)),
            camera_pos=pos_w.tolist(),
            camera_quat_wxyz=model.cam_quat[cam].tolist(),
            misregistration_px=list(misreg),
            stereo_valid_fraction=float(np.isfinite(stereo).mean()),
            fx=float(f),
            fy=float(f),
            cx=(s - 1) / 2,
            cy=(s - 1) / 2,
            width=s,
            height=s,
            attempts=attempt + 1,
        )
        return {
            "rgb": rgb_out,
            "depth": depth,
            "stereo_mm": stereo_to_mm(stereo),
            "mask": target_mask,
            "instances": instances,
            "grasps": grasps,
            "camera": info,
        }
    raise RuntimeError(
        f"{target.object_id}: no valid cluttered view with a grasp in {cfg.max_attempts} attempts"
    )


def write_hard(out: Path, index: int, spec: ObjectSpec, result: dict) -> None:
    import json

    from ..grasp import format_jacquard_grasps

    folder = out / spec.object_id
    folder.mkdir(parents=True, exist_ok=True)
    prefix = folder / f"{index:05d}_{spec.object_id}_"
    cv2.imwrite(f"{prefix}RGB.png", cv2.cvtColor(result["rgb"], cv2.COLOR_RGB2BGR))
    cv2.imwrite(f"{prefix}perfect_depth.tiff", result["depth"])
    cv2.imwrite(f"{prefix}stereo_depth.tiff", result["stereo_mm"])
    cv2.imwrite(f"{prefix}mask.png", result["mask"].astype(np.uint8) * 255)
    cv2.imwrite(f"{prefix}instances.png", result["instances"])
    Path(f"{prefix}grasps.txt").write_text(format_jacquard_grasps(result["grasps"]))
    camera = dict(result["camera"], object=spec.object_id, family=spec.family, heldout=spec.heldout)
    Path(f"{prefix}camera.json").write_text(json.dumps(camera, indent=1))
