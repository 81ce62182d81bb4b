"""After the lift, in a clearing run (issue 33, "Place and carry"): carry (the arm tucks with the
bag, the base walks to the drop box), place (the bag lowered into the box, the jaw opened, the
arm home) and placed (the bag is in the box: clearing chooses the next one).

The drop box comes from the node every tick, in base_link, from the odometry and the box's
documented pose in odom (``jtp_planner.clearing``); without it (no clearing run) a lift ends in
``done`` as it always did. The walk is the walk-to machinery's (``walk_to.walk_command``, the
stand check), with the box as the target and ``place_standoff`` as the standoff.

The bag's mass is estimated from the arm's effort once the arm stands still in the carry pose
(``jtp_planner.payload``); the whole robot's centre of mass with it is reported (the crawl's
static margin with it is tested in ``test_jtp_phases_placing``). Without efforts in the joint
states the mass stays unknown (None) and nothing depends on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from jtp_planner.interpolation import interpolate_joints
from jtp_planner.kinematics import GraspPose
from jtp_planner.payload import EffortWindow, com_with_payload, estimate_payload_mass
from jtp_planner.phases.context import PhaseContext
from jtp_planner.phases.grasping import Done
from jtp_planner.phases.motions import ARM_MOVE_SPEED, stand_up
from jtp_planner.phases.walking import HOME, WALKING_PHASES
from jtp_planner.planner_output import JointTrajectory, PlannerOutput
from jtp_planner.walk_to import StandWatch, walk_command
from quadruped_grasp.grasp_pose import heading
from quadruped_grasp.leg_kinematics import feet_in_base
from quadruped_grasp.names import ARM_JOINTS, LEG_JOINTS
from quadruped_grasp.wire import Phase, PlannerEvent, RejectionKind
from quadruped_grasp.world_model import target_half_size

# the phases in which the base may be commanded to walk (a zero cmd_vel is sent on leaving them)
BASE_MOVING_PHASES = (*WALKING_PHASES, Phase.CARRY)
SEGMENT_STEPS = 10  # waypoints per arm move (eq. 15)


@dataclass
class CarryMemory:
    """What carry and place share: the drop box (set by the node every tick), the stage, the
    arm's efforts and the bag's estimated mass."""

    box: np.ndarray | None = None  # the bag's place in the drop box, base_link (x, y); None: none
    raise_m: float = 0.0  # m: its release this much above place_height (a bag on bags)
    axis: float | None = None  # rad, base_link: the bag's long axis there (None: as it hangs)
    efforts: EffortWindow = field(default_factory=EffortWindow)
    stage: str = ""
    stage_end: float = math.inf
    stand: StandWatch | None = None
    over: np.ndarray | None = None  # the arm's joints with the bag over the box
    aimed: np.ndarray | None = None  # the box (base_link x, y) the place was aimed at
    release: np.ndarray | None = None  # the arm's joints at the release aimed there
    mass: float | None = None  # kg, from the effort (None: not estimated)
    com: np.ndarray | None = None  # the robot's centre of mass with the bag (base_link)

    def reset(self) -> None:
        """A new pick: the stage and the estimate forgotten (the box stays: the node's)."""
        self.stage, self.stage_end, self.stand, self.over = "", math.inf, None, None
        self.aimed = self.release = None
        self.mass = self.com = None


def arm_move(
    ctx: PhaseContext, now: float, start: np.ndarray, goals: list[np.ndarray]
) -> JointTrajectory:
    """Through ``goals`` in turn (eq. 15 per segment), each at ``ARM_MOVE_SPEED`` on the joint
    that moves most, at least ``min_move_duration``."""
    shortest = ctx.config.place.min_move_duration
    points, times, t, here = [], [], 0.0, np.asarray(start, dtype=float)
    for goal in goals:
        duration = max(shortest, float(np.abs(goal - here).max()) / ARM_MOVE_SPEED)
        points.append(interpolate_joints(here, goal, SEGMENT_STEPS))
        times.append(t + duration * np.arange(1, SEGMENT_STEPS + 1) / SEGMENT_STEPS)
        t, here = t + duration, goal
    return JointTrajectory(ARM_JOINTS, now, np.concatenate(times), np.vstack(points))


def tool_down(
    ctx: PhaseContext, point_arm, theta: np.ndarray, roll: float | None = None
) -> np.ndarray | None:
    """The joints with the tool point at ``point_arm`` ({O_0}) pointing down, the wrist's roll
    ``roll`` (None: kept); None when out of reach."""
    x, y, z = (float(v) for v in point_arm)
    roll = float(theta[4]) if roll is None else roll
    ik = ctx.kin.solve_ik(GraspPose(x, y, z, roll, math.atan2(y, x), -math.pi / 2), theta)
    return ik.theta if ik.ok else None


def held_lengthwise(opening: float | None) -> bool:
    """The jaw closed on a supply bag across its length, not its width (the measured opening
    nearer the bag's length, ``world_model.target_half_size``)."""
    length, width, _ = target_half_size()
    return opening is not None and opening > length + width


def release_rolls(point_arm, axis_arm: float, lengthwise: bool, theta: np.ndarray) -> list[float]:
    """The two wrist rolls (the nearer to ``theta``'s first) that put a bag held by a tool
    pointing down at ``point_arm`` with its long axis along ``axis_arm`` (rad, {O_0}, modulo
    pi). The tool is R = Rz(yaw) Ry(pi/2) Rx(roll) (``jtp_planner.kinematics``): its z axis
    (a bag held across its width lies along it) points at yaw - roll, its y axis (the jaw's
    closing) at yaw + pi/2 - roll."""
    yaw = math.atan2(float(point_arm[1]), float(point_arm[0]))
    roll = yaw - axis_arm + (math.pi / 2 if lengthwise else 0.0)
    near = float(theta[4]) + math.remainder(roll - float(theta[4]), math.pi)
    return [near, near - math.copysign(math.pi, near - float(theta[4]) or 1.0)]


def jaw_level(ctx: PhaseContext, point_arm, theta: np.ndarray) -> np.ndarray | None:
    """The joints with the tool point at ``point_arm`` ({O_0}), the tool level and the jaw
    closing vertically, so that the bag lies on the lower finger: its weight presses into a
    pad instead of pulling along both (hanging from a tool pointing down, a 1 kg bag crept out
    of the 200 N grip in MuJoCo at about 2.4 mm/s and fell on the carry walk). Of the two
    rolls (±π/2) the one nearer the wrist's; None when out of reach."""
    x, y, z = (float(v) for v in point_arm)
    best = None
    for roll in (math.pi / 2, -math.pi / 2):
        ik = ctx.kin.solve_ik(GraspPose(x, y, z, roll, math.atan2(y, x), 0.0), theta)
        if ik.ok and (best is None or abs(ik.theta[4] - theta[4]) < abs(best[4] - theta[4])):
            best = ik.theta
    return best


def bag_dropped(ctx: PhaseContext) -> bool:
    """The jaw closed further than ``empty_opening``: it holds nothing any more."""
    opening = ctx.gripper_opening()
    return opening is not None and opening < ctx.config.grasp.empty_opening


class DoneOrCarry:
    """``done`` as before; in a clearing run (a drop box given) its next tick starts the carry."""

    def __init__(self, ctx: PhaseContext, done: Done, carry: CarryMemory):
        self.ctx, self.done, self.carry = ctx, done, carry

    def enter(self, now: float, event: PlannerEvent, reason: str) -> PlannerOutput:
        return self.done.enter(now, event=event, reason=reason)

    def update(self, now: float) -> PlannerOutput:
        if self.carry.box is not None and self.ctx.theta is not None:
            return self.ctx.enter(Phase.CARRY, now)
        return self.done.update(now)


class Carry:
    """The arm brings the bag into the carry pose (straight up to ``carry_z``, then to
    ``carry_x`` with the tool level and the bag lying on the lower finger: ``jaw_level``; a
    leaning torso stands up); once it stands
    still the bag's mass is estimated; then the base walks to ``place_standoff`` from the drop
    box and stands; then ``place``. A jaw that empties on the way dropped the bag: failed."""

    def __init__(self, ctx: PhaseContext, carry: CarryMemory):
        self.ctx, self.carry = ctx, carry

    def enter(self, now: float) -> PlannerOutput:
        ctx, c, cfg = self.ctx, self.carry, self.ctx.config.place
        theta = ctx.theta
        # straight up first, then to the carry pose: the bag never swings into the torso
        x, y, _ = ctx.kin.tool_point(theta)
        up = tool_down(ctx, (x, y, cfg.carry_z), theta)
        goal = jaw_level(ctx, (cfg.carry_x, 0.0, cfg.carry_z), theta if up is None else up)
        if goal is None:
            return ctx.enter(
                Phase.FAILED,
                now,
                kind=RejectionKind.UNREACHABLE,
                reason="the carry pose is out of the arm's reach",
            )
        ctx.phase = Phase.CARRY
        c.reset()
        arm = arm_move(ctx, now, theta, [goal] if up is None else [up, goal])
        c.stage, c.stage_end = "tuck", now + float(arm.times_from_start[-1])
        return ctx.out(
            PlannerEvent.CARRYING,
            arm_trajectory=arm,
            leg_trajectory=stand_up(ctx, now),
            base_velocity=np.zeros(3),
            reason="lifted: tucking the arm with the bag to carry it to the drop box",
        )

    def update(self, now: float) -> PlannerOutput:
        ctx, c = self.ctx, self.carry
        stop = np.zeros(3)
        if bag_dropped(ctx):
            return ctx.enter(
                Phase.FAILED,
                now,
                kind=RejectionKind.TARGET_LOST,
                reason=f"the bag dropped while carrying ({c.stage})",
                base_velocity=stop,
            )
        if c.stage == "tuck":
            if now < c.stage_end or not self._weighed(now):
                return ctx.out(base_velocity=stop)
            c.stage = "walk"
        if c.box is None:
            return ctx.out(base_velocity=stop)
        if c.stage == "walk":
            walk = replace(ctx.config.walk, standoff=ctx.config.place.place_standoff)
            cmd, arrived = walk_command(walk, c.box)
            if not arrived:
                return ctx.out(base_velocity=cmd)
            c.stage = "stand"
            c.stand = StandWatch(ctx.stand_feet, walk.stand_tolerance, walk.stand_timeout)
            return ctx.out(
                PlannerEvent.WALK_ARRIVED,
                base_velocity=stop,
                reason="at the drop box: stopping",
            )
        legs = ctx.leg_joints
        if legs is None:
            return ctx.out(base_velocity=stop)
        vector = np.array([legs[j] for j in LEG_JOINTS])
        if not c.stand.add(ctx.joints.stamp, vector, feet_in_base(ctx.legs, legs)):
            return ctx.out(base_velocity=stop)
        return ctx.enter(
            Phase.PLACE, now, note=c.stand.off_stance_note() if c.stand.off_stance else ""
        )

    def _weighed(self, now: float) -> bool:
        """The arm still in the carry pose: the mass from its efforts; without efforts (or
        never still for a window) the carry goes on unweighed once the arm has stopped, or
        ``weigh_timeout`` after the tuck."""
        ctx, c = self.ctx, self.carry
        still = c.efforts.still_mean()
        if still is None:
            late = now >= c.stage_end + ctx.config.place.weigh_timeout
            return late or (not c.efforts.has_efforts and ctx.arm_stalled())
        q, tau = still
        joints = {**(ctx.leg_joints or {}), **dict(zip(ARM_JOINTS, q, strict=True))}
        robot = ctx.kin.robot
        c.mass = estimate_payload_mass(robot, joints, dict(zip(ARM_JOINTS, tau, strict=True)))
        c.com = com_with_payload(robot, joints, max(c.mass, 0.0))
        return True


class Place:
    """At the box: the bag over its place (the node's: its slot in the box), ``above_height``
    up; there the place is aimed again at the box as it is then (the camera measures it while
    the arm moves: ``measure_drop_box``; a shift beyond ``REAIM_M``, as much of it as the arm
    reaches); then lowered to ``place_height`` (plus the slot's raise); the jaw opens for
    ``release_duration``; the arm rises and goes home; then ``placed``."""

    REAIM_M = 0.02  # m: a box that moved less than this while the arm came over it is kept

    def __init__(self, ctx: PhaseContext, carry: CarryMemory):
        self.ctx, self.carry = ctx, carry

    def _goals(self, box: np.ndarray, theta: np.ndarray) -> list[np.ndarray | None]:
        """The joints over ``box`` (base_link x, y) and at its release, tool down, the bag's
        long axis along the slot's (``CarryMemory.axis``) where the wrist reaches it, else as
        it hangs."""
        ctx, c, cfg = self.ctx, self.carry, self.ctx.config.place
        hip = ctx.hip_height()
        ground = -(hip if hip is not None else 0.0)  # base_link z of the ground
        height = ground + cfg.place_height + c.raise_m
        release = np.asarray(ctx.base_T_arm.actInv(np.array([*box, height])))
        over = release + np.array([0.0, 0.0, cfg.above_height])
        rolls: list[float | None] = [None]
        if c.axis is not None:
            mount = np.asarray(ctx.base_T_arm.rotation)
            axis_arm = c.axis - heading(mount)
            lengthwise = held_lengthwise(ctx.gripper_opening())
            rolls = [*release_rolls(release, axis_arm, lengthwise, theta), None]
        for roll in rolls:
            goals = [tool_down(ctx, p, theta, roll) for p in (over, release)]
            if all(g is not None for g in goals):
                return goals
        return goals

    def enter(self, now: float, note: str = "") -> PlannerOutput:
        """``note``: why the place starts from where the robot stands (for the log)."""
        ctx, c = self.ctx, self.carry
        theta = ctx.theta
        goals = self._goals(c.box, theta)
        if any(g is None for g in goals):
            return ctx.enter(
                Phase.FAILED,
                now,
                kind=RejectionKind.UNREACHABLE,
                reason=f"the drop box at {np.round(c.box, 2).tolist()} (base_link) is out of reach",
            )
        ctx.phase = Phase.PLACE
        arm = arm_move(ctx, now, theta, goals[:1])
        c.stage, c.stage_end = "over", now + float(arm.times_from_start[-1])
        c.over, c.release, c.aimed = goals[0], goals[1], np.array(c.box, dtype=float)
        return ctx.out(
            PlannerEvent.PLACING,
            arm_trajectory=arm,
            base_velocity=np.zeros(3),
            reason="at the drop box: lowering the bag into it" + (f" ({note})" if note else ""),
        )

    def _lower(self, now: float) -> PlannerOutput:
        """From over the box, aimed again at the box as it is now, down to the release."""
        ctx, c = self.ctx, self.carry
        theta, shift = ctx.theta, np.asarray(c.box, dtype=float) - c.aimed
        moved = float(np.hypot(*shift))
        goals, taken = [c.release], 0.0  # straight down, as aimed at the start
        if moved >= self.REAIM_M:
            for share in (1.0, 0.75, 0.5, 0.25):  # as much of the shift as the arm reaches
                aimed = self._goals(c.aimed + share * shift, theta)
                if all(g is not None for g in aimed):
                    goals, taken, c.over = aimed, share, aimed[0]
                    break
        arm = arm_move(ctx, now, theta, goals)
        c.stage, c.stage_end = "lower", now + float(arm.times_from_start[-1])
        if moved < self.REAIM_M:
            return ctx.out(arm_trajectory=arm)
        return ctx.out(
            PlannerEvent.PLACING,
            arm_trajectory=arm,
            reason=f"over the drop box, {moved:.2f} m from where the place was aimed (the box as "
            f"measured): {100 * taken:.0f} % of that taken",
        )

    def update(self, now: float) -> PlannerOutput:
        ctx, c, cfg = self.ctx, self.carry, self.ctx.config
        if now < c.stage_end:
            return ctx.out()
        if c.stage == "over":
            return self._lower(now)
        if c.stage == "lower":
            c.stage, c.stage_end = "release", now + cfg.place.release_duration
            return ctx.out(
                PlannerEvent.PLACING,
                gripper_command=cfg.grasp.gripper_open,
                reason="the bag in the box: opening the jaw",
            )
        if c.stage == "release":
            arm = arm_move(ctx, now, ctx.theta, [c.over, HOME])
            c.stage, c.stage_end = "home", now + float(arm.times_from_start[-1])
            return ctx.out(arm_trajectory=arm)
        mass = "unknown" if c.mass is None else f"{c.mass:.2f} kg"
        return ctx.enter(
            Phase.PLACED, now, reason=f"the bag is in the drop box (its mass {mass}), arm home"
        )


class Placed:
    """The bag is in the box: nothing more until clearing chooses the next (a reset)."""

    def __init__(self, ctx: PhaseContext):
        self.ctx = ctx

    def enter(self, now: float, reason: str) -> PlannerOutput:
        self.ctx.phase = Phase.PLACED
        return self.ctx.out(PlannerEvent.PLACED, reason=reason)

    def update(self, now: float) -> PlannerOutput:
        return self.ctx.out()
