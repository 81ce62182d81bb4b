"""Baseline joint-space planners of Table 4: A* on a joint grid, RRT and RRT* (OMPL).

They plan a collision-free joint path from the current joints to the same IK goal as ours and
optimise path length only (A*: grid path cost with a Euclidean heuristic; RRT: none, the
first path found; RRT*: path length, asymptotically optimal) -- none of them looks at the
target. They share the state validity below (joint limits, the arm above the support surface
of the target and out of the torso) and, in the benchmark, the time law of our planner, so
Table 4 compares paths and nothing else.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from dataclasses import dataclass

import numpy as np

from jtp_planner.kinematics import ArmKinematics


@dataclass(frozen=True)
class ArmValidity:
    """Collision model for the kinematic benchmark: a few points along the arm.

    Points: the elbow, the wrist, the tool point and the camera (closed form, vectorised).
    Invalid: outside the joint limits, below ``floor_z`` (the target's support surface in
    {O_0}), or inside the torso box (torso top at z = 0 of {O_0}, front edge at ``torso_front``).
    """

    floor_z: float
    torso_front: float = 0.21
    torso_half_width: float = 0.20
    clearance: float = 0.02

    def points(self, kin: ArmKinematics, theta: np.ndarray) -> np.ndarray:
        g = kin.geometry
        t = np.atleast_2d(theta)
        c1, s1 = np.cos(t[:, 0]), np.sin(t[:, 0])
        a, b = t[:, 1], t[:, 1] + t[:, 2]
        elbow_r, elbow_z = g.a2 * np.cos(a), g.d1 + g.a2 * np.sin(a)
        wrist_r, wrist_z = elbow_r + g.a3 * np.cos(b), elbow_z + g.a3 * np.sin(b)
        elbow = np.stack([c1 * elbow_r, s1 * elbow_r, elbow_z], axis=-1)
        wrist = np.stack([c1 * wrist_r, s1 * wrist_r, wrist_z], axis=-1)
        return np.stack([elbow, wrist, kin.tool_point(t), kin.camera_position(t)], axis=1)

    def valid(self, kin: ArmKinematics, theta: np.ndarray) -> np.ndarray:
        t = np.atleast_2d(theta)
        p = self.points(kin, t)
        above_floor = np.all(p[..., 2] >= self.floor_z + self.clearance, axis=1)
        in_torso = (
            (p[..., 0] <= self.torso_front + self.clearance)
            & (np.abs(p[..., 1]) <= self.torso_half_width + self.clearance)
            & (p[..., 2] <= self.clearance)
        )
        return kin.within_limits(t) & above_floor & ~np.any(in_torso, axis=1)


class PlannerFailure(Exception):
    """A baseline found no path (message says why)."""


def densify(path: np.ndarray, max_step: float) -> np.ndarray:
    """Insert points so no joint moves more than ``max_step`` between consecutive rows."""
    out = [path[0]]
    for a, b in itertools.pairwise(path):
        n = max(1, math.ceil(np.abs(b - a).max() / max_step))
        out.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    return np.array(out)


def _segment_valid(kin, validity, a, b, step: float) -> bool:
    pts = densify(np.array([a, b]), step)
    return bool(np.all(validity.valid(kin, pts)))


# --- A* on a joint grid -----------------------------------------------------------------------
@dataclass(frozen=True)
class AStarConfig:
    resolution: float = 0.1  # rad, grid spacing in every joint
    max_expansions: int = 20000
    check_step: float = 0.05  # rad, edge collision checking


def grid_distance(delta: np.ndarray) -> np.ndarray:
    """Shortest path length on a free 3^n - 1 neighbour grid (n-D octile distance).

    With |delta| sorted d_1 >= ... >= d_n, the path moves i axes at once for d_i - d_(i+1)
    steps of length sqrt(i): an exact, hence admissible and consistent, A* heuristic.
    """
    d = -np.sort(-np.abs(np.atleast_2d(delta)), axis=1)
    nxt = np.concatenate([d[:, 1:], np.zeros((len(d), 1))], axis=1)
    return ((d - nxt) * np.sqrt(np.arange(1, d.shape[1] + 1))).sum(axis=1)


def astar(kin, validity, start, goal, config: AStarConfig = AStarConfig()) -> np.ndarray:
    """A* over the grid {start + k * resolution}, 3^5 - 1 neighbours, Euclidean edge cost.

    Heuristic: the grid (octile) distance to the goal; ties go to the deeper node. The goal
    (off grid) is connected from the first expanded node within one cell of it.
    """
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    res = config.resolution
    n = len(start)
    steps = np.array(list(itertools.product((-1, 0, 1), repeat=n)))
    steps = steps[np.any(steps != 0, axis=1)]
    step_cost = np.linalg.norm(steps * res, axis=1)
    # Grid cells as integers: key = sum((index + offset) * base^i), index in [-offset, offset).
    offset = 1 << 10  # (2 * offset)^5 < 2^63
    powers = (2 * offset) ** np.arange(n, dtype=np.int64)

    def decode(key: int) -> np.ndarray:
        return (key // powers) % (2 * offset) - offset

    root = int(offset * powers.sum())
    g_cost = {root: 0.0}
    parent: dict[int, int | None] = {root: None}
    counter = itertools.count()
    heap = [(float(grid_distance(goal - start)[0]), 0.0, next(counter), root)]
    closed = set()
    expansions = 0
    while heap:
        _, _, _, key = heapq.heappop(heap)
        if key in closed:
            continue
        closed.add(key)
        idx = decode(key)
        q = start + idx * res
        if np.abs(goal - q).max() <= res + 1e-9 and _segment_valid(
            kin, validity, q, goal, config.check_step
        ):
            path = [goal]
            node = key
            while node is not None:
                path.append(start + decode(node) * res)
                node = parent[node]
            return np.array(path[::-1])
        expansions += 1
        if expansions > config.max_expansions:
            raise PlannerFailure(f"A*: no path within {config.max_expansions} expansions")
        nbrs = q + steps * res
        # Endpoints and the edge midpoint must be valid (cells are small).
        both = validity.valid(kin, np.vstack([nbrs, q + steps * res * 0.5]))
        ok = both[: len(steps)] & both[len(steps) :]
        h = grid_distance((goal - nbrs) / res) * res
        keys = ((idx + steps + offset) @ powers).tolist()
        base = g_cost[key]
        for i in np.flatnonzero(ok).tolist():
            k = keys[i]
            if k in closed:
                continue
            cand = base + step_cost[i]
            if cand < g_cost.get(k, math.inf):
                g_cost[k] = cand
                parent[k] = key
                heapq.heappush(heap, (cand + float(h[i]), -cand, next(counter), k))
    raise PlannerFailure("A*: the grid has no path to the goal")


# --- RRT / RRT* through OMPL ------------------------------------------------------------------
@dataclass(frozen=True)
class SamplingConfig:
    range: float | None = None  # rad, extension length (None: OMPL's default, 0.2 x extent)
    goal_bias: float = 0.05
    rrt_time_limit: float = 2.0  # s of planning for RRT (stops at the first solution)
    rrtstar_iterations: int = 5000  # RRT* stops after this many state checks (deterministic)
    rrtstar_time_limit: float = 5.0  # s, a hard cap on top
    check_resolution: float = 0.01  # fraction of the space extent per motion check


def ompl_plan(
    kin, validity, start, goal, algorithm: str, seed: int, config: SamplingConfig = SamplingConfig()
) -> np.ndarray:
    """Plan with OMPL's RRT or RRT* in the 5-D joint box; returns the path's states."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    if algorithm not in ("rrt", "rrtstar"):
        raise ValueError(f"unknown sampling planner '{algorithm}'")
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(seed) + 1)  # OMPL needs a seed > 0
    g = kin.geometry
    n = len(start)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(g.lower[i]))
        bounds.setHigh(i, float(g.upper[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    checks = [0]

    def is_valid(state) -> bool:
        checks[0] += 1
        return bool(validity.valid(kin, np.array([state[i] for i in range(n)]))[0])

    ss.setStateValidityChecker(is_valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(config.check_resolution)
    s, gl = space.allocState(), space.allocState()
    for i in range(n):
        s[i], gl[i] = float(start[i]), float(goal[i])
    ss.setStartAndGoalStates(s, gl)
    if algorithm == "rrt":
        planner = og.RRT(si)
    else:
        ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        planner = og.RRTstar(si)
    if config.range is not None:
        planner.setRange(config.range)
    planner.setGoalBias(config.goal_bias)
    ss.setPlanner(planner)
    if algorithm == "rrt":
        status = ss.solve(config.rrt_time_limit)  # returns at the first solution
    else:
        budget = config.rrtstar_iterations
        deadline = time.perf_counter() + config.rrtstar_time_limit
        ptc = ob.PlannerTerminationCondition(
            lambda: checks[0] >= budget or time.perf_counter() > deadline
        )
        status = ss.solve(ptc)
    if not ss.haveExactSolutionPath():
        raise PlannerFailure(f"{algorithm}: no exact solution ({status})")
    path = ss.getSolutionPath()
    return np.array([[path.getState(k)[i] for i in range(n)] for k in range(path.getStateCount())])


def plan_baseline(kin, validity, start, goal, name: str, seed: int) -> np.ndarray:
    """Joint path (rows) from ``start`` to ``goal`` by baseline ``name``."""
    if name == "astar":
        return astar(kin, validity, start, goal)
    if name in ("rrt", "rrtstar"):
        return ompl_plan(kin, validity, start, goal, name, seed)
    raise ValueError(f"unknown baseline '{name}'")
