"""Leg odometry (issue 18, item 2): the base's motion from the legs' kinematics and the IMU,
never from ground truth, as a legged robot's state estimator does before any map.

A foot in stance stays where it is in the world, so between two joint states the base moved by
minus the mean displacement of the stance feet seen from the base (``feet_in_base``, the one
leg FK), turned into the world by the IMU's orientation; the yaw is the IMU's. ``update`` takes the
gait's stance set: all four standing, three in a crawl.

The height is integrated like the rest, and drifts: 0.12 m in 80 s of walking in lockstep and
0.5 m with 50-250 ms of loop delay (MuJoCo, ``grasp_eval.closed_loop.WalkLoop``). In a delayed
loop the gait's plan runs ahead of the legs, and a foot it has set down is still descending: its
descent reads as the base rising. With ``height_from_feet`` the height is not integrated: on
flat ground it is the base's height over the feet down (the same FK and orientation), less that
at the first state, so it cannot drift. "Down" is within ``CONTACT_TOLERANCE_M`` of the lowest
stance foot (the height's error in that run: 0.5 cm at most, 1.2 cm counting every stance
foot). The horizontal motion keeps every stance foot: leaving out the descending ones made it
worse (22 against 18 cm over 1.6 m with the delay). The class integrates by default; the leg
controller takes the height from the feet (its ``odom_height_from_feet``, true by default).
Every mean runs over the legs in their fixed order (``names.LEGS``), not the stance set's: a
set's order of strings changes from process to process, and two lockstep runs of one seed
differed in the odometry's last bits (0.24 s in), then in ``odometry_height_error_m``.
The angular velocity is the IMU's gyro (base_link), or, without one, the turn between two IMU
orientations over their time.

``OdometryNoise`` says how far to trust it (nav_msgs/Odometry's covariances): a stated model,
its constants from the measured drift (``OdometryNoise``'s docstring).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from quadruped_grasp import names
from quadruped_grasp.frames import matrix_from_quaternion_xyzw
from quadruped_grasp.grasp_pose import heading
from quadruped_grasp.leg_kinematics import LegGeometry, feet_in_base
from quadruped_grasp.timeline import Stamp, Timeline


@dataclass
class OdometryState:
    stamp: float | None = None
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))  # odom frame
    yaw: float = 0.0
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))  # odom frame, m/s
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))  # base_link, rad/s
    path_length: float = 0.0  # horizontal distance travelled (m)


@dataclass(frozen=True)
class OdometryNoise:
    """Standard deviations of the leg odometry's errors, for nav_msgs/Odometry's covariances
    (diagonal: the axes' errors are not modelled as correlated).

    Position (odom frame): the estimate drifts with the distance walked (stance feet slip; the
    odometry assumes them still), so x and y have ``position_floor + drift_per_metre * path``.
    ``drift_per_metre`` 0.05 per axis makes the horizontal error's RMS 7 % of the path: the far
    benches measured 1.8 % (RMS of error / path, lockstep, results/scenarios_far.json) and 7.5 %
    (real time, results/scenarios_far_realtime.json), README "Walking and walk to grasp". The
    height rests on the flat-ground assumption: ``height`` (the torso stays within 0.612-0.624
    m while walking). Orientation: the IMU's, ``orientation`` (the simulated IMU is exact; on
    a robot, its datasheet's). Linear velocity (base_link): the position's difference over one
    odometry period, ``velocity_floor`` (0.1 mm of foot position over 20 ms) plus the same
    relative drift of the speed. Angular velocity: the gyro's, ``angular_velocity``."""

    position_floor: float = 0.001  # m
    drift_per_metre: float = 0.05  # m of x and of y per m walked
    height: float = 0.01  # m
    orientation: float = 0.001  # rad, each of roll, pitch, yaw
    velocity_floor: float = 0.005  # m/s
    angular_velocity: float = 0.001  # rad/s

    def pose_covariance(self, state: OdometryState) -> np.ndarray:
        """6x6 (x, y, z, rotation about x, y, z) in odom, row-major as in the message."""
        xy = self.position_floor + self.drift_per_metre * state.path_length
        return np.diag(np.square([xy, xy, self.height, *[self.orientation] * 3]))

    def twist_covariance(self, state: OdometryState) -> np.ndarray:
        """6x6 (vx, vy, vz, wx, wy, wz) in base_link."""
        v = self.velocity_floor + self.drift_per_metre * float(np.linalg.norm(state.velocity))
        return np.diag(np.square([v, v, v, *[self.angular_velocity] * 3]))


# m: a stance foot this far above the lowest one is not down yet (a touch-down still descending
# in a delayed loop) or already lifting, and is left out of the height
CONTACT_TOLERANCE_M = 0.015


def feet_down(feet_world: Mapping[str, np.ndarray], stance: Iterable[str]) -> list[str]:
    """The stance legs whose feet (in the world's orientation, base-relative) are down: within
    ``CONTACT_TOLERANCE_M`` of the lowest of them (flat ground)."""
    legs = [leg for leg in stance if leg in feet_world]
    if not legs:
        return []
    lowest = min(float(feet_world[leg][2]) for leg in legs)
    return [leg for leg in legs if float(feet_world[leg][2]) <= lowest + CONTACT_TOLERANCE_M]


class LegOdometry:
    def __init__(self, geom: LegGeometry, height_from_feet: bool = False):
        """``height_from_feet``: the height over the feet down, not integrated (flat ground;
        the leg controller's default, the module's docstring)."""
        self.geom = geom
        self.height_from_feet = height_from_feet
        self.state = OdometryState()
        self._feet: dict[str, np.ndarray] | None = None  # the last feet in base_link
        self._rotation: np.ndarray | None = None  # the last base orientation (odom)
        self._height0: float | None = None  # the base's height over the feet at the first state
        self.timeline = Timeline()  # a late state, or one of another clock, is ignored

    def reset(self) -> None:
        self.state = OdometryState()
        self._feet = self._rotation = self._height0 = None
        self.timeline.clear()

    def update(
        self,
        stamp: float,
        joint_positions: Mapping[str, float],
        imu_orientation_xyzw,
        stance: Iterable[str] = names.LEGS,
        imu_angular_velocity=None,
    ) -> OdometryState:
        """One joint state with the IMU's orientation (and gyro, base_link, when it has one) at
        its time; returns the estimate (the last one, unchanged, for a state stamped late or by
        another clock; time going back for good starts afresh)."""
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
        world = {leg: rotation @ p for leg, p in feet.items()}  # base-relative, odom's axes
        # in the legs' fixed order, not the stance set's: a set's order of strings changes from
        # process to process (hash randomisation), and with it the last bits of each mean
        stance = set(stance)
        legs = [leg for leg in names.LEGS if leg in stance and leg in feet]
        s = self.state
        if self._feet is not None and s.stamp is not None:
            if legs:
                # world displacement of the base = R_prev p_prev - R_now p_now for a planted foot
                moves = [self._rotation @ self._feet[leg] - world[leg] for leg in legs]
                step = np.mean(moves, axis=0)
                if self.height_from_feet:
                    step[2] = 0.0  # the height: from the feet down, below
                s.position = s.position + step
                s.velocity = step / (stamp - s.stamp)
                s.path_length += float(np.hypot(step[0], step[1]))
        if self.height_from_feet and (down := feet_down(world, legs)):
            height = -float(np.mean([world[leg][2] for leg in down]))
            if self._height0 is None:
                self._height0 = height
            z = height - self._height0
            if s.stamp is not None and self._feet is not None:
                s.velocity[2] = (z - s.position[2]) / (stamp - s.stamp)
            s.position[2] = z
        gyro = None if imu_angular_velocity is None else np.asarray(imu_angular_velocity, float)
        if gyro is not None and gyro.shape == (3,) and np.all(np.isfinite(gyro)):
            s.angular_velocity = gyro.copy()
        elif self._rotation is not None and s.stamp is not None:
            s.angular_velocity = pin.log3(self._rotation.T @ rotation) / (stamp - s.stamp)
        s.stamp = stamp
        s.yaw = heading(rotation)
        self._feet, self._rotation = feet, rotation
        return s
