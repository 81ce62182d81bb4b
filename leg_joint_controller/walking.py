"""Walking from ``cmd_vel`` (issue 18, item 2): the crawl's foot plan turned into the leg
controller's joint references, one per joint state, on the joint-state clock.

ROS's convention for a base velocity command is geometry_msgs/Twist on ``cmd_vel`` (nav2,
teleop_twist_keyboard, diff_drive_controller): linear.x forward, linear.y left, angular.z
counter-clockwise, in base_link. As diff_drive_controller does, a command older than
``cmd_timeout`` (joint-state time) is replaced by zero, so a lost or late publisher makes the
robot stop, never walk on. A zero command finishes the step in progress, squares the feet up
under the body and centres it (``CrawlGait``): the legs end in the stance they started from.

:class:`Walker` owns no ROS: the leg controller's node feeds it commands and joint-state
times and streams what it returns into its ``JointController``; tests drive it in MuJoCo.
Walking starts only from a standing controller: not while a leg trajectory (a squat) runs,
not under e-stop or a hold; the squat and the arm's planner see the legs again once it stopped.

With the effort interface (the controller closes the joint loop over the middleware) a
delayed loop slows the gait down (``WalkConfig.slow_*``), as ``DelaySchedule`` lowers the
gains: the crawl's three-leg phases have a few centimetres of static margin, and a real-time
loop's delay (the leg controller's estimate from the state stamps) lets the body roll towards
the lifted leg: turning in place at the full rate in MuJoCo, 1.5 deg of roll in lockstep, 7.8
deg with a 2-25 ms jittered delay, a fall with 5-50 ms; slowed to half, 3.8 deg with 5-50 ms
(test/test_walking.py). With the drive interface (the default, as on a real legged robot) the
drives close the loop at their own rate and a delay only makes the set-points late: the gait
walks at the commanded speed, upright at 50-250 ms of jittered delay (roll under 5 deg). With
no delay (lockstep) the speeds are the commanded ones.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from leg_joint_controller.crawl import CrawlConfig, CrawlGait
from quadruped_grasp import names
from quadruped_grasp.leg_kinematics import LegGeometry, LegIKError, feet_in_base


@dataclass(frozen=True)
class WalkConfig:
    cmd_timeout: float = 0.5  # s (joint-state time) without a new command -> zero
    crawl: CrawlConfig = field(default_factory=CrawlConfig)
    # the gait's speeds scale from 1 at slow_delay_start of estimated loop delay down to
    # slow_scale at slow_delay_full and beyond (the delay schedule's 20 ms)
    slow_delay_start: float = 0.005  # s
    slow_delay_full: float = 0.02  # s
    slow_scale: float = 0.5
    # the drives close the joint loop (the drive interface): a delay only makes the set-points
    # late, and the gait walks at the commanded speed (upright with 50-250 ms of jittered
    # delay in MuJoCo: test_walking.py); False (the effort interface: the controller closes
    # the loop over the middleware) slows it for the delay as above
    drives_close_loop: bool = True

    def __post_init__(self):
        if not 0.0 <= self.slow_delay_start < self.slow_delay_full:
            raise ValueError("0 <= slow_delay_start < slow_delay_full required")
        if not 0.0 < self.slow_scale <= 1.0:
            raise ValueError(f"slow_scale must be in (0, 1], got {self.slow_scale}")

    def speed_scale(self, delay: float) -> float:
        """The factor on the commanded speeds at an estimated loop delay ``delay`` (s): 1 while
        the drives close the loop; none to trust (not finite): ``slow_scale``."""
        if self.drives_close_loop:
            return 1.0
        if not math.isfinite(delay):
            return self.slow_scale
        u = (delay - self.slow_delay_start) / (self.slow_delay_full - self.slow_delay_start)
        return 1.0 - (1.0 - self.slow_scale) * min(max(u, 0.0), 1.0)


@dataclass
class WalkCounters:
    commands: int = 0
    rejected_commands: int = 0
    command_timeouts: int = 0
    walks: int = 0  # starts from standing
    steps: int = 0  # touch-downs
    aborted: int = 0  # stopped by a hold, an e-stop, a reset or an unreachable foot
    slowed: int = 0  # joint states walked below the commanded speed (a delayed loop)


class Walker:
    def __init__(self, geom: LegGeometry, com_xy=(0.0, 0.0), config: WalkConfig | None = None):
        self.geom = geom
        self.com_xy = np.asarray(com_xy, dtype=float)
        self.config = config or WalkConfig()
        self.gait: CrawlGait | None = None
        self.counters = WalkCounters()
        self.abort_reason = ""  # why the last gait was aborted (for the log)
        self.cmd = np.zeros(3)
        self._cmd_time: float | None = None  # joint-state time the command arrived at
        self._last_t: float | None = None
        self.stance: frozenset[str] = frozenset(names.LEGS)
        self.speed_scale = 1.0  # on the command, from the loop's delay (set_loop_delay)

    @property
    def walking(self) -> bool:
        return self.gait is not None

    # --- the command ----------------------------------------------------------------------
    def command(self, vx: float, vy: float, yaw_rate: float, now: float | None) -> str | None:
        """A /cmd_vel; ``now``: the newest joint-state time (None: none yet). Returns why it
        was rejected, or None."""
        values = (vx, vy, yaw_rate)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
            self.counters.rejected_commands += 1
            return f"a velocity command must be finite, got {values}"
        self.counters.commands += 1
        self.cmd = np.array(values, dtype=float)
        self._cmd_time = now if now is not None else self._last_t
        self._command_gait()
        return None

    def _command_gait(self) -> None:
        """The command, scaled for the loop's delay, to the gait under way (if any)."""
        if self.gait is not None:
            self.gait.command(*(self.cmd * self.speed_scale))

    def set_loop_delay(self, delay: float) -> None:
        """The control loop's estimated delay (s, the controller's ``delay.estimate``): the
        gait walks at ``config.speed_scale(delay)`` of the command (issue: a real-time fall)."""
        scale = self.config.speed_scale(delay)
        if scale != self.speed_scale:
            self.speed_scale = scale
            self._command_gait()

    def wants_to_walk(self) -> bool:
        return bool(np.any(self.cmd != 0.0)) and self.gait is None

    # --- one joint state ------------------------------------------------------------------
    def start(self, leg_references: Mapping[str, float]) -> None:
        """Start from the legs' present references (a standing controller)."""
        feet = feet_in_base(self.geom, leg_references)
        self.gait = CrawlGait(self.geom, feet, self.config.crawl, com_xy=self.com_xy)
        self._command_gait()
        self.counters.walks += 1

    def update(self, t: float) -> tuple[dict[str, float], frozenset[str]] | None:
        """The leg joint references and the feet on the ground at joint-state time ``t``;
        None when not walking (the controller keeps its own references)."""
        last, self._last_t = self._last_t, t
        if last is not None and t < last:  # time went back (a reset): stand where we are
            self.abort("time went back (a reset)")
            return None
        if self._cmd_time is not None and t - self._cmd_time > self.config.cmd_timeout:
            if np.any(self.cmd != 0.0):
                self.counters.command_timeouts += 1
            self.cmd, self._cmd_time = np.zeros(3), None
            if self.gait is not None:
                self.gait.command(0.0, 0.0, 0.0)
        if self.gait is None:
            return None
        if self.speed_scale < 1.0 and np.any(self.cmd != 0.0):
            self.counters.slowed += 1
        dt = 0.0 if last is None else t - last
        steps_before = self.gait.state.steps
        feet, stance, _ = self.gait.step(dt)
        self.counters.steps += self.gait.state.steps - steps_before
        try:
            joints = self.gait.joints(feet)
        except LegIKError as exc:
            self.abort(f"a foot out of the leg's reach: {exc}")
            return None
        self.stance = frozenset(stance)
        if self.gait.stopped:
            self.gait = None  # standing again: the references stay where the gait left them
            self.stance = frozenset(names.LEGS)
        return joints, self.stance

    def abort(self, reason: str = "") -> None:
        """Stop driving the legs now (the controller holds): a hold, an e-stop or a reset;
        ``reason`` for the log (``abort_reason``)."""
        if self.gait is not None:
            self.counters.aborted += 1
        self.abort_reason = reason
        self.gait = None
        self.stance = frozenset(names.LEGS)
        self.cmd = np.zeros(3)
        self._cmd_time = None

    def planned_body(self) -> np.ndarray | None:
        """x, y, yaw the gait has moved the body since it started (None: standing)."""
        return None if self.gait is None else self.gait.state.body.copy()


