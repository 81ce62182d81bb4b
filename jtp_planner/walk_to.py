"""Walk to grasp (issue 18, item 3): when the target lies beyond the arm's reach, the base walks
towards it (``cmd_vel``), the arm keeps the wrist camera on it (``gaze``), and at a standoff
the robot stops, squares up and hands over to Algorithm 1; optionally, with nothing in view,
the camera first scans the ground around the robot.

This is the paper's "remote target recognition and autonomous navigation" (sec. 5) in its
simplest useful form: no map, no obstacles, a flat floor. Positions come from gdc's target
points (``gdc/target_point``, arm_base_link, every frame the target is seen in, at any
distance); the planner turns them into base_link with the arm base's fixed offset.

The walk law (unicycle, the crawl's own limits clamp it): with the target at bearing b and
distance r from the base origin, turn at ``k_yaw * b``; walk at ``k_forward * (r - standoff)``
(only while |b| < ``turn_first``, scaled by cos b); stop within ``stop_distance`` and
``stop_bearing``. ``standoff`` puts the target where the dbs layout has it (1.15 m ahead, on
the ground): the squat and the top grasp of the paper take it from there. A target unseen for
``target_timeout`` stops the walk (the robot stands and looks where it last saw it); unseen for
``lost_timeout`` it is lost (scan again, or fail).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from quadruped_grasp.params import param


@dataclass(frozen=True)
class WalkToConfig:
    walk_trigger_distance: float = field(
        default=1.45,
        metadata=param(
            "m from the base origin: a target seen farther away (before a grasp starts) is "
            "walked to (0: never walk)",
            min=0.0,
        ),
    )
    walk_trigger_bearing: float = field(
        default=0.6,
        metadata=param("rad: a target seen further to the side is walked to (turned to)", min=0.0),
    )
    standoff: float = field(
        default=1.15, metadata=param("m from the base origin where the walk stops", min=0.5)
    )
    stop_distance: float = field(
        default=0.06, metadata=param("m of standoff error accepted to stop", min=0.005)
    )
    stop_bearing: float = field(
        default=0.10, metadata=param("rad of bearing accepted to stop", min=0.005)
    )
    turn_first: float = field(
        default=0.35, metadata=param("rad: turn in place while the bearing is larger", min=0.0)
    )
    k_forward: float = field(default=0.25, metadata=param("1/s, forward speed per m", min=0.0))
    k_yaw: float = field(default=0.4, metadata=param("1/s, turn rate per rad of bearing", min=0.0))
    target_timeout: float = field(
        default=1.5, metadata=param("s without a target point: stop walking, keep looking", min=0.1)
    )
    lost_timeout: float = field(
        default=10.0,
        metadata=param("s without a target point while walking: lost (scan or fail)", min=0.5),
    )
    stand_timeout: float = field(
        default=8.0,
        metadata=param(
            "s stopped with the legs still but a foot off the walk's start stance (beyond "
            "stand_tolerance): then the robot goes on from where it stands (the grasp after a "
            "walk, the place after a carry)",
            min=0.0,
        ),
    )
    gaze: bool = field(
        default=True,
        metadata=param(
            "aim the camera at the target while walking and scanning (false: the arm stays at "
            "home, the baseline the gaze is measured against)"
        ),
    )
    gaze_period: float = field(
        default=0.2, metadata=param("s between gaze updates of the arm while walking", min=0.02)
    )
    stand_tolerance: float = field(
        default=0.015,
        metadata=param(
            "m: feet this close to the stance the walk began from count as standing", min=0.001
        ),
    )
    scan_after: float = field(
        default=0.0,
        metadata=param(
            "s idle with no target seen before the camera scans the ground around the robot "
            "(0: never scan)",
            min=0.0,
        ),
    )
    scan_dwell: float = field(
        default=1.2, metadata=param("s the camera looks at each scan point", min=0.1)
    )


# Where the scan looks (base_link, on the ground): near to far, left and right; the camera's
# view covers about +-0.6 m across at 2 m.
SCAN_POINTS = tuple(
    (r * math.cos(b), r * math.sin(b))
    for r, bearings in ((1.6, (0.0, 0.45, -0.45)), (2.5, (0.0, 0.3, -0.3, 0.6, -0.6)))
    for b in bearings
)


def bearing_and_range(target_base_xy) -> tuple[float, float]:
    x, y = (float(v) for v in target_base_xy[:2])
    return math.atan2(y, x), math.hypot(x, y)


def should_walk(config: WalkToConfig, target_base_xy) -> bool:
    if config.walk_trigger_distance <= 0.0:
        return False
    b, r = bearing_and_range(target_base_xy)
    return r > config.walk_trigger_distance or abs(b) > config.walk_trigger_bearing


def walk_command(config: WalkToConfig, target_base_xy) -> tuple[np.ndarray, bool]:
    """((vx, vy, yaw rate) towards the standoff, arrived)."""
    b, r = bearing_and_range(target_base_xy)
    error = r - config.standoff
    if abs(error) < config.stop_distance and abs(b) < config.stop_bearing:
        return np.zeros(3), True
    vx = config.k_forward * error * math.cos(b) if abs(b) < config.turn_first else 0.0
    return np.array([vx, 0.0, config.k_yaw * b]), False


@dataclass
class StandWatch:
    """The legs stand still where the walk began: feet within ``tolerance`` of the start stance
    and no leg joint moved more than 2 mrad over the last 0.3 s of states; or, still but a foot
    off the stance, ``timeout`` s after the watch began (the gait may end a foot off it, and the
    stance would never come: :attr:`off_stance` says so, :meth:`off_stance_note` for the log)."""

    nominal_feet: dict[str, np.ndarray]
    tolerance: float
    timeout: float = math.inf  # s: still legs off the stance are accepted after this
    history: deque = field(default_factory=lambda: deque(maxlen=200))
    feet_offset: float = math.inf  # m: the farthest foot from its start stance at the last state
    since: float | None = None  # the first state's stamp (when the watch began)
    off_stance: bool = False  # the last True of add came from the timeout, a foot off

    def add(self, stamp: float, leg_vector: np.ndarray, feet: dict[str, np.ndarray]) -> bool:
        self.since = stamp if self.since is None else self.since
        self.history.append((stamp, np.asarray(leg_vector, dtype=float)))
        while self.history and stamp - self.history[0][0] > 0.3:
            self.history.popleft()
        self.feet_offset = max(
            float(np.linalg.norm(feet[leg] - p)) for leg, p in self.nominal_feet.items()
        )
        self.off_stance = False
        if stamp - self.history[0][0] < 0.25:
            return False
        span = np.max([np.abs(v - self.history[0][1]).max() for _, v in self.history])
        if span >= 0.002:
            return False
        if self.feet_offset <= self.tolerance:
            return True
        self.off_stance = stamp - self.since >= self.timeout
        return self.off_stance

    def off_stance_note(self) -> str:
        """For the log: how far off the stance, after how long."""
        waited = self.history[-1][0] - self.since if self.history else 0.0
        return (
            f"a foot {100 * self.feet_offset:.1f} cm off the stance after {waited:.1f} s "
            "standing: going on from here"
        )
