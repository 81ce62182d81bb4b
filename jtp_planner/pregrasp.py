"""The pre-grasp pose and the descent along the jaw's axis (not in the paper; issue 33 item 3).

MoveIt's pick "approach": the gripper first reaches a pre-grasp pose ``pregrasp_distance`` back
along its approach direction (the tool's +X at the grasp, ``ee_link``), then moves straight
along that axis onto the grasp point, and closes there. Algorithm 1 (eq. 15) interpolates in
joint space from wherever the arm is, so its last centimetres come in on a curve, in general
across the grasp's axis: from beyond the bag the open jaw meets the bag's top and pushes it.
Here eq. 15 ends at the pre-grasp pose, and the descent's waypoints are the IK (eq. 14) of
points on the axis every ``descent_step``, timed by the joint speed law and at most
``descent_speed`` along the axis.

A plan made with the tool already in the descent's corridor (within
``descent_lateral_tolerance`` of the axis, at most that much beyond the pre-grasp pose along
it) descends from the tool's own depth on the axis (at most the pre-grasp's), its offset from
the axis shrinking with the square of the depth so that the last centimetres run along the
axis: a replan during
the descent, for a grasp that moved a little, does not go back up, and an approach does not
creep up to the pre-grasp pose (eq. 15 replanned every tenth of a plan would close the last
centimetres by a tenth each time).

Why the descent keeps the target in view about as long as the mounting allows: at the grasp the
camera sits 0.15 m beside the target (o_c along ee +Z), so eq. 16's angle there is
90° - 35° = 55° for any path (the toe-in, ``docs/robot.md``). For a cone of half-angle h < 55°
the blind part of any approach is at least 0.15 sin(55° - h) of tool travel (the distance from
the grasp to the cone, in ee coordinates); along the axis it is 0.15 / tan(35° + h), e.g.
2.64 cm against 2.60 cm at 90° FOV and 7.0 against 6.3 cm at 60°.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from jtp_planner.kinematics import ArmKinematics, GraspPose
from quadruped_grasp.params import param


@dataclass(frozen=True)
class PregraspConfig:
    """The pre-grasp pose and the descent along the jaw's axis."""

    pregrasp_distance: float = field(
        default=0.14,
        metadata=param(
            "m: the pre-grasp pose lies this far back along the grasp's approach axis; the jaw "
            "descends from it along the axis (0: eq. 15 straight to the grasp, the paper's plan)",
            min=0.0,
        ),
    )
    descent_speed: float = field(
        default=0.30,
        metadata=param(
            "m/s: the tool's largest speed along the axis in the descent (the joint speed law "
            "may make it slower)",
            min=1e-3,
        ),
    )
    descent_step: float = field(
        default=0.01, metadata=param("m between the descent's waypoints", min=1e-3)
    )
    descent_lateral_tolerance: float = field(
        default=0.05,
        metadata=param(
            "m: a tool this close to the axis, below the pre-grasp pose, descends from where it "
            "is (a replan during the descent does not go back up)",
            min=0.0,
        ),
    )

    @property
    def enabled(self) -> bool:
        return self.pregrasp_distance > 0.0


@dataclass(frozen=True)
class Descent:
    """The descent of one plan: joint waypoints on the axis (the last one the grasp) and each
    waypoint's distance to the grasp along the axis. ``pregrasp``: the pre-grasp joints eq. 15
    goes to first, None when the tool is already in the corridor."""

    pregrasp: np.ndarray | None
    waypoints: np.ndarray  # (m, 5)
    depths: np.ndarray  # (m,) m along the axis to the grasp, decreasing to 0


def approach_axis(kin: ArmKinematics, goal: np.ndarray) -> np.ndarray:
    """The jaw's approach direction at the grasp: ``ee_link``'s +X in {O_0} at the goal joints."""
    return kin.tool_rotation(goal)[:, 0]


def corridor_depth(
    config: PregraspConfig, axis: np.ndarray, grasp_point: np.ndarray, tool: np.ndarray
) -> float | None:
    """How far along ``axis`` the tool is from the grasp when it is inside the descent's
    corridor, else None."""
    rel = np.asarray(grasp_point, dtype=float) - np.asarray(tool, dtype=float)
    depth = float(rel @ axis)
    lateral = float(np.linalg.norm(rel - depth * axis))
    inside = (
        0.0 <= depth <= config.pregrasp_distance + config.descent_lateral_tolerance
        and lateral <= config.descent_lateral_tolerance
    )
    return min(depth, config.pregrasp_distance) if inside else None


def plan_descent(
    kin: ArmKinematics,
    config: PregraspConfig,
    grasp: GraspPose,
    goal: np.ndarray,
    tool_to_grasp: np.ndarray,
) -> Descent | None:
    """The descent onto ``grasp`` ({O_0} as it will be at the grasp; ``goal``: its IK), with
    the tool now at ``grasp - tool_to_grasp``. None: no descent (disabled, the tool already at
    the grasp, or a point of the axis the arm cannot reach: then eq. 15 goes to the goal)."""
    if not config.enabled:
        return None
    axis = approach_axis(kin, goal)
    point = grasp.position
    tool = point - np.asarray(tool_to_grasp, dtype=float)
    depth = corridor_depth(config, axis, point, tool)
    in_corridor = depth is not None
    start = depth if in_corridor else config.pregrasp_distance
    n = max(1, math.ceil(start / config.descent_step - 1e-9))
    depths = start * (1.0 - np.arange(0, n + 1) / n)  # start .. 0
    offsets = np.zeros((len(depths), 3))
    if in_corridor:
        # the tool's offset from the axis shrinks with the square of the depth: the jaw's
        # path is tangent to the axis at the grasp, its last centimetres along it
        along = float((point - tool) @ axis)
        aside = tool - (point - along * axis)
        offsets = np.outer((depths / max(along, 1e-9)) ** 2, aside)
        depths, offsets = (depths[1:], offsets[1:]) if n > 1 else (depths[-1:], offsets[-1:])
    joints = []
    seed = goal
    for s, off in zip(depths[::-1], offsets[::-1], strict=True):  # from the grasp up
        ik = kin.solve_ik(grasp.translated(*(off - s * axis)), seed=seed)
        if not ik.ok:
            return None
        joints.append(ik.theta)
        seed = ik.theta
    joints = np.array(joints[::-1])
    joints[-1] = goal
    if in_corridor:
        return Descent(None, joints, depths)
    return Descent(joints[0], joints[1:], depths[1:])


def along_axis_times(descent: Descent, start_depth: float, speed: float) -> np.ndarray:
    """The least time (s) of each of the descent's segments: at most ``speed`` along the axis,
    from ``start_depth`` (where the descent starts) down its waypoints' depths."""
    steps = np.abs(np.diff(np.concatenate([[start_depth], descent.depths])))
    return steps / speed
