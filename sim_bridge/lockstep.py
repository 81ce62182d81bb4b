"""When the simulator may step: the lockstep barrier, or real-time pacing (no ROS here).

Lockstep: after publishing the state of step k the bridge waits until every controller in
``controllers`` has answered with one command (``answered``), and, with perception in the loop,
until gdc has handled the last camera frame (``frame_done`` with its stamp); then it advances
one control period. A controller that does not answer within ``resend_after`` gets the state
again (``due_for_resend``). A command one node sends another outside the state (jtp's stamped
cmd_vel to the leg controller) is counted when sent and when received (``command_sent``,
``command_received``, per stamp: the two reports may come in either order); time waits until
every one sent was received, so the command takes effect at the same state in every run. A
perception node that stays silent for ``perception_timeout`` is not waited for until it
answers again (``ready`` reports that once as a ``PerceptionLost``).
Wall time is read through ``clock`` (``time.monotonic``; a test passes a fake one).

Real time (``RealtimePacer``), Gazebo's rule: one control period of physics per period of wall
time, never faster. A step that comes late by up to ``max_lag`` (one period: the scheduler's
jitter) is caught up; further behind, the backlog is dropped: the next step is one period from
now, so the simulation runs slower than real time (and the real-time factor says so) instead of
stepping a burst of periods back to back on commands that were all computed for its past.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from quadruped_grasp import names
from quadruped_grasp.rolling_stats import RollingStats

FRAME_STAMP_TOLERANCE = 1e-6  # s: /gdc/frame_done names the frame by its stamp


def acks_owed(frame_done_id: str, planner: str | None) -> list[str]:
    """The acks ``planner`` owes for a frame by its /gdc/frame_done frame_id (None: the
    planner is not acked in lockstep): its pose ack ("<planner>") for a grasp pose, "<planner>:
    target" for a target point, and "<planner>:detections" when the detections went out too."""
    if planner is None:
        return []
    base = frame_done_id.removesuffix(names.FRAME_DONE_DETECTIONS)
    owed = {
        names.FRAME_DONE_WITH_POSE: [planner],
        names.FRAME_DONE_WITH_TARGET: [planner + names.TARGET_ACK_SUFFIX],
    }.get(base, [])
    if base != frame_done_id:
        owed.append(planner + names.DETECTIONS_ACK_SUFFIX)
    return owed


@dataclass(frozen=True)
class PerceptionLost:
    """Perception missed its frame by ``timeout`` wall seconds: no longer waited for."""

    timeout: float


