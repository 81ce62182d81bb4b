"""High-visibility waypoint optimisation (paper Section 3.3, eq. 16-23), solved with SLSQP.

At a waypoint the view angle theta (eq. 16) is the angle between the camera's line of sight
n_zc (its -Z axis) and the camera-to-target vector n_co = G_r - P_c. When theta exceeds half the
field of view the waypoint is replaced by the solution of eq. 22:

    min J = 1 - n_zc . n_co / |n_co|  (eq. 17)  [+ w/2 |Theta' - Theta'_ref|^2, see below]
    s.t. b_min <= Theta' <= b_max       (eq. 23, Theta' = theta_1..theta_4)
         z_c(Theta') <= z_c(t)          (eq. 18, z_c from eq. 21 plus the camera offset)

theta_5 (wrist roll) is not a variable, as in the paper: it is fixed by the grasp.

Deviation, stated: the camera is 0.15 m off the tool axis, so P_c is eq. 19-21 (the tool-axis
point) plus R_05 o_c. For four joints the set of configurations that centre the target is (at
least) two-dimensional; the small proximity term w picks the one nearest the interpolated
waypoint so that consecutive optimised waypoints do not jump between distant solutions. w = 0
is the paper's eq. 17 exactly.

FOV: ``fov_deg`` is the full apex angle of a visibility cone around the line of sight; the
target is in view when theta <= fov/2. The simulated camera's fovy is its VERTICAL FOV;
a cone of half-angle fovy/2 lies inside the image rectangle (height is the smaller side), so it
is the conservative in-image test. ``FovKind`` converts to the horizontal or diagonal FOV.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

from jtp_planner.kinematics import ArmGeometry, ArmKinematics
from quadruped_grasp.camera import FovKind, camera_fovy_deg, fov_of_kind
from quadruped_grasp.params import param


def view_angle(kin: ArmKinematics, theta: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Eq. 16, vectorised: angle between n_zc and n_co for joint vectors ``theta`` (..., 5)."""
    n_co = np.asarray(target, dtype=float) - kin.camera_position(theta)
    n_zc = kin.view_axis(theta)
    cos = np.sum(n_zc * n_co, axis=-1) / np.maximum(np.linalg.norm(n_co, axis=-1), 1e-12)
    return np.arccos(np.clip(cos, -1.0, 1.0))


@dataclass(frozen=True)
class VisibilityConfig:
    # Full cone angle in degrees; None: the description's camera fovy converted to fov_kind.
    fov_deg: float | None = field(
        default=None,
        metadata=param(
            "full cone angle (deg); 0 = the robot description's camera FOV", none_value=0.0
        ),
    )
    fov_kind: FovKind = field(  # which image FOV the cone uses (vertical: inscribed)
        default=FovKind.VERTICAL,
        metadata=param(
            "vertical | horizontal | diagonal (when fov_deg is 0)",
            choices=("vertical", "horizontal", "diagonal"),
        ),
    )
    image_aspect: float = 640.0 / 480.0  # width / height, for the horizontal/diagonal FOV
    proximity_weight: float = 1e-3  # w above; 0 = eq. 17 exactly
    # Optimise when theta > trigger * FOV/2 (1.0: Algorithm 1 step 7, out of view only).
    trigger_fraction: float = field(
        default=1.0,
        metadata=param("optimise when theta > trigger * FOV/2 (1: out of view only)", min=0.0),
    )
    max_iter: int = 60
    ftol: float = 1e-7
    z_tol: float = 1e-6  # m: tolerance on eq. 18 when accepting a solution
    gradient: str = "analytic"  # "analytic" (closed form) or "numeric" (SLSQP finite diff.)
    # Multi-start: when the first SLSQP run (from the warm start) fails or leaves the target
    # out of view, SLSQP runs again from the ``restarts`` best of ``start_samples`` fixed
    # quasi-random joint vectors (those that satisfy eq. 18, ranked by eq. 16). 0 = one run.
    restarts: int = 3
    start_samples: int = 256

    def __post_init__(self):
        if self.fov_deg is not None and not 0.0 < self.fov_deg < 180.0:
            raise ValueError(f"fov_deg must be in (0, 180), got {self.fov_deg}")
        if self.gradient not in ("analytic", "numeric"):
            raise ValueError(f"gradient must be 'analytic' or 'numeric', not {self.gradient!r}")
        if self.restarts < 0 or self.start_samples < 1:
            raise ValueError("restarts must be >= 0 and start_samples >= 1")

    @property
    def resolved_fov_deg(self) -> float:
        if self.fov_deg is not None:
            return float(self.fov_deg)
        return fov_of_kind(camera_fovy_deg(), self.fov_kind, self.image_aspect)

    @property
    def half_angle(self) -> float:
        """FOV / 2 in radians: the target is in view when eq. 16 gives theta <= this."""
        return math.radians(self.resolved_fov_deg) / 2.0


