"""A clear episode's figures (issue 33): what the recorder logs of the clear world and of jtp's
clearing, and the figures scored from it. ROS-free: the recorder feeds a ``ClearingLog``.

- **clearance_rate**: bags in the drop box at the end (ground truth: the bag's centre inside
  the box's walls, below their top) over the bags of the layout.
- **picks_per_hour**: bags in the box per hour of sim time (the whole episode).
- **wrong_picks**: distractors lifted more than ``LIFTED_M`` above where they lay.
- **distractors_pushed**: distractors not lifted but moved more than ``PUSHED_M`` over the
  floor from where they lay (the robot, the arm or a carried bag ran into them).
- **drops**: jtp's count (a jaw that emptied while carrying); **place_failures** jtp's count
  of carries that failed with the bag held (the box out of reach); **bags_lifted** the ground
  truth's (a bag risen more than ``LIFTED_M``).
- **falls**: the robot fell (the recorder's ground truth).
- **time_per_pick_s**: sim s from the start of clearing (the first ``picking``) to the last
  place, over the bags placed.
- **objects**: per body of the layout, its kind, where it lay first and at the end (world, m),
  its tilt at the end (deg, its z axis from the vertical), while it was carried (``LIFTED_M``
  above where it lay, not within the box's walls) its largest tilt and its last (over the box,
  just before it went in: how it hung when the jaw let it go), whether it was lifted, pushed, and
  (bags) whether it ended in the box and where it lay at each place (``at_places_m``: at the
  status that counted that place, so which release disturbed which bag shows): where a placed
  bag that is not counted came to rest (on the walls, stacked above them, beside the box).
- **visibility_approaching**: the share of jtp's ticks in ``approach`` while clearing with the
  target within half the FOV (eq. 16 at the measured joints, to jtp's estimate of its target:
  jtp's view, not the ground truth's; its status's ``approach_in_view / approach_ticks``).

Times are the status's ``stamp`` (jtp's joint-state time), so a lockstep episode gives the
same figures every run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadruped_grasp.world_model import DROP_BOX_HALF_SIZE, DROP_BOX_XY_YAW

LIFTED_M = 0.10  # m above the first height: lifted (as a grasp episode's success)
PUSHED_M = 0.05  # m over the floor from where it lay: a distractor pushed (a collision)
DONE_STATES = ("no_bag", "time_up")  # clearing's states once it has stopped choosing


@dataclass
class ClearingLog:
    bodies: tuple[tuple[str, str], ...]  # (body, "bag" | "distractor"), sim/object_poses order
    first: np.ndarray | None = None  # (N, 3) world positions of the first sample
    last: np.ndarray | None = None
    max_z: np.ndarray | None = None
    tilt_deg: np.ndarray | None = None  # (N,) the last sample's tilts, when it had orientations
    # (N,) while carried (LIFTED_M above its first height, not within the box's walls): the
    # largest tilt and the last (over the box, just before it was lowered in); NaN: never
    carried_tilt_max: np.ndarray | None = None
    carried_tilt_last: np.ndarray | None = None
    at_places: list[np.ndarray] = field(default_factory=list)  # ``last`` at each place
    status: dict[str, str] = field(default_factory=dict)  # jtp's last clearing status
    started_at: float | None = None  # sim s of the first "picking"
    placed_at: list[float] = field(default_factory=list)  # sim s of each place
    ended_at: float | None = None  # sim s when clearing stopped choosing after a start

    def add_objects(self, positions: np.ndarray, quaternions_xyzw=None) -> None:
        """One sample of every body's position (world) and, optionally, orientation."""
        p = np.asarray(positions, dtype=float).reshape(-1, 3)
        if p.shape[0] != len(self.bodies):
            return
        if self.first is None:
            self.first, self.max_z = p.copy(), p[:, 2].copy()
        self.last = p
        self.max_z = np.maximum(self.max_z, p[:, 2])
        if quaternions_xyzw is not None:
            tilt = tilts_deg(quaternions_xyzw)
            self.tilt_deg = tilt if tilt.shape[0] == p.shape[0] else None
            if self.tilt_deg is None:
                return
            if self.carried_tilt_max is None:
                self.carried_tilt_max = np.full(p.shape[0], np.nan)
                self.carried_tilt_last = np.full(p.shape[0], np.nan)
            for i in range(p.shape[0]):
                if p[i, 2] >= self.first[i, 2] + LIFTED_M and not in_drop_box(p[i]):
                    self.carried_tilt_max[i] = np.fmax(self.carried_tilt_max[i], tilt[i])
                    self.carried_tilt_last[i] = tilt[i]

    def add_status(self, values: dict[str, str]) -> None:
        """One clearing status, timed by its ``stamp``."""
        t = float(values.get("stamp", "nan"))
        placed = int(values.get("placed", "0") or 0)
        if values.get("state") == "picking" and self.started_at is None:
            self.started_at = t
        while len(self.placed_at) < placed:
            self.placed_at.append(t)
            if self.last is not None:
                self.at_places.append(self.last.copy())
        if self.started_at is not None and values.get("state") in DONE_STATES:
            self.ended_at = self.ended_at if self.ended_at is not None else t
        self.status = dict(values)


