"""Which bag next (issue 33, "Target choice"): the bags seen, remembered in the odometry frame,
and the choice of the next one to pick. ROS-free; ``jtp_node`` feeds it gdc's detections
placed in ``odom`` (:class:`CameraInOdom`) and asks it for the next target.

- **Association.** Each detection of a frame goes to the nearest remembered bag within
  ``association_radius`` (pairs taken nearest first, one detection per bag); the bag's position
  becomes the mean of its sightings, the newest weighted at least ``position_gain``: the legs'
  odometry drifts over an episode, and with the plain mean a bag seen again after a carry
  could lie beyond the radius from its lagging mean and be remembered twice (clear seed 7:
  16 bags remembered for 5; the stale copy is walked to and dropped when not found). A
  detection near none is a new bag.
- **States.** ``seen`` (a candidate), ``picked`` (grasped and lifted), ``skipped`` (after
  ``max_failed_attempts`` failed attempts: another bag is tried), ``lost`` (dropped: not
  re-detected near its place in ``drop_after_misses`` frames in a row that should have shown
  it; seen there again, it is ``seen`` again with its history, so a bag the detector finds only
  now and then keeps its misses in its cost instead of coming back as a new bag each time:
  clear seed 7 in real time chose and dropped 17 such copies of two bags in 55 s; it is a
  candidate again only once seen ``confirm_sightings`` frames in a row, and a chosen bag
  dropped so counts a failed attempt: in clear seed 7 in lockstep a far bag the detector
  found only now and then was chosen and dropped every second, the search turn and the walk
  to it taking turns, until the robot fell), ``gone``
  (carried off and not placed: seen again, a new bag). Only ``seen`` bags are candidates and
  count as bags left.
- **Re-observation.** A bag is chosen again only from a frame that saw it: ``next_target``
  skips bags not seen within ``confirm_within`` s, and a frame that should show a bag but does
  not counts a miss (:meth:`BagMemory.observe` with the frame's view test).
- **Cost.** ``cost`` policy: the walk distance (m, from the base to the bag), plus
  ``step_cost`` when the bag is not reachable without stepping (``walk_to.should_walk``: the
  same test that starts a walk), plus ``visibility_cost`` x (1 - visibility), visibility the
  share of the frames that should have shown the bag that did (seen / (seen + missed)) decayed
  by the age of the last sighting over ``recent_s``. ``nearest`` policy (the baseline): the
  walk distance alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from jtp_planner.walk_to import WalkToConfig, should_walk
from quadruped_grasp.params import param


class BagState(Enum):
    SEEN = "seen"
    PICKED = "picked"
    SKIPPED = "skipped"  # too many failed attempts
    LOST = "lost"  # not re-detected where it should have been seen (seen there again: seen)
    GONE = "gone"  # carried off and not placed (dropped, a failed place): seen again, a new bag


class ChoicePolicy(Enum):
    COST = "cost"
    NEAREST = "nearest"  # the baseline: nearest bag first


@dataclass(frozen=True)
class TargetsConfig:
    association_radius: float = field(
        default=0.25,
        metadata=param("m (odom): a detection this near a remembered bag is that bag", min=1e-3),
    )
    position_gain: float = field(
        default=0.3,
        metadata=param(
            "the least weight of a sighting in its bag's remembered position (1: the newest "
            "sighting alone; the mean of the sightings while they are fewer than 1 / this)",
            min=0.01,
            max=1.0,
        ),
    )
    max_failed_attempts: int = field(
        default=2, metadata=param("failed picks of one bag before another is tried", min=1)
    )
    drop_after_misses: int = field(
        default=3,
        metadata=param(
            "frames in a row that should have shown a remembered bag and did not: dropped", min=1
        ),
    )
    confirm_sightings: int = field(
        default=2,
        metadata=param(
            "frames in a row that must show a dropped (lost) bag again before it is chosen",
            min=1,
        ),
    )
    confirm_within: float = field(
        default=5.0,
        metadata=param("s: only a bag seen this recently is chosen (re-observed)", min=0.0),
    )
    step_cost: float = field(
        default=1.0,
        metadata=param("m-equivalent cost of a bag not reachable without a walk", min=0.0),
    )
    visibility_cost: float = field(
        default=0.5,
        metadata=param(
            "m-equivalent cost of a bag seen in none of the frames that showed it", min=0.0
        ),
    )
    recent_s: float = field(
        default=5.0, metadata=param("s over which a sighting's weight in the cost decays", min=1e-3)
    )
    choice_policy: ChoicePolicy = field(
        default=ChoicePolicy.COST,
        metadata=param(
            "cost (walk, stepping, visibility) | nearest (nearest bag first, the baseline)",
            choices=("cost", "nearest"),
        ),
    )
    selection_period: float = field(
        default=0.2,
        metadata=param(
            "s of joint-state time between gdc/selection updates while a bag is chosen", min=0.01
        ),
    )
    pose_gate_radius: float = field(
        default=0.4,
        metadata=param(
            "m: while a bag is chosen, a grasp pose or target point farther than this from it "
            "(horizontally) is another bag's and is ignored (0: no gate)",
            min=0.0,
        ),
    )


@dataclass
class Bag:
    """One remembered bag (positions in odom, m)."""

    id: int
    position: np.ndarray
    first_seen: float
    last_seen: float
    sightings: int = 1
    misses: int = 0  # in a row
    streak: int = 1  # sightings in a row (since the last miss)
    was_lost: bool = False  # dropped once: chosen again only after confirm_sightings in a row
    missed_total: int = 0
    failed_attempts: int = 0
    state: BagState = BagState.SEEN

    def visibility(self, now: float, recent_s: float) -> float:
        """How recently and consistently the bag was seen, in [0, 1]."""
        share = self.sightings / (self.sightings + self.missed_total)
        return share * math.exp(-max(0.0, now - self.last_seen) / recent_s)


@dataclass(frozen=True)
class RobotPose:
    """The base in odom: position (m) and heading (rad)."""

    x: float
    y: float
    yaw: float

    def to_base(self, point_odom) -> np.ndarray:
        """A point of odom (x, y) in base_link's horizontal axes."""
        dx, dy = float(point_odom[0]) - self.x, float(point_odom[1]) - self.y
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([c * dx + s * dy, -s * dx + c * dy])


