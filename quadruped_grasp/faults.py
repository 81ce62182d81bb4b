"""What a node's last line of defence saw (no ROS): unexpected exceptions in its callbacks.

A callback that raises is a bug or an input nobody foresaw; it must not end the node. The
node's guard (``quadruped_grasp.ros.guarded_node``) catches it, logs the first one of each
callback with its traceback, sends the node to its safe state and counts it here. The node's
``/diagnostics`` status is ERROR from the first one until ``error_hold_s`` of steady time pass
without another (a monitor polling at 1 Hz sees it), with the counts as values.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

ERROR_HOLD_S = 10.0


@dataclass
class CallbackFaults:
    """Counts of unexpected callback exceptions, per callback (``where``)."""

    error_hold_s: float = ERROR_HOLD_S
    clock: Callable[[], float] = time.monotonic
    total: int = 0
    by_site: dict[str, int] = field(default_factory=dict)
    last: str = ""  # "<where>: <type>: <message>" of the newest
    last_traceback: str = ""  # the newest one's (kept for tests and debuggers, not published)
    safe_state_failures: int = 0  # the safe-state hook itself raised
    _last_time: float | None = None

    def record(self, where: str, exc: BaseException) -> bool:
        """Count one; True when it is the first from ``where`` (log its traceback)."""
        first = where not in self.by_site
        self.by_site[where] = self.by_site.get(where, 0) + 1
        self.total += 1
        text = str(exc)
        if len(text) > 200:
            text = text[:200] + "..."
        self.last = f"{where}: {type(exc).__name__}: {text}"
        self.last_traceback = "".join(traceback.format_exception(exc))
        self._last_time = self.clock()
        return first

    @property
    def active(self) -> bool:
        """A fault within the last ``error_hold_s`` seconds: the node reports ERROR."""
        return self._last_time is not None and self.clock() - self._last_time <= self.error_hold_s

    def values(self) -> dict[str, str]:
        """The key/values every node adds to its /diagnostics status."""
        out = {"callback_errors": str(self.total)}
        if self.total:
            out["last_callback_error"] = self.last
            out["callback_errors_by_site"] = ", ".join(
                f"{k} {v}" for k, v in sorted(self.by_site.items())
            )
        if self.safe_state_failures:
            out["safe_state_failures"] = str(self.safe_state_failures)
        return out

    def message(self) -> str:
        return f"callback error ({self.total} so far): {self.last}"
