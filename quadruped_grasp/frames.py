"""Fixed frame conventions, written once.

``camera_link`` follows the paper (eq. 16) and MuJoCo: the camera looks along its -Z, +X right,
+Y up. ``camera_color_optical_frame`` follows ROS (REP-103/104): +Z forward, +X right, +Y down.
The optical frame is ``camera_link`` turned by pi about its X axis.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

# Columns: the optical frame's axes expressed in camera_link.
CAMERA_LINK_R_OPTICAL = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
CAMERA_LINK_T_OPTICAL = pin.SE3(CAMERA_LINK_R_OPTICAL, np.zeros(3))


def optical_from_camera_link(pose_camera_link: pin.SE3) -> pin.SE3:
    """Pose of the optical frame given the pose of camera_link (both in the same parent)."""
    return pose_camera_link * CAMERA_LINK_T_OPTICAL


def quaternion_xyzw_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion [x, y, z, w] (geometry_msgs order) of a rotation matrix."""
    q = pin.Quaternion(np.asarray(rotation, dtype=float))
    q.normalize()
    return np.array([q.x, q.y, q.z, q.w])


def unit_quaternion_xyzw(xyzw, tolerance: float = 0.01) -> tuple[float, ...] | None:
    """``xyzw`` normalised when it is a rotation as sent (finite, norm within ``tolerance``
    of 1: what a driver sends, with rounding), else None."""
    q = tuple(float(v) for v in xyzw)
    if len(q) != 4 or not all(math.isfinite(v) for v in q):
        return None
    norm = math.sqrt(sum(v * v for v in q))
    if not abs(norm - 1.0) <= tolerance:
        return None
    return tuple(v / norm for v in q)


def matrix_from_quaternion_xyzw(xyzw) -> np.ndarray:
    """Rotation matrix of a quaternion [x, y, z, w]; raises ValueError when not finite or zero."""
    x, y, z, w = (float(v) for v in xyzw)
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    if not np.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"quaternion {xyzw} is not a rotation")
    return pin.Quaternion(w / norm, x / norm, y / norm, z / norm).toRotationMatrix()
