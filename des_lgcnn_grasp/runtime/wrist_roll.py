"""The wrist roll of a grasp (theta_gr of G_r, eq. 13): from the jaw's closing direction in the
image to the roll that puts the jaws along it in arm_base_link."""

from __future__ import annotations

import math

import numpy as np

from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.grasp_pose import GraspPose, rot_y, rot_z, wrap_jaw_angle


def roll_for_jaw(jaw_dir: np.ndarray, yaw: float, pitch: float) -> float:
    """Wrist roll that puts the jaw-closing axis (ee +Y) along ``jaw_dir`` (arm_base_link).

    With R = Rz(yaw) Ry(-pitch) Rx(roll), ee +Y = cos(roll) y0 + sin(roll) z0 where y0, z0 are
    the columns of Rz(yaw) Ry(-pitch); a parallel jaw is symmetric, so roll is in [-pi/2, pi/2).
    """
    r0 = rot_z(yaw) @ rot_y(-pitch)
    roll = math.atan2(float(jaw_dir @ r0[:, 2]), float(jaw_dir @ r0[:, 1]))
    return float(wrap_jaw_angle(roll))


def roll_from_image_angle(
    u: float,
    v: float,
    theta: float,
    z: float,
    intrinsics: PinholeIntrinsics,
    arm_T_optical,
    yaw: float,
    pitch: float,
) -> float:
    """theta_g (image closing direction at pixel (u, v), depth z) -> theta_gr (wrist roll).

    The image direction is a line on the surface the jaws close on: the plane through the grasp
    point normal to the approach axis. The ray through a pixel 10 px along it is intersected
    with that plane (in arm_base_link), which undoes the camera's perspective and tilt.
    """
    p = arm_T_optical.act(intrinsics.backproject(u, v, z))
    approach = GraspPose(0.0, 0.0, 0.0, 0.0, yaw, pitch).rotation()[:, 0]
    du, dv = 10.0 * math.cos(theta), 10.0 * math.sin(theta)
    ray = arm_T_optical.rotation @ intrinsics.backproject(u + du, v + dv, 1.0)
    origin = arm_T_optical.translation
    denom = float(approach @ ray)
    if abs(denom) < 1e-6:  # the surface is seen edge-on: stay in the image plane
        p2 = arm_T_optical.act(intrinsics.backproject(u + du, v + dv, z))
    else:
        p2 = origin + ray * float(approach @ (p - origin)) / denom
    jaw = (p2 - p) / np.linalg.norm(p2 - p)
    return roll_for_jaw(jaw, yaw, pitch)
