"""What robot_state_publisher does with each input, without ROS: which joint states go on tf
and their transforms (``JointStateFrames``), and the simulator's ground truth as world -> odom
(``GroundTruthOdom``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import pinocchio as pin

from quadruped_grasp import names
from quadruped_grasp.joint_states import JointStateSelector
from quadruped_grasp.timeline import StampPairs, TickClock, Timeline
from quadruped_grasp.urdf_tree import Transform, UrdfTree


@dataclass
class FrameCounters:
    published: int = 0  # joint states whose transforms went out
    rejected: int = 0  # refused whole (quadruped_grasp.joint_states)
    late: int = 0  # stamped late or by another clock (quadruped_grasp.timeline)


class JointStateFrames:
    """The moving joints' transforms of each joint state due on tf: ``publish_period`` s of
    stamps apart (0: every state), a state refused whole when it names a joint twice or one of
    the URDF's moving joints is not finite, one stamped late or by another clock ignored."""

    def __init__(self, tree: UrdfTree, publish_period: float):
        self.tree = tree
        actuated = [j.name for j in tree.moving if j.mimic is None]
        self.selector = JointStateSelector((), context_joints=actuated)
        self.ticks = TickClock(publish_period) if publish_period > 0 else None
        self.timeline = Timeline()
        self.counters = FrameCounters()
        self.last_stamp: float | None = None  # of the newest state used

    def update(
        self,
        stamp: float,
        state_names: Sequence[str],
        positions: Sequence[float],
        velocities: Sequence[float] = (),
    ) -> list[Transform] | str | None:
        """The transforms to publish at ``stamp``; a string: why the state was refused; None:
        nothing due."""
        if self.timeline.observe(stamp).ignored:
            self.counters.late += 1
            return None
        state = self.selector(state_names, positions, velocities)
        if isinstance(state, str):
            self.counters.rejected += 1
            return state
        self.last_stamp = float(stamp)
        if self.ticks is not None and not self.ticks.due(stamp):
            return None
        self.counters.published += 1
        return self.tree.moving_transforms(state.all_positions)


class GroundTruthOdom:
    """world -> odom from the simulator's base pose (world -> base_link, ground truth) and the
    odometry's estimate (odom -> base_link) of the same state: world_T_odom = world_T_base *
    odom_T_base^-1, so that world -> odom -> base_link puts the base where it truly is and
    odom -> base_link stays the estimate. Each ground-truth pose is paired with the estimate
    nearest its stamp (within ``tolerance``: one odometry period at 50 Hz)."""

    def __init__(self, tolerance: float = 0.02):
        self.pairs = StampPairs(tolerance=tolerance)

    def ground_truth(self, stamp: float, world_T_base: pin.SE3) -> list[tuple[float, Transform]]:
        return self._done(self.pairs.add(0, stamp, world_T_base))

    def odometry(self, stamp: float, odom_T_base: pin.SE3) -> list[tuple[float, Transform]]:
        return self._done(self.pairs.add(1, stamp, odom_T_base))

    @staticmethod
    def _done(pairs) -> list[tuple[float, Transform]]:
        """(the ground truth's stamp, world -> odom) for each completed pair."""
        return [
            (
                t,
                Transform(
                    names.WORLD_FRAME, names.ODOM_FRAME, world_T_base * odom_T_base.inverse()
                ),
            )
            for t, world_T_base, odom_T_base in pairs
        ]