class LockstepBarrier:
    def __init__(
        self,
        controllers: Iterable[str],
        perception: bool,
        perception_timeout: float,
        resend_after: float,
        clock: Callable[[], float] = time.monotonic,
        acks: Iterable[str] = (),
    ):
        # Controllers answer a state with a command; the ``acks`` nodes (jtp, a recorder) with
        # a /lockstep/ack: for the barrier both are an answer to the state.
        self.controllers = tuple(controllers) + tuple(a for a in acks if a not in controllers)
        self.perception = bool(perception)
        self.perception_timeout = float(perception_timeout)
        self.resend_after = float(resend_after)
        self.clock = clock
        self.perception_timeouts = 0
        self.perception_wait = RollingStats(200)  # wall s from a frame to its frame_done
        self._answered: set[str] = set()
        # after a frame that gave a grasp pose: the nodes still to handle it (stamp, names)
        self._pose_owed: tuple[float, set[str]] | None = None
        self._pose_acked: dict[str, float] = {}
        self._commands: dict[float, int] = {}  # per stamp: commands sent - commands received
        self._commands_since = 0.0
        self._awaiting_frame: float | None = None  # stamp of the frame perception still owes
        self._awaiting_since = 0.0
        self._perception_present = True
        self._state_sent = clock()

    # --- what happened ---------------------------------------------------------------------
    def state_published(self) -> None:
        """A new (or repeated) state went out: every controller owes an answer again."""
        self._answered.clear()
        self._state_sent = self.clock()

    def answered(self, controller: str) -> None:
        self._answered.add(controller)

    def frame_published(self, stamp: float) -> None:
        """A camera frame went out; with perception in the loop (and present) it is awaited."""
        if self.perception and self._perception_present:
            self._awaiting_frame = float(stamp)
            self._awaiting_since = self.clock()

    def frame_done(self, stamp: float, pose_acks: Iterable[str] = ()) -> bool:
        """Perception handled the frame of ``stamp``; ``pose_acks``: the nodes that must also
        handle the grasp pose it gave (their ``pose_acked``) before time goes on. True when
        perception was absent until now."""
        returned = not self._perception_present
        self._perception_present = True
        if (
            self._awaiting_frame is not None
            and abs(stamp - self._awaiting_frame) < FRAME_STAMP_TOLERANCE
        ):
            self._awaiting_frame = None
            self.perception_wait.add(self.clock() - self._awaiting_since)
            owed = {
                n
                for n in pose_acks
                if n not in self._pose_acked
                or abs(self._pose_acked[n] - stamp) >= FRAME_STAMP_TOLERANCE
            }
            self._pose_owed = (float(stamp), owed) if owed else None
            if owed:
                self._awaiting_since = self.clock()
        return returned

    def pose_acked(self, node: str, stamp: float) -> None:
        """``node`` handled the grasp pose of ``stamp`` (and published what it led to)."""
        self._pose_acked[node] = float(stamp)
        if self._pose_owed is not None and abs(self._pose_owed[0] - stamp) < FRAME_STAMP_TOLERANCE:
            self._pose_owed[1].discard(node)
            if not self._pose_owed[1]:
                self._pose_owed = None

    def command_sent(self, stamp: float) -> None:
        self._count_command(stamp, +1)

    def command_received(self, stamp: float) -> None:
        self._count_command(stamp, -1)

    def _count_command(self, stamp: float, step: int) -> None:
        if not self._commands:
            self._commands_since = self.clock()
        n = self._commands.get(float(stamp), 0) + step
        if n:
            self._commands[float(stamp)] = n
        else:
            self._commands.pop(float(stamp), None)

    @property
    def commands_in_flight(self) -> int:
        """Commands sent and not yet received (a receipt reported first counts as -1)."""
        return sum(n for n in self._commands.values() if n > 0)

    # --- decisions -------------------------------------------------------------------------
    @property
    def missing(self) -> list[str]:
        return sorted(set(self.controllers) - self._answered)

    def ready(self) -> tuple[bool, PerceptionLost | None]:
        """(may advance, the perception loss to report when it just happened)."""
        lost = None
        if self.commands_in_flight:
            if self.clock() - self._commands_since <= self.perception_timeout:
                return False, None
            self._commands.clear()  # the receiver is gone: perception_timeout, as for gdc
        if self._pose_owed is not None:
            if self.clock() - self._awaiting_since <= self.perception_timeout:
                return False, None
            self._pose_owed = None  # the planner is gone: perception_timeout, as for gdc
        if self._awaiting_frame is not None:
            if self.clock() - self._awaiting_since <= self.perception_timeout:
                return False, None
            self.perception_timeouts += 1
            self._perception_present = False
            self._awaiting_frame = None
            lost = PerceptionLost(self.perception_timeout)
        return all(c in self._answered for c in self.controllers), lost

    def due_for_resend(self) -> bool:
        """A controller has not answered the state for ``resend_after`` wall seconds."""
        return bool(self.missing) and self.clock() - self._state_sent > self.resend_after


class RealtimePacer:
    """Steps every ``dt`` wall seconds; more than ``max_lag`` behind, it drops the backlog."""

    def __init__(self, dt: float, start: float, max_lag: float | None = None):
        self.dt = float(dt)
        self.max_lag = self.dt if max_lag is None else float(max_lag)
        self._next = float(start) + self.dt
        self.dropped_periods = 0  # periods of wall time the simulation did not step (behind)

    def wait_time(self, now: float) -> float:
        """Wall seconds from ``now`` until the next step is due (<= 0: due)."""
        return self._next - now

    def stepped(self, now: float) -> None:
        """The step due at ``now`` was taken: schedule the next; far behind, one period from
        ``now`` (the periods in between are dropped, not stepped in a burst)."""
        self._next += self.dt
        behind = now - self._next
        if behind > self.max_lag:
            self.dropped_periods += int(behind / self.dt)
            self._next = now + self.dt
