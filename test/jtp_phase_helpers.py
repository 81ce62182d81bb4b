"""Shared set-up of the phase tests (test_jtp_phases_*.py): a planner on a standing robot, joint
states, and an approach under way."""

from __future__ import annotations

import numpy as np

from jtp_planner.kinematics import ArmKinematics, GraspPose
from jtp_planner.planner import JointTrajectoryPlanner
from jtp_planner.planner_config import PlannerConfig
from quadruped_grasp import names
from quadruped_grasp.robot_model import ARM_HOME
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.wire import Phase

STAND = standing_joint_positions()
HOME = np.array([ARM_HOME[j] for j in names.ARM_JOINTS])
GRASP = GraspPose.top_down(0.7, 0.0, -0.35)  # on the sorting box, in reach without a squat
_KIN: list[ArmKinematics] = []


def kinematics() -> ArmKinematics:
    """One ArmKinematics for every test (building it checks the closed forms: slow)."""
    if not _KIN:
        _KIN.append(ArmKinematics())
    return _KIN[0]


def planner(**flat) -> JointTrajectoryPlanner:
    return JointTrajectoryPlanner(PlannerConfig.flat(**flat), kinematics=kinematics())


def state(p: JointTrajectoryPlanner, t: float, arm=HOME, gripper: float | None = None, legs=None):
    """A joint state at ``t``: standing (or ``legs``), the arm at ``arm``, the jaw open
    ``gripper`` m (None: no gripper_joint). After a gap longer than the timeline's jump the
    stream continues with three stamps (a forward jump counts once seen 3 times in a row)."""
    joints = {**STAND, **(legs or {}), **dict(zip(names.ARM_JOINTS, arm, strict=True))}
    if gripper is not None:
        joints[names.GRIPPER_JOINT] = gripper / 2
    newest = p.timeline.newest
    gap = newest is not None and t - newest > p.timeline.jump
    for s in (t - 0.002, t - 0.001, t) if gap else (t,):
        out = p.on_joint_state(list(joints), list(joints.values()), s)
    assert out is None, out.reason
    return joints


def approaching(p: JointTrajectoryPlanner, t: float = 1.0, grasp: GraspPose = GRASP, **kw):
    """``p`` in the approach of ``grasp`` planned at ``t`` from home."""
    state(p, t, **kw)
    out = p.on_grasp(grasp, t)
    assert p.phase is Phase.APPROACH and p.plan is not None, out.reason
    return out