FIRST_PERIOD_S = 0.005  # the reference's duration at a first state (the simulator's period)


@dataclass
class DriveStep:
    """What ``drive`` did at one joint state (for the caller to log)."""

    started: bool = False  # the gait began here
    ended: str = ""  # "done" (standing again), "aborted" (a reset, an unreachable foot) or
    # "refused" (the controller refused the gait's reference: ``reason``)
    reason: str = ""


def drive(walker: Walker, controller, t: float) -> DriveStep:
    """One joint state at time ``t`` of walking, as the leg controller runs it: start the gait
    when a command waits and no trajectory or e-stop holds the legs, then stream the gait's
    joint references into ``controller`` (a ``JointController``) as a one-point trajectory
    ending at this state, and tell its stance feed-forward which feet are down."""
    step = DriveStep()
    walker.set_loop_delay(controller.delay.estimate)
    held = controller.trajectory_active or controller.estop_engaged
    if walker.wants_to_walk() and not held:
        walker.start(dict(zip(controller.joints, controller.q_ref, strict=True)))
        step.started = True
    was_walking = walker.walking
    out = walker.update(t)
    if out is None:
        if was_walking:  # aborted with a foot maybe in the air: all four carry the weight again
            step.ended, step.reason = "aborted", walker.abort_reason
            if controller.feedforward is not None:
                controller.feedforward.stance = walker.stance
        return step
    joints, stance = out
    if controller.feedforward is not None:
        controller.feedforward.stance = stance
    last = controller.last_time
    period = t - last if last is not None and t > last else FIRST_PERIOD_S
    order = list(joints)
    reason = controller.set_trajectory(order, [period], [[joints[j] for j in order]])
    if reason is not None:
        walker.abort()
        step.ended, step.reason = "refused", reason
    elif not walker.walking:
        step.ended = "done"
    return step
