"""Static stance feed-forward for the 12 leg joints.

With all four feet on the ground and the torso level, the joint torques that hold the robot
still follow from the floating-base statics (pinocchio, same model as the simulator):

    g(q) = S^T tau + sum_i J_i^T f_i        (M qdd + h = S^T tau + J_c^T f at rest)

where f_i is the vertical ground reaction on foot i and J_i the z-row of that foot's Jacobian
(LOCAL_WORLD_ALIGNED). The six base rows fix the forces: sum f_i = m g and the moments of f_i
about the whole-body centre of mass vanish. Four feet and three useful equations leave one
degree of freedom; the minimum-norm (pseudo-inverse) solution is linear in the foot positions,
which is what equally stiff legs under a rigid torso share. The leg rows then give

    tau_legs = g_legs(q) - sum_i J_i,legs^T f_i

The arm's pose moves the centre of mass and so the shares. The base orientation is not measured
by the controllers (no IMU topic): the torso is assumed level; on slopes the PID's integral
absorbs the difference.

A gait names the feet on the ground (``stance``, issue 18's crawl): only those carry the weight.
With three feet the three equations fix the forces exactly; the swing foot carries none, so its
leg holds only its own weight. Dynamic gaits (two feet down) are out of scope.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin

from quadruped_grasp import names
from quadruped_grasp.robot_model import RobotModel

_LEVEL_STANCE_ROWS = [2, 3, 4]  # free-flyer rows: linear z, angular x, angular y


class StanceFeedForward:
    """tau for ``joints`` (default names.LEG_JOINTS) that balances gravity in a level stance."""

    def __init__(self, robot: RobotModel | None = None, joints: Sequence[str] = names.LEG_JOINTS):
        self.robot = robot or RobotModel()
        self.joints = tuple(joints)
        self._v_idx = np.array([self.robot.joint_v_index(j) for j in self.joints])
        self._foot_ids = [self.robot.frame_id(f) for f in names.FOOT_FRAMES]
        self.last_foot_forces = np.zeros(len(self._foot_ids))
        self._stance = np.ones(len(names.LEGS), dtype=bool)

    @property
    def stance(self) -> frozenset[str]:
        return frozenset(leg for leg, on in zip(names.LEGS, self._stance, strict=True) if on)

    @stance.setter
    def stance(self, legs) -> None:
        """The legs whose feet are on the ground (at least three: a statically stable gait)."""
        legs = set(legs)
        if unknown := legs - set(names.LEGS):
            raise ValueError(f"unknown legs {sorted(unknown)}; legs are {names.LEGS}")
        if len(legs) < 3:
            raise ValueError(f"the stance feed-forward needs three feet down, got {sorted(legs)}")
        self._stance = np.array([leg in legs for leg in names.LEGS])

    def foot_forces_and_torques(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(vertical foot forces in N, tau for ``joints``) at pinocchio configuration ``q``."""
        model, data = self.robot.model, self.robot.data
        g = pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        jz = np.array(
            [
                pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[2]
                for fid in self._foot_ids
            ]
        )  # (feet, nv): vertical velocity of each foot
        # Base rows (free-flyer: 6 first dofs): g_base = jz[:, :6]^T f, solved with min norm.
        # Level torso: only the vertical force and the moments about x and y are not zero
        # rows (z row: 1 per foot; x, y rows: the foot's y and -x), so the min-norm solution is
        # B^T (B B^T)^-1 c on those three rows; it equals the 6-row pseudo-inverse's (a test
        # holds them together) at half its cost.
        base = jz[:, :6].T
        rows = _LEVEL_STANCE_ROWS
        b = base[rows][:, self._stance]
        forces = np.zeros(len(self._foot_ids))
        forces[self._stance] = b.T @ np.linalg.solve(b @ b.T, g[:6][rows])
        tau = g[self._v_idx] - jz[:, self._v_idx].T @ forces
        return forces, tau

    def __call__(self, positions: Mapping[str, float]) -> np.ndarray:
        q = self.robot.q_from_joints(positions)
        forces, tau = self.foot_forces_and_torques(q)
        self.last_foot_forces = forces
        return tau