class OptStatus(enum.Enum):
    IN_VIEW = "in_view"  # no optimisation needed (Algorithm 1 step 11)
    OPTIMISED = "optimised"  # replaced by the eq. 22 solution, target in view
    IMPROVED = "improved"  # eq. 22 solution accepted, target still outside the FOV
    FALLBACK = "fallback"  # SLSQP failed: unoptimised waypoint kept (counted)


@dataclass(frozen=True)
class WaypointResult:
    theta: np.ndarray  # five joints
    status: OptStatus
    angle_before: float
    angle_after: float
    iterations: int = 0
    message: str = ""

    @property
    def in_view(self) -> bool:
        return self.status in (OptStatus.IN_VIEW, OptStatus.OPTIMISED)


@dataclass
class VisibilityStats:
    """Counts over a plan or a run: how often eq. 22 ran and how often it fell back."""

    waypoints: int = 0
    optimised: int = 0
    improved: int = 0
    fallbacks: int = 0
    fallback_messages: dict[str, int] = field(default_factory=dict)

    def add(self, result: WaypointResult) -> None:
        self.waypoints += 1
        if result.status is OptStatus.OPTIMISED:
            self.optimised += 1
        elif result.status is OptStatus.IMPROVED:
            self.improved += 1
        elif result.status is OptStatus.FALLBACK:
            self.fallbacks += 1
            self.fallback_messages[result.message] = (
                self.fallback_messages.get(result.message, 0) + 1
            )


class _Evaluated:
    """What SLSQP asks of a problem whose ``_eval(x)`` fills ``_f, _df, _g, _dg, _cos`` at x
    (one evaluation for all of them: SLSQP asks for each at the same x)."""

    def fun_and_grad(self, x):
        self._eval(x)
        return self._f, self._df

    def cons(self, x):
        self._eval(x)
        return self._g

    def cons_jac(self, x):
        self._eval(x)
        return self._dg

    def angle(self, x) -> float:
        """Eq. 16 at x (rad)."""
        self._eval(np.asarray(x, dtype=float))
        return math.acos(max(-1.0, min(1.0, self._cos)))


