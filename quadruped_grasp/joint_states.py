"""Reading a sensor_msgs/JointState safely (no ROS): every node that reads /joint_states uses this.

A state is refused whole, with a reason, when its arrays disagree in length, it names no joint,
it names a joint twice (which copy is meant is ambiguous: the last-copy-wins of a ``{name: i}``
lookup let an injected duplicate move the arm), a required joint is missing, or a joint in use is
NaN or infinite. ``JointStateSelector`` keeps the lookup of the last name list, since a driver
sends the same names every time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MeasuredState:
    """One joint state reduced to the joints a reader needs (``positions``, ``velocities`` in its
    order) and every other joint it checked (``all_positions``, by name)."""

    positions: np.ndarray
    velocities: np.ndarray | None  # None: the message carried no velocities
    all_positions: dict[str, float]


def duplicated_names(state_names: Sequence[str]) -> list[str]:
    """Names given more than once (a state naming a joint twice is ambiguous: rejected whole)."""
    seen: set[str] = set()
    return sorted({n for n in state_names if n in seen or seen.add(n)})


def select_joint_state(
    state_names: Sequence[str],
    positions: Sequence[float],
    velocities: Sequence[float],
    joints: Sequence[str],
    context_joints: Sequence[str] = (),
) -> MeasuredState | str:
    """The reader's ``joints`` from a JointState's arrays, or why the state is unusable.

    ``context_joints`` (e.g. every robot joint, for the feed-forward model) must be finite too
    when present; they need not be. A state with no names, or a name twice, is refused whole.
    """
    return JointStateSelector(joints, context_joints)(state_names, positions, velocities)


class JointStateSelector:
    """``select_joint_state`` for one reader, with the name lookup of the last name list
    kept: a driver sends the same names every time, so only a changed list is looked up."""

    def __init__(self, joints: Sequence[str], context_joints: Sequence[str] = ()):
        self.joints = tuple(joints)
        self.context_joints = tuple(context_joints)
        self._names: tuple[str, ...] | None = None
        self._rows = np.zeros(0, dtype=int)
        self._checked: list[str] = []

    def _lookup(self, state_names: tuple[str, ...]) -> str | None:
        if not state_names:
            return "no joint names"
        twice = duplicated_names(state_names)
        if twice:
            return f"joint names {twice} given more than once"
        index = {name: i for i, name in enumerate(state_names)}
        missing = [j for j in self.joints if j not in index]
        if missing:
            return f"state lacks joints {missing}"
        checked = list(
            dict.fromkeys([*self.joints, *(j for j in self.context_joints if j in index)])
        )
        self._names, self._checked = state_names, checked
        self._rows = np.array([index[j] for j in checked], dtype=int)  # [] for no joint
        return None

    def __call__(
        self, state_names: Sequence[str], positions: Sequence[float], velocities: Sequence[float]
    ) -> MeasuredState | str:
        if len(positions) != len(state_names):
            return f"{len(positions)} positions for {len(state_names)} names"
        if len(velocities) not in (0, len(state_names)):
            return f"{len(velocities)} velocities for {len(state_names)} names"
        key = tuple(state_names)
        if key != self._names:
            reason = self._lookup(key)
            if reason is not None:
                return reason
        return _select_rows(self._rows, self._checked, positions, velocities, len(self.joints))


def _select_rows(
    rows: np.ndarray,
    checked: list[str],
    positions: Sequence[float],
    velocities: Sequence[float],
    n: int,
) -> MeasuredState | str:
    pos = np.asarray(positions, dtype=float)[rows]
    vel = np.asarray(velocities, dtype=float)[rows] if len(velocities) else None
    if not np.all(np.isfinite(pos)) or (vel is not None and not np.all(np.isfinite(vel))):
        bad = [j for k, j in enumerate(checked) if not np.isfinite(pos[k])]
        if vel is not None:
            bad += [j for k, j in enumerate(checked) if not np.isfinite(vel[k])]
        return f"non-finite position or velocity for {sorted(set(bad))}"
    return MeasuredState(
        positions=pos[:n],
        velocities=None if vel is None else vel[:n],
        all_positions={j: float(v) for j, v in zip(checked, pos, strict=True)},
    )
