"""The safety states of one joint controller (the node adds the watchdog and the e-stop
service), and the counts of what the controller refused or survived.

* Until the first joint state arrives nothing is commanded. The first state sets the reference
  to the measured position ("hold").
* Stale states (``on_stale``): the active trajectory is aborted, the integral is reset and the
  reference is frozen at the last measured position with zero reference velocity. When states
  resume the controller holds that position until a new trajectory arrives.
* E-stop engaged: reference := measured position at engagement, trajectory aborted, integral
  reset, feed-forward zero (the PID keeps holding), new trajectories and gripper commands
  rejected until released. On release the controller keeps holding that position, with the
  feed-forward back on and the integral reset again.
* Time going backwards (a simulator reset) is treated like a fresh start: hold the measured
  position, integral reset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from joint_control.pid import Pid
from joint_control.references import References
from joint_control.timing import StateClock


@dataclass
class ControllerCounters:
    """What the controller refused or survived; the node logs and exposes these."""

    rejected_states: int = 0
    rejected_trajectories: int = 0
    rejected_gripper_commands: int = 0
    stale_events: int = 0
    time_resets: int = 0
    clamped_trajectory_points: int = 0  # within the position tolerance of a limit
    old_states: int = 0  # stamped before the newest state (late, injected) or far ahead of it
    fault_holds: int = 0  # holds after an unexpected error in the node


class Safety:
    """Holds (abort, integral reset, reference frozen) and the e-stop, over the controller's
    references, PID and last measured state."""

    def __init__(
        self, references: References, pid: Pid, clock: StateClock, counters: ControllerCounters
    ):
        self.references = references
        self.pid = pid
        self.clock = clock
        self.counters = counters
        self.estop_engaged = False

    def refusal(self) -> str | None:
        """Why no command is taken now (e-stop, no joint state yet), or None."""
        if self.estop_engaged:
            return "e-stop engaged"
        if self.clock.last_positions is None:
            return "no joint state received yet"
        return None

    def hold(self, q: np.ndarray) -> None:
        """Abort, reset the integral, freeze the reference at ``q``."""
        self.references.hold(q)
        self.pid.reset()

    def hold_measured(self) -> None:
        """Abort, reset the integral, freeze the reference at the last measured position."""
        if self.clock.last_positions is not None:
            self.hold(self.clock.last_positions)
        else:
            self.pid.reset()

    def on_time_reset(self, q: np.ndarray) -> None:
        """A state stamped before the last one: start afresh, holding ``q``."""
        self.counters.time_resets += 1
        self.hold(q)

    def on_stale(self) -> None:
        """Joint states stopped: hold where the joints were last measured."""
        self.counters.stale_events += 1
        self.hold_measured()

    def on_fault(self) -> None:
        """An unexpected error in the node: hold where the joints were last measured."""
        self.counters.fault_holds += 1
        self.hold_measured()

    def engage_estop(self) -> None:
        self.estop_engaged = True
        self.hold_measured()

    def release_estop(self) -> None:
        """Back to normal; the integral restarts so it does not add to the returning feed-forward."""
        self.estop_engaged = False
        self.pid.reset()
