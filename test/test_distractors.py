"""Distractors (issue 16 item 5): objects of the detector's other classes behind the target."""

from __future__ import annotations

import numpy as np
import pytest

from quadruped_grasp.world_model import distractor_geometry
from sim_bridge.scenarios import DISTRACTOR_GAP_M, MAX_DISTRACTORS, SCENARIOS, make_scenario
from sim_bridge.simulation import SimConfig, Simulation


def test_distractors_are_placed_behind_the_target_clear_of_each_other():
    geometry = distractor_geometry()
    assert len(geometry) == MAX_DISTRACTORS
    for name in SCENARIOS[:4]:
        for seed in range(5):
            plain = make_scenario(name, seed)
            layout = make_scenario(name, seed, MAX_DISTRACTORS).layout
            assert plain.layout.distractors == () and make_scenario(name, seed, 0) == plain
            # the same world otherwise: target, box and drag are those without distractors
            assert layout.target_xyz_yaw == plain.layout.target_xyz_yaw
            assert make_scenario(name, seed, 2).drag == plain.drag
            bodies = [d[0] for d in layout.distractors]
            assert sorted(bodies) == sorted(geometry)
            far_edge = plain.layout.target_xyz_yaw[0] + 0.14
            for i, (body, x, y, _) in enumerate(layout.distractors):
                assert x - geometry[body][1] > far_edge  # beyond the target, seen from the robot
                for other, ox, oy, _ in layout.distractors[i + 1 :]:
                    gap = np.hypot(x - ox, y - oy) - geometry[body][1] - geometry[other][1]
                    assert gap >= DISTRACTOR_GAP_M - 1e-9
    assert make_scenario("idle", 0, 3).layout.distractors == ()
    with pytest.raises(ValueError, match="distractors"):
        make_scenario("static", 0, MAX_DISTRACTORS + 1)


def test_distractors_rest_on_the_ground_where_they_are_placed():
    sim = Simulation(SimConfig(depth_noise="off"))
    try:
        scenario = make_scenario("dbs", 4, 3)
        sim.reset(scenario.layout)
        geometry = distractor_geometry()
        for _ in range(100):  # 0.5 s, no commands: the drives hold the robot
            sim.step_control()
        for body, x, y, _ in scenario.layout.distractors:
            pos = sim.data.body(body).xpos
            np.testing.assert_allclose(pos, [x, y, geometry[body][0]], atol=0.01)
        parked = set(geometry) - {d[0] for d in scenario.layout.distractors}
        for body in parked:  # left where the world parks them, far behind the robot
            assert sim.data.body(body).xpos[0] < -3.0
        bad = scenario.layout.__class__(distractors=(("distractor_piano", 1.0, 0.0, 0.0),))
        with pytest.raises(ValueError, match="unknown distractor"):
            sim.reset(bad)
    finally:
        sim.close()
