"""Clearing bags as a task a user drives (issue 33, "Interfaces a user drives"): start, abort,
and what the status says. ROS-free; ``jtp_node`` wires it to its services
(``jtp/clear/start``, ``jtp/clear/abort``), gdc's detections, the odometry, gdc's selection and
the status topic.

What "start" does today: the next pick by the memory's choice (:mod:`jtp_planner.targets`).
The bag chosen is sent to gdc (``gdc/selection``), the planner grasps it and lifts it
(``done``: the bag is ``picked``); a failed attempt (``failed``) counts against the bag and the
next choice is tried at once (the same bag until its second failure, then another). A chosen
bag the camera should see and does not is dropped by the memory, and another is chosen. There
is no place phase and no carry yet: after a pick the robot holds the bag, and clearing waits
for the next start (the status says ``mode: one pick per start``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from jtp_planner.camera_in_odom import CameraInOdom
from jtp_planner.targets import Bag, BagMemory, BagState, TargetsConfig
from jtp_planner.walk_to import WalkToConfig
from quadruped_grasp.wire import Phase

MODE = "one pick per start"  # no place phase yet: the status says so


class ClearingState(Enum):
    IDLE = "idle"  # nothing requested (or the last pick's outcome is in)
    PICKING = "picking"  # a chosen bag is being picked
    ABORTED = "aborted"
    NO_BAG = "no_bag"  # started, and no bag left to choose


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
    state: ClearingState = ClearingState.IDLE
    target: Bag | None = None
    picks: int = 0

    def __post_init__(self) -> None:
        if self.memory is None:
            self.memory = BagMemory(self.config, self.walk)

    # --- what the camera saw --------------------------------------------------------------
    def on_detections(
        self, stamp: float, frame_id: str, points_optical: Sequence[Sequence[float]]
    ) -> Decision:
        """One gdc/detections message: placed in odom and remembered. A chosen bag that the
        memory dropped (not re-detected where it should be) is replaced by the next choice."""
        odom_T_opt = self.camera.odom_T_optical(stamp, frame_id)
        if odom_T_opt is None:
            return Decision()
        points = self.camera.place(odom_T_opt, points_optical)
        self.memory.observe(stamp, points, self.camera.in_view(odom_T_opt))
        if self.state is ClearingState.PICKING and self.target.state is BagState.LOST:
            lost = self.target.id
            return self._choose(stamp, f"bag {lost} not re-detected where it was: dropped")
        return Decision()

    # --- a user's requests ----------------------------------------------------------------
    def start(self, now: float) -> Decision:
        if self.state is ClearingState.PICKING:
            return Decision(message=f"already picking bag {self.target.id}")
        return self._choose(now, "start")

    def abort(self) -> Decision:
        if self.state is not ClearingState.PICKING:
            return Decision(message=f"nothing to abort ({self.state.value})")
        bag, self.target, self.state = self.target.id, None, ClearingState.ABORTED
        return Decision(stop=True, message=f"aborted the pick of bag {bag}: holding")

    # --- the planner's outcome ------------------------------------------------------------
    def on_phase(self, phase: Phase, now: float) -> Decision:
        if self.state is not ClearingState.PICKING:
            return Decision()
        if phase is Phase.DONE:
            self.memory.picked(self.target.id)
            self.picks += 1
            bag, self.target, self.state = self.target.id, None, ClearingState.IDLE
            return Decision(message=f"bag {bag} picked ({self.memory.bags_left} left)")
        if phase is Phase.FAILED:
            self.memory.failed(self.target.id)
            return self._choose(now, f"the pick of bag {self.target.id} failed")
        return Decision()

    def _choose(self, now: float, why: str) -> Decision:
        robot = self.camera.robot_pose()
        chosen = None if robot is None else self.memory.next_target(robot, now)
        if chosen is None:
            self.target, self.state = None, ClearingState.NO_BAG
            seen = "no odometry yet" if robot is None else "no bag seen recently"
            return Decision(stop=True, message=f"{why}; {seen}: nothing to pick")
        self.target, self.state = chosen, ClearingState.PICKING
        x, y = chosen.position[:2]
        return Decision(grasp=True, message=f"{why}; picking bag {chosen.id} at ({x:.2f}, {y:.2f})")

    # --- what gdc and the user are told ---------------------------------------------------
    def selection(self) -> np.ndarray | None:
        """The chosen bag in arm_base_link as the robot stands now (None: none chosen)."""
        if self.state is not ClearingState.PICKING:
            return None
        return self.camera.to_arm_base(self.target.position)

    def status(self, phase: Phase) -> dict[str, str]:
        """The status topic's key-value pairs (docs/running.md "Clearing bags")."""
        target = self.target
        return {
            "state": self.state.value,
            "phase": phase.value,
            "bags_left": str(self.memory.bags_left),
            "bags_seen": str(len(self.memory.bags)),
            "picked": str(self.picks),
            "skipped": str(sum(b.state is BagState.SKIPPED for b in self.memory.bags)),
            "target": "" if target is None else str(target.id),
            "target_odom": "" if target is None else " ".join(f"{v:.3f}" for v in target.position),
            "target_failed_attempts": "" if target is None else str(target.failed_attempts),
            "policy": self.config.choice_policy.value,
            "mode": MODE,
        }
