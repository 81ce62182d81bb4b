"""Objects to walk round (issue 33: "leave everything else alone"): what the camera saw that is
not a bag, remembered in ``odom``, and a collision monitor that keeps the walking robot's
footprint off them.

In clear seed 7 the walks pushed the toolbox 7-17 cm in three of four real-time runs: each time
the robot turned in place next to it after a place, and the 1.42 m torso swept over it. Nothing
in the walk law knew the toolbox was there; the detector did (it knows six classes), but gdc
reported bags only.

- **Memory.** gdc reports every class it detects in ``gdc/detections``; jtp keeps the target
  type's as bags (``jtp_planner.targets``) and every other class's here, placed in ``odom`` by
  the same :class:`CameraInOdom`, associated by the same rule as the bags
  (:class:`BagMemory`: the nearest within ``association_radius``, a running mean), forgotten
  only after ``obstacle_forget_misses`` frames in a row that should have shown it and did not
  (the shipped detector finds the clear world's distractors in about one frame of three, at
  scores 0.29-0.39). An object is an obstacle once seen ``obstacle_confirm`` times (one frame's
  false detection is not); one within ``association_radius`` of a remembered bag seen as often
  or more is the bag (the detector calls a bag a crate now and then, and the toolbox a bag:
  the majority holds), and the drop box's neighbourhood is left to the place (the robot
  stands 0.1 m from it).
  Each obstacle is a disc: the largest half extent the camera measured of it, at least
  ``MIN_RADIUS_M``.
- **Monitor.** Before a walking command goes to ``cmd_vel`` (:meth:`ObstacleAvoidance.command`)
  its motion over ``obstacle_horizon`` s, the command held (the crawl's own scaling of combined
  commands, ``quadruped_grasp.crawl_command``), is swept with the robot's footprint
  (the torso and the feet, from the description, grown by ``obstacle_margin``). A clear sweep is
  sent as it is. Otherwise the clear command nearest it (in units of the crawl's limits) among
  a grid of forward, sideways and turning commands is sent: next to the toolbox the turn in
  place becomes a turn while stepping forward or aside; a steered command is kept while it
  stays clear and nearly as near (``STEER_HYSTERESIS``). A robot already nearer an obstacle
  than the margin may take any command that does not bring it nearer; an obstacle the bare
  footprint already overlaps is left out (steering cannot help, and in real time such ones
  were misplaced: one 0.6 m inside the footprint held the turns at half speed). With no clear
  command
  the robot stands; after ``blocked_timeout`` s standing so the walk's own command goes
  through (the walk never deadlocks; the log says so), as before the monitor. Steering that
  gets nowhere is bounded the same way: steered for ``blocked_timeout`` s with the base moved
  less than ``STEER_PROGRESS_M`` (a real-time carry turned left and right in place round an
  obstacle beside it for 10 min), the walk's own command goes through for ``blocked_timeout``
  s, then the monitor steers again.

Like nav2's collision monitor it sits between the planner and the base and changes nothing
else; unlike it, it steers round instead of only slowing. It needs the obstacles in the
camera's history: a robot that never looked at the toolbox cannot avoid it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from jtp_planner.targets import BagMemory, BagState, RobotPose, TargetsConfig
from quadruped_grasp.crawl_command import LIMITS, scaled_command
from quadruped_grasp.params import param

MIN_RADIUS_M = 0.05  # m: the least radius of an obstacle's disc
MAX_RADIUS_M = 0.5  # m: a larger measured extent is a detection spanning several objects
SWEEP_STEPS = 20  # poses along a command's motion over the horizon
# a steered command is kept while clear and at most this much farther from the walk's (in
# units of the limits) than the nearest: in real time two mirror-image side steps took turns
STEER_HYSTERESIS = 0.3
# s: the monitor's answer to an unchanged walk command is reused this long (jtp sends one every
# 20 ms tick; the body moves 1 cm in 0.2 s, the margin is 8 cm, and a steer took 7 ms squeezed)
RECHECK_S = 0.2
# candidate commands, in units of the crawl's limits (vx, vy, yaw rate), before its scaling
_AXIS = (-1.0, -0.5, 0.0, 0.5, 1.0)
CANDIDATES = np.array([(x, y, w) for x in _AXIS for y in (-1.0, 0.0, 1.0) for w in _AXIS])


@dataclass(frozen=True)
class ObstacleConfig:
    avoid_obstacles: bool = field(
        default=True,
        metadata=param(
            "keep the walking robot's footprint off the objects the camera saw that are not "
            "bags (false: every walk command sent as the walk law gives it, the baseline)"
        ),
    )
    obstacle_margin: float = field(
        default=0.08,
        metadata=param("m added round the robot's footprint (torso and feet)", min=0.0),
    )
    obstacle_horizon: float = field(
        default=10.0,
        metadata=param("s of a walk command's motion checked against the obstacles", min=0.5),
    )
    obstacle_confirm: int = field(
        default=2, metadata=param("sightings before an object is an obstacle", min=1)
    )
    obstacle_forget_misses: int = field(
        default=20,
        metadata=param(
            "frames in a row that should have shown an obstacle and did not before it is "
            "forgotten (the detector finds the clear world's distractors in a frame or two of "
            "three: a bag's drop_after_misses would forget them between sightings)",
            min=1,
        ),
    )
    blocked_timeout: float = field(
        default=30.0,
        metadata=param(
            "s the robot stands with no clear command before the walk's own goes through",
            min=0.0,
        ),
    )


@lru_cache(maxsize=1)
def robot_footprint() -> tuple[float, float]:
    """Half extents (m, base_link x and y) of the box round the torso and the standing feet,
    from the description."""
    from quadruped_grasp.leg_kinematics import default_leg_geometry, feet_in_base
    from quadruped_grasp.robot_model import mjcf_geom, robot_mjcf_path
    from quadruped_grasp.standing import standing_joint_positions

    path = str(robot_mjcf_path())
    torso = [float(v) for v in mjcf_geom(path, "torso")["size"].split()]
    foot = float(mjcf_geom(path, "lf_foot")["size"].split()[0])
    feet = np.array(list(feet_in_base(default_leg_geometry(), standing_joint_positions()).values()))
    half_x = max(torso[0], float(np.abs(feet[:, 0]).max()) + foot)
    half_y = max(torso[1], float(np.abs(feet[:, 1]).max()) + foot)
    return half_x, half_y


@dataclass(frozen=True)
class Obstacle:
    id: int
    xy: np.ndarray  # odom
    radius: float  # m


@dataclass
class ObstacleMemory:
    """The objects that are not bags, in odom (the module's docstring)."""

    config: ObstacleConfig = field(default_factory=ObstacleConfig)
    targets: TargetsConfig = field(default_factory=TargetsConfig)
    seen: BagMemory = field(init=False)
    radius: dict[int, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        forget = self.config.obstacle_forget_misses
        self.seen = BagMemory(replace(self.targets, drop_after_misses=forget))

    def observe(
        self,
        stamp: float,
        points_odom: Sequence[Sequence[float]],
        sizes_m: Sequence[tuple[float, float]],
        in_view: Callable[[np.ndarray], bool] | None = None,
    ) -> None:
        """One frame's objects that are not bags (odom) and their measured extents (m)."""
        ids = self.seen.observe(stamp, points_odom, in_view)
        finite = [s for p, s in zip(points_odom, sizes_m, strict=True) if np.all(np.isfinite(p))]
        for obj_id, size in zip(ids, finite, strict=True):
            half = 0.5 * max((float(v) for v in size if math.isfinite(float(v))), default=0.0)
            if half <= MAX_RADIUS_M:
                self.radius[obj_id] = max(self.radius.get(obj_id, MIN_RADIUS_M), half)

    def obstacles(self, bags: BagMemory, keep_off: Sequence[tuple[np.ndarray, float]] = ()):
        """The confirmed obstacles: none within ``association_radius`` of a remembered bag seen
        at least as often (the detector's class changes from frame to frame: the majority
        holds), none within a ``keep_off`` disc (odom centre, radius: the drop box's)."""
        out = []
        near = self.targets.association_radius
        for o in self.seen.bags:
            if o.state is not BagState.SEEN or o.sightings < self.config.obstacle_confirm:
                continue
            xy = o.position[:2]
            if any(
                np.hypot(*(xy - b.position[:2])) <= near and b.sightings >= o.sightings
                for b in bags.bags
                if b.state is not BagState.GONE
            ):
                continue
            if any(np.hypot(*(xy - np.asarray(c)[:2])) <= r for c, r in keep_off):
                continue
            out.append(Obstacle(o.id, xy.copy(), self.radius.get(o.id, MIN_RADIUS_M)))
        return out


def box_distance(u: np.ndarray, v: np.ndarray, half: tuple[float, float]) -> np.ndarray:
    """The signed distance (m) of points (u, v), base_link, to the footprint box of half
    extents ``half``: positive outside, negative inside."""
    bx, by = np.abs(u) - half[0], np.abs(v) - half[1]
    outside = np.hypot(np.maximum(bx, 0.0), np.maximum(by, 0.0))
    return outside + np.minimum(np.maximum(bx, by), 0.0)


def sweep_clearance(
    commands: np.ndarray,
    robot: RobotPose,
    obstacles: Sequence[Obstacle],
    horizon: float,
    half: tuple[float, float],
) -> np.ndarray:
    """For each (vx, vy, yaw rate) held ``horizon`` s from ``robot``: the least distance (m)
    between the footprint (half extents ``half``, base_link) and an obstacle's disc over the
    motion, now excluded, and the same now (shape (n, 2); inf without obstacles)."""
    cmds = np.atleast_2d(np.asarray(commands, dtype=float))
    n = cmds.shape[0]
    if not obstacles:
        return np.full((n, 2), np.inf)
    centres = np.array([o.xy for o in obstacles])  # (m, 2)
    radii = np.array([o.radius for o in obstacles])
    dt = horizon / SWEEP_STEPS
    x = np.full(n, robot.x)
    y = np.full(n, robot.y)
    yaw = np.full(n, robot.yaw)
    least = np.full(n, np.inf)
    now = None
    for k in range(SWEEP_STEPS + 1):
        c, s = np.cos(yaw), np.sin(yaw)
        dx = centres[None, :, 0] - x[:, None]
        dy = centres[None, :, 1] - y[:, None]
        u = c[:, None] * dx + s[:, None] * dy  # the obstacles in each pose's base frame
        v = -s[:, None] * dx + c[:, None] * dy
        gap = (box_distance(u, v, half) - radii[None, :]).min(axis=1)
        if k == 0:
            now = gap
        else:
            least = np.minimum(least, gap)
        # the command held: the body's velocity turns with it (exact for a constant twist
        # to first order over dt)
        mid = yaw + 0.5 * cmds[:, 2] * dt
        cm, sm = np.cos(mid), np.sin(mid)
        x = x + (cm * cmds[:, 0] - sm * cmds[:, 1]) * dt
        y = y + (sm * cmds[:, 0] + cm * cmds[:, 1]) * dt
        yaw = yaw + cmds[:, 2] * dt
    return np.stack([least, now], axis=1)


def footprint_gaps(
    robot: RobotPose, obstacles: Sequence[Obstacle], half: tuple[float, float]
) -> np.ndarray:
    """Each obstacle's disc's distance (m) to the footprint (half extents ``half``) now,
    negative where they overlap."""
    if not obstacles:
        return np.zeros(0)
    c, s = math.cos(robot.yaw), math.sin(robot.yaw)
    d = np.array([o.xy for o in obstacles]) - (robot.x, robot.y)
    u, v = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    return box_distance(u, v, half) - np.array([o.radius for o in obstacles])


def crawl_scaled(unit_commands: np.ndarray, limits: np.ndarray = LIMITS) -> np.ndarray:
    """Commands in units of the limits, as the crawl executes them
    (``quadruped_grasp.crawl_command.scaled_command``)."""
    return np.array([scaled_command(u * limits, limits) for u in np.atleast_2d(unit_commands)])


STEER_PROGRESS_M = 0.15  # m the base must move while steering for blocked_timeout


@dataclass
class ObstacleAvoidance:
    """The collision monitor (the module's docstring); the obstacles come with each command
    (the node's :class:`ObstacleMemory`, ``Clearing.obstacles_now``)."""

    config: ObstacleConfig = field(default_factory=ObstacleConfig)
    limits: np.ndarray = field(default_factory=LIMITS.copy)  # the crawl's (vx, vy, yaw rate)
    blocked_since: float | None = None
    # how often the monitor began to steer, to hold the robot (no clear command), to let the
    # walk through after blocked_timeout: a run of such commands counts once
    steered: int = 0
    stopped: int = 0
    let_through: int = 0
    mode: str = ""  # the last command's: "" (sent as it was), "steer", "hold", "through"
    last_steer: np.ndarray | None = None  # the last steered command
    under: int = 0  # obstacles the footprint overlapped at the last command (left out)
    # the last answer: (time, the walk's command, the obstacles' ids, what was sent)
    _last: tuple[float, np.ndarray, tuple[int, ...], np.ndarray] | None = None
    note: str = ""  # why the last command was changed ("" when it was not)
    # the steering under way: (since when, the base's x, y then); the walk's own command let
    # through until this time after steering that got nowhere
    steer_from: tuple[float, float, float] | None = None
    through_until: float = -math.inf

    def _no_progress(self, robot: RobotPose, now: float) -> bool:
        """Steering (or about to) since ``steer_from``: whether it has gone on for
        ``blocked_timeout`` with the base within ``STEER_PROGRESS_M`` of where it began (then
        the walk's own command is let through for ``blocked_timeout``); progress restarts the
        count."""
        timeout = self.config.blocked_timeout
        if now < self.through_until:
            return True
        start = self.steer_from
        if start is None or now < start[0] or self.mode not in ("steer", "through"):
            self.steer_from = (now, robot.x, robot.y)
            return False
        if now - start[0] < timeout:
            return False
        self.steer_from = (now, robot.x, robot.y)
        if math.hypot(robot.x - start[1], robot.y - start[2]) >= STEER_PROGRESS_M:
            return False
        self.through_until = now + timeout
        return True

    def _enter(self, mode: str) -> None:
        if mode != self.mode:
            if mode == "steer":
                self.steered += 1
            elif mode == "hold":
                self.stopped += 1
            elif mode == "through":
                self.let_through += 1
        self.mode = mode

    def command(
        self,
        cmd: Sequence[float],
        robot: RobotPose | None,
        obstacles: Sequence[Obstacle],
        now: float,
    ) -> np.ndarray:
        """The command to send for the walk's ``cmd`` (vx, vy, yaw rate) with the robot at
        ``robot`` (odom; None: unknown, sent as it is); the same command with the same
        obstacles within ``RECHECK_S`` of the last check gets the same answer."""
        cmd = np.asarray(cmd, dtype=float)
        ids = tuple(o.id for o in obstacles)
        last = self._last
        if last is not None and 0.0 <= now - last[0] < RECHECK_S and last[2] == ids:
            if np.allclose(cmd, last[1], rtol=0.0, atol=1e-6):
                return last[3].copy()
        sent = self._check(cmd, robot, obstacles, now)
        self._last = (now, cmd.copy(), ids, np.asarray(sent, dtype=float).copy())
        return sent

    def _check(
        self,
        cmd: np.ndarray,
        robot: RobotPose | None,
        obstacles: Sequence[Obstacle],
        now: float,
    ) -> np.ndarray:
        self.note = ""
        if not self.config.avoid_obstacles or robot is None or not np.any(cmd) or not obstacles:
            self.blocked_since = None
            self._enter("")
            return cmd
        limits = self.limits
        nominal = scaled_command(cmd, limits)
        bare = robot_footprint()
        # one the bare footprint overlaps already cannot be steered round (most likely it is
        # misplaced, or low under the torso, 0.48 m up): left out, counted
        gaps = footprint_gaps(robot, obstacles, bare)
        self.under = int(np.sum(gaps < 0.0))
        obstacles = [o for o, gap in zip(obstacles, gaps, strict=True) if gap >= 0.0]
        if not obstacles:
            self.blocked_since = None
            self._enter("")
            return cmd
        half = tuple(h + self.config.obstacle_margin for h in bare)
        horizon = self.config.obstacle_horizon
        least, gap_now = sweep_clearance(nominal, robot, obstacles, horizon, half)[0]
        if least >= min(gap_now, 0.0):
            self.blocked_since = None
            self._enter("")
            return cmd
        options = crawl_scaled(CANDIDATES, limits)
        sweep = sweep_clearance(options, robot, obstacles, horizon, half)
        clear = (sweep[:, 0] >= np.minimum(sweep[:, 1], 0.0)) & np.any(options != 0.0, axis=1)
        if np.any(clear) and self._no_progress(robot, now):
            self._enter("through")
            self.note = (
                f"steered {self.config.blocked_timeout:g} s (blocked_timeout) with the base moved "
                f"under {STEER_PROGRESS_M:g} m: the walk's own goes through"
            )
            return cmd
        if np.any(clear):
            distance = np.linalg.norm((options - nominal) / limits, axis=1)
            pick = np.flatnonzero(clear)[np.argmin(distance[clear])]
            last = self.last_steer
            if last is not None and self.mode == "steer":  # no flipping between near ties
                same = np.flatnonzero(clear & np.all(np.isclose(options, last), axis=1))
                if same.size and distance[same[0]] <= distance[pick] + STEER_HYSTERESIS:
                    pick = same[0]
            best = options[pick]
            self.last_steer = best
            self.blocked_since = None
            self._enter("steer")
            self.note = (
                f"steered round an obstacle {least:.2f} m off the walk's sweep: "
                f"{np.round(best, 3).tolist()} for {np.round(nominal, 3).tolist()}"
            )
            return best
        self.steer_from = None
        self.blocked_since = now if self.blocked_since is None else self.blocked_since
        if now - self.blocked_since >= self.config.blocked_timeout:
            self._enter("through")
            self.note = (
                f"no clear command for {now - self.blocked_since:.0f} s (blocked_timeout): "
                "the walk's own goes through"
            )
            return cmd
        self._enter("hold")
        self.note = "no clear command round the obstacles: standing"
        return np.zeros(3)