class _Problem(_Evaluated):
    """Eq. 22 for one waypoint: cost, constraint and their closed-form gradients (eq. 19-21).

    SLSQP asks for f, df, g and dg at the same x; one evaluation fills a cache for all four.
    """

    def __init__(self, geom: ArmGeometry, theta5: float, target, x_ref, z_max: float, w: float):
        self.d1, self.a2, self.a3, self.d5 = geom.d1, geom.a2, geom.a3, geom.d5
        c5, s5 = math.cos(theta5), math.sin(theta5)
        o, n = geom.camera_offset, geom.camera_view_dir
        # Rx(theta_5) applied to the camera offset and line of sight (constant here).
        self.m = (float(o[0]), c5 * o[1] - s5 * o[2], s5 * o[1] + c5 * o[2])
        self.n = (float(n[0]), c5 * n[1] - s5 * n[2], s5 * n[1] + c5 * n[2])
        self.target = (float(target[0]), float(target[1]), float(target[2]))
        self.x_ref = np.asarray(x_ref, dtype=float)
        self.z_max = float(z_max)
        self.w = float(w)
        self._key: bytes | None = None

    def _eval(self, x: np.ndarray) -> None:
        key = x.tobytes()
        if key == self._key:
            return
        x0, x1, x2, x3 = float(x[0]), float(x[1]), float(x[2]), float(x[3])
        c1, s1 = math.cos(x0), math.sin(x0)
        a, b = x1, x1 + x2
        phi = b + x3
        ca, sa, cb, sb, cp, sp = (
            math.cos(a),
            math.sin(a),
            math.cos(b),
            math.sin(b),
            *(
                math.cos(phi),
                math.sin(phi),
            ),
        )
        a2, a3, d5 = self.a2, self.a3, self.d5
        rho = a2 * ca + a3 * cb + d5 * cp  # eq. 19-20 radial part
        zp = self.d1 + a2 * sa + a3 * sb + d5 * sp  # eq. 21
        drho = (-(a2 * sa + a3 * sb + d5 * sp), -(a3 * sb + d5 * sp), -d5 * sp)
        dzp = (rho, a3 * cb + d5 * cp, d5 * cp)

        def rotate(m):  # Rz(x0) Ry(-phi) m and its derivatives w.r.t. x0 and phi
            ux, uy, uz = m[0] * cp - m[2] * sp, m[1], m[0] * sp + m[2] * cp
            dux, duz = -m[0] * sp - m[2] * cp, m[0] * cp - m[2] * sp
            val = (c1 * ux - s1 * uy, s1 * ux + c1 * uy, uz)
            d0 = (-s1 * ux - c1 * uy, c1 * ux - s1 * uy, 0.0)
            dphi = (c1 * dux, s1 * dux, duz)
            return val, d0, dphi

        off, off_d0, off_dphi = rotate(self.m)
        v, v_d0, v_dphi = rotate(self.n)
        c = (c1 * rho + off[0], s1 * rho + off[1], zp + off[2])
        # dc/dx: columns x0..x3
        dc = [
            (-s1 * rho + off_d0[0], c1 * rho + off_d0[1], off_d0[2]),
            *[
                (c1 * drho[i] + off_dphi[0], s1 * drho[i] + off_dphi[1], dzp[i] + off_dphi[2])
                for i in range(3)
            ],
        ]
        dv = [v_d0, v_dphi, v_dphi, v_dphi]
        e = (self.target[0] - c[0], self.target[1] - c[1], self.target[2] - c[2])
        ne = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) or 1e-12
        ve = v[0] * e[0] + v[1] * e[1] + v[2] * e[2]
        cos = ve / ne
        grad = np.empty(4)
        for i in range(4):
            dvi, dci = dv[i], dc[i]
            dve = dvi[0] * e[0] + dvi[1] * e[1] + dvi[2] * e[2]
            vdc = v[0] * dci[0] + v[1] * dci[1] + v[2] * dci[2]
            edc = e[0] * dci[0] + e[1] * dci[1] + e[2] * dci[2]
            # d cos = (dv.e + v.de)/|e| - (v.e)(e.de)/|e|^3 with de = -dc
            grad[i] = -((dve - vdc) / ne + ve * edc / (ne * ne * ne))
        dx = x - self.x_ref
        self._f = 1.0 - cos + 0.5 * self.w * float(dx @ dx)  # eq. 17 (+ proximity)
        self._c, self._dc = c, dc  # for the torso variables (_TorsoProblem)
        self._df_target = tuple(-(v[i] / ne - ve * e[i] / (ne * ne * ne)) for i in range(3))
        self._df = grad + self.w * dx
        self._g = self.z_max - c[2]  # eq. 18 as g >= 0
        self._dg = -np.array([dc[0][2], dc[1][2], dc[2][2], dc[3][2]])
        self._cos = cos
        self._cz = c[2]
        self._key = key

    def set_z_max(self, z_max: float) -> None:
        self.z_max = float(z_max)
        self._key = None

    def set_target(self, target) -> None:
        self.target = (float(target[0]), float(target[1]), float(target[2]))
        self._key = None

    def fun(self, x):
        self._eval(x)
        return self._f

    def camera_z(self, x) -> float:
        self._eval(np.asarray(x, dtype=float))
        return self._cz


