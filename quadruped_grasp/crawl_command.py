"""What a walking command can be (the contract between whoever sends ``cmd_vel`` and the crawl):
the crawl's speed limits and the shape into which it scales combined commands. The gait
(``leg_joint_controller.crawl``) executes commands so; the planner's collision monitor
(``jtp_planner.obstacles``) predicts the motion of a command with the same numbers.

Forward and turning share the legs' reach inside (|vx|^p + |yaw rate|^p)^(1/p) <= 1 of their
limits, and sideways on top of both linearly. Swept over 66 directions on that boundary, every
command keeps the centre of mass >= 3.2 cm inside the feet down and every foot in reach; the
ellipsoid of the three limits left 0.9 cm backwards, right and clockwise at once and put a foot
out of reach backwards, left and anticlockwise (test_crawl.py). p = 2 for forward and turning
left 2.6 cm backing clockwise.
"""

from __future__ import annotations

import numpy as np

TURN_EXPONENT = 1.5
# The crawl's default speed limits: strides (speed x period) the legs reach with the COM >= 3 cm
# inside the support polygon at a 6 s cycle (leg_joint_controller.crawl.CrawlConfig)
MAX_SPEED = 0.055  # m/s, forward and back
MAX_LATERAL_SPEED = 0.025  # m/s
MAX_YAW_RATE = 0.045  # rad/s
LIMITS = np.array([MAX_SPEED, MAX_LATERAL_SPEED, MAX_YAW_RATE])


def command_size(unit: np.ndarray) -> float:
    """A command in units of the three limits (vx, vy, yaw rate): its size in the shape the
    crawl accepts (1 on its boundary; each axis alone, 1 at its own limit)."""
    x, y, w = (abs(float(v)) for v in unit)
    return (x**TURN_EXPONENT + w**TURN_EXPONENT) ** (1.0 / TURN_EXPONENT) + y


def scaled_command(cmd, limits=LIMITS) -> np.ndarray:
    """A (vx, vy, yaw rate) as the crawl executes it: each axis alone up to its own limit,
    together onto the boundary of :func:`command_size` (the direction kept) when beyond it."""
    cmd = np.asarray(cmd, dtype=float)
    scale = float(np.max(np.abs(cmd)))
    if scale == 0.0:
        return cmd.copy()
    unit = cmd / scale  # no overflow for a finite but huge command (1e308)
    size = command_size(unit / np.asarray(limits, dtype=float))
    return unit / size if scale * size > 1.0 else cmd.copy()
