"""d_min, one definition for the graph (paper sec. 3.3, Algorithm 1 steps 13-19).

Near the target the paper stops detecting ("when the distance between the EE and the object is
less than 20 cm, the grasp detection algorithm stops its process and the planned trajectory does
not change"). Two nodes act on that distance: gdc stops publishing poses, jtp follows its last
plan blind, and jtp holds the arm when poses stop coming while it is still far. Each measured it
its own way, and between the two ways there was a band where gdc had stopped while jtp waited
for poses (a real-time far-dtbs episode timed out in it): gdc from ``ee_link`` to the last point
it had published, in arm_base_link as it was at that frame (a squat since had moved it); jtp from
its tool point to the last pose it had *accepted* (an outlier it had ignored was gdc's last).

Now both measure one thing, here: ``approach_distance``, from the tool point (``ee_link``, the
TCP of eq. 19-21) to the last grasp point gdc published, moved into the present arm base by the
torso's motion since that frame (``point_now``, from the planted feet, as jtp moves its grasp),
and the thresholds come from one ``ApproachDistances``:

- gdc stops detecting below ``stop_detection`` (d_min + margin: its poses degrade in the last
  centimetres) and detects again beyond ``resume_detection`` (+ hysteresis);
- jtp follows its plan blind below ``d_min`` (to its own estimate of the target, as Algorithm
  1 does) and holds for want of poses only beyond ``hold_beyond`` = ``resume_detection``:
  where jtp waits for poses, gdc sends them; where gdc has stopped, jtp goes on.

The three values reach both nodes from one place: the same parameters (``d_min``,
``d_min_margin``, ``resume_hysteresis``) with these defaults, and grasp_launch's shared
override ``--param '*:d_min:=0.25'`` (``quadruped_grasp.nodes.SHARED_PARAMETERS``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from quadruped_grasp.leg_kinematics import base_motion_from_feet

D_MIN_M = 0.20
"""d_min of Algorithm 1 (m): the tool-to-target distance below which the JTP stops replanning
and follows its last plan blind (steps 13-19)."""
D_MIN_MARGIN_M = 0.05
RESUME_HYSTERESIS_M = 0.05


@dataclass(frozen=True)
class ApproachDistances:
    d_min: float = D_MIN_M
    margin: float = D_MIN_MARGIN_M
    hysteresis: float = RESUME_HYSTERESIS_M

    def __post_init__(self) -> None:
        if not (self.d_min >= 0.0 and self.margin >= 0.0 and self.hysteresis >= 0.0):
            raise ValueError(f"d_min, margin and hysteresis must be >= 0: {self}")

    @property
    def stop_detection(self) -> float:
        return self.d_min + self.margin

    @property
    def resume_detection(self) -> float:
        return self.stop_detection + self.hysteresis

    @property
    def hold_beyond(self) -> float:
        """jtp holds for want of poses only farther than this: where gdc detects."""
        return self.resume_detection


def approach_distance(tool_point, target) -> float:
    """The one d_min distance: the tool point to a target point, both in one frame (m)."""
    return float(np.linalg.norm(np.asarray(tool_point, float) - np.asarray(target, float)))


def point_now(
    point_then,
    feet_then: Mapping[str, np.ndarray] | None,
    feet_now: Mapping[str, np.ndarray] | None,
    base_T_arm,
) -> np.ndarray:
    """A point measured in the arm base {O_0} when the feet (in base_link) were ``feet_then``,
    in the present {O_0} (the feet ``feet_now``): the torso's motion over planted feet, a squat
    or a lean, taken out. ``base_T_arm``: base_link -> arm_base_link (pinocchio SE3). Without
    both feet sets, the point as it was."""
    p = np.asarray(point_then, dtype=float)
    if feet_then is None or feet_now is None:
        return p
    rotation, shift = base_motion_from_feet(feet_then, feet_now)  # the present base, before
    rot_ba, p_ba = base_T_arm.rotation, base_T_arm.translation
    r_arm = rot_ba.T @ rotation @ rot_ba  # the present {O_0} in the earlier one
    t_arm = rot_ba.T @ (rotation @ p_ba + shift - p_ba)
    return r_arm.T @ (p - t_arm)
