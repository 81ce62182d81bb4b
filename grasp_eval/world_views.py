"""Held-out views of the project's own world (models/robot/world.xml) for the detector.

The detector trains on randomised scenes (``des_lgcnn_grasp.yolo.data``); this renders the
simulation itself, as the scenarios lay it out, to check that it transfers. It lives in the
harness because it drives the simulator; perception never imports it.

    python -m grasp_eval.world_views --out DIR --n 100 --seed 2000 [--distractors 3]
    python -m des_lgcnn_grasp.yolo.cli eval --model models/nets/yolo_supply.onnx --data DIR
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import mujoco
import numpy as np

from des_lgcnn_grasp.yolo.data import Scene, SceneConfig, boxes_from_segmentation, write_dataset
from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.cli_common import add_options
from quadruped_grasp.world_model import SORTING_BOX_BODY, TARGET_BODY
from sim_bridge.scenarios import make_scenario
from sim_bridge.simulation import Simulation

WORLD_SCENARIOS = ("static", "dts", "dbs", "dtbs")


# The world's bodies with a detector class, in instance order, and their class ids.
DISTRACTOR_CLASSES = {
    "distractor_toolbox": 2,
    "distractor_bottle": 3,
    "distractor_ball": 4,
    "distractor_crate": 5,
}
LABELLED_BODIES = ((TARGET_BODY, 0), (SORTING_BOX_BODY, 1), *DISTRACTOR_CLASSES.items())


def render_world_views(
    n_images: int, seed: int, config: SceneConfig | None = None, distractors: int = 0
):
    """Scenes of the simulation itself: the robot, the bag and the sorting box as placed by the
    scenarios (static/dts/dbs/dtbs), with ``distractors`` of the world's distractors behind the
    bag, seen from a free camera where the wrist camera would be while approaching (on the
    robot's side, 0.4-1.2 m above the bag, 40-90 degrees down).

    Yields :class:`Scene` with the labels of every visible labelled body (``supply_bag``,
    ``sorting_box`` and the distractors' toolbox, bottle, ball, crate) from segmentation. A
    domain check: the detector never trains on this world.
    """
    cfg = config or SceneConfig()
    rng = np.random.default_rng(seed)
    sim = Simulation()
    m = sim.model
    m.vis.global_.fovy = cfg.fovy_deg
    geom_label = np.full(m.ngeom, -1, dtype=np.int64)  # instance index per geom
    for k, (body, _) in enumerate(LABELLED_BODIES):
        geom_label[m.geom_bodyid == m.body(body).id] = k
    bodies = np.array([b for b, _ in LABELLED_BODIES])
    classes = np.array([c for _, c in LABELLED_BODIES])
    renderer = mujoco.Renderer(m, cfg.height, cfg.width)
    flags = renderer.scene.flags  # as Simulation.render_camera renders the wrist camera
    flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    try:
        for _ in range(n_images):
            name = WORLD_SCENARIOS[rng.integers(len(WORLD_SCENARIOS))]
            sim.reset(make_scenario(name, int(rng.integers(1 << 30)), distractors).layout)
            target, _ = sim.target_pose()
            height = rng.uniform(*cfg.camera_height_m)
            pitch = rng.uniform(*cfg.pitch_deg)
            camera.lookat[:] = target + [*rng.normal(0, 0.06, 2), 0]
            camera.distance = height / math.sin(math.radians(pitch))
            camera.azimuth = rng.uniform(-50, 50)  # looking away from the robot (+x)
            camera.elevation = -pitch
            flags[mujoco.mjtRndFlag.mjRND_SHADOW] = rng.random() < cfg.shadow_prob
            renderer.update_scene(sim.data, camera=camera)
            rgb = renderer.render().copy()
            renderer.enable_segmentation_rendering()
            renderer.update_scene(sim.data, camera=camera)
            seg = renderer.render()
            renderer.disable_segmentation_rendering()
            geom_ids = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
            boxes, counts = boxes_from_segmentation(geom_ids, geom_label, len(bodies))
            keep = counts >= cfg.min_visible_px
            k = PinholeIntrinsics.from_vertical_fov(cfg.fovy_deg, cfg.width, cfg.height)
            yield Scene(
                rgb=rgb,
                boxes_xyxy=boxes[keep],
                class_ids=classes[keep],
                visible_px=counts[keep],
                instance_names=tuple(bodies[keep]),
                camera_pos=np.array(camera.lookat),
                camera_mat=np.eye(3),
                intrinsics=(k.fx, k.fy, k.cx, k.cy),
            )
    finally:
        renderer.close()
        sim.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--n", type=int, required=True)
    add_options(parser, seed=0, quiet=False)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument(
        "--distractors",
        type=int,
        default=0,
        metavar="N",
        help="place N of the world's distractors behind the bag (0-4)",
    )
    args = parser.parse_args(argv)

    def scenes(n, seed, config):
        return render_world_views(n, seed, config, args.distractors)

    summary = write_dataset(
        args.out,
        args.n,
        args.seed,
        SceneConfig(width=args.width, height=args.height),
        progress=not args.quiet,
        scenes=scenes,
        source=f"world.xml scenarios, {args.distractors} distractors",
    )
    print(json.dumps({k: v for k, v in summary.items() if k != "config"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
