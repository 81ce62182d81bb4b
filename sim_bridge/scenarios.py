"""Scenario layouts of the paper's experiments (section 4.4) for the simulated world.

- ``static``: the bag on the (still) sorting box in front of the robot.
- ``dts``:  dynamic target scenario — the bag rides on the wheeled sorting box, which a scripted
  force drags sideways across the arm's workspace; the robot's base stays still.
- ``dbs``:  dynamic base scenario — the bag lies on the ground below the arm's dexterous
  workspace, so the body has to squat.
- ``dtbs``: both — the bag lies on the ground and is dragged by a scripted force (a person
  pulling it), so the body squats while the arm follows a moving target.
- ``far``: (issue 18) the bag on the ground 1.2-3 m from the robot, up to 40 deg to the side,
  any yaw: the robot walks to it (and, when it is out of view, first looks for it).
- ``far-dtbs``: ``far``, and the bag is dragged away from the robot (within 45 deg of straight
  away, 0.02-0.04 m/s, slower than the crawl) while the robot walks to it.
- ``reach``: (issue 18, item 1) the bag on the ground straight ahead 15-25 cm beyond what the
  arm reaches with the squat (1.58-1.68 m from the base origin; the arm with the squat reaches
  a bag 1.43 m away): the torso leans over its planted feet to grasp it
  (``jtp_planner.whole_body``).
- ``idle``: nothing in reach (the bag is parked far away); used by controller tests.
- ``clear``: (issue 33) the clear world (``models/robot/world_clear.xml``,
  :mod:`sim_bridge.clear_world`): 3-5 supply bags and 2-4 distractors of the other classes at
  random poses on a 4 x 4 m floor round the robot (more than ``CLEAR_ROBOT_CLEARANCE_M`` from
  its start, so some lie outside the first view, behind or beside it), each clear of the others
  and of the drop box, which stands at its known pose (``world_model.DROP_BOX_XY_YAW``).

Per seed: target start, drag direction, speed and start time. ``distractors`` (0-4) puts that
many objects of the detector's other classes (toolbox, bottle, ball, crate; which ones and where
from the seed) on the ground behind the target, out of the robot's way and of the drag's path,
each clear of the others; without them the layouts are those of before (their draws come from a
stream of their own).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from quadruped_grasp.world_model import (
    CLEAR_FLOOR_HALF_M,
    DROP_BOX_HALF_SIZE,
    DROP_BOX_XY_YAW,
    MAX_CLEAR_BAGS,
    SORTING_BOX_BODY,
    TARGET_BODY,
    distractor_geometry,
    sorting_box_top,
    supply_bag_body,
    target_half_height,
    target_half_size,
)
from sim_bridge.clear_world import clear_world_path
from sim_bridge.simulation import Simulation, WorldLayout

SCENARIOS = ("static", "dts", "dbs", "dtbs", "far", "far-dtbs", "reach", "idle", "clear")
FAR_SCENARIOS = ("far", "far-dtbs")  # the robot walks: jtp scans when it sees nothing
BAG_HALF_HEIGHT = target_half_height()
# the arm with the squat reaches a bag on the ground 1.43 m ahead of the base origin
# (test_whole_body checks it); ``reach`` puts it 15-25 cm further
SQUAT_REACH_M = 1.43
REACH_RANGE_M = (SQUAT_REACH_M + 0.15, SQUAT_REACH_M + 0.25)


@dataclass(frozen=True)
class DragScript:
    """Velocity-tracking horizontal force: F = gain * (v_ref(t) - v) + friction feed-forward."""

    body: str
    direction_xy: tuple[float, float]
    speed: float  # m/s
    start_s: float
    duration_s: float
    gain: float  # N / (m/s)
    friction_feedforward: float = 0.0  # N along the motion, to break static friction

    def reference_velocity(self, t: float) -> np.ndarray:
        if not self.start_s <= t < self.start_s + self.duration_s:
            return np.zeros(2)
        # smooth start and stop over 0.5 s each
        ramp = min(1.0, (t - self.start_s) / 0.5, (self.start_s + self.duration_s - t) / 0.5)
        return self.speed * ramp * np.asarray(self.direction_xy)


@dataclass(frozen=True)
class Scenario:
    name: str
    seed: int
    layout: WorldLayout
    drag: DragScript | None = None
    world: str | None = None  # the MJCF the layout needs (None: world.xml)

    def apply(self, sim: Simulation) -> None:
        """Per-control-step hook: the scripted drag force (and nothing else)."""
        if self.drag is None:
            return
        drag = self.drag
        force = np.zeros(3)
        # Drag, then brake for a second (the person stops the box), then let go.
        if drag.start_s <= sim.time < drag.start_s + drag.duration_s + 1.0:
            bid = sim.model.body(drag.body).id
            dof = int(sim.model.jnt_dofadr[sim.model.body_jntadr[bid]])
            v_xy = sim.data.qvel[dof : dof + 2]  # free joint: world-frame linear velocity
            v_ref = drag.reference_velocity(sim.time)
            force[:2] = drag.gain * (v_ref - v_xy)
            if np.any(v_ref):
                force[:2] += drag.friction_feedforward * np.asarray(drag.direction_xy)
        sim.apply_body_force(drag.body, force)


MAX_DISTRACTORS = 4
DISTRACTOR_GAP_M = 0.06  # clearance between a distractor and anything else on the ground
SORTING_BOX_HALF_XY = (0.3, 0.22)


def make_scenario(name: str, seed: int = 0, distractors: int = 0) -> Scenario:
    """The layout (and drag script) of scenario ``name`` for ``seed``, with ``distractors``
    objects of other classes behind the target."""
    if not 0 <= distractors <= MAX_DISTRACTORS:
        raise ValueError(f"distractors must be 0..{MAX_DISTRACTORS}, got {distractors}")
    if name == "clear":
        return _clear_scenario(seed, distractors)
    scenario = _make_scenario(name, seed)
    if distractors == 0 or name == "idle":
        return scenario
    layout = scenario.layout
    x, y = layout.target_xyz_yaw[:2]
    if layout.sorting_box_xy_yaw is not None:  # the bag on the box: clear the box
        x, y = layout.sorting_box_xy_yaw[:2]
        back = SORTING_BOX_HALF_XY[0]
    else:
        back = float(np.hypot(*target_half_size()[:2]))
    placed = _place_distractors(
        np.random.default_rng((seed, 101)), distractors, float(x + back), float(y)
    )
    return Scenario(scenario.name, seed, replace(layout, distractors=tuple(placed)), scenario.drag)


def _place_distractors(
    rng: np.random.Generator, n: int, behind_x: float, centre_y: float
) -> list[tuple[str, float, float, float]]:
    """``n`` distractors on the ground beyond ``behind_x`` (the far edge of what the target
    rests on, seen from the robot at the origin; up to 0.45 m further), within +-0.6 m of
    ``centre_y``, clear of each other by DISTRACTOR_GAP_M (the largest placed first; a crowded
    draw widens the area by half every 100 tries)."""
    geometry = distractor_geometry()
    chosen = [list(geometry)[i] for i in rng.permutation(len(geometry))[:n]]
    bodies = sorted(chosen, key=lambda b: -geometry[b][1])  # the largest first: they fit
    placed: list[tuple[str, float, float, float]] = []
    for body in bodies:
        r = geometry[body][1]
        for attempt in range(400):
            widen = 1.0 + 0.5 * (attempt // 100)  # a crowded draw spreads further out
            px = behind_x + DISTRACTOR_GAP_M + r + float(rng.uniform(0.0, 0.45 * widen))
            py = centre_y + float(rng.uniform(-0.6, 0.6) * widen)
            clear = all(
                np.hypot(px - qx, py - qy) >= r + geometry[other][1] + DISTRACTOR_GAP_M
                for other, qx, qy, _ in placed
            )
            if clear:
                placed.append((body, px, py, float(rng.uniform(-np.pi, np.pi))))
                break
        else:
            raise RuntimeError(f"no free spot for {body} behind the target")
    return placed


CLEAR_BAGS = (3, MAX_CLEAR_BAGS)
CLEAR_DISTRACTORS = (2, 4)
CLEAR_ROBOT_CLEARANCE_M = 0.9  # from the base origin: the legs and the arm's first swing


def _clear_scenario(seed: int, distractors: int = 0) -> Scenario:
    """The ``clear`` layout: bags and distractors (``distractors`` of them, 0: 2-4 by the seed)
    at random poses on the floor, each clear of the others, of the robot's start and of the
    drop box by DISTRACTOR_GAP_M; the largest placed first."""
    rng = np.random.default_rng((seed, 33))
    n_bags = int(rng.integers(CLEAR_BAGS[0], CLEAR_BAGS[1] + 1))
    n_other = distractors or int(rng.integers(CLEAR_DISTRACTORS[0], CLEAR_DISTRACTORS[1] + 1))
    geometry = distractor_geometry()
    others = [list(geometry)[i] for i in rng.permutation(len(geometry))[:n_other]]
    bag_radius = float(np.hypot(*target_half_size()[:2]))
    items = sorted(
        [(body, geometry[body][1]) for body in others] + [("bag", bag_radius)] * n_bags,
        key=lambda item: -item[1],
    )
    bx, by, _ = DROP_BOX_XY_YAW
    placed: list[tuple[str, float, float, float, float]] = []  # body, x, y, yaw, radius
    reach = CLEAR_FLOOR_HALF_M
    for body, r in items:
        for _ in range(1000):
            x, y = (float(v) for v in rng.uniform(-reach + r, reach - r, size=2))
            clear = (
                math.hypot(x, y) >= CLEAR_ROBOT_CLEARANCE_M + r
                and math.hypot(x - bx, y - by)
                >= float(np.hypot(*DROP_BOX_HALF_SIZE[:2])) + r + DISTRACTOR_GAP_M
                and all(
                    math.hypot(x - qx, y - qy) >= r + qr + DISTRACTOR_GAP_M
                    for _, qx, qy, _, qr in placed
                )
            )
            if clear:
                placed.append((body, x, y, float(rng.uniform(-math.pi, math.pi)), r))
                break
        else:
            raise RuntimeError(f"no free spot on the clear floor for {body} (seed {seed})")
    bags = [(x, y, yaw) for body, x, y, yaw, _ in placed if body == "bag"]
    (tx, ty, tyaw), *more = bags
    layout = WorldLayout(
        target_xyz_yaw=(tx, ty, BAG_HALF_HEIGHT, tyaw),
        distractors=tuple((b, x, y, yaw) for b, x, y, yaw, _ in placed if b != "bag"),
        bags=tuple(more),
    )
    return Scenario("clear", seed, layout, world=str(clear_world_path()))


def clear_bodies(layout: WorldLayout) -> tuple[tuple[str, str], ...]:
    """(body, kind) of what a clear layout put on the floor, in the order of
    ``sim/object_poses``: the bags (``bag``: the target bag, then ``supply_bag_1``, ...), then
    the distractors (``distractor``)."""
    bags = [TARGET_BODY, *(supply_bag_body(k) for k in range(1, len(layout.bags) + 1))]
    return tuple((b, "bag") for b in bags) + tuple((d[0], "distractor") for d in layout.distractors)


def _make_scenario(name: str, seed: int) -> Scenario:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario '{name}' (one of {', '.join(SCENARIOS)})")
    rng = np.random.default_rng(seed)
    yaw = float(rng.uniform(-0.6, 0.6))
    if name == "idle":
        return Scenario(name, seed, WorldLayout(target_xyz_yaw=(0.0, -6.0, BAG_HALF_HEIGHT, 0.0)))
    if name in ("static", "dts"):
        bx, by = float(rng.uniform(1.15, 1.35)), float(rng.uniform(-0.15, 0.15))
        target_z = sorting_box_top() + BAG_HALF_HEIGHT + 0.002
        drag = None
        if name == "dts":
            by = float(rng.uniform(-0.35, -0.2)) * rng.choice([-1.0, 1.0])
            direction = (0.0, -math.copysign(1.0, by))
            drag = DragScript(
                SORTING_BOX_BODY,
                direction,
                speed=float(rng.uniform(0.05, 0.1)),
                start_s=float(rng.uniform(0.5, 1.5)),
                duration_s=float(rng.uniform(3.0, 5.0)),
                gain=80.0,
            )
        layout = WorldLayout(
            target_xyz_yaw=(bx, by, target_z, yaw), sorting_box_xy_yaw=(bx, by, 0.0)
        )
        return Scenario(name, seed, layout, drag)
    if name in FAR_SCENARIOS:
        r, b = float(rng.uniform(1.2, 3.0)), math.radians(float(rng.uniform(-40.0, 40.0)))
        x, y, yaw = r * math.cos(b), r * math.sin(b), float(rng.uniform(-math.pi, math.pi))
        drag = None
        if name == "far-dtbs":
            away = b + math.radians(float(rng.uniform(-45.0, 45.0)))
            drag = DragScript(
                TARGET_BODY,
                (math.cos(away), math.sin(away)),
                speed=float(rng.uniform(0.02, 0.04)),
                start_s=float(rng.uniform(3.0, 8.0)),
                duration_s=float(rng.uniform(4.0, 8.0)),
                gain=150.0,
                friction_feedforward=11.0,
            )
        layout = WorldLayout(target_xyz_yaw=(x, y, BAG_HALF_HEIGHT, yaw))
        return Scenario(name, seed, layout, drag)
    if name == "reach":
        x, y = float(rng.uniform(*REACH_RANGE_M)), float(rng.uniform(-0.1, 0.1))
        return Scenario(name, seed, WorldLayout(target_xyz_yaw=(x, y, BAG_HALF_HEIGHT, yaw)))
    # dbs / dtbs: the bag on the ground
    # on the ground the arm reaches less far (top-down grasp after the squat): keep it closer
    x, y = float(rng.uniform(1.10, 1.25)), float(rng.uniform(-0.15, 0.15))
    drag = None
    if name == "dtbs":
        y = float(rng.uniform(-0.3, -0.15)) * rng.choice([-1.0, 1.0])
        drag = DragScript(
            TARGET_BODY,
            (0.0, -math.copysign(1.0, y)),
            speed=float(rng.uniform(0.04, 0.08)),
            start_s=float(rng.uniform(0.5, 1.5)),
            duration_s=float(rng.uniform(3.0, 5.0)),
            gain=150.0,
            friction_feedforward=11.0,  # ~ mu * m * g of the 1 kg bag on the ground
        )
    return Scenario(name, seed, WorldLayout(target_xyz_yaw=(x, y, BAG_HALF_HEIGHT, yaw)), drag)
