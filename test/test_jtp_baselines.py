"""Table 4 baselines (A*, RRT, RRT*) and the kinematic visibility simulation."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_eval.baselines import ArmValidity, densify, grid_distance, plan_baseline
from grasp_eval.kinematic_sim import evaluate_path, in_view, run_ours
from jtp_planner.kinematics import ArmKinematics, GraspPose
from quadruped_grasp import names
from quadruped_grasp.robot_model import ARM_HOME

TABLE_Z = -0.35


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics()


@pytest.fixture(scope="module")
def problem(kin):
    start = np.array([ARM_HOME[j] for j in names.ARM_JOINTS])
    grasp = GraspPose.top_down(0.75, 0.2, TABLE_Z, roll=0.3)
    goal = kin.solve_ik(grasp, seed=start).theta
    return start, grasp, goal, ArmValidity(floor_z=TABLE_Z - 0.06)


def test_validity_model_rejects_the_floor_and_the_torso(kin, problem):
    start, _, goal, validity = problem
    assert validity.valid(kin, np.array([start, goal])).all()
    below = kin.solve_ik(GraspPose.top_down(0.75, 0.2, TABLE_Z - 0.2), seed=start).theta
    assert not validity.valid(kin, below)[0]
    # Arm turned backwards with the shoulder pitched down: the elbow is inside the torso.
    into_torso = np.array([2.9, -0.6, 0.0, 0.0, 0.0])
    elbow = validity.points(kin, into_torso)[0, 0]
    assert elbow[0] < 0.0 and elbow[2] < 0.0
    assert kin.within_limits(into_torso) and not validity.valid(kin, into_torso)[0]


def test_grid_distance_is_the_octile_generalisation():
    assert grid_distance(np.array([3.0, 0, 0, 0, 0]))[0] == pytest.approx(3.0)
    assert grid_distance(np.array([2.0, 2, 0, 0, 0]))[0] == pytest.approx(2 * np.sqrt(2))
    assert grid_distance(np.array([3.0, 1, 0, 0, 0]))[0] == pytest.approx(2 + np.sqrt(2))


@pytest.mark.parametrize("name", ["astar", "rrt", "rrtstar"])
def test_baselines_find_valid_paths_to_the_goal(kin, problem, name):
    start, _, goal, validity = problem
    path = plan_baseline(kin, validity, start, goal, name, seed=1)
    assert path[0] == pytest.approx(start) and path[-1] == pytest.approx(goal)
    dense = densify(path, 0.02)
    assert np.abs(np.diff(dense, axis=0)).max() <= 0.02 + 1e-12
    assert validity.valid(kin, dense).all()


def test_rrtstar_shortens_the_rrt_path(kin, problem):
    start, _, goal, validity = problem
    length = {
        n: np.linalg.norm(
            np.diff(plan_baseline(kin, validity, start, goal, n, 3), axis=0), axis=1
        ).sum()
        for n in ("rrt", "rrtstar")
    }
    assert length["rrtstar"] <= length["rrt"] + 1e-9
    assert length["rrtstar"] >= np.linalg.norm(goal - start) - 1e-9


def test_visibility_ratio_is_t_in_over_t(kin, problem):
    start, grasp, goal, validity = problem
    straight = np.array([start, goal])
    (res,) = evaluate_path(kin, "line", straight, grasp, [90.0], validity)
    assert 0.0 < res.ratio < 1.0  # the last stretch is blind (camera 0.15 m off the axis)
    assert res.time_in_view == pytest.approx(res.ratio * res.duration)
    (wide,) = evaluate_path(kin, "line", straight, grasp, [179.0], validity)
    assert wide.ratio >= res.ratio
    assert in_view(kin, start, grasp.position, 60.0)


def test_our_episode_reaches_the_grasp(kin, problem):
    start, grasp, _, validity = problem
    res = run_ours(kin, start, grasp, 90.0, validity)
    assert res.reached and res.final_error < 1e-3
    assert 0.0 < res.ratio <= 1.0 and res.invalid_time == 0.0
