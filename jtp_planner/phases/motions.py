"""The motions more than one phase sends: hold where the joints are, stand the torso up over its
planted feet (onto the standing pose when the feet are near their standing places), raise the
tool keeping its orientation."""

from __future__ import annotations

import numpy as np

from jtp_planner.interpolation import interpolate_joints
from jtp_planner.kinematics import GraspPose
from jtp_planner.phases.context import PhaseContext
from jtp_planner.planner_output import JointTrajectory
from quadruped_grasp.leg_kinematics import LegIKError, feet_in_base
from quadruped_grasp.names import ARM_JOINTS, LEG_JOINTS
from quadruped_grasp.standing import standing_joint_positions

# arm moves of the walk (gaze, home) and the torso's stand-up: slow enough for every joint's
# speed limit
ARM_MOVE_SPEED = 0.6  # rad/s on the joint that moves most
# Planted feet this close to their standing places (after the torso's own motion is taken out)
# stand up onto the standing pose itself; farther off, over where they are.
STAND_CAPTURE_M = 0.05
STANDS_ALREADY_RAD = 0.01  # every leg joint this close to the goal: no trajectory


def hold_trajectories(
    ctx: PhaseContext,
) -> tuple[JointTrajectory | None, JointTrajectory | None]:
    """Stop where we are: one-point trajectories at the measured joints (legs only while a
    squat or a lean is under way)."""
    hold = legs = None
    theta, stamp, plan = ctx.theta, ctx.joints.stamp, ctx.episode.plan
    if theta is not None:
        hold = JointTrajectory(ARM_JOINTS, stamp, np.array([0.1]), theta[None, :])
        leg_now = ctx.leg_joints
        moves_legs = plan is not None and (plan.squat is not None or plan.torso is not None)
        if moves_legs and leg_now is not None:
            legs = JointTrajectory(
                LEG_JOINTS,
                stamp,
                np.array([0.1]),
                np.array([[leg_now[j] for j in LEG_JOINTS]]),
            )
    return hold, legs


def stand_up(ctx: PhaseContext, now: float, min_duration: float = 0.5) -> JointTrajectory | None:
    """The torso back to the stand over its planted feet: before a walk (the leg controller
    refuses cmd_vel until it is done), to carry, or to lift when the arm cannot; None when it
    stands already.

    Feet within ``STAND_CAPTURE_M`` of their standing places go to the standing pose itself,
    not to the measured feet: the measured joints carry the legs' tracking error (their sag
    under the arm and the bag), and a stand-up onto them made it the next reference, whose
    sag the next stand-up took in again. In clear seed 7 the references drifted pick after
    pick until a hip needed its limit in a turn and every walk aborted."""
    stance = ctx.stance()
    if stance is None:
        return None
    try:
        legs = ctx.whole_body.legs_at(stance, np.zeros(6))
    except LegIKError:
        return None
    planted = feet_in_base(ctx.legs, legs)  # the torso at the stand over the planted feet
    off = max(float(np.linalg.norm(planted[k] - ctx.stand_feet[k])) for k in ctx.stand_feet)
    if off <= STAND_CAPTURE_M:
        legs = standing_joint_positions()
    start = np.array([ctx.leg_joints[j] for j in LEG_JOINTS])
    goal = np.array([legs[j] for j in LEG_JOINTS])
    largest = float(np.abs(goal - start).max())
    if largest < STANDS_ALREADY_RAD:
        return None
    duration = max(min_duration, largest / ARM_MOVE_SPEED)
    return JointTrajectory(LEG_JOINTS, now, np.array([duration]), goal[None, :])


def rise(
    ctx: PhaseContext, height: float, duration: float, now: float
) -> tuple[JointTrajectory | None, str]:
    """Raise the tool by ``height`` from ``now``, keeping its orientation (eq. 15 in joint
    space); None and the reason when the raised pose is unreachable."""
    theta = ctx.theta
    if theta is None:
        return None, "no arm joint state"
    here = GraspPose.from_position_rotation(ctx.kin.tool_point(theta), ctx.kin.tool_rotation(theta))
    ik = ctx.kin.solve_ik(here.translated(dz=height), seed=theta)
    if not ik.ok:
        return None, ik.reason
    steps = 10
    wps = interpolate_joints(theta, ik.theta, steps)
    times = duration * np.arange(1, steps + 1) / steps
    return JointTrajectory(ARM_JOINTS, now, times, wps), ""
