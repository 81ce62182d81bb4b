"""Deadline accounting of the drives: how late commands come, how late steps run (no ROS).

Each effort command carries the stamp of the joint state it answers; the bridge remembers when
(wall clock) it published each state, so a command's arrival gives the state-to-command latency
of the whole loop (transport to the controller, its compute, transport back). In real time the
bridge also counts the control periods it stepped late by a whole period or more (the pacer was
behind). ``/diagnostics`` gets percentiles over the last 1000 samples, and WARN names what went
wrong since the last report (rejections, saturations) rather than staying WARN for good.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping

from quadruped_grasp.rolling_stats import RollingStats

_REMEMBERED_STATES = 400  # 2 s of states at 200 Hz


def _key(stamp: float) -> int:
    return round(stamp * 1e9)


class DriveAccounting:
    def __init__(self, groups: Iterable[str], clock: Callable[[], float] = time.monotonic):
        self.groups = tuple(groups)
        self.clock = clock
        self.latency = {g: RollingStats() for g in self.groups}
        # sim s from a state to its command's arrival, the last 200 (about a second): what the
        # physics sees, whatever the real-time factor (the health's latency)
        self.sim_latency = {g: RollingStats(200) for g in self.groups}
        self.lateness = RollingStats()
        self.late_steps = 0
        self.unknown_stamps = {g: 0 for g in self.groups}
        self._published: OrderedDict[int, float] = OrderedDict()
        self._latest: float | None = None
        self._saturating = {g: False for g in self.groups}
        self._burst_started = {g: False for g in self.groups}
        self._reported: dict[str, tuple[int, int]] = {}

    # --- states and commands ---------------------------------------------------------------
    def state_published(self, stamp: float) -> None:
        self._latest = stamp
        self._published[_key(stamp)] = self.clock()
        while len(self._published) > _REMEMBERED_STATES:
            self._published.popitem(last=False)

    def from_the_future(self, stamp: float) -> bool:
        """The command answers a state newer than the newest one published: it was sent before
        a reset of time (``/sim/reset``) and belongs to the old timeline."""
        return self._latest is not None and stamp > self._latest + 1e-9

    def answers_latest(self, stamp: float) -> bool:
        """The command answers the newest state (lockstep counts only those)."""
        return self._latest is not None and abs(stamp - self._latest) < 1e-9

    def command(
        self, group: str, stamp: float | None, saturated: bool, sim_now: float | None = None
    ) -> None:
        """An accepted command of ``group`` answering the state of ``stamp`` arrived now (at
        sim time ``sim_now``)."""
        if stamp is not None and sim_now is not None:
            self.sim_latency[group].add(max(sim_now - stamp, 0.0))
        if stamp is not None:
            sent = self._published.get(_key(stamp))
            if sent is None:
                self.unknown_stamps[group] += 1
            else:
                self.latency[group].add(self.clock() - sent)
        self._burst_started[group] = saturated and not self._saturating[group]
        self._saturating[group] = saturated

    def saturation_burst_started(self, group: str) -> bool:
        """The last command was the first saturated one after unsaturated ones (log it)."""
        return self._burst_started[group]

    def step_lateness(self, late: float, period: float) -> None:
        """A real-time step ran ``late`` seconds after its due time (a whole period or more:
        it missed its deadline)."""
        self.lateness.add(max(late, 0.0))
        if late >= period:
            self.late_steps += 1

    # --- reporting -------------------------------------------------------------------------
    def values(self) -> dict[str, str]:
        out = {"missed_periods": str(self.late_steps), **self.lateness.summary_ms("step_late")}
        for g in self.groups:
            out.update(self.latency[g].summary_ms(f"{g}_latency"))
            out.update(self.sim_latency[g].summary_ms(f"{g}_sim_latency"))
            out[f"{g}_unknown_stamps"] = str(self.unknown_stamps[g])
        return out

    def new_problems(self, drives: Mapping[str, object]) -> list[str]:
        """What went wrong since the last report: rejected or saturated commands."""
        out = []
        for g, d in drives.items():
            rejected, saturated = d.rejected, d.saturated
            r0, s0 = self._reported.get(g, (0, 0))
            if rejected > r0:
                out.append(f"{g}: {rejected - r0} commands rejected")
            if saturated > s0:
                out.append(f"{g}: {saturated - s0} commands saturated")
            self._reported[g] = (rejected, saturated)
        return out
