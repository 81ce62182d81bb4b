"""A statically stable crawl (issue 18, item 2, its planner): foot positions from a base
velocity command, one leg in the air at a time, the body swaying away from the lifting leg first
so that the centre of mass stays inside the three feet on the ground.

The cycle has four slots, one per leg in the crawl order (LH, LF, RH, RF). Each slot starts
with all four feet down while the body moves to that leg's sway offset (``shift_fraction`` of
the slot), then the leg swings: lifted ``step_height`` on a sine arc to its touch-down point,
the neutral point of the coming stance ahead by half a stride (Raibert's rule, v * T_stance / 2).
The body moves at its velocity all the time, feet on the ground stay where they are in the
world. The velocity is the commanded (vx, vy, yaw rate), reached at once from rest and when
slowing down, and at ``ramp_time``'s rate when speeding up or reversing while walking: a foot
is placed for the velocity at its lift-off, and a turn reversed at once carried one a whole
stride the other way before its next step. ``step`` returns the feet in base_link (the leg IK
turns them into joint references for the leg PID controller), the stance set (for the
odometry) and the planned body pose. A zero command does not step: the robot stands still.
When the command goes to zero the gait finishes the swing in progress, then steps every foot
that is off its nominal place under the body (a zero-speed step lands on it), then moves the
body back from its sway, so a stop leaves the nominal stance a squat or the arm's planner
expects (``stopped``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadruped_grasp import names
from quadruped_grasp.crawl_command import (  # noqa: F401  (command_size: re-exported)
    MAX_LATERAL_SPEED,
    MAX_SPEED,
    MAX_YAW_RATE,
    command_size,
    scaled_command,
)
from quadruped_grasp.leg_kinematics import LegGeometry, legs_for_feet, rotation_rpy

CRAWL_ORDER = ("lh", "lf", "rh", "rf")


@dataclass(frozen=True)
class CrawlConfig:
    period: float = 6.0  # s, one cycle: each leg steps once
    step_height: float = 0.06  # m
    sway: float = 0.11  # m, the COM's lateral offset away from the lifting leg's side
    shift_fraction: float = 0.5  # of a slot: four feet down while the body sways
    # strides (speed x period) the legs reach with the COM >= 3 cm inside the support polygon:
    # 0.33 m along, 0.15 m across (the HAA range), 0.27 rad of turn a cycle. A 4.8 s cycle
    # swayed the body at 3 m/s^2: the feet slipped (0.12 m short on 1 m, 6.7 deg of roll in
    # MuJoCo); at 6 s, 0.2 cm short, 1.9 deg (scripts/crawl_mujoco_try.py).
    max_speed: float = MAX_SPEED  # m/s, forward and back
    max_lateral_speed: float = MAX_LATERAL_SPEED  # m/s
    max_yaw_rate: float = MAX_YAW_RATE  # rad/s
    # s for the gait's velocity to change by one axis's whole limit while walking: the feet
    # are placed for the velocity at their lift-off, and a turn reversed at once carried a
    # foot placed half a stride ahead a whole stride the other way before its next step
    # (clear seed 7: a hip at its limit, or a knee straight and a fall)
    ramp_time: float = 9.0

    @property
    def limits(self) -> np.ndarray:
        """The speed limits (vx, vy, yaw rate) as one vector."""
        return np.array([self.max_speed, self.max_lateral_speed, self.max_yaw_rate])


@dataclass
class CrawlState:
    t: float = 0.0
    body: np.ndarray = field(default_factory=lambda: np.zeros(3))  # x, y, yaw (gait's world)
    feet: dict[str, np.ndarray] = field(default_factory=dict)  # world, each foot (x, y, z)
    swing: str | None = None
    lift_off: np.ndarray | None = None
    touch_down: np.ndarray | None = None
    slot: int = -1
    sway: np.ndarray = field(default_factory=lambda: np.zeros(2))  # base frame offset now
    sway_from: np.ndarray = field(default_factory=lambda: np.zeros(2))  # at the slot's start
    centring: float | None = None  # s into the final move back from the sway
    steps: int = 0  # touch-downs so far


def _rot(yaw: float) -> np.ndarray:
    return rotation_rpy(0.0, 0.0, yaw)


class CrawlGait:
    def __init__(
        self,
        geom: LegGeometry,
        nominal_feet: dict[str, np.ndarray],
        config: CrawlConfig | None = None,
        com_xy=(0.0, 0.0),
    ):
        """``com_xy``: the robot's centre of mass in base_link (the sway moves it, not the
        base's origin, away from the lifting leg)."""
        self.geom = geom
        self.com_xy = np.asarray(com_xy, dtype=float)
        self.config = config or CrawlConfig()
        self.nominal = {leg: np.asarray(p, dtype=float) for leg, p in nominal_feet.items()}
        self.centre = np.mean([p for p in self.nominal.values()], axis=0)
        self.state = CrawlState(feet={leg: p.copy() for leg, p in self.nominal.items()})
        self.cmd = np.zeros(3)  # the command, within the limits
        self.velocity = np.zeros(3)  # the body's, towards cmd at the ramp's rate

    # --- the command ---------------------------------------------------------------------------
    def command(self, vx: float, vy: float, yaw_rate: float) -> None:
        """/cmd_vel's linear.x, linear.y, angular.z, scaled into the crawl's limits: each axis
        alone up to its own, together onto the boundary of ``command_size`` (the direction
        kept), so a combined command's strides stay within the legs' reach and margin."""
        if not all(math.isfinite(v) for v in (vx, vy, yaw_rate)):
            raise ValueError("a velocity command must be finite")
        self.cmd = scaled_command((vx, vy, yaw_rate), self.config.limits)

    SQUARE_TOLERANCE_M = 0.01  # a foot this close to its nominal place needs no step

    @property
    def moving(self) -> bool:
        return bool(np.any(self.cmd != 0.0))

    def off_nominal(self, leg: str) -> bool:
        s = self.state
        home = np.array([s.body[0], s.body[1], 0.0]) + _rot(s.body[2]) @ self.nominal[leg]
        return bool(np.linalg.norm((s.feet[leg] - home)[:2]) > self.SQUARE_TOLERANCE_M)

    def _ramp(self, dt: float) -> None:
        """The body's velocity towards the command. A zero command stops it at once (the stop
        finishes the swing and squares up), and so does each axis slowing down or reversing
        (to zero first): the feet were placed for more of that velocity, not less. From rest
        with every foot home it starts at the command; otherwise an axis speeds up by at most
        its limit per ``ramp_time``: the feet placed for the old velocity go on carrying the
        body until each steps again."""
        c, s = self.config, self.state
        if not self.moving:
            self.velocity = np.zeros(3)
            return
        at_rest = not np.any(self.velocity) and s.swing is None
        if at_rest and not any(self.off_nominal(leg) for leg in names.LEGS):
            self.velocity = self.cmd.copy()
            return
        step = c.limits * dt / c.ramp_time if c.ramp_time > 0.0 else np.full(3, np.inf)
        v = np.where(np.sign(self.velocity) == np.sign(self.cmd), self.velocity, 0.0)
        slower = np.abs(self.cmd) <= np.abs(v)
        self.velocity = np.where(slower, self.cmd, v + np.clip(self.cmd - v, -step, step))

    @property
    def stopped(self) -> bool:
        """Four feet on their nominal places, the body centred, no command: standing."""
        s = self.state
        return (
            not self.moving
            and s.swing is None
            and not any(self.off_nominal(leg) for leg in names.LEGS)
            and not np.any(s.sway)
        )

    # kept for the callers that ask whether the gait still drives the legs
    @property
    def walking(self) -> bool:
        return not self.stopped

    # --- the cycle -----------------------------------------------------------------------------
    def sway_target(self, leg: str) -> np.ndarray:
        """The body's offset (base frame, x, y) while ``leg`` swings: the centre of mass
        ``sway`` to the side away from that leg's (both legs of a side step in a row in the
        crawl order, so the body crosses over only twice a cycle)."""
        side = math.copysign(1.0, self.nominal[leg][1] - self.centre[1])
        return self.centre[:2] + np.array([0.0, -side * self.config.sway]) - self.com_xy

    def _slot(self, t: float) -> tuple[int, float]:
        slot_time = self.config.period / 4.0
        k = int(t // slot_time) % 4
        return k, (t % slot_time) / slot_time

    def step(self, dt: float) -> tuple[dict[str, np.ndarray], set[str], np.ndarray]:
        """Advance ``dt`` s: (feet in base_link, legs on the ground, body pose x, y, yaw)."""
        s, c = self.state, self.config
        if self.stopped:
            return self._feet_in_base(s.sway), set(names.LEGS), s.body.copy()
        if (
            not self.moving
            and s.swing is None
            and not any(self.off_nominal(leg) for leg in names.LEGS)
        ):
            return self._centre(dt)
        if s.centring is not None:  # moving again while centring: a new cycle from here
            s.centring, s.t, s.slot = None, 0.0, -1
        s.t += dt
        self._ramp(dt)
        v = self.velocity
        # the body moves at its velocity (in its own frame), feet on the ground stay
        yaw = s.body[2]
        s.body[:2] += (_rot(yaw)[:2, :2] @ v[:2]) * dt
        s.body[2] += v[2] * dt
        k, phase = self._slot(s.t)
        leg = CRAWL_ORDER[k]
        if k != s.slot and s.swing is None and not self.moving and not self.off_nominal(leg):
            # squaring up: this foot is already home, on to the next slot
            slot_time = c.period / 4.0
            s.t = (s.t // slot_time + 1) * slot_time
            s.slot = k
            return self._feet_in_base(s.sway), set(names.LEGS), s.body.copy()
        if k != s.slot:  # a new slot: sway from wherever the body is
            s.slot, s.sway_from = k, s.sway.copy()
        # the sway: towards this slot's offset during the shift, held while the leg swings
        now = self.sway_target(leg)
        a = min(1.0, phase / c.shift_fraction)
        s.sway = s.sway_from + (now - s.sway_from) * 0.5 * (1 - math.cos(math.pi * a))
        sway = s.sway
        if phase >= c.shift_fraction:
            if s.swing != leg:  # lift-off: aim at the neutral point of the coming stance
                s.swing = leg
                s.lift_off = s.feet[leg].copy()
                swing_time = (1 - c.shift_fraction) * c.period / 4.0
                stance_time = c.period - swing_time
                ahead = swing_time + stance_time / 2.0  # body travel until mid-stance
                future_yaw = s.body[2] + v[2] * ahead
                future_xy = s.body[:2] + (_rot(s.body[2])[:2, :2] @ v[:2]) * ahead
                nominal = _rot(future_yaw) @ self.nominal[leg]
                s.touch_down = np.array([future_xy[0], future_xy[1], 0.0]) + nominal
                s.touch_down[2] = self.nominal[leg][2]
            u = (phase - c.shift_fraction) / (1 - c.shift_fraction)
            w = 0.5 * (1 - math.cos(math.pi * u))  # horizontal: smooth start and stop
            foot = s.lift_off + (s.touch_down - s.lift_off) * w
            foot[2] = s.lift_off[2] + (s.touch_down[2] - s.lift_off[2]) * w
            foot[2] += c.step_height * math.sin(math.pi * u)
            s.feet[leg] = foot
        elif s.swing is not None:  # the slot turned over: the last swing foot is down
            s.feet[s.swing] = s.touch_down.copy()
            s.swing = None
            s.steps += 1
        stance = set(names.LEGS) - ({s.swing} if s.swing else set())
        return self._feet_in_base(sway), stance, s.body.copy()

    def _centre(self, dt: float):
        """Four feet home: the body moves back from its sway (the shift's duration), then the
        cycle starts afresh at the next command."""
        s, c = self.state, self.config
        duration = c.shift_fraction * c.period / 4.0
        if s.centring is None:
            s.centring, s.sway_from = 0.0, s.sway.copy()
        s.centring = min(duration, s.centring + dt)
        a = s.centring / duration
        s.sway = s.sway_from * (1.0 - 0.5 * (1 - math.cos(math.pi * a)))
        if a >= 1.0:
            s.sway = np.zeros(2)
            s.centring, s.t, s.slot = None, 0.0, -1
        return self._feet_in_base(s.sway), set(names.LEGS), s.body.copy()

    def _feet_in_base(self, sway: np.ndarray) -> dict[str, np.ndarray]:
        s = self.state
        origin = np.array([s.body[0], s.body[1], 0.0]) + _rot(s.body[2]) @ np.array(
            [sway[0], sway[1], 0.0]
        )
        r = _rot(s.body[2])
        return {leg: r.T @ (p - origin) for leg, p in s.feet.items()}

    def joints(self, feet_in_base: dict[str, np.ndarray]) -> dict[str, float]:
        return legs_for_feet(self.geom, feet_in_base)
