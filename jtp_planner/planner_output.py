"""What the planner gives back: a ``PlannerOutput`` per call (the phase, trajectories, the
gripper command, the view angle, the event), trajectories without ROS, and the counts."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from jtp_planner.visibility import VisibilityStats
from quadruped_grasp.wire import Phase, PlannerEvent, RejectionKind


@dataclass(frozen=True)
class JointTrajectory:
    """A trajectory_msgs/JointTrajectory without ROS: start_time + times_from_start."""

    joint_names: tuple[str, ...]
    start_time: float
    times_from_start: np.ndarray  # (K,), > 0, increasing
    positions: np.ndarray  # (K, len(joint_names))

    @property
    def duration(self) -> float:
        return float(self.times_from_start[-1])


@dataclass(frozen=True)
class PlannerOutput:
    phase: Phase
    arm_trajectory: JointTrajectory | None = None
    leg_trajectory: JointTrajectory | None = None
    gripper_command: float | None = None
    visibility: float | None = None  # eq. 16 angle at the measured joints (rad)
    base_velocity: np.ndarray | None = None  # (vx, vy, yaw rate) for cmd_vel while walking
    event: PlannerEvent = PlannerEvent.NONE
    rejection: RejectionKind | None = None  # with event POSE_REJECTED / FAILED
    reason: str = ""


@dataclass
class PlannerStats:
    plans: int = 0
    visibility: VisibilityStats = field(default_factory=VisibilityStats)
    rejected_poses: int = 0
    # valid or not, not used: the phase, an older stamp, no arm state, no grasp requested, e-stop
    # (target points too)
    ignored_poses: int = 0
    outlier_poses: int = 0  # G_r ignored by the outlier gate
    rejected_joint_states: int = 0
    old_joint_states: int = 0  # stamped too far before (or after: another clock) the newest
    time_resets: int = 0
    failures: int = 0  # planner-level: unreachable, impossible squat, target lost
    walks: int = 0  # walks to a far target started
    walks_arrived: int = 0  # ... that reached the standoff and stood
    scans: int = 0
    target_points: int = 0  # gdc target points used
    rejected_target_points: int = 0
    replan_failures: int = 0  # replans that failed while the plan under way went on
    leans: int = 0  # approaches that lean the torso (whole-body reach)
    torso_gazes: int = 0  # waypoints where eq. 22 turned the torso too
