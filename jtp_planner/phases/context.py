"""What every phase reads and writes: the measured joints, the grasp in the frames the phases
use, the configuration, the counts, the memories and the output builder.

A phase unit (``PhaseUnit``) has ``enter`` (the transition into it: its state set, its first
output) and ``update`` (one timer tick while it is the planner's phase). Units change the phase
only through ``PhaseContext.enter``, which looks the target up in the planner's phase table;
what they share lives here (``Episode``, ``WalkMemory``), never in another unit.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from jtp_planner.algorithm1 import Plan, PlanContext, make_plan
from jtp_planner.episode import Episode, WalkMemory
from jtp_planner.kinematics import ArmKinematics, GraspPose
from jtp_planner.measured_joints import MeasuredJoints
from jtp_planner.planner_config import PlannerConfig
from jtp_planner.planner_output import PlannerOutput, PlannerStats
from jtp_planner.target_estimator import TargetEstimator
from jtp_planner.visibility import VisibilityOptimizer, view_angle
from jtp_planner.whole_body import WholeBody, feasible_grasp
from quadruped_grasp import names
from quadruped_grasp.approach import point_now
from quadruped_grasp.leg_kinematics import (
    LegGeometry,
    base_motion_from_feet,
    current_hip_height,
    feet_in_base,
)
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.wire import Phase, PlannerEvent


class PhaseUnit(Protocol):
    """One phase: ``enter(now, ...)`` switches to it (each unit takes its own keywords),
    ``update(now)`` is its timer tick."""

    def enter(self, now: float, **kw) -> PlannerOutput: ...

    def update(self, now: float) -> PlannerOutput: ...


class PhaseContext:
    """The planner's state and services as the phases see them."""

    def __init__(self, config: PlannerConfig, kin: ArmKinematics, legs: LegGeometry):
        self.config, self.kin, self.legs = config, kin, legs
        self.optimizer = VisibilityOptimizer(kin, config.plan.visibility)
        self.whole_body = WholeBody(
            kin, legs, config.plan.whole_body, config.plan.squat, config.grasp.lift_height
        )
        self.plan_context = PlanContext(config.plan, kin, self.optimizer, legs, self.whole_body)
        self.stats = PlannerStats()
        self.estimator = TargetEstimator(config.target)
        # arm_base_link in base_link (fixed): target points arrive in the first
        standing = standing_joint_positions()
        stand = kin.robot.q_from_joints(standing)
        self.base_T_arm = kin.robot.relative_pose(stand, names.BASE_FRAME, names.ARM_BASE_FRAME)
        # the feet standing (a walk squares up to them): where the stand check expects them
        self.stand_feet = feet_in_base(legs, standing)
        self.scan_allowed = True  # the node clears it while no grasp is requested
        self.phases: dict[Phase, PhaseUnit] = {}  # the planner's phase table
        self.reset()

    def reset(self) -> None:
        """Everything about the target and the joints forgotten: idle."""
        self.phase = Phase.IDLE
        self.episode = Episode()
        self.walk = WalkMemory()
        self.joints = MeasuredJoints(self.config.grasp.stall_window)
        self.estimator.reset()

    def enter(self, phase: Phase, now: float, **kw) -> PlannerOutput:
        """Into ``phase`` through its unit's ``enter``."""
        return self.phases[phase].enter(now, **kw)

    # --- the output builder -----------------------------------------------------------------
    def out(self, event: PlannerEvent = PlannerEvent.NONE, **kw) -> PlannerOutput:
        """The output of this call: the phase now, the view angle at the measured joints."""
        if event is PlannerEvent.POSE_IGNORED:
            self.stats.ignored_poses += 1
        return PlannerOutput(self.phase, visibility=self.visibility_angle(), event=event, **kw)

    # --- the measured joints ----------------------------------------------------------------
    @property
    def theta(self) -> np.ndarray | None:
        """theta_real: the measured arm joints."""
        return self.joints.arm

    @property
    def leg_joints(self) -> dict[str, float] | None:
        return self.joints.legs

    def feet(self) -> dict[str, np.ndarray] | None:
        legs = self.leg_joints
        return None if legs is None else feet_in_base(self.legs, legs)

    def hip_height(self) -> float | None:
        legs = self.leg_joints
        return None if legs is None else current_hip_height(self.legs, legs)

    def gripper_opening(self) -> float | None:
        """Measured jaw opening (m): twice gripper_joint, one finger's travel."""
        travel = self.joints.positions.get(names.GRIPPER_JOINT)
        return None if travel is None else 2.0 * travel

    def arm_stalled(self) -> bool:
        """The arm joints moved less than ``stall_tolerance`` over the last ``stall_window``."""
        return self.joints.stalled(self.config.grasp.stall_tolerance)

    def in_base(self, position_arm) -> np.ndarray:
        """A point of arm_base_link in base_link (the robot standing)."""
        return np.asarray(self.base_T_arm.act(np.asarray(position_arm, dtype=float)), dtype=float)

    # --- the grasp in the phases' frames ----------------------------------------------------
    def current_grasp(self) -> GraspPose | None:
        """The latest G_r in the current {O_0}: the torso's motion since it was measured (a
        squat lifts it, a lean shifts and turns it), from the planted feet."""
        ep = self.episode
        if ep.grasp is None:
            return None
        now, then = self.feet(), ep.grasp_feet
        if now is None or then is None:
            return ep.grasp
        rotation, shift = base_motion_from_feet(then, now)  # the present base in the earlier
        rot_ba = self.base_T_arm.rotation
        r_arm = rot_ba.T @ rotation @ rot_ba  # the present {O_0} in the earlier one
        position = point_now(ep.grasp.position, then, now, self.base_T_arm)
        turned = math.acos(max(-1.0, min(1.0, (float(np.trace(r_arm)) - 1.0) / 2.0)))
        if turned < 2e-3:  # a squat (its legs' tracking errors tilt the body by a mrad or so)
            return ep.grasp.translated(*(position - ep.grasp.position))
        # turned: the same approach in the world, as the 5-DoF arm can take it (eq. 13)
        return feasible_grasp(position, r_arm.T @ ep.grasp.rotation())[0]

    def visibility_angle(self) -> float | None:
        theta, grasp = self.theta, self.current_grasp()
        if theta is None or grasp is None:
            return None
        return float(view_angle(self.kin, theta, grasp.position))

    # The estimator fits the target's motion in the stance frame (fixed in the world while the
    # feet stand): in {O_0} a leaning torso would read as a moving target.
    def stance(self):
        legs = self.leg_joints
        return None if legs is None else self.whole_body.stance(legs)

    def in_stance(self, grasp: GraspPose, stance) -> GraspPose:
        """``grasp`` ({O_0} now) in the stance frame, for the estimator."""
        if stance is None:
            return grasp
        p = self.whole_body.to_stance(stance, grasp.position)
        return GraspPose(*(float(v) for v in p), grasp.roll, grasp.yaw, grasp.pitch)

    def from_stance(self, aimed: GraspPose, grasp: GraspPose, stance) -> GraspPose:
        """The estimator's aim (stance frame) back in {O_0}, with ``grasp``'s orientation."""
        if stance is None:
            return aimed
        p = self.whole_body.point_in_arm(stance.pose, aimed.position)
        return GraspPose(*(float(v) for v in p), grasp.roll, grasp.yaw, grasp.pitch)

    def target_moving(self) -> bool:
        """The estimator's fit of the last detections reads a significant motion (a lead)."""
        return bool(np.any(self.estimator.velocity() != 0.0))

    # --- Algorithm 1 ------------------------------------------------------------------------
    def _plan_for(self, theta_real: np.ndarray, grasp: GraspPose, now: float) -> Plan:
        plan = make_plan(
            self.plan_context, theta_real, grasp, self.leg_joints, now, self.episode.lean
        )
        for res in plan.optimised:
            self.stats.visibility.add(res)
        self.stats.plans += 1
        return plan

    def make_plan(
        self, theta_real: np.ndarray, grasp: GraspPose, now: float, blind: bool = False
    ) -> Plan:
        """Algorithm 1's plan for ``grasp`` as the estimator aims it: at the robust fit's
        position when ``smooth_target`` (orientation and height from the newest pose), led by
        the target's motion when it moves (``blind``: within d_min, by the blind caps)."""
        stance = self.stance()
        aimed, v = self.estimator.aim(self.in_stance(grasp, stance))
        aimed = self.from_stance(aimed, grasp, stance)
        plan = self._plan_for(theta_real, aimed, now)
        age = now - self.episode.grasp_stamp
        # Within d_min the lead is made again for the led plan's own duration (its descent
        # from where the tool is can be much shorter than the unled plan's way round).
        for _ in range(2 if blind else 1):
            lead = self.estimator.lead(v, age, plan.duration, blind)
            if lead is None:  # not moving
                return plan
            offset = np.array([lead[0], lead[1], 0.0])
            if stance is not None:  # the lead is in the stance frame: turn it into {O_0}
                offset = self.whole_body.arm_frame(stance.pose)[0].T @ offset
            plan = self._plan_for(theta_real, aimed.translated(*offset), now)
        return plan
