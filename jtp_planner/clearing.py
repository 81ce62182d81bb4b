"""Clearing bags as a task a user drives (issue 33): start, abort, the loop over the bags, and
what the status says. ROS-free; ``jtp_node`` wires it to its services (``jtp/clear/start``,
``jtp/clear/abort``), gdc's detections, the odometry, gdc's selection, the planner's drop box
and the status topic.

One start clears the floor: the next bag by the memory's choice (:mod:`jtp_planner.targets`)
is sent to gdc (``gdc/selection``), the planner grasps and lifts it (``done``: the bag is
``picked``), carries it to the drop box and puts it in (``carry``, ``place``, ``placed``:
``jtp_planner/phases/placing.py``), and the next bag is chosen, until none is left or
``clear_time_limit`` is reached. A failed attempt (``failed``) counts against the bag and the
next choice is tried at once (the same bag until its second failure, then another); a bag that
falls from the jaw while carried is a drop (the memory forgets it; seen again, it is a new
bag); a carry that fails with the bag still held (the box out of the arm's reach) is a place
failure, not a drop (forgotten the same way). A chosen bag the camera should see and does not
is dropped by the memory, and another is chosen; while the planner grasps it
(``GRASPING_PHASES``) it counts no misses, as close up a whole-frame search may not find it.
After a place, a drop, a failed pick or a lost target the robot may face away from the other
bags: the choice then takes the remembered bags too (not only those seen within
``confirm_within``), and while the chosen one is not in view its remembered place is the
walk's target (``look_at``), until gdc sees it again (re-observed before the approach: the
approach needs gdc's grasp poses). Bags seen inside the drop box (within ``drop_box_radius``
of its centre) are not remembered.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
import pinocchio as pin

from jtp_planner.camera_in_odom import CameraInOdom
from jtp_planner.drop_box_estimate import DropBoxEstimate
from jtp_planner.obstacles import Obstacle, ObstacleMemory
from jtp_planner.targets import Bag, BagMemory, BagState, TargetsConfig
from jtp_planner.walk_to import WalkToConfig
from quadruped_grasp import names
from quadruped_grasp.grasp_pose import heading
from quadruped_grasp.params import param
from quadruped_grasp.robot_model import NOMINAL_TORSO_HEIGHT
from quadruped_grasp.wire import Phase, RejectionKind
from quadruped_grasp.world_model import DROP_BOX_HALF_SIZE, DROP_BOX_XY_YAW

MODE = "clearing"  # every bag picked, carried and placed in the drop box
QUEUE_WAIT_S = 1.0  # s of joint-state time a detection waits for its odometry at most
# m above the floor: where gdc's detection of a bag lying on it is (the seen surface of a 0.12 m
# bag); the chosen bag is sent at this height, not at its odom z (the odometry drifts in height)
SEEN_BAG_HEIGHT = 0.1
# Where the k-th bag placed is released in the drop box: (along the box's x, along its y, m, box
# frame; the layer: 0 on the box's floor, 1 on the bags below; the bag's long axis, rad from the
# box's x). A supply bag is 0.25 x 0.15 x 0.12 m (``BAG_LAYER_M`` high); the box is 0.56 x 0.40 m
# inside with 0.24 m walls, and a bag counts as in it only with its centre below their top: two
# layers (centres 0.08 and 0.20 m up), so five bags need three on the floor. Two lie along the
# box's x side by side, the third across it at the other end; the fourth on the pair, the fifth
# on the third. Every footprint keeps 3.5 cm from the walls and the floor's bags 3-8 cm apart,
# for the release's error once the camera has measured the box (``measure_drop_box``). Before,
# the slots stayed near the centre in any heading (the legs' odometry put the box 0.1-0.2 m off),
# and the fifth went on a third layer, above the rim by construction.
DROP_SLOTS = (
    (-0.12, 0.09, 0, 0.0),
    (-0.12, -0.09, 0, 0.0),
    (0.16, 0.0, 0, math.pi / 2),
    (-0.12, 0.0, 1, 0.0),
    (0.16, 0.0, 1, math.pi / 2),
)
BAG_LAYER_M = 0.12  # m: the release of a slot one layer up is this much higher
SLOT_LAYERS = 1 + max(slot[2] for slot in DROP_SLOTS)  # layers one round of slots fills
# The planner's phases in which the chosen bag is being grasped: gdc tracks it close up, where a
# whole-frame search may miss it (the bag fills the view, the jaw hides it); the planner's own
# timeouts handle a target lost then, so the memory does not count it as missed.
GRASPING_PHASES = (
    Phase.APPROACH,
    Phase.BLIND_APPROACH,
    Phase.CLOSING,
    Phase.LIFTING,
    Phase.RETREAT,
)


@dataclass(frozen=True)
class ClearingConfig:
    drop_box_x: float = field(
        default=DROP_BOX_XY_YAW[0],
        metadata=param("m (odom): the drop box's centre, x (default: the clear world's box)"),
    )
    drop_box_y: float = field(
        default=DROP_BOX_XY_YAW[1],
        metadata=param("m (odom): the drop box's centre, y (default: the clear world's box)"),
    )
    drop_box_yaw: float = field(
        default=DROP_BOX_XY_YAW[2],
        metadata=param(
            "rad (odom): the drop box's heading (its x axis: the slots' frame, DROP_SLOTS)"
        ),
    )
    drop_box_radius: float = field(
        default=float(np.hypot(*DROP_BOX_HALF_SIZE[:2])) + 0.1,
        metadata=param(
            "m (odom): bags seen this near the drop box's centre are in it: not remembered",
            min=0.0,
        ),
    )
    search_time: float = field(
        default=25.0,
        metadata=param(
            "s of joint-state time the base turns in place looking for bags when none is left "
            "to choose, before clearing ends (0: it ends at once)",
            min=0.0,
        ),
    )
    search_rate: float = field(
        default=0.3,
        metadata=param("rad/s: the turn of the search (positive: to the left)", min=-1.0, max=1.0),
    )
    clear_time_limit: float = field(
        default=0.0,
        metadata=param(
            "s of joint-state time after jtp/clear/start: no new pick is started later "
            "(0: no limit)",
            min=0.0,
        ),
    )
    unseen_limit: float = field(
        default=180.0,
        metadata=param(
            "s of joint-state time the chosen bag may stay unseen (by the memory and by gdc's "
            "poses of it) while it is not being grasped: then a failed attempt, and the next "
            "choice (a livelock's bound; 0: no limit)",
            min=0.0,
        ),
    )
    # In real time (clear seed 7, README "Clearing bags"): off, 1 of 5 bags in the box, four
    # beside it; on, the place aimed again over the box as measured, all five over it, three in
    measure_drop_box: bool = field(
        default=True,
        metadata=param(
            "while placing, ask gdc to fit the drop box to the depth (gdc/drop_box_hint) and "
            "correct the box by its fits"
        ),
    )


class ClearingState(Enum):
    IDLE = "idle"  # nothing requested
    SEARCHING = "searching"  # no bag to choose: the base turns in place, the camera looking
    PICKING = "picking"  # a chosen bag is being picked
    CARRYING = "carrying"  # a picked bag is carried to the drop box and placed
    ABORTED = "aborted"
    NO_BAG = "no_bag"  # started, and no bag left to choose
    TIME_UP = "time_up"  # clear_time_limit reached: no new pick


@dataclass(frozen=True)
class Decision:
    """What the node does after an input: ``grasp`` arms the planner for a (new) attempt on
    ``target``; ``stop`` ends the attempt under way (hold); ``message`` for the log or a
    service's answer."""

    grasp: bool = False
    stop: bool = False
    message: str = ""