def tilts_deg(quaternions_xyzw) -> np.ndarray:
    """Each orientation's tilt: the angle of its z axis from the world's vertical (deg). A
    quaternion of another norm is normalised; a zero one gives NaN."""
    q = np.asarray(quaternions_xyzw, dtype=float).reshape(-1, 4)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y = q[:, 0], q[:, 1]
    return np.degrees(np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)))


def in_drop_box(position, box_xy_yaw=DROP_BOX_XY_YAW, half_size=DROP_BOX_HALF_SIZE) -> bool:
    """Whether a point (world) lies inside the drop box's walls, below their top."""
    x, y, yaw = box_xy_yaw
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = float(position[0]) - x, float(position[1]) - y
    u, v = c * dx + s * dy, -s * dx + c * dy
    return abs(u) < half_size[0] and abs(v) < half_size[1] and float(position[2]) < 2 * half_size[2]


def ratio(values: dict[str, str], part: str, whole: str) -> float:
    n = int(values.get(whole, "0") or 0)
    return int(values.get(part, "0") or 0) / n if n else math.nan


def clearing_figures(log: ClearingLog, sim_time_s: float, fell: bool) -> dict:
    """The episode's clearing figures (the module's docstring)."""
    kinds = [k for _, k in log.bodies]
    bags = [i for i, k in enumerate(kinds) if k == "bag"]
    others = [i for i, k in enumerate(kinds) if k == "distractor"]
    risen = (
        np.zeros(len(kinds), dtype=bool) if log.first is None else log.max_z - log.first[:, 2]
    ) > LIFTED_M
    pushed = (
        np.zeros(len(kinds), dtype=bool)
        if log.first is None
        else np.hypot(*(log.last[:, :2] - log.first[:, :2]).T) > PUSHED_M
    ) & ~risen  # moved over the floor, not lifted (a lifted one counts as lifted)
    in_box = 0 if log.last is None else sum(in_drop_box(log.last[i]) for i in bags)
    placed = log.placed_at
    per_pick = (
        (placed[-1] - log.started_at) / len(placed)
        if placed and log.started_at is not None
        else math.nan
    )
    hours = sim_time_s / 3600.0
    return {
        "bags": len(bags),
        "distractors": len(others),
        "bags_in_box": int(in_box),
        "clearance_rate": in_box / len(bags) if bags else math.nan,
        "picks_per_hour": in_box / hours if hours > 0 else math.nan,
        "wrong_picks": int(sum(risen[i] for i in others)),
        "distractors_pushed": int(sum(pushed[i] for i in others)),
        "bags_lifted": int(sum(risen[i] for i in bags)),
        "drops": int(log.status.get("drops", "0") or 0),
        "place_failures": int(log.status.get("place_failures", "0") or 0),
        "placed": len(placed),
        "falls": int(bool(fell)),
        "time_per_pick_s": per_pick,
        "visibility_approaching": ratio(log.status, "approach_in_view", "approach_ticks"),
        "started_at_s": log.started_at if log.started_at is not None else math.nan,
        "ended_at_s": log.ended_at if log.ended_at is not None else math.nan,
        "objects": objects(log, risen, pushed),
        "status": dict(log.status),
    }


def objects(log: ClearingLog, risen: np.ndarray, pushed: np.ndarray) -> list[dict]:
    """Per body, what :func:`clearing_figures` says of it (its docstring's ``objects``)."""
    if log.first is None or log.last is None:
        return []
    rows = []
    for i, (body, kind) in enumerate(log.bodies):
        row = {
            "body": body,
            "kind": kind,
            "first_m": [round(float(v), 3) for v in log.first[i]],
            "last_m": [round(float(v), 3) for v in log.last[i]],
            "lifted": bool(risen[i]),
            "pushed": bool(pushed[i]),
        }
        if log.tilt_deg is not None and math.isfinite(log.tilt_deg[i]):
            row["tilt_deg"] = round(float(log.tilt_deg[i]), 1)
        if log.carried_tilt_max is not None and math.isfinite(log.carried_tilt_max[i]):
            row["carried_tilt_max_deg"] = round(float(log.carried_tilt_max[i]), 1)
            row["carried_tilt_last_deg"] = round(float(log.carried_tilt_last[i]), 1)
        if kind == "bag":
            row["in_box"] = bool(in_drop_box(log.last[i]))
            row["at_places_m"] = [[round(float(v), 3) for v in at[i]] for at in log.at_places]
        rows.append(row)
    return rows