@dataclass(frozen=True)
class TorsoFreedom:
    """Eq. 22's torso variables at one waypoint of a whole-body plan (``whole_body``): delta =
    (yaw, pitch) added to the waypoint's torso pose. ``target(delta)``: the target in {O_0}
    after the torso turns by delta; ``camera_row(delta)``: (row 2 of R_NA, t_NA z), the camera's
    height in the stance frame N being row . P_c + t_z (eq. 18 is kept in N: a leaning arm base
    is not level)."""

    target: Callable[[np.ndarray], np.ndarray]
    camera_row: Callable[[np.ndarray], tuple[np.ndarray, float]]
    bounds: tuple[tuple[float, float], tuple[float, float]]
    weight: float  # proximity weight on delta (per rad^2)


class _TorsoProblem(_Evaluated):
    """Eq. 22 over (theta_1..4, delta yaw, delta pitch): the arm part from ``_Problem`` (its
    closed-form gradients), the torso part by central differences of the target and of N's
    height row (both cheap 3-vectors)."""

    def __init__(self, prob: _Problem, freedom: TorsoFreedom, z_max: float, step: float = 1e-6):
        self.prob, self.freedom, self.z_max, self.h = prob, freedom, float(z_max), step
        self._key: bytes | None = None

    def _eval(self, x: np.ndarray) -> None:
        key = np.asarray(x, dtype=float).tobytes()
        if key == self._key:
            return
        prob, fr, h = self.prob, self.freedom, self.h
        delta = np.asarray(x[4:6], dtype=float)
        prob.set_target(fr.target(delta))
        prob._eval(np.ascontiguousarray(x[:4], dtype=float))
        row, tz = fr.camera_row(delta)
        c, dc = np.asarray(prob._c), np.asarray(prob._dc)
        df = np.empty(6)
        dg = np.empty(6)
        df[:4] = prob._df
        dg[:4] = -(dc @ row)
        dft = np.asarray(prob._df_target)
        for i in range(2):
            e = np.zeros(2)
            e[i] = h
            dt = (fr.target(delta + e) - fr.target(delta - e)) / (2 * h)
            (rp, zp), (rm, zm) = fr.camera_row(delta + e), fr.camera_row(delta - e)
            df[4 + i] = float(dft @ dt) + fr.weight * delta[i]
            dg[4 + i] = -(float((rp - rm) @ c) + zp - zm) / (2 * h)
        self._f = prob._f + 0.5 * fr.weight * float(delta @ delta)
        self._df, self._dg = df, dg
        self._g = self.z_max - (float(row @ c) + tz)
        self._cos = prob._cos
        self._key = key


