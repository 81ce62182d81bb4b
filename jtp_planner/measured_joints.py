"""The measured joints the planner works from: the newest positions by name and the arm's
recent trajectory, for the stall check before closing the jaw."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from quadruped_grasp.names import ARM_JOINTS, LEG_JOINTS


class MeasuredJoints:
    """The newest joint positions by name and the arm's recent trajectory (stall detection)."""

    def __init__(self, stall_window: float):
        self.stall_window = stall_window
        self.positions: dict[str, float] = {}
        self.stamp = -math.inf
        self._arm_log: deque[tuple[float, np.ndarray]] = deque()  # (stamp, theta)

    def add(self, joint_names: Sequence[str], positions: Sequence[float], stamp: float) -> None:
        """Store measured positions (finite values only; unknown names kept but unused)."""
        for name, value in zip(joint_names, positions, strict=False):
            v = float(value)
            if math.isfinite(v):
                self.positions[name] = v
        self.stamp = max(self.stamp, float(stamp))
        theta = self.arm
        if theta is not None and math.isfinite(stamp):
            log = self._arm_log
            log.append((float(stamp), theta))
            while log and log[0][0] < self.stamp - 1.5 * self.stall_window:
                log.popleft()

    @property
    def arm(self) -> np.ndarray | None:
        """theta_real: the five arm joints, None until all are known."""
        if not all(j in self.positions for j in ARM_JOINTS):
            return None
        return np.array([self.positions[j] for j in ARM_JOINTS])

    @property
    def legs(self) -> dict[str, float] | None:
        if not all(j in self.positions for j in LEG_JOINTS):
            return None
        return {j: self.positions[j] for j in LEG_JOINTS}

    def stalled(self, tolerance: float) -> bool:
        """The arm joints moved less than ``tolerance`` over the last ``stall_window``."""
        log = self._arm_log
        if tolerance <= 0.0 or not log:
            return False
        recent = [q for t, q in log if t >= self.stamp - self.stall_window]
        if log[0][0] > self.stamp - self.stall_window or len(recent) < 2:
            return False  # not watched for a whole window yet
        q = np.array(recent)
        return float((q.max(axis=0) - q.min(axis=0)).max()) < tolerance
