"""G_r, the grasp pose that GDC sends and JTP executes (paper eq. 12-13), with its conventions.

G_r = [X, Y, Z, roll, yaw, pitch] in ``arm_base_link`` ({O_0}); the gripper frame (``ee_link``,
+X = approach, the jaws close along +Y) is R = Rz(yaw) Ry(-pitch) Rx(roll): yaw = atan2(Y, X)
(eq. 13), pitch = elevation of the approach axis (a grasp from above is pitch = -pi/2), roll =
the wrist roll (theta_5). On the wire it is a geometry_msgs/PoseStamped (position + quaternion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin


def wrap_to_pi(a):
    """Angle(s) modulo 2 pi, in [-pi, pi] (a joint or a heading)."""
    return np.arctan2(np.sin(a), np.cos(a))


def wrap_jaw_angle(a):
    """Angle(s) modulo pi, in [-pi/2, pi/2): a parallel-jaw grasp is the same after a half
    turn (an image grasp angle, a wrist roll)."""
    return (np.asarray(a, dtype=float) + np.pi / 2) % np.pi - np.pi / 2


def approach_yaw(x, y):
    """Eq. 13: the grasp's yaw, atan2(Y, X), the azimuth of the target in {O_0} (vectorised)."""
    return np.arctan2(y, x)


def heading(rotation) -> float:
    """The yaw (rad) of a rotation's x axis in the horizontal plane of its parent frame:
    atan2(R[1, 0], R[0, 0])."""
    r = np.asarray(rotation, dtype=float)
    return math.atan2(float(r[1, 0]), float(r[0, 0]))


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class GraspPose:
    """G_r = [X, Y, Z, roll, yaw, pitch] in {O_0} (metres, radians); see the module docstring."""

    x: float
    y: float
    z: float
    roll: float
    yaw: float
    pitch: float

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z])

    def is_finite(self) -> bool:
        return bool(np.all(np.isfinite([self.x, self.y, self.z, self.roll, self.yaw, self.pitch])))

    def rotation(self) -> np.ndarray:
        return rot_z(self.yaw) @ rot_y(-self.pitch) @ rot_x(self.roll)

    def translated(self, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> GraspPose:
        """The same grasp seen from a base moved by (-dx, -dy, -dz) (e.g. after a squat)."""
        return GraspPose(self.x + dx, self.y + dy, self.z + dz, self.roll, self.yaw, self.pitch)

    @classmethod
    def top_down(cls, x: float, y: float, z: float, roll: float = 0.0) -> GraspPose:
        """A grasp from above with yaw from eq. 13."""
        return cls(x, y, z, roll, float(approach_yaw(x, y)), -math.pi / 2)

    @classmethod
    def from_position_rotation(cls, position, rotation) -> GraspPose:
        """G_r from a position and a rotation matrix (the gripper frame, +X = approach).

        Raises ValueError for non-finite input or a matrix that is not a rotation.
        """
        p = np.asarray(position, dtype=float).reshape(3)
        r = np.asarray(rotation, dtype=float).reshape(3, 3)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(r))):
            raise ValueError("grasp pose is not finite")
        if np.abs(r.T @ r - np.eye(3)).max() > 1e-6 or np.linalg.det(r) < 0.0:
            raise ValueError("grasp orientation is not a rotation matrix")
        approach = r[:, 0]
        pitch = math.atan2(approach[2], math.hypot(approach[0], approach[1]))
        if math.hypot(approach[0], approach[1]) > 1e-9:
            yaw = math.atan2(approach[1], approach[0])
        else:  # vertical approach: the yaw is free, take eq. 13 (or 0 on the base axis)
            yaw = float(approach_yaw(p[0], p[1])) if math.hypot(p[0], p[1]) > 1e-9 else 0.0
        local = (rot_z(yaw) @ rot_y(-pitch)).T @ r  # = Rx(roll)
        roll = math.atan2(local[2, 1], local[1, 1])
        return cls(float(p[0]), float(p[1]), float(p[2]), roll, yaw, pitch)

    @classmethod
    def from_position_quaternion(cls, position, quat_xyzw) -> GraspPose:
        """G_r from a geometry_msgs-style position and [x, y, z, w] quaternion."""
        q = np.asarray(quat_xyzw, dtype=float).reshape(4)
        norm = float(np.linalg.norm(q))
        if not np.isfinite(norm) or norm < 1e-9:
            raise ValueError(f"quaternion {q.tolist()} is not a rotation")
        q = q / norm
        return cls.from_position_rotation(
            position, pin.Quaternion(q[3], q[0], q[1], q[2]).toRotationMatrix()
        )

    def quaternion_xyzw(self) -> np.ndarray:
        """The orientation as a geometry_msgs-style [x, y, z, w] quaternion."""
        q = pin.Quaternion(self.rotation())
        q.normalize()
        return np.array([q.x, q.y, q.z, q.w])
