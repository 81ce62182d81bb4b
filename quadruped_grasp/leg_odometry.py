"""Leg odometry (issue 18, item 2): the base's motion from the legs' kinematics and the IMU,
never from ground truth, as a legged robot's state estimator does before any map.

A foot in stance stays where it is in the world, so between two joint states the base moved by
minus the mean displacement of the stance feet seen from the base (``feet_in_base``, the one
leg FK), turned into the world by the IMU's orientation; the yaw is the IMU's. Flat ground is
assumed for the height. ``update`` takes the stance set: all four standing, three in a crawl.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from quadruped_grasp import names
from quadruped_grasp.frames import matrix_from_quaternion_xyzw
from quadruped_grasp.leg_kinematics import LegGeometry, feet_in_base
from quadruped_grasp.timeline import Stamp, Timeline


@dataclass
class OdometryState:
    stamp: float | None = None
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))  # odom frame
    yaw: float = 0.0
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))  # odom frame, m/s
    path_length: float = 0.0  # horizontal distance travelled (m)


class LegOdometry:
    def __init__(self, geom: LegGeometry):
        self.geom = geom
        self.state = OdometryState()
        self._feet: dict[str, np.ndarray] | None = None  # the last feet in base_link
        self._rotation: np.ndarray | None = None  # the last base orientation (odom)
        self.timeline = Timeline()  # a late state, or one of another clock, is ignored

    def reset(self) -> None:
        self.state = OdometryState()
        self._feet = self._rotation = None
        self.timeline.clear()

    def update(
        self,
        stamp: float,
        joint_positions: Mapping[str, float],
        imu_orientation_xyzw,
        stance: Iterable[str] = names.LEGS,
    ) -> OdometryState:
        """One joint state with the IMU's orientation at its time; returns the estimate (the
        last one, unchanged, for a state stamped late or by another clock; time going back for
        good starts afresh)."""
        verdict = self.timeline.observe(stamp)
        if verdict.ignored:
            return self.state
        if verdict is Stamp.RESET:
            self.reset()
            self.timeline.observe(stamp)
        elif self.state.stamp is not None and stamp <= self.state.stamp:
            return self.state  # reordered (or repeated): the newest stays the reference
        rotation = matrix_from_quaternion_xyzw(imu_orientation_xyzw)
        feet = feet_in_base(self.geom, joint_positions)
        s = self.state
        if self._feet is not None and s.stamp is not None:
            legs = [leg for leg in stance if leg in feet]
            if legs:
                # world displacement of the base = R_prev p_prev - R_now p_now for a planted foot
                moves = [self._rotation @ self._feet[leg] - rotation @ feet[leg] for leg in legs]
                step = np.mean(moves, axis=0)
                dt = stamp - s.stamp
                s.position = s.position + step
                s.velocity = step / dt
                s.path_length += float(np.hypot(step[0], step[1]))
        s.stamp = stamp
        s.yaw = math.atan2(rotation[1, 0], rotation[0, 0])
        self._feet, self._rotation = feet, rotation
        return s
