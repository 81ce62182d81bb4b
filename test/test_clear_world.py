"""The clear world and layout (issue 33): world_clear.xml is what sim_bridge.clear_world writes,
every seed's layout is a valid floor of bags and distractors, the simulator builds and places it
(the bags rest where they were put, the drop box stands at its pose), and gdc reports every bag
of a rendered frame of it with the shipped nets."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from quadruped_grasp.world_model import (
    CLEAR_FLOOR_HALF_M,
    DROP_BOX_BODY,
    DROP_BOX_HALF_SIZE,
    DROP_BOX_XY_YAW,
    TARGET_BODY,
    distractor_geometry,
    supply_bag_body,
    target_half_height,
    target_half_size,
)
from sim_bridge.clear_world import main as clear_world_main
from sim_bridge.scenarios import (
    CLEAR_ROBOT_CLEARANCE_M,
    DISTRACTOR_GAP_M,
    SCENARIOS,
    make_scenario,
)
from sim_bridge.simulation import SimConfig, Simulation

BAG_RADIUS = float(np.hypot(*target_half_size()[:2]))


def test_the_committed_clear_world_is_what_the_generator_writes():
    assert clear_world_main(["--check"]) == 0


def objects(layout) -> list[tuple[str, float, float, float]]:
    """(kind, x, y, radius) of everything the layout puts on the floor."""
    tx, ty = layout.target_xyz_yaw[:2]
    out = [("bag", tx, ty, BAG_RADIUS)]
    out += [("bag", x, y, BAG_RADIUS) for x, y, _ in layout.bags]
    geometry = distractor_geometry()
    out += [(body, x, y, geometry[body][1]) for body, x, y, _ in layout.distractors]
    return out


@pytest.mark.parametrize("seed", range(20))
def test_every_seed_lays_out_a_floor_of_bags_and_distractors_clear_of_each_other(seed):
    assert "clear" in SCENARIOS
    scenario = make_scenario("clear", seed)
    layout = scenario.layout
    assert scenario.world.endswith("world_clear.xml")
    placed = objects(layout)
    assert 3 <= sum(kind == "bag" for kind, *_ in placed) <= 5
    assert 2 <= len(layout.distractors) <= 4 and len({d[0] for d in layout.distractors}) == len(
        layout.distractors
    )
    bx, by, _ = DROP_BOX_XY_YAW
    box_radius = math.hypot(*DROP_BOX_HALF_SIZE[:2])
    for i, (kind, x, y, r) in enumerate(placed):
        assert abs(x) <= CLEAR_FLOOR_HALF_M - r and abs(y) <= CLEAR_FLOOR_HALF_M - r, kind
        assert math.hypot(x, y) >= CLEAR_ROBOT_CLEARANCE_M + r
        assert math.hypot(x - bx, y - by) >= box_radius + r + DISTRACTOR_GAP_M
        for other, ox, oy, orad in placed[i + 1 :]:
            assert math.hypot(x - ox, y - oy) >= r + orad + DISTRACTOR_GAP_M, (kind, other)
    assert make_scenario("clear", seed).layout == layout  # the seed fixes it


def test_some_bags_lie_outside_the_first_view():
    """The camera's first view is the ground ahead (about +-35 deg): over the seeds, bags lie
    beside and behind the robot too, so clearing has to search."""
    bearings = [
        math.degrees(math.atan2(y, x))
        for seed in range(20)
        for kind, x, y, _ in objects(make_scenario("clear", seed).layout)
        if kind == "bag"
    ]
    assert sum(abs(b) <= 35.0 for b in bearings) >= 5
    assert sum(abs(b) > 90.0 for b in bearings) >= 5


def test_the_simulator_builds_the_clear_world_and_places_every_bag():
    scenario = make_scenario("clear", 3)
    sim = Simulation(SimConfig(), scenario.world)
    try:
        sim.reset(scenario.layout)
        for _ in range(100):  # 0.5 s: everything settles where it was put
            sim.step_control()
        bags = [scenario.layout.target_xyz_yaw[:2], *(b[:2] for b in scenario.layout.bags)]
        for k, (x, y) in enumerate(bags):
            position, _ = sim.body_pose(supply_bag_body(k))
            assert np.hypot(position[0] - x, position[1] - y) < 0.01, k
            assert abs(position[2] - target_half_height()) < 0.01, k
        parked, _ = sim.body_pose(supply_bag_body(len(bags)))  # an unused one stays parked
        assert parked[0] < -4.0
        box, _ = sim.body_pose(DROP_BOX_BODY)
        np.testing.assert_allclose(box[:2], DROP_BOX_XY_YAW[:2])
        base, _ = sim.base_pose()
        assert base[2] > 0.4  # the robot stands
    finally:
        sim.close()
    # the standard world has no room for more bags
    standard = Simulation(SimConfig())
    try:
        with pytest.raises(ValueError, match="clear world"):
            standard.reset(scenario.layout)
    finally:
        standard.close()


def test_gdc_reports_every_bag_of_a_rendered_clear_world_frame():
    """Three bags on the ground in front of the robot and a distractor beside them: the shipped
    detector's whole-frame search reports the three bags, each located within a few cm of its
    true place, and not the distractor."""
    from des_lgcnn_grasp.runtime.config import GdcNodeConfig
    from des_lgcnn_grasp.runtime.controller import CameraFrame, GraspDetectionController
    from des_lgcnn_grasp.runtime.detector import Detector, DetectorConfig
    from des_lgcnn_grasp.runtime.inference import GraspPredictor
    from des_lgcnn_grasp.runtime.pipeline import GdcPipeline
    from quadruped_grasp.robot_model import RobotModel, resolve_model_path

    scenario = make_scenario("clear", 0)
    bags = ((1.25, -0.4, 0.3), (1.65, 0.0, -0.5))
    layout = replace(
        scenario.layout,
        target_xyz_yaw=(1.2, 0.35, target_half_height(), 1.2),
        bags=bags,
        distractors=(("distractor_bottle", 1.3, 0.0, 0.0),),
    )
    sim = Simulation(SimConfig(), scenario.world)
    try:
        sim.reset(layout)
        frame = sim.render_camera()
        state = sim.joint_state()
        truth = [sim.body_pose(supply_bag_body(k))[0] for k in range(3)]
        assert np.allclose(sim.body_pose(TARGET_BODY)[0], truth[0])
    finally:
        sim.close()
    cfg = GdcNodeConfig()
    detector = Detector.from_files(
        resolve_model_path(cfg.detector_model),
        resolve_model_path(cfg.detector_classes),
        DetectorConfig(num_threads=1),
    )
    predictor = GraspPredictor(resolve_model_path(cfg.grasp_model), threads=1)
    robot = RobotModel()
    pipeline = GdcPipeline(detector, predictor, robot, cfg.pipeline)
    c = GraspDetectionController(pipeline, cfg, detector.names)
    c.on_joint_state(frame.time, list(state.names), list(state.position), [])
    k = frame.intrinsics
    size = (k.width, k.height)
    camera = CameraFrame(frame.time, size, size, size, lambda: (frame.rgb, frame.depth_m, k))
    result = c.process(camera)
    assert result.seen is not None and len(result.seen) == 3, result.message
    assert {o.detection.class_name for o in result.seen} == {"supply_bag"}
    # in the world's axes: the base stands at the origin, facing +x (the layout's start)
    joints = dict(zip(state.names, state.position, strict=True))
    base_T_arm = robot.relative_pose(robot.neutral(), "base_link", "arm_base_link")
    base_T_opt = base_T_arm * pipeline.arm_T_optical(joints)
    seen = [np.asarray(base_T_opt.act(o.point_optical)) for o in result.seen]
    for p in truth:  # the seen surface's centre: within a few cm of the bag's
        assert min(math.hypot(p[0] - q[0], p[1] - q[1]) for q in seen) < 0.08, (p, seen)
