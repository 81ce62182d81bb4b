"""Arm kinematics of the 5-DoF manipulator: FK, Jacobians, IK (eq. 13-14), camera pose (eq. 19-21).

Everything is expressed in the arm base frame {O_0} (``arm_base_link``). Pinocchio on the shared
robot description is the reference; the closed forms below (the paper's eq. 19-21 plus the
camera's offset from the tool axis) are fast, vectorised, and checked against pinocchio when an
``ArmKinematics`` is built, so a changed description cannot silently disagree with them.

Chain (models/robot/sdu150_arm.xml): theta_1 yaw about z, theta_2..4 pitch about -Y (positive
lifts the link), theta_5 roll about the tool x axis. With phi = theta_2 + theta_3 + theta_4 the
tool orientation is R_05 = Rz(theta_1) Ry(-phi) Rx(theta_5); the tool x axis (approach) is
(c1 c_phi, s1 c_phi, s_phi).

Grasp pose convention G_r = [X, Y, Z, roll, yaw, pitch]: R = Rz(yaw) Ry(-pitch) Rx(roll), i.e.
yaw = theta_1 (eq. 13: atan2(Y, X)), pitch = phi (elevation of the approach axis; a grasp from
above is pitch = -pi/2), roll = theta_5.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from quadruped_grasp import names
from quadruped_grasp.grasp_pose import (  # noqa: F401  (GraspPose, rot_*: re-exported)
    GraspPose,
    approach_yaw,
    rot_x,
    rot_y,
    rot_z,
    wrap_to_pi,
)
from quadruped_grasp.robot_model import RobotModel

ARM_JOINTS = names.ARM_JOINTS
_AXIS_CHECK_TOL = 1e-9


# --- IK results -------------------------------------------------------------------------------
class IKStatus(enum.Enum):
    """Why an IK solve did or did not succeed."""

    OK = "ok"
    NON_FINITE = "non_finite"
    OUT_OF_REACH = "out_of_reach"
    JOINT_LIMITS = "joint_limits"
    ORIENTATION_UNREACHABLE = "orientation_unreachable"
    NOT_CONVERGED = "not_converged"


@dataclass(frozen=True)
class IKResult:
    status: IKStatus
    theta: np.ndarray | None = None
    method: str = ""
    position_error: float = float("inf")
    orientation_error: float = float("inf")
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.status is IKStatus.OK


@dataclass(frozen=True)
class IKConfig:
    position_tol: float = 1e-4  # m: accept a solution this close (analytic solutions are exact)
    orientation_tol: float = 1e-3  # rad
    yaw_tol: float = 1e-3  # rad: |yaw - atan2(Y, X)| within this uses the analytic solver
    dls_damping: float = 0.05
    dls_max_iter: int = 200
    dls_step_limit: float = 0.3  # rad per iteration


# --- geometry ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class ArmGeometry:
    """Link lengths (eq. 19-21), the camera mounting and the joint limits, from the description."""

    d1: float
    a2: float
    a3: float
    d5: float
    camera_offset: np.ndarray  # camera origin in {O_5} (ee_link), metres
    camera_view_dir: np.ndarray  # the camera's -Z axis in {O_5} (line of sight, eq. 16)
    camera_rotation: np.ndarray  # R_5c: wrist_camera's axes in {O_5}
    lower: np.ndarray  # eq. 23 b_min, five joints
    upper: np.ndarray  # eq. 23 b_max
    joint_names: tuple[str, ...] = field(default=ARM_JOINTS)

    @classmethod
    def from_robot_model(cls, robot: RobotModel) -> ArmGeometry:
        q0 = robot.q_from_joints({})

        def origin(frame: str) -> np.ndarray:
            return robot.relative_pose(q0, names.ARM_BASE_FRAME, frame).translation.copy()

        j2, j3, j4 = origin("arm_joint_2"), origin("arm_joint_3"), origin("arm_joint_4")
        ee = origin(names.EE_FRAME)
        for p in (j2, j3, j4, ee):
            if abs(p[1]) > _AXIS_CHECK_TOL:
                raise ValueError("arm description is not planar at zero joint angles")
        cam = robot.relative_pose(q0, names.EE_FRAME, names.WRIST_CAMERA_FRAME)
        limits = robot.limits(ARM_JOINTS)
        return cls(
            d1=float(j2[2]),
            a2=float(j3[0] - j2[0]),
            a3=float(j4[0] - j3[0]),
            d5=float(ee[0] - j4[0]),
            camera_offset=cam.translation.copy(),
            camera_view_dir=-cam.rotation[:, 2].copy(),
            camera_rotation=cam.rotation.copy(),
            lower=limits.lower.copy(),
            upper=limits.upper.copy(),
        )


# --- kinematics -------------------------------------------------------------------------------
class ArmKinematics:
    """FK, Jacobians and IK of the arm in {O_0}; pinocchio reference plus closed forms."""

    def __init__(
        self,
        robot: RobotModel | None = None,
        ik: IKConfig | None = None,
        camera_on_tool_axis: bool = False,
    ):
        """``camera_on_tool_axis``: the paper's camera model (P_c = eq. 19-21 exactly, line of
        sight = tool axis) instead of the described camera 0.15 m off the axis. Only the closed
        forms change; pinocchio's ``wrist_camera`` frame stays the real camera."""
        self.robot = robot or RobotModel()
        self.geometry = ArmGeometry.from_robot_model(self.robot)
        self.ik_config = ik or IKConfig()
        self.camera_on_tool_axis = camera_on_tool_axis
        self._q = self.robot.q_from_joints({})
        self._iq = np.array([self.robot.joint_q_index(j) for j in ARM_JOINTS])
        self._iv = np.array([self.robot.joint_v_index(j) for j in ARM_JOINTS])
        self._base_id = self.robot.frame_id(names.ARM_BASE_FRAME)
        self._check_closed_form()
        if camera_on_tool_axis:
            self.geometry = replace(
                self.geometry,
                camera_offset=np.zeros(3),
                camera_view_dir=np.array([1.0, 0.0, 0.0]),
                camera_rotation=np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
            )

    # --- pinocchio reference ----------------------------------------------------------------
    def _config(self, theta: np.ndarray) -> np.ndarray:
        q = self._q.copy()
        q[self._iq] = np.asarray(theta, dtype=float).reshape(5)
        return q

    def frame_pose(self, theta: np.ndarray, frame: str = names.EE_FRAME) -> pin.SE3:
        """Pose of ``frame`` in {O_0} by pinocchio."""
        return self.robot.relative_pose(self._config(theta), names.ARM_BASE_FRAME, frame)

    def frame_jacobian(self, theta: np.ndarray, frame: str = names.EE_FRAME) -> np.ndarray:
        """6x5 Jacobian [v; w] of ``frame``'s origin, axes of {O_0}, by pinocchio."""
        model, data = self.robot.model, self.robot.data
        q = self._config(theta)
        fid = self.robot.frame_id(frame)
        jac = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        r_w0 = data.oMf[self._base_id].rotation  # world axes -> {O_0} axes
        jac = jac[:, self._iv]
        return np.vstack([r_w0.T @ jac[:3], r_w0.T @ jac[3:]])

    # --- closed forms (vectorised over leading axes) -----------------------------------------
    def tool_point(self, theta: np.ndarray) -> np.ndarray:
        """Eq. 19-21: the point d5 along the tool axis from the wrist pitch axis (ee_link)."""
        g = self.geometry
        t = np.asarray(theta, dtype=float)
        t2, t23, t234 = t[..., 1], t[..., 1] + t[..., 2], t[..., 1] + t[..., 2] + t[..., 3]
        rho = g.a2 * np.cos(t2) + g.a3 * np.cos(t23) + g.d5 * np.cos(t234)
        z = g.a2 * np.sin(t2) + g.d1 + g.a3 * np.sin(t23) + g.d5 * np.sin(t234)
        return np.stack([np.cos(t[..., 0]) * rho, np.sin(t[..., 0]) * rho, z], axis=-1)

    def tool_rotation(self, theta: np.ndarray) -> np.ndarray:
        """R_05 = Rz(theta_1) Ry(-phi) Rx(theta_5), phi = theta_2 + theta_3 + theta_4."""
        t = np.asarray(theta, dtype=float)
        c1, s1 = np.cos(t[..., 0]), np.sin(t[..., 0])
        phi = t[..., 1] + t[..., 2] + t[..., 3]
        cp, sp = np.cos(phi), np.sin(phi)
        c5, s5 = np.cos(t[..., 4]), np.sin(t[..., 4])
        # Columns: Rz Ry(-phi) e_x, Rz Ry(-phi) Rx e_y, Rz Ry(-phi) Rx e_z
        x = np.stack([c1 * cp, s1 * cp, sp], axis=-1)
        uy = np.stack([-sp * s5, c5, cp * s5], axis=-1)  # Ry(-phi) (0, c5, s5)
        uz = np.stack([-sp * c5, -s5, cp * c5], axis=-1)  # Ry(-phi) (0, -s5, c5)

        def rz(u: np.ndarray) -> np.ndarray:
            return np.stack(
                [c1 * u[..., 0] - s1 * u[..., 1], s1 * u[..., 0] + c1 * u[..., 1], u[..., 2]],
                axis=-1,
            )

        return np.stack([x, rz(uy), rz(uz)], axis=-1)

    def camera_position(self, theta: np.ndarray) -> np.ndarray:
        """Eq. 19-21 plus the camera offset: P_c = p_tool + R_05 o_c (o_c = 0.15 m along ee +Z)."""
        return self.tool_point(theta) + self.tool_rotation(theta) @ self.geometry.camera_offset

    def view_axis(self, theta: np.ndarray) -> np.ndarray:
        """n_zc of eq. 16 in {O_0}: the camera's -Z axis (here the tool approach axis)."""
        return self.tool_rotation(theta) @ self.geometry.camera_view_dir

    def _check_closed_form(self) -> None:
        rng = np.random.default_rng(0)
        g = self.geometry
        for theta in rng.uniform(g.lower, g.upper, size=(4, 5)):
            ee = self.frame_pose(theta, names.EE_FRAME)
            cam = self.frame_pose(theta, names.WRIST_CAMERA_FRAME)
            err = max(
                np.abs(ee.translation - self.tool_point(theta)).max(),
                np.abs(ee.rotation - self.tool_rotation(theta)).max(),
                np.abs(cam.translation - self.camera_position(theta)).max(),
                np.abs(-cam.rotation[:, 2] - self.view_axis(theta)).max(),
            )
            if err > 1e-9:
                raise ValueError(
                    f"closed-form arm kinematics disagree with the description by {err:.2e}"
                )

    # --- limits -----------------------------------------------------------------------------
    def within_limits(self, theta: np.ndarray, margin: float = 0.0) -> np.ndarray | bool:
        g = self.geometry
        t = np.asarray(theta)
        ok = np.all((t >= g.lower + margin - 1e-12) & (t <= g.upper - margin + 1e-12), axis=-1)
        return bool(ok) if ok.ndim == 0 else ok

    def _fold_into_limits(self, theta: np.ndarray) -> np.ndarray:
        """Shift each angle by a multiple of 2 pi into the limits where possible."""
        g = self.geometry
        out = np.asarray(theta, dtype=float).copy()
        for shift in (-2.0 * np.pi, 2.0 * np.pi):
            shifted = out + shift
            better = (out < g.lower) | (out > g.upper)
            fits = (shifted >= g.lower) & (shifted <= g.upper)
            out = np.where(better & fits, shifted, out)
        return out

    # --- IK ---------------------------------------------------------------------------------
    def ik_candidates(
        self, position: np.ndarray, pitch: np.ndarray, roll: np.ndarray, yaw: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Analytic IK (eq. 14) for N targets: all 4 branches (base yaw +-pi, elbow up/down).

        ``position`` is (N, 3), the angles (N,); ``yaw`` must be atan2(Y, X) (eq. 13) or that
        plus pi. Returns theta (N, 4, 5) and a mask (N, 4) of the geometrically valid branches
        (limits not yet applied).
        """
        g = self.geometry
        p = np.atleast_2d(np.asarray(position, dtype=float))
        n = p.shape[0]
        pitch = np.broadcast_to(np.asarray(pitch, dtype=float), (n,))
        roll = np.broadcast_to(np.asarray(roll, dtype=float), (n,))
        yaw = np.broadcast_to(np.asarray(yaw, dtype=float), (n,))
        radial = np.hypot(p[:, 0], p[:, 1])
        azimuth = np.where(radial > 1e-9, approach_yaw(p[:, 0], p[:, 1]), yaw)  # eq. 13
        out = np.zeros((n, 4, 5))
        mask = np.zeros((n, 4), dtype=bool)
        for b, over in enumerate((False, True)):
            # theta_1 = azimuth, or azimuth + pi reaching over the base (radial coordinate < 0).
            t1 = azimuth + np.pi if over else azimuth
            r = -radial if over else radial
            # An approach pointing away from theta_1's half plane: phi = pi - pitch and
            # Rz(pi) Ry(pitch - pi) = Ry(-pitch) Rx(pi), so theta_5 = roll + pi.
            away = np.cos(yaw - t1) < 0.0
            phi = np.where(away, np.pi - pitch, pitch)
            t5 = np.where(away, roll + np.pi, roll)
            rw = r - g.d5 * np.cos(phi)
            zw = p[:, 2] - g.d1 - g.d5 * np.sin(phi)
            cos3 = (rw**2 + zw**2 - g.a2**2 - g.a3**2) / (2.0 * g.a2 * g.a3)
            reach = np.abs(cos3) <= 1.0 + 1e-12
            cos3 = np.clip(cos3, -1.0, 1.0)
            for e, sign in enumerate((-1.0, 1.0)):  # theta_3 < 0: elbow above the wrist line
                t3 = sign * np.arccos(cos3)
                t2 = np.arctan2(zw, rw) - np.arctan2(g.a3 * np.sin(t3), g.a2 + g.a3 * np.cos(t3))
                t4 = phi - t2 - t3
                theta = np.stack([t1, t2, t3, t4, t5], axis=-1)
                theta = self._fold_into_limits(wrap_to_pi(theta))
                out[:, 2 * b + e] = theta
                mask[:, 2 * b + e] = reach
        return out, mask

    def solve_ik(self, grasp: GraspPose, seed: np.ndarray | None = None) -> IKResult:
        """Eq. 14: Theta_goal = IK(G_r). Analytic when the yaw obeys eq. 13, else DLS.

        Among the valid analytic branches the one closest to ``seed`` (default: mid-range) wins.
        """
        cfg = self.ik_config
        if not grasp.is_finite():
            return IKResult(IKStatus.NON_FINITE, reason="grasp pose contains NaN or inf")
        g = self.geometry
        seed = (g.lower + g.upper) / 2.0 if seed is None else np.asarray(seed, dtype=float)
        radial = math.hypot(grasp.x, grasp.y)
        vertical = abs(abs(grasp.pitch) - math.pi / 2) < 1e-9
        roll = grasp.roll
        if vertical and radial > 1e-9:
            # Straight down/up: yaw and roll turn about the same axis; move the difference
            # into the roll so that yaw = atan2(Y, X) (eq. 13). Rz(d) Ry(+-pi/2) = Ry Rx(-+d).
            d = float(approach_yaw(grasp.x, grasp.y)) - grasp.yaw
            roll = grasp.roll + (d if grasp.pitch < 0 else -d)
        eq13 = float(approach_yaw(grasp.x, grasp.y))
        yaw_err = abs(wrap_to_pi(grasp.yaw - eq13)) if radial > 1e-9 else 0
        yaw_err = min(yaw_err, abs(wrap_to_pi(yaw_err - math.pi)))  # the reach-over branch
        if vertical or yaw_err <= cfg.yaw_tol:
            yaw = eq13 if vertical and radial > 1e-9 else grasp.yaw
            thetas, reach = self.ik_candidates(grasp.position, grasp.pitch, roll, yaw)
            thetas, reach = thetas[0], reach[0]
            if not reach.any():
                return IKResult(
                    IKStatus.OUT_OF_REACH,
                    method="analytic",
                    reason=f"wrist point out of reach for G_r position {grasp.position.round(3)}"
                    f" at pitch {math.degrees(grasp.pitch):.1f} deg",
                )
            ok = reach & self.within_limits(thetas)
            ok &= self._matches(thetas, grasp)
            if not ok.any():
                return IKResult(
                    IKStatus.JOINT_LIMITS,
                    method="analytic",
                    reason="every IK branch violates the joint limits",
                )
            candidates = thetas[ok]
            best = candidates[np.argmin(np.abs(wrap_to_pi(candidates - seed)).sum(axis=1))]
            pos_err, ori_err = self.pose_error(best, grasp)
            return IKResult(IKStatus.OK, best, "analytic", pos_err, ori_err)
        return self.solve_ik_dls(grasp, seed)

    def _matches(self, thetas: np.ndarray, grasp: GraspPose) -> np.ndarray:
        """Branches whose FK equals G_r (guards the closed form against a sign slip)."""
        pos = np.linalg.norm(self.tool_point(thetas) - grasp.position, axis=-1)
        rot = np.abs(self.tool_rotation(thetas) - grasp.rotation()).max(axis=(-2, -1))
        return (pos < self.ik_config.position_tol) & (rot < 2.0 * self.ik_config.yaw_tol + 1e-9)

    def pose_error(self, theta: np.ndarray, grasp: GraspPose) -> tuple[float, float]:
        """(position error in m, orientation error in rad) of the tool frame w.r.t. G_r."""
        pos = float(np.linalg.norm(self.tool_point(theta) - grasp.position))
        r_err = grasp.rotation().T @ self.tool_rotation(theta)
        ori = float(np.linalg.norm(pin.log3(r_err)))
        return pos, ori

    def solve_ik_dls(self, grasp: GraspPose, seed: np.ndarray | None = None) -> IKResult:
        """Damped least squares on the 6-D pose error, clamped to the joint limits every step.

        A 5-DoF arm cannot reach every orientation: this finds the closest pose and reports
        ORIENTATION_UNREACHABLE when the residual orientation error is above tolerance.
        """
        cfg, g = self.ik_config, self.geometry
        if not grasp.is_finite():
            return IKResult(IKStatus.NON_FINITE, reason="grasp pose contains NaN or inf")
        theta = np.clip((g.lower + g.upper) / 2.0 if seed is None else seed, g.lower, g.upper)
        target_r, target_p = grasp.rotation(), grasp.position
        lam2 = cfg.dls_damping**2
        for _ in range(cfg.dls_max_iter):
            r = self.tool_rotation(theta)
            e_p = target_p - self.tool_point(theta)
            e_o = r @ pin.log3(r.T @ target_r)
            jac = self.frame_jacobian(theta)
            j_p, j_o = jac[:3], jac[3:]
            # Position first; the orientation uses what is left (null space of the position task).
            step = j_p.T @ np.linalg.solve(j_p @ j_p.T + lam2 * np.eye(3), e_p)
            null = np.eye(5) - np.linalg.pinv(j_p) @ j_p
            j_on = j_o @ null
            step += null @ (
                j_on.T @ np.linalg.solve(j_on @ j_on.T + lam2 * np.eye(3), e_o - j_o @ step)
            )
            n = float(np.abs(step).max())
            if n > cfg.dls_step_limit:
                step *= cfg.dls_step_limit / n
            theta = np.clip(theta + step, g.lower, g.upper)
            if n < 1e-9:
                break
        pos_err, ori_err = self.pose_error(theta, grasp)
        if pos_err > cfg.position_tol:
            at_limit = np.any((theta <= g.lower + 1e-9) | (theta >= g.upper - 1e-9))
            return IKResult(
                IKStatus.JOINT_LIMITS if at_limit else IKStatus.OUT_OF_REACH,
                theta,
                "dls",
                pos_err,
                ori_err,
                f"DLS residual {pos_err * 100:.1f} cm" + (" at a joint limit" if at_limit else ""),
            )
        if ori_err > cfg.orientation_tol:
            return IKResult(
                IKStatus.ORIENTATION_UNREACHABLE,
                theta,
                "dls",
                pos_err,
                ori_err,
                f"a 5-DoF arm reaches this position only {math.degrees(ori_err):.1f} deg off the"
                " requested orientation (the yaw must be atan2(Y, X), eq. 13)",
            )
        return IKResult(IKStatus.OK, theta, "dls", pos_err, ori_err)