@dataclass
class BagMemory:
    config: TargetsConfig = field(default_factory=TargetsConfig)
    walk: WalkToConfig = field(default_factory=WalkToConfig)
    bags: list[Bag] = field(default_factory=list)
    _next_id: int = 0

    # --- what the camera saw --------------------------------------------------------------
    def observe(
        self,
        stamp: float,
        points_odom: Sequence[Sequence[float]],
        in_view: Callable[[np.ndarray], bool] | None = None,
        exempt: Collection[int] = (),
    ) -> list[int]:
        """One frame's bags (odom): each associated to a remembered bag or a new one; the ids,
        in the order of ``points_odom``. ``in_view(position)`` says whether a remembered bag
        should be in this frame's view: a candidate it shows that nothing was associated to
        counts a miss; ``drop_after_misses`` in a row drop it (``lost``). Bags in ``exempt`` (the
        one being grasped: close up the detector may lose it) count no misses."""
        points = [np.asarray(p, dtype=float) for p in points_odom]
        points = [p for p in points if p.shape == (3,) and np.all(np.isfinite(p))]
        active = [b for b in self.bags if b.state is not BagState.GONE]
        pairs = sorted(
            (float(np.linalg.norm(p[:2] - b.position[:2])), i, b.id)
            for i, p in enumerate(points)
            for b in active
        )
        by_id = {b.id: b for b in active}
        matched: dict[int, int] = {}  # detection -> bag id
        taken: set[int] = set()
        for distance, i, bag_id in pairs:
            if distance > self.config.association_radius:
                break
            if i in matched or bag_id in taken:
                continue
            matched[i], taken = bag_id, taken | {bag_id}
        ids = []
        for i, p in enumerate(points):
            if i in matched:
                bag = by_id[matched[i]]
                if bag.state is BagState.LOST:  # seen again where it was: the same bag
                    bag.state = BagState.SEEN  # (its streak: 0, from the miss that lost it)
                bag.sightings += 1
                bag.streak += 1
                gain = max(1.0 / bag.sightings, self.config.position_gain)
                bag.position = bag.position + gain * (p - bag.position)
                bag.last_seen, bag.misses = stamp, 0
            else:
                bag = Bag(self._next_id, p.copy(), stamp, stamp)
                self._next_id += 1
                self.bags.append(bag)
            ids.append(bag.id)
        if in_view is not None:
            for bag in active:
                if bag.id in exempt or bag.id in taken:
                    continue
                if bag.state is BagState.SEEN and in_view(bag.position):
                    bag.misses += 1
                    bag.missed_total += 1
                    bag.streak = 0
                    if bag.misses >= self.config.drop_after_misses:
                        bag.state, bag.was_lost = BagState.LOST, True
        return ids

    # --- outcomes -------------------------------------------------------------------------
    def get(self, bag_id: int) -> Bag | None:
        return next((b for b in self.bags if b.id == bag_id), None)

    def picked(self, bag_id: int) -> None:
        bag = self.get(bag_id)
        if bag is not None:
            bag.state = BagState.PICKED

    def failed(self, bag_id: int) -> None:
        """A failed attempt on the bag (a failed pick, or dropped while chosen: ``lost``); the
        ``max_failed_attempts``-th skips it."""
        bag = self.get(bag_id)
        if bag is not None and bag.state in (BagState.SEEN, BagState.LOST):
            bag.failed_attempts += 1
            if bag.failed_attempts >= self.config.max_failed_attempts:
                bag.state = BagState.SKIPPED

    @property
    def candidates(self) -> list[Bag]:
        return [b for b in self.bags if b.state is BagState.SEEN]

    @property
    def bags_left(self) -> int:
        return len(self.candidates)

    # --- the choice -----------------------------------------------------------------------
    def reachable_standing(self, bag: Bag, robot: RobotPose) -> bool:
        """Whether the arm (with the squat and the lean) can take the bag without a walk."""
        return not should_walk(self.walk, robot.to_base(bag.position))

    def cost(self, bag: Bag, robot: RobotPose, now: float) -> float:
        distance = float(np.hypot(*robot.to_base(bag.position)))
        if self.config.choice_policy is ChoicePolicy.NEAREST:
            return distance
        step = 0.0 if self.reachable_standing(bag, robot) else self.config.step_cost
        seen = bag.visibility(now, self.config.recent_s)
        return distance + step + self.config.visibility_cost * (1.0 - seen)

    def confirmed(self, bag: Bag, now: float) -> bool:
        """Seen within ``confirm_within`` s, and a bag once dropped ``confirm_sightings`` times
        in a row since."""
        c = self.config
        recent = now - bag.last_seen <= c.confirm_within
        return recent and (not bag.was_lost or bag.streak >= c.confirm_sightings)

    def next_target(self, robot: RobotPose, now: float) -> Bag | None:
        """The cheapest confirmed candidate (ties: the lower id)."""
        fresh = [b for b in self.candidates if self.confirmed(b, now)]
        if not fresh:
            return None
        return min(fresh, key=lambda b: (self.cost(b, robot, now), b.id))
