"""What the phases remember: about the current target (``Episode``) and about the walk to a far
target (``WalkMemory``). The planner starts both afresh on a reset, a walk starts a new episode."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jtp_planner.algorithm1 import Plan
from jtp_planner.walk_to import StandWatch
from quadruped_grasp.grasp_pose import GraspPose


@dataclass
class Episode:
    """What the phase machine remembers about the current target; ``reset`` starts afresh."""

    plan: Plan | None = None
    grasp: GraspPose | None = None  # the last accepted G_r
    grasp_stamp: float = -math.inf
    grasp_feet: dict[str, np.ndarray] | None = None  # feet in base_link when G_r was measured
    lean: np.ndarray | None = None  # the approach's torso goal (stance frame) once it leans
    replan_retry_at: float = -math.inf  # after a failed replan, the next try
    close_start: float | None = None
    lift_end: float | None = None
    retreat_end: float | None = None
    attempt: int = 1  # grasp attempt under way (see max_attempts)
    observe: np.ndarray | None = None  # joints the first approach started from
    waiting_since: float | None = None  # after a retreat, no plan yet since then
    searched: bool = False  # went back to `observe` already
    holding: bool = False  # approach paused for want of fresh grasp poses
    hold_since: float = -math.inf  # when the hold under way began
    # the last pose gdc sent (accepted or not: gdc's d_min gate measures to it) and the feet
    seen: np.ndarray | None = None
    seen_feet: dict[str, np.ndarray] | None = None


@dataclass
class WalkMemory:
    """The walk-to-target phases' memory (walk_to.py)."""

    target: np.ndarray | None = None  # newest target point, base_link
    target_stamp: float = -math.inf
    last_gaze: float = -math.inf
    stand: StandWatch | None = None
    home_end: float | None = None  # the arm's move home after the walk ends then
    scan_index: int = 0
    scan_next: float = -math.inf
    idle_since: float | None = None