@dataclass
class Clearing:
    config: TargetsConfig = field(default_factory=TargetsConfig)
    walk: WalkToConfig = field(default_factory=WalkToConfig)
    camera: CameraInOdom = field(default_factory=CameraInOdom)
    memory: BagMemory | None = None
    clearing: ClearingConfig = field(default_factory=ClearingConfig)
    state: ClearingState = ClearingState.IDLE
    target: Bag | None = None
    picks: int = 0  # bags lifted
    placed: int = 0  # bags put in the drop box
    drops: int = 0  # bags that fell from the jaw while carried
    place_failures: int = 0  # carries that failed with the bag still held (box out of reach)
    started: float | None = None  # joint-state time of the start
    search_since: float | None = None  # joint-state time the search began (SEARCHING)
    grasping: bool = False  # the planner is grasping the chosen bag (GRASPING_PHASES)
    view_ticks: int = 0  # planner ticks in approach while clearing
    view_in: int = 0  # ... of them with the target within half the FOV (jtp's estimate)
    # detections received and not yet placed: (stamp, frame_id, points, boxes, others), in
    # arrival order
    queued: list[tuple[float, str, list, list, list]] = field(default_factory=list)
    box: DropBoxEstimate | None = None  # the drop box as the camera measured it (odom)
    obstacles: ObstacleMemory | None = None  # what the camera saw that is not a bag (odom)
    # the newest image stamp of a gdc grasp pose or target point of the chosen bag (gated:
    # within pose_gate_radius of it); -inf until one after the choice
    reported: float = -math.inf
    chosen_at: float = -math.inf  # joint-state time the chosen bag was chosen

    def __post_init__(self) -> None:
        if self.memory is None:
            self.memory = BagMemory(self.config, self.walk)
        if self.box is None:
            c = self.clearing
            self.box = DropBoxEstimate(np.array([c.drop_box_x, c.drop_box_y]), c.drop_box_yaw)
        if self.obstacles is None:
            self.obstacles = ObstacleMemory(targets=self.config)

    # --- what the camera saw --------------------------------------------------------------
    def queue_detections(
        self,
        stamp: float,
        frame_id: str,
        points_optical: Sequence[Sequence[float]],
        boxes_optical: Sequence[tuple[Sequence[float], Sequence[float]]] = (),
        others_optical: Sequence[tuple[Sequence[float], Sequence[float]]] = (),
    ) -> None:
        """A gdc/detections message, placed later by ``apply_due`` (at the joint state after
        it): the memory then changes at a joint state's tick, whenever the message came.
        ``boxes_optical``: the drop box's fits in it, (centre, quaternion xyzw);
        ``others_optical``: the objects of other classes than the bags', (point, extents m)."""
        self.queued.append(
            (
                float(stamp),
                frame_id,
                [tuple(p) for p in points_optical],
                [(tuple(c), tuple(q)) for c, q in boxes_optical],
                [(tuple(p), tuple(e)) for p, e in others_optical],
            )
        )

    def apply_due(self, state_stamp: float) -> list[Decision]:
        """The queued detections stamped before ``state_stamp`` whose odometry has come (a
        sample at or after their stamp), in stamp order; the others wait for a later state,
        at most ``QUEUE_WAIT_S`` (then they are placed with the odometry there is). Those
        stamped beyond that after the state are from before a reset: dropped."""
        odom = self.camera.newest_odom_stamp
        odom = -math.inf if odom is None else odom
        kept, due = [], []
        for q in self.queued:
            if q[0] > state_stamp + QUEUE_WAIT_S:
                continue
            ready = q[0] < state_stamp and (odom >= q[0] or state_stamp - q[0] > QUEUE_WAIT_S)
            (due if ready else kept).append(q)
        self.queued = kept
        return [self.on_detections(*q) for q in sorted(due, key=lambda q: q[0])]

    def on_detections(
        self,
        stamp: float,
        frame_id: str,
        points_optical: Sequence[Sequence[float]],
        boxes_optical: Sequence[tuple[Sequence[float], Sequence[float]]] = (),
        others_optical: Sequence[tuple[Sequence[float], Sequence[float]]] = (),
    ) -> Decision:
        """One gdc/detections message: placed in odom and remembered, the bags and the other
        objects (obstacles: ``jtp_planner.obstacles``). A chosen bag that the memory dropped
        (not re-detected where it should be) is replaced by the next choice. While a bag is
        carried nothing is remembered: the camera sees the bag in the jaw (in the carry pose
        0.4 m and more from it, so camera_in_odom's near filter lets it through: bags on the
        floor that are not there, dozens in one MuJoCo carry; as an obstacle it would walk
        in front of the robot). The drop box's fits move the box's estimate
        (:class:`DropBoxEstimate`), carrying or not."""
        odom_T_opt = self.camera.odom_T_optical(stamp, frame_id)
        if odom_T_opt is None:
            return Decision()
        for centre, quat in boxes_optical if self.clearing.measure_drop_box else ():
            x, y, z, w = (float(v) for v in quat)
            norm = math.sqrt(x * x + y * y + z * z + w * w)
            if not 0.5 < norm < 2.0:  # not a rotation (NaN fails too)
                self.box.refused += 1
                continue
            unit = pin.Quaternion(w / norm, x / norm, y / norm, z / norm)
            rotation = odom_T_opt.rotation @ unit.matrix()
            self.box.observe(
                odom_T_opt.act(np.asarray(centre, dtype=float)),
                heading(rotation),
            )
        if self.state is ClearingState.CARRYING:
            return Decision()
        in_view = self.camera.in_view(odom_T_opt)
        points = [p for p in self.camera.place(odom_T_opt, points_optical) if not self.in_box(p)]
        grasped = (self.target.id,) if self.grasping and self.target is not None else ()
        self.memory.observe(stamp, points, in_view, exempt=grasped)
        others = [
            (placed[0], extents)
            for point, extents in others_optical
            for placed in [self.camera.place(odom_T_opt, [point])]
            if placed
        ]
        self.obstacles.observe(stamp, [p for p, _ in others], [e for _, e in others], in_view)
        if self.state is ClearingState.SEARCHING:
            robot = self.camera.robot_pose()
            if robot is not None and self.memory.next_target(robot, stamp) is not None:
                return self._choose(stamp, "a bag seen while searching")
            return Decision()
        if self.state is ClearingState.PICKING and self.target.state is BagState.LOST:
            lost = self.target.id
            self.memory.failed(lost)  # a failed attempt: the second skips it
            return self._choose(
                stamp, f"bag {lost} not re-detected where it was: dropped", remembered=True
            )
        return Decision()

    # --- a user's requests ----------------------------------------------------------------
    def count_view(self, phase: Phase, angle: float | None, half_fov: float) -> None:
        """One planner tick: in ``approach`` while clearing, whether the view angle (eq. 16 at
        the measured joints, to the planner's target) is within ``half_fov``."""
        if phase is Phase.APPROACH and self.state is ClearingState.PICKING and angle is not None:
            self.view_ticks += 1
            self.view_in += int(angle <= half_fov)

    def obstacles_now(self) -> list[Obstacle]:
        """The confirmed obstacles (odom), none at a remembered bag or at the drop box (its
        neighbourhood, ``drop_box_radius``, is the place's)."""
        keep_off = [(self.box.centre(), self.clearing.drop_box_radius)]
        return self.obstacles.obstacles(self.memory, keep_off)

    def in_box(self, point_odom) -> bool:
        """A point of odom within ``drop_box_radius`` of the drop box's centre (horizontally)."""
        p, centre = np.asarray(point_odom, dtype=float), self.box.centre()
        return float(np.hypot(*(p[:2] - centre))) <= self.clearing.drop_box_radius

    def start(self, now: float) -> Decision:
        if self.state in (ClearingState.PICKING, ClearingState.CARRYING):
            return Decision(message=f"already {self.state.value} bag {self.target.id}")
        if self.state is ClearingState.SEARCHING:
            return Decision(message="already searching for bags")
        if not math.isfinite(now):  # a search from -inf would end at its first tick
            return Decision(stop=True, message="no joint state yet: nothing to pick")
        self.started = now
        return self._choose(now, "start")

    def abort(self) -> Decision:
        if self.state is ClearingState.SEARCHING:
            self.state, self.search_since = ClearingState.ABORTED, None
            return Decision(stop=True, message="aborted the search: holding")
        if self.state not in (ClearingState.PICKING, ClearingState.CARRYING):
            return Decision(message=f"nothing to abort ({self.state.value})")
        what = "pick" if self.state is ClearingState.PICKING else "carry"
        bag, self.target, self.state = self.target.id, None, ClearingState.ABORTED
        return Decision(stop=True, message=f"aborted the {what} of bag {bag}: holding")

    # --- the planner's outcome ------------------------------------------------------------
    def on_phase(
        self, phase: Phase, now: float, rejection: RejectionKind | None = None
    ) -> Decision:
        """The planner entered ``phase``; ``rejection``: why, when it failed (a carry that
        failed with ``target_lost`` dropped the bag; any other kind failed with it held)."""
        self.grasping = self.state is ClearingState.PICKING and phase in GRASPING_PHASES
        if self.state is ClearingState.CARRYING:
            bag = self.target.id
            if phase is Phase.PLACED:
                self.placed += 1
                return self._choose(now, f"bag {bag} placed in the drop box", remembered=True)
            if phase is Phase.FAILED:
                self.memory.get(bag).state = BagState.GONE  # seen again, it is a new bag
                if rejection is RejectionKind.TARGET_LOST:  # the jaw emptied: it fell
                    self.drops += 1
                    return self._choose(now, f"bag {bag} dropped while carried", remembered=True)
                self.place_failures += 1
                why = rejection.value if rejection is not None else "unknown"
                return self._choose(
                    now, f"the carry of bag {bag} failed with it held ({why})", remembered=True
                )
            return Decision()
        if self.state is not ClearingState.PICKING:
            return Decision()
        if phase is Phase.DONE:
            self.memory.picked(self.target.id)
            self.picks += 1
            self.state = ClearingState.CARRYING
            return Decision(
                message=f"bag {self.target.id} picked: carrying it to the drop box "
                f"({self.memory.bags_left} left)"
            )
        if phase is Phase.FAILED:
            self.memory.failed(self.target.id)
            return self._choose(now, f"the pick of bag {self.target.id} failed", remembered=True)
        return Decision()

    def _choose(self, now: float, why: str, remembered: bool = False) -> Decision:
        """The next bag: among those seen within ``confirm_within``, or (``remembered``: after a
        place, a drop, a failed pick or a lost target) any candidate when none was seen that
        recently: the robot walks to its remembered place to see it again (``look_at``)."""
        self.grasping = False
        limit = self.clearing.clear_time_limit
        if limit > 0.0 and self.started is not None and now - self.started >= limit:
            self.target, self.state = None, ClearingState.TIME_UP
            return Decision(stop=True, message=f"{why}; the time limit ({limit:g} s) is up")
        robot = self.camera.robot_pose()
        chosen = None if robot is None else self.memory.next_target(robot, now)
        if chosen is None and remembered and robot is not None and self.memory.candidates:
            chosen = min(
                self.memory.candidates, key=lambda b: (self.memory.cost(b, robot, now), b.id)
            )
        if chosen is None:
            seen = "no odometry yet" if robot is None else "no bag seen recently"
            if remembered and robot is not None:
                seen = "no bag left"
            self.target = None
            if robot is not None and self.clearing.search_time > 0.0:
                if self.state is not ClearingState.SEARCHING:
                    self.state, self.search_since = ClearingState.SEARCHING, now
                return Decision(
                    stop=True,
                    message=f"{why}; {seen}: turning in place to look for bags "
                    f"(for {self.clearing.search_time:g} s)",
                )
            self.state = ClearingState.NO_BAG
            return Decision(stop=True, message=f"{why}; {seen}: nothing to pick")
        self.target, self.state, self.search_since = chosen, ClearingState.PICKING, None
        self.reported, self.chosen_at = -math.inf, now
        x, y = chosen.position[:2]
        return Decision(grasp=True, message=f"{why}; picking bag {chosen.id} at ({x:.2f}, {y:.2f})")

    def tick(self, now: float) -> Decision:
        """One planner tick: a search that found nothing in ``search_time`` ends clearing; a
        chosen bag unseen for ``unseen_limit`` while not grasped is a failed attempt."""
        if self.state is ClearingState.PICKING:
            return self._unseen_too_long(now)
        if self.state is not ClearingState.SEARCHING or self.search_since is None:
            return Decision()
        if now < self.search_since or not math.isfinite(self.search_since):
            self.search_since = now  # time went back (a reset), or no time yet: from now
        if now - self.search_since < self.clearing.search_time:
            return Decision()
        self.state, self.search_since = ClearingState.NO_BAG, None
        return Decision(
            stop=True,
            message=f"searched {self.clearing.search_time:g} s turning in place: no bag left",
        )

    def _unseen_too_long(self, now: float) -> Decision:
        """The chosen bag seen neither by the memory nor by gdc's poses since it was chosen, for
        ``unseen_limit``, while the planner is not grasping it (a walk to its remembered place
        takes a fraction of that: 110 s for 3 m and a half turn): whatever keeps it from view,
        the robot moves on (a failed attempt; the second skips it)."""
        limit = self.clearing.unseen_limit
        if limit <= 0.0 or self.grasping or not math.isfinite(now):
            return Decision()
        if now < self.chosen_at:  # time went back (a reset): from now
            self.chosen_at = now
        seen = max(self.target.last_seen, self.reported, self.chosen_at)
        if now - seen <= limit:
            return Decision()
        bag = self.target.id
        self.memory.failed(bag)
        return self._choose(now, f"bag {bag} unseen for {limit:g} s", remembered=True)

    def out_of_view(self, now: float, frame_id: str = names.CAMERA_OPTICAL_FRAME) -> bool:
        """Whether the chosen bag's remembered place, on the floor under the robot (the legs'
        odometry drifts in height), lies outside the camera's view at ``now``: a look at it
        must move the camera (a walk that turns to it, gazing), not wait. False without the
        pose to tell."""
        odom = self.camera.odom_T_base(now)
        odom_T_opt = self.camera.odom_T_optical(now, frame_id)
        if self.state is not ClearingState.PICKING or odom is None or odom_T_opt is None:
            return False
        # at SEEN_BAG_HEIGHT above the floor under the standing robot, not at its odom height:
        # the legs' odometry drifts in height (0.6 m in 270 s of a real-time clear run). Only
        # for the look (the robot stands then): the memory's misses keep the odom height, as
        # judging them so while the torso squats counted misses for bags in no view (a
        # real-time clear run dropped every bag but the one grasped, then ended)
        base = np.asarray(odom.inverse().act(np.asarray(self.target.position, dtype=float)))
        base[2] = -NOMINAL_TORSO_HEIGHT + SEEN_BAG_HEIGHT
        return not self.camera.in_view(odom_T_opt)(np.asarray(odom.act(base)))

    def search_velocity(self) -> np.ndarray | None:
        """The base's (vx, vy, yaw rate) while searching; None otherwise."""
        if self.state is not ClearingState.SEARCHING:
            return None
        return np.array([0.0, 0.0, self.clearing.search_rate])

    # --- what gdc and the user are told ---------------------------------------------------
    def selection(self) -> np.ndarray | None:
        """The chosen bag in arm_base_link as the robot stands now (None: none chosen)."""
        if self.state is not ClearingState.PICKING:
            return None
        return self.camera.to_arm_base(self.target.position, SEEN_BAG_HEIGHT)

    def off_target(self, point_arm: np.ndarray) -> str | None:
        """Why a grasp pose or target point at ``point_arm`` (arm_base_link) is not the chosen
        bag's: farther than ``pose_gate_radius`` from it, horizontally (another bag: gdc's
        pose for the bag just placed in the box, from before the new selection reached it);
        None: it is, or no bag is chosen."""
        radius, chosen = self.memory.config.pose_gate_radius, self.selection()
        if radius <= 0.0 or chosen is None or not np.all(np.isfinite(point_arm)):
            return None
        off = float(np.hypot(*(np.asarray(point_arm, dtype=float)[:2] - chosen[:2])))
        if off <= radius:
            return None
        return f"{off:.2f} m from the chosen bag {self.target.id} (pose_gate_radius {radius:g} m)"

    def report(self, stamp: float) -> None:
        """gdc sent a grasp pose or target point of the chosen bag (it passed ``off_target``),
        image-stamped ``stamp``: gdc sees it, whether or not the memory matched its detection
        to the bag (odometry drift)."""
        if self.state is ClearingState.PICKING and math.isfinite(stamp):
            self.reported = max(self.reported, float(stamp))

    def look_at(self, now: float) -> np.ndarray | None:
        """The chosen bag's remembered place (arm_base_link) while neither the memory nor gdc's
        poses (``report``) have seen it for the walk's ``target_timeout``: where the robot
        turns and walks to see it again. While gdc reports the bag, its poses steer: a look
        stamped after them would make the planner drop them as older than the walk's target
        (a livelock in a real-time clear run: the look's point near, gdc's beyond the walk
        trigger, neither plan nor walk for 900 s)."""
        if self.state is not ClearingState.PICKING:
            return None
        seen = max(self.target.last_seen, self.reported)
        if now - seen <= self.walk.target_timeout:
            return None
        return self.camera.to_arm_base(self.target.position, SEEN_BAG_HEIGHT)

    def drop_slot(self) -> tuple[np.ndarray, float, float]:
        """Where the next bag goes (:data:`DROP_SLOTS`, by the bags placed so far; past the
        last, the slots again on top of them): the point in odom (x, y), how much higher than
        on the box's floor it is released (m) and the heading of the bag's long axis in odom
        (rad, modulo pi)."""
        k = self.placed
        u, v, layer, axis = DROP_SLOTS[k % len(DROP_SLOTS)]
        layer += SLOT_LAYERS * (k // len(DROP_SLOTS))
        (x, y), yaw = self.box.centre(), self.box.yaw
        cy, sy = math.cos(yaw), math.sin(yaw)
        point = np.array([x + cy * u - sy * v, y + sy * u + cy * v])
        return point, layer * BAG_LAYER_M, yaw + axis

    def drop_box_hint(self) -> tuple[np.ndarray, float] | None:
        """Where the camera should find the drop box while a bag is carried (placed): its
        centre on the floor in arm_base_link as the robot stands now and its x axis's yaw
        there (gdc/drop_box_hint); None otherwise or without odometry."""
        robot = self.camera.robot_pose()
        measure = self.clearing.measure_drop_box
        if not measure or self.state is not ClearingState.CARRYING or robot is None:
            return None
        centre = self.camera.to_arm_base((*self.box.centre(), 0.0), above_floor=0.0)
        if centre is None:
            return None
        mount = np.asarray(self.camera.base_T_arm_base.rotation)
        yaw = self.box.yaw - robot.yaw - heading(mount)
        return centre, math.remainder(yaw, 2 * math.pi)

    def drop_box(self) -> np.ndarray | None:
        """The next bag's slot in the drop box (:meth:`drop_slot`) in base_link as the robot
        stands now, its release's raise and its long axis's heading there: (x, y, raise, yaw in
        [-pi/2, pi/2)), while a bag is picked or carried (the planner's place); None otherwise
        or without odometry."""
        if self.state not in (ClearingState.PICKING, ClearingState.CARRYING):
            return None
        robot = self.camera.robot_pose()
        if robot is None:
            return None
        point, lift, axis = self.drop_slot()
        heading = (axis - robot.yaw + math.pi / 2) % math.pi - math.pi / 2
        return np.array([*robot.to_base(point), lift, heading])

    def status(self, phase: Phase, bag_mass: float | None = None) -> dict[str, str]:
        """The status topic's key-value pairs (docs/running.md "Clearing bags"); ``bag_mass``:
        the carried bag's mass estimated from the arm's effort (kg)."""
        target = self.target
        return {
            "state": self.state.value,
            "phase": phase.value,
            "bags_left": str(self.memory.bags_left),
            "bags_seen": str(len(self.memory.bags)),
            "picked": str(self.picks),
            "placed": str(self.placed),
            "drops": str(self.drops),
            "place_failures": str(self.place_failures),
            "drop_box_sightings": str(self.box.sightings),
            "drop_box_refused": str(self.box.refused),
            "drop_box_held": str(self.box.held),
            "drop_box_offset": " ".join(f"{v:.3f}" for v in self.box.offset),
            "bag_mass_kg": "" if bag_mass is None else f"{bag_mass:.2f}",
            "obstacles": str(len(self.obstacles_now())),
            "skipped": str(sum(b.state is BagState.SKIPPED for b in self.memory.bags)),
            "target": "" if target is None else str(target.id),
            "target_odom": "" if target is None else " ".join(f"{v:.3f}" for v in target.position),
            "target_failed_attempts": "" if target is None else str(target.failed_attempts),
            "policy": self.config.choice_policy.value,
            "mode": MODE,
            "approach_ticks": str(self.view_ticks),
            "approach_in_view": str(self.view_in),
        }