class VisibilityOptimizer:
    """Algorithm 1 steps 6-12 for one waypoint: test eq. 16, solve eq. 22 when out of view."""

    def __init__(self, kin: ArmKinematics, config: VisibilityConfig | None = None):
        self.kin = kin
        self.config = config or VisibilityConfig()
        self.half_angle = self.config.half_angle
        g = kin.geometry
        self._bounds = list(zip(g.lower[:4].tolist(), g.upper[:4].tolist(), strict=True))
        # Fixed (seeded) Halton starts in the eq. 23 box: the same run gives the same result.
        unit = qmc.Halton(d=4, scramble=True, seed=0).random(self.config.start_samples)
        self._starts = g.lower[:4] + unit * (g.upper[:4] - g.lower[:4])

    def angle(self, theta: np.ndarray, target: np.ndarray) -> float:
        return float(view_angle(self.kin, theta, target))

    def process(
        self,
        theta_ref: np.ndarray,
        target: np.ndarray,
        z_c_max: float | None = None,
        x0: np.ndarray | None = None,
        force: bool = False,
    ) -> WaypointResult:
        """Check the waypoint ``theta_ref`` and optimise it if the target is out of view.

        ``z_c_max`` is z_c(t) of eq. 18 (default: the camera height at ``theta_ref``); ``x0``
        warm-starts SLSQP (default ``theta_ref``); ``force`` optimises even when in view.
        """
        cfg, g = self.config, self.kin.geometry
        theta_ref = np.asarray(theta_ref, dtype=float)
        prob = _Problem(g, float(theta_ref[4]), target, theta_ref[:4], 0.0, cfg.proximity_weight)
        ref = np.ascontiguousarray(theta_ref[:4])
        before = prob.angle(ref)
        if before <= self.half_angle * cfg.trigger_fraction and not force:
            return WaypointResult(theta_ref.copy(), OptStatus.IN_VIEW, before, before)
        prob.set_z_max(prob.camera_z(ref) if z_c_max is None else z_c_max)
        return self._solve(prob, theta_ref, x0, before)

    def solve(self, theta_ref, target, z_c_max, x0=None) -> WaypointResult:
        """Eq. 22 by SLSQP from ``x0``; falls back to ``theta_ref`` when SLSQP fails."""
        theta_ref = np.asarray(theta_ref, dtype=float)
        prob = _Problem(
            self.kin.geometry,
            float(theta_ref[4]),
            target,
            theta_ref[:4],
            z_c_max,
            self.config.proximity_weight,
        )
        return self._solve(prob, theta_ref, x0, prob.angle(theta_ref[:4].copy()))

    def _solve(self, prob: _Problem, theta_ref, x0, before: float) -> WaypointResult:
        g = self.kin.geometry
        start = theta_ref[:4] if x0 is None else np.asarray(x0, dtype=float)[:4]
        start = np.clip(start, g.lower[:4], g.upper[:4])
        if prob.cons(start) < 0.0:  # a warm start above z_c(t): restart from the reference
            start = np.clip(theta_ref[:4], g.lower[:4], g.upper[:4])
        best = self._run(prob, theta_ref, start, before)
        if best.in_view or self.config.restarts == 0:
            return best
        for x in self._restart_points(prob, theta_ref):
            res = self._run(prob, theta_ref, x, before)
            if res.status is OptStatus.FALLBACK:
                continue
            if best.status is OptStatus.FALLBACK or res.angle_after < best.angle_after:
                best = res
            if best.in_view:
                break
        return best

    def process_with_torso(
        self, theta_ref: np.ndarray, freedom: TorsoFreedom, x0: np.ndarray | None = None
    ) -> tuple[WaypointResult, np.ndarray]:
        """Eq. 22 with the torso's yaw and pitch as two variables more (a whole-body plan's
        waypoint that the arm alone could not bring into view): (result, delta). Eq. 18 bounds
        the camera's height in N by its height at ``theta_ref`` with delta = 0. A failed or
        worse solve returns the waypoint unchanged with delta = 0 (FALLBACK)."""
        cfg, g = self.config, self.kin.geometry
        theta_ref = np.asarray(theta_ref, dtype=float)
        zero = np.zeros(2)
        prob = _Problem(
            g, float(theta_ref[4]), freedom.target(zero), theta_ref[:4], 0.0, cfg.proximity_weight
        )
        ref = np.ascontiguousarray(theta_ref[:4])
        before = prob.angle(ref)
        row, tz = freedom.camera_row(zero)
        z_max = float(row @ np.asarray(prob._c)) + tz
        torso = _TorsoProblem(prob, freedom, z_max)
        start = np.concatenate([ref if x0 is None else np.asarray(x0, float)[:4], zero])
        bounds = self._bounds + [tuple(b) for b in freedom.bounds]
        lo, hi = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])
        start = np.clip(start, lo, hi)
        if torso.cons(start) < 0.0:
            start = np.clip(np.concatenate([ref, zero]), lo, hi)
        unchanged = (WaypointResult(theta_ref.copy(), OptStatus.FALLBACK, before, before), zero)
        x, nit, message = self._slsqp(torso, start, bounds)
        if x is None:
            return unchanged
        after = torso.angle(x)
        if after >= before:
            return unchanged
        theta = theta_ref.copy()
        theta[:4] = np.clip(x[:4], lo[:4], hi[:4])
        status = OptStatus.OPTIMISED if after <= self.half_angle else OptStatus.IMPROVED
        result = WaypointResult(theta, status, before, after, nit, message)
        return result, np.clip(x[4:], lo[4:], hi[4:])

    def _restart_points(self, prob: _Problem, theta_ref) -> np.ndarray:
        """The ``restarts`` sampled starts that satisfy eq. 18 with the smallest eq. 16 angle."""
        thetas = np.column_stack([self._starts, np.full(len(self._starts), theta_ref[4])])
        feasible = self.kin.camera_position(thetas)[:, 2] <= prob.z_max
        if not feasible.any():
            return self._starts[:0]
        cand = thetas[feasible]
        angles = view_angle(self.kin, cand, np.asarray(prob.target))
        return cand[np.argsort(angles)[: self.config.restarts], :4]

    def _slsqp(self, prob, start, bounds, analytic: bool = True):
        """One SLSQP run of eq. 22 on ``prob`` (the arm's problem or the one with the torso)
        from ``start``: (x, iterations, message), x None when SLSQP raised or ended outside
        ``bounds`` or eq. 18."""
        cfg = self.config
        cons = {"type": "ineq", "fun": prob.cons}
        if analytic:
            cons["jac"] = prob.cons_jac
        try:
            res = minimize(
                prob.fun_and_grad if analytic else prob.fun,
                start,
                jac=True if analytic else None,
                method="SLSQP",
                bounds=bounds,
                constraints=(cons,),
                options={"maxiter": cfg.max_iter, "ftol": cfg.ftol},
            )
        except (ValueError, ArithmeticError) as exc:  # scipy raises on a degenerate problem
            return None, 0, f"SLSQP error: {exc}"
        x = np.asarray(res.x, dtype=float)
        lo, hi = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])
        feasible = (
            np.all(np.isfinite(x))
            and np.all(x >= lo - 1e-9)
            and np.all(x <= hi + 1e-9)
            and prob.cons(x) >= -cfg.z_tol
        )
        if not feasible:
            return None, int(res.nit), "infeasible: " + str(res.message)
        return x, int(res.nit), str(res.message)

    def _run(self, prob: _Problem, theta_ref, start, before: float) -> WaypointResult:
        """One SLSQP run of eq. 22 from ``start``; the checks that decide its status."""
        g = self.kin.geometry
        x, nit, message = self._slsqp(prob, start, self._bounds, self.config.gradient == "analytic")
        if x is None:
            return WaypointResult(
                theta_ref.copy(), OptStatus.FALLBACK, before, before, nit, message
            )
        after = prob.angle(x)
        if after >= before and before > self.half_angle:
            return WaypointResult(
                theta_ref.copy(),
                OptStatus.FALLBACK,
                before,
                before,
                nit,
                "no improvement: " + message,
            )
        theta = theta_ref.copy()
        theta[:4] = np.clip(x, g.lower[:4], g.upper[:4])
        status = OptStatus.OPTIMISED if after <= self.half_angle else OptStatus.IMPROVED
        return WaypointResult(theta, status, before, after, nit, message)
