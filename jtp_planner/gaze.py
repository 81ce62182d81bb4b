"""Gaze (issue 18, item 3): arm joints that point the wrist camera at a target while the base
walks, as Spot's arm does with a GazeCommand, so the detector keeps seeing the target.

The shoulder and elbow stay at the home pose (the arm stays folded over the body, out of the
legs' way); the base yaw joint (theta_1) and the wrist pitch (theta_4) turn the camera's line
of sight (eq. 16's n_zc) onto the target: the angle between n_zc and the camera-to-target ray
is minimised over those two joints within their limits (a 2-variable bounded problem, from
the azimuth and the present wrist angle). Returns the joints and the remaining angle.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from jtp_planner.kinematics import ArmKinematics
from quadruped_grasp import names
from quadruped_grasp.robot_model import ARM_HOME

GAZE_JOINTS = (0, 3)  # theta_1 (base yaw), theta_4 (wrist pitch)


def gaze_angle(kin: ArmKinematics, theta: np.ndarray, target) -> float:
    """Angle (rad) between the camera's line of sight and the ray to ``target`` ({O_0})."""
    ray = np.asarray(target, dtype=float) - kin.camera_position(theta)
    n = np.linalg.norm(ray)
    if n < 1e-9:
        return 0.0
    c = float(np.dot(kin.view_axis(theta), ray / n))
    return math.acos(max(-1.0, min(1.0, c)))


def gaze_joints(
    kin: ArmKinematics, target, start: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """(theta with the camera looking at ``target``, the angle left in rad)."""
    target = np.asarray(target, dtype=float)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise ValueError(f"gaze target must be 3 finite numbers, got {target!r}")
    home = np.array([ARM_HOME[j] for j in names.ARM_JOINTS])
    theta0 = home.copy()
    theta0[0] = math.atan2(target[1], target[0])
    if start is not None:
        theta0[3] = float(start[3])
    lower, upper = (
        kin.robot.limits(names.ARM_JOINTS).lower,
        kin.robot.limits(names.ARM_JOINTS).upper,
    )
    bounds = [(float(lower[i]), float(upper[i])) for i in GAZE_JOINTS]
    x0 = np.clip([theta0[i] for i in GAZE_JOINTS], [b[0] for b in bounds], [b[1] for b in bounds])

    def cost(x: np.ndarray) -> float:
        theta = theta0.copy()
        theta[list(GAZE_JOINTS)] = x
        return 1.0 - float(np.cos(gaze_angle(kin, theta, target)))

    res = minimize(cost, x0, method="L-BFGS-B", bounds=bounds, options={"maxiter": 60})
    theta = theta0.copy()
    theta[list(GAZE_JOINTS)] = res.x
    return theta, gaze_angle(kin, theta, target)
