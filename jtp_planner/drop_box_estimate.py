"""The drop box as the camera measured it, in odom (issue 33, "Place and carry").

The box stands at a documented pose (``ClearingConfig.drop_box_x`` ...), but the legs' odometry
drifts, so late in a clearing run its odom pose is 0.1-0.2 m from where the robot finds it (a
bag released over the documented pose landed beside the box in MuJoCo). While a bag is placed
jtp sends gdc the box's expected pose (:meth:`DropBoxEstimate.centre`, ``gdc/drop_box_hint``);
gdc fits the box's walls to the depth and reports the box it measured with its detections;
:meth:`DropBoxEstimate.observe` moves the estimate towards it. The next release goes over the
box as measured. A measurement far from the documented pose (``max_offset``) or turned from
it (``max_yaw_error``) is refused: a fit on something else.

A fit farther than ``agree_m`` from the estimate is held until the next one: if that agrees
with it (within ``agree_m``) the estimate goes to the two's mean (the odometry drifted: the
first fit of a place came 0.14-0.35 m from the estimate in real time); if not, it is dropped.
A single wrong fit so never moves the estimate: in clear seed 7 in lockstep the fits of one
place, the robot standing, ranged over 0.36 m (the bags in the box, the arm over it), and the
release that followed landed 0.15 m off its slot, on the wall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class DropBoxEstimate:
    documented: np.ndarray  # (x, y) in odom: the box's documented centre
    yaw: float  # rad in odom: its x axis
    gain: float = 0.5  # of each measurement's offset taken
    # m: a measurement farther from the documented pose is refused (in real time the legs'
    # odometry put the box 0.45 m off by the fourth place of clear seed 7, and 0.5 m refused
    # every fit after: the releases went where the odometry put the box)
    max_offset: float = 1.0
    max_yaw_error: float = 0.3  # rad: ... or turned more than this from it
    agree_m: float = 0.05  # m: fits this near the estimate, or one another, agree
    offset: np.ndarray = field(default_factory=lambda: np.zeros(2))  # measured - documented
    pending: np.ndarray | None = None  # a held fit's offset (None: none held)
    sightings: int = 0  # fits taken
    refused: int = 0
    held: int = 0  # fits held for disagreeing with the estimate (taken later or dropped)

    def centre(self) -> np.ndarray:
        """The box's centre (x, y) in odom as measured so far (the documented one before)."""
        return np.asarray(self.documented, dtype=float) + self.offset

    def observe(self, centre_odom, yaw_odom: float) -> str | None:
        """One measurement (centre on the floor in odom, the box's yaw there); why it was
        refused, or None."""
        c = np.asarray(centre_odom, dtype=float)[:2]
        if c.shape != (2,) or not np.all(np.isfinite(c)) or not math.isfinite(yaw_odom):
            self.refused += 1
            return "not finite"
        turned = abs(math.remainder(yaw_odom - self.yaw, math.pi))  # a box is symmetric
        off = c - np.asarray(self.documented, dtype=float)
        if float(np.hypot(*off)) > self.max_offset or turned > self.max_yaw_error:
            self.refused += 1
            return (
                f"{float(np.hypot(*off)):.2f} m and {math.degrees(turned):.0f} deg from the "
                f"documented box (max_offset {self.max_offset:g} m, "
                f"max_yaw_error {self.max_yaw_error:g} rad)"
            )
        if float(np.hypot(*(off - self.offset))) <= self.agree_m:
            self.offset = self.offset + self.gain * (off - self.offset)
            self.sightings, self.pending = self.sightings + 1, None
            return None
        if self.pending is not None and float(np.hypot(*(off - self.pending))) <= self.agree_m:
            self.offset = 0.5 * (off + self.pending)  # two fits agree: the box is there
            self.sightings, self.pending = self.sightings + 2, None
            return None
        self.pending = off
        self.held += 1
        jump = float(np.hypot(*(off - self.offset)))
        return f"held: {jump:.2f} m from the estimate, until a second fit agrees"
