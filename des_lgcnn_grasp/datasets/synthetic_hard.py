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

from dataclasses import dataclass, field

import cv2
import numpy as np

from quadruped_grasp.camera import focal_length_px
from quadruped_grasp.depth_sensor import draw_misregistration, simulate_stereo_depth

from .labels import SurfaceCheckConfig, antipodal_grasps, check_grasps_on_surface
from .scene import (
    OBJECT_TEXTURES,
    TABLE_TEXTURES,
    MjcfScene,
    add_parts,
    add_surface_textures,
    camera_quat,
    fmt,
    headless_gl,
    instance_map,
    light_direction,
    render_views,
)
from .shapes import ObjectSpec, Part, footprint_polygons
from .textures import hsv_rgba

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


def _scene(
    placed: list, size: int, rng: np.random.Generator, cfg: HardSceneConfig
) -> tuple[str, dict[str, bytes], dict]:
    """MJCF of the scene, its texture assets and the scene parameters."""
    scene = MjcfScene(
        "synthetic_grasp_clutter", size, size, shadow_size=1024, zfar="20", radians=True
    )
    assets = add_surface_textures(scene, rng)

    def material(name: str, textures, prefix: str, repeat) -> str:
        t = textures[int(rng.integers(len(textures)))]
        rgba = hsv_rgba(rng, v=(0.75, 1.0)) if t == "camo" else hsv_rgba(rng)
        tex = {} if t == "flat" else {"texture": f"{prefix}{t}", "texrepeat": repeat}
        if prefix == "o_" and t != "flat":
            tex["texuniform"] = "true"
        specular, shininess = rng.uniform(0, 0.5), rng.uniform(0, 0.8)
        scene.material(
            name,
            rgba=fmt(rgba, ".3f"),
            specular=f"{specular:.3f}",
            shininess=f"{shininess:.3f}",
            **tex,
        )
        return t

    scene.geom("floor", type="plane", size="6 6 0.1", pos="0 0 -0.75", material="floor")
    frame = scene.body("table_frame")  # the table's tilt, drawn below, is its pose
    info_objects = []
    for k, (spec, yaw, xy) in enumerate(placed):
        tex_names = []
        for g in (0, 1):
            rep = f"{rng.uniform(2, 12):.2f} {rng.uniform(2, 12):.2f}"
            tex_names.append(material(f"o{k}_g{g}", OBJECT_TEXTURES, "o_", rep))
        body = scene.body(
            f"obj{k}", frame, pos=f"{xy[0]:.5f} {xy[1]:.5f} 0", euler=f"0 0 {yaw:.5f}"
        )
        add_parts(scene, body, spec.parts, f"o{k}_p{{j}}", f"o{k}_g{{group}}")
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
    ttex = material(
        "table", TABLE_TEXTURES, "t_", f"{rng.uniform(2, 10):.2f} {rng.uniform(2, 10):.2f}"
    )
    material("floor", TABLE_TEXTURES, "t_", "8 8")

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
        material("bin", OBJECT_TEXTURES, "o_", "4 4")
        walls = [
            ("w0", (cx, blo[1] + wt, wh), (hx, wt, wh)),
            ("w1", (cx, bhi[1] - wt, wh), (hx, wt, wh)),
            ("w2", (blo[0] + wt, cy, wh), (wt, hy, wh)),
            ("w3", (bhi[0] - wt, cy, wh), (wt, hy, wh)),
        ]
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
    scene.geom(
        "table", frame, type="box", size=fmt(t_half, ".3f"), pos=fmt(t_pos, ".3f"), material="table"
    )
    for name, pos, size_ in walls:
        scene.geom(
            f"bin_{name}",
            frame,
            type="box",
            size=fmt(size_, ".3f"),
            pos=fmt(pos, ".3f"),
            material="bin",
        )
    tilt_info = 0.0
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    if rng.random() < cfg.table_tilt_p:
        tilt_info = float(rng.uniform(*cfg.table_tilt_deg))
        ax = rng.uniform(-np.pi, np.pi)
        half_a = np.deg2rad(tilt_info) / 2
        quat = np.array(
            [np.cos(half_a), np.sin(half_a) * np.cos(ax), np.sin(half_a) * np.sin(ax), 0.0]
        )
    frame.set("quat", fmt(quat, ".3f"))
    n_lights = int(rng.integers(1, 4))
    for i in range(n_lights):
        elev, azim = rng.uniform(np.deg2rad(35), np.pi / 2), rng.uniform(-np.pi, np.pi)
        diff = rng.uniform(0.25, 0.8) * rng.uniform(0.85, 1.0, 3)
        scene.light(
            f"l{i}",
            directional="true",
            castshadow="true" if i == 0 else "false",
            pos="0 0 3",
            dir=fmt(light_direction(elev, azim), ".3f"),
            diffuse=fmt(diff, ".3f"),
        )
    amb, hdif = rng.uniform(0.1, 0.4), rng.uniform(0.1, 0.4)
    scene.headlight(ambient=fmt([amb] * 3, ".3f"), diffuse=fmt([hdif] * 3, ".3f"))
    scene.camera("cam", pos="0 0 1", fovy="45")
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
    return scene.xml(), assets, info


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
    """One cluttered view around ``target`` (neighbours from ``pool``); see the module docs.
    ``cfg`` is the :class:`.synthetic.SyntheticConfig`."""
    headless_gl()
    import mujoco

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
        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "cam")
        pos_w = rot @ pos_t
        model.cam_pos[cam] = pos_w
        model.cam_quat[cam] = camera_quat(rot @ (aim - pos_t), rng.uniform(-np.pi, np.pi))
        model.cam_fovy[cam] = np.rad2deg(fovy)
        geom_obj = np.full(model.ngeom, -1, np.int32)
        for k, (spec, _, _) in enumerate(placed):
            for j in range(len(spec.parts)):
                geom_obj[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"o{k}_p{j}")] = k
        for w in range(4):
            gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"bin_w{w}")
            if gid >= 0:
                geom_obj[gid] = 254
        renderer = mujoco.Renderer(model, s, s)
        try:
            rgb, depth, geom_ids = render_views(renderer, model, data, "cam")
        finally:
            renderer.close()
        inst = instance_map(geom_ids, geom_obj)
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
