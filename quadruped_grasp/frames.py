"""Fixed frame conventions, written once.

``wrist_camera`` (the MJCF's camera and its site) follows the paper (eq. 16) and MuJoCo: the
camera looks along its -Z, +X right, +Y up. The ROS frames below it follow realsense-ros and
REP-103: ``camera_link`` is a body frame (+X forward, +Y left, +Z up), the optical frames
(``camera_color_optical_frame``, ``camera_depth_optical_frame``) are +Z forward, +X right, +Y
down. The optical frame is ``wrist_camera`` turned by pi about its X axis. Every rotation here
is a signed permutation, so composing them is exact in floating point.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

# Columns: the optical frame's axes expressed in wrist_camera.
WRIST_CAMERA_R_OPTICAL = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
WRIST_CAMERA_T_OPTICAL = pin.SE3(WRIST_CAMERA_R_OPTICAL, np.zeros(3))
# Columns: camera_link's axes in wrist_camera (forward = -Z, left = -X, up = +Y).
WRIST_CAMERA_R_CAMERA_LINK = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
# Columns: an optical frame's axes in its REP-103 body frame (realsense-ros's camera_link ->
# camera_*_optical_frame, roll -pi/2 and yaw -pi/2).
BODY_R_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def optical_from_wrist_camera(pose_wrist_camera: pin.SE3) -> pin.SE3:
    """Pose of the optical frame given the pose of wrist_camera (both in the same parent)."""
    return pose_wrist_camera * WRIST_CAMERA_T_OPTICAL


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
