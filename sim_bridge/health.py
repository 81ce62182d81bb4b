"""The simulator's diagnostic level from thresholds (no ROS), as ros2_control's controller
manager judges a control loop by its periodicity and execution time.

A diagnostic that says OK while the robot falls is a bug: every level here comes from a figure
with a threshold, measured over the last report's interval (``HealthInputs``):

- the real-time factor (real time only: lockstep waits for its nodes by design): WARN below
  ``rtf_warn`` (0.9), ERROR below ``rtf_error`` (0.5);
- the command latency, the sim time from a state to the command that answers it (p99 over the
  last commands): WARN above two control periods, ERROR above the command timeout (then the
  drives hold instead of following the controller);
- the missed control periods (real time): WARN when more than ``missed_warn`` of the interval's
  periods were stepped late or dropped;
- the robot: ERROR once it has fallen (when, and how: torso height, roll, pitch).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

OK, WARN, ERROR = 0, 1, 2


@dataclass(frozen=True)
class HealthThresholds:
    rtf_warn: float = 0.9
    rtf_error: float = 0.5
    latency_warn_periods: float = 2.0
    missed_warn: float = 0.1


@dataclass(frozen=True)
class Fall:
    time: float
    height: float
    roll: float
    pitch: float

    def text(self) -> str:
        return (
            f"the robot fell at {self.time:.2f} s (torso {self.height:.2f} m, roll "
            f"{math.degrees(self.roll):.0f} deg, pitch {math.degrees(self.pitch):.0f} deg)"
        )


@dataclass(frozen=True)
class HealthInputs:
    realtime: bool
    rtf: float  # over the interval
    control_dt: float
    command_timeout: Mapping[str, float]  # per group: its interface's timeout (sim s)
    latency_p99: Mapping[str, float] = field(default_factory=dict)  # sim s, per group
    periods: int = 0  # control periods due in the interval (real time)
    missed: int = 0  # of them, stepped late or dropped
    fall: Fall | None = None


def health(i: HealthInputs, th: HealthThresholds = HealthThresholds()) -> tuple[int, list[str]]:
    """(level, the problems in words)."""
    level, problems = OK, []

    def say(lvl: int, text: str) -> None:
        nonlocal level
        level = max(level, lvl)
        problems.append(text)

    if i.fall is not None:
        say(ERROR, i.fall.text())
    if i.realtime and math.isfinite(i.rtf):
        if i.rtf < th.rtf_error:
            say(
                ERROR,
                f"real-time factor {i.rtf:.2f} (< {th.rtf_error:g}): the machine cannot run "
                "this graph in real time",
            )
        elif i.rtf < th.rtf_warn:
            say(WARN, f"real-time factor {i.rtf:.2f} (< {th.rtf_warn:g}): slower than real time")
    for group, p99 in sorted(i.latency_p99.items()):
        if not math.isfinite(p99):
            continue
        timeout = i.command_timeout.get(group, math.inf)
        if p99 > timeout:
            say(
                ERROR,
                f"{group} command latency p99 {1e3 * p99:.0f} ms > its timeout "
                f"{1e3 * timeout:.0f} ms: the drives hold",
            )
        elif p99 > th.latency_warn_periods * i.control_dt:
            say(
                WARN,
                f"{group} command latency p99 {1e3 * p99:.0f} ms > "
                f"{th.latency_warn_periods:g} control periods",
            )
    if i.realtime and i.periods > 0 and i.missed / i.periods > th.missed_warn:
        say(WARN, f"{i.missed} of {i.periods} control periods missed")
    return level, problems
