"""Walking in MuJoCo without ROS (issue 18, item 2): the Walker's references streamed into the
leg controller every control period, as leg_controller_node does, with the leg odometry beside
the ground truth. Used by test/test_walking.py and scripts/crawl_mujoco_try.py."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from test_controller_closed_loop import CONTROL_DT, ClosedLoop, Delays

from leg_joint_controller.walking import WalkConfig, Walker, drive
from quadruped_grasp import names
from quadruped_grasp.leg_kinematics import default_leg_geometry, rpy_from_rotation
from quadruped_grasp.leg_odometry import LegOdometry
from quadruped_grasp.robot_model import standing_com_xy


@dataclass
class WalkRecord:
    start: np.ndarray  # base x, y, z (world) at the start
    start_yaw: float
    moved: np.ndarray = field(default_factory=lambda: np.zeros(2))  # in the start frame
    yaw: float = 0.0  # rad turned
    odometry: np.ndarray = field(default_factory=lambda: np.zeros(2))  # in the start frame
    odometry_yaw: float = 0.0
    min_height: float = math.inf
    max_height: float = 0.0
    worst_roll: float = 0.0  # rad
    worst_pitch: float = 0.0
    steps: int = 0
    walking_at_end: bool = False
    refused: str = ""


class WalkLoop:
    """A ClosedLoop (MuJoCo + both controllers) with a Walker driving the legs; ``delays``
    (a :class:`Delays`) puts a real-time loop's jittered state-to-command delay in it."""

    def __init__(
        self,
        config: WalkConfig | None = None,
        settle_s: float = 1.0,
        delays: Delays | None = None,
        interface: str = "drive",
    ):
        self.loop = ClosedLoop(delays=delays, interface=interface)
        self.loop.run(settle_s)
        self.geom = default_leg_geometry()
        self.walker = Walker(self.geom, standing_com_xy(self.loop.robot), config)
        self.odometry = LegOdometry(self.geom)
        self.base = self.loop.model.body("base_link").id
        self._odometry_update()

    def _base(self) -> tuple[np.ndarray, np.ndarray]:
        d = self.loop.data
        return d.xpos[self.base].copy(), d.xmat[self.base].reshape(3, 3).copy()

    def _odometry_update(self) -> None:
        w, x, y, z = self.loop.data.xquat[self.base]  # the IMU's orientation
        q = dict(zip(names.LEG_JOINTS, self.loop.positions(names.LEG_JOINTS), strict=True))
        self.odometry.update(self.loop.time, q, (x, y, z, w), self.walker.stance)

    def step(self) -> str | None:
        """One control period: the walker's references into the leg controller (``drive``, as
        the node does), then physics; the controller's refusal, if any (no physics then)."""
        step = drive(self.walker, self.loop.leg, self.loop.time)
        if step.ended == "refused":
            return step.reason
        self.loop.step()
        self._odometry_update()
        return None

    def run(self, schedule: list[tuple[float, tuple[float, float, float]]],
            settle_s: float = 12.0) -> WalkRecord:  # fmt: skip
        """``schedule``: (seconds, (vx, vy, yaw rate)) in turn, the command re-sent every
        control period; then a zero command for up to ``settle_s`` until the gait stands."""
        p0, r0 = self._base()
        rec = WalkRecord(start=p0, start_yaw=math.atan2(r0[1, 0], r0[0, 0]))
        odo0 = self.odometry.state.position[:2].copy()
        odo_yaw0 = self.odometry.state.yaw

        def watch():
            p, r = self._base()
            rec.min_height = min(rec.min_height, float(p[2]))
            rec.max_height = max(rec.max_height, float(p[2]))
            roll, pitch, _ = rpy_from_rotation(r)
            rec.worst_roll = max(rec.worst_roll, abs(roll))
            rec.worst_pitch = max(rec.worst_pitch, abs(pitch))

        segments = [(s, c, False) for s, c in schedule] + [(settle_s, (0.0, 0.0, 0.0), True)]
        for seconds, cmd, settling in segments:
            for _ in range(round(seconds / CONTROL_DT)):
                self.walker.command(*cmd, now=self.loop.time)
                if reason := self.step():
                    rec.refused = reason
                    break
                watch()
                if settling and not self.walker.walking:
                    break
        p, r = self._base()
        yaw = math.atan2(r[1, 0], r[0, 0])
        c, s = math.cos(rec.start_yaw), math.sin(rec.start_yaw)
        to_start = np.array([[c, s], [-s, c]])
        rec.moved = to_start @ (p - p0)[:2]
        rec.yaw = math.remainder(yaw - rec.start_yaw, 2 * math.pi)
        rec.odometry = to_start @ (self.odometry.state.position[:2] - odo0)
        rec.odometry_yaw = math.remainder(self.odometry.state.yaw - odo_yaw0, 2 * math.pi)
        rec.steps = self.walker.counters.steps
        rec.walking_at_end = self.walker.walking
        return rec
