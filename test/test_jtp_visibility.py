"""High-visibility optimisation: eq. 16 against pinocchio, eq. 22 gradients, bounds and eq. 18."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import approx_fprime

from jtp_planner.kinematics import ArmKinematics, GraspPose
from jtp_planner.visibility import (
    OptStatus,
    VisibilityConfig,
    VisibilityOptimizer,
    VisibilityStats,
    _Problem,
    view_angle,
)
from quadruped_grasp import names
from quadruped_grasp.camera import FovKind, camera_fovy_deg, fov_of_kind


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics()


@pytest.fixture(scope="module")
def opt(kin) -> VisibilityOptimizer:
    return VisibilityOptimizer(kin, VisibilityConfig(fov_deg=67.0))


def hover_cases(kin, n, seed=0, h=(0.0, 0.06)):
    """Waypoints with the tool straight above a table target: out of view for h < ~6 cm (the
    camera is 0.15 m off the tool axis, toed in by 35 deg: atan(0.15 / h) > 35 + 33.5 deg)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        x, y, hh = rng.uniform(0.5, 0.9), rng.uniform(-0.4, 0.4), rng.uniform(*h)
        res = kin.solve_ik(GraspPose.top_down(x, y, -0.55 + hh, float(rng.uniform(-1, 1))))
        if res.ok:
            out.append((res.theta, np.array([x, y, -0.55])))
    return out


def test_eq16_angle_against_pinocchio_camera_frame(kin):
    rng = np.random.default_rng(0)
    g = kin.geometry
    for theta in rng.uniform(g.lower, g.upper, size=(20, 5)):
        target = rng.uniform(-1, 1, 3)
        cam = kin.frame_pose(theta, names.WRIST_CAMERA_FRAME)
        n_zc = -cam.rotation[:, 2]  # the camera looks along its -Z (eq. 16)
        n_co = target - cam.translation
        ref = math.acos(np.clip(n_zc @ n_co / np.linalg.norm(n_co), -1, 1))
        assert float(view_angle(kin, theta, target)) == pytest.approx(ref, abs=1e-9)


def test_analytic_gradients_match_finite_differences(kin):
    rng = np.random.default_rng(1)
    g = kin.geometry
    for theta in rng.uniform(g.lower, g.upper, size=(10, 5)):
        prob = _Problem(g, theta[4], rng.uniform(-1, 1, 3), theta[:4] + 0.1, 0.2, 0.01)
        x = theta[:4].copy()
        _, grad = prob.fun_and_grad(x)
        assert grad == pytest.approx(approx_fprime(x, prob.fun, 1e-7), abs=1e-5)
        assert prob.cons_jac(x) == pytest.approx(approx_fprime(x, prob.cons, 1e-7), abs=1e-5)
        assert prob.cons(x) == pytest.approx(0.2 - kin.camera_position(theta)[2], abs=1e-12)
        assert prob.angle(x) == pytest.approx(float(view_angle(kin, theta, prob.target)))


def test_optimiser_brings_out_of_view_targets_into_view(kin, opt):
    brought = fallbacks = 0
    for theta, target in hover_cases(kin, 60):
        before = float(view_angle(kin, theta, target))
        res = opt.process(theta, target)
        if before <= opt.config.half_angle:
            assert res.status is OptStatus.IN_VIEW
            continue
        if res.status is OptStatus.FALLBACK:  # where SLSQP stops at its limit is the CPU's: a
            assert np.array_equal(res.theta, theta)  # rare case may end there, safely
            fallbacks += 1
            continue
        assert res.status is OptStatus.OPTIMISED, res.message
        assert float(view_angle(kin, res.theta, target)) <= opt.config.half_angle + 1e-9
        assert res.theta[4] == theta[4]  # theta_5 is not a variable of eq. 22
        brought += 1
    assert brought >= 30 and fallbacks <= 2, (brought, fallbacks)


def test_optimiser_never_violates_the_bounds_or_eq18(kin, opt):
    rng = np.random.default_rng(2)
    g = kin.geometry
    statuses = set()
    for theta in rng.uniform(g.lower, g.upper, size=(60, 5)):
        target = rng.uniform([-1, -1, -1], [1.5, 1, 1])
        z_ref = float(kin.camera_position(theta)[2])
        res = opt.process(theta, target, force=True)
        statuses.add(res.status)
        assert kin.within_limits(res.theta)
        assert kin.camera_position(res.theta)[2] <= z_ref + 1e-6  # eq. 18
    assert OptStatus.OPTIMISED in statuses


def test_failed_solve_falls_back_to_the_waypoint_and_is_counted(kin, opt):
    theta, target = hover_cases(kin, 1, seed=3)[0]
    impossible_z = -5.0  # no configuration puts the camera 5 m below the arm base
    res = opt.process(theta, target, z_c_max=impossible_z)
    assert res.status is OptStatus.FALLBACK
    assert np.array_equal(res.theta, theta)
    stats = VisibilityStats()
    stats.add(res)
    assert stats.fallbacks == 1 and sum(stats.fallback_messages.values()) == 1


def test_in_view_waypoints_are_left_alone(kin, opt):
    theta, target = hover_cases(kin, 1, seed=4, h=(0.4, 0.45))[0]
    res = opt.process(theta, target)
    assert res.status is OptStatus.IN_VIEW and np.array_equal(res.theta, theta)


def test_trigger_fraction_zero_centres_in_view_targets(kin):
    centring = VisibilityOptimizer(kin, VisibilityConfig(fov_deg=67.0, trigger_fraction=0.0))
    theta, target = hover_cases(kin, 1, seed=4, h=(0.4, 0.45))[0]
    res = centring.process(theta, target)
    assert res.status is OptStatus.OPTIMISED
    assert res.angle_after < res.angle_before


def test_numeric_gradient_mode_reaches_the_same_visibility(kin):
    numeric = VisibilityOptimizer(kin, VisibilityConfig(fov_deg=67.0, gradient="numeric"))
    for theta, target in hover_cases(kin, 5, seed=5):
        assert numeric.process(theta, target, force=True).in_view


def test_fov_from_the_description_and_conversions():
    assert camera_fovy_deg() == pytest.approx(67.0)
    assert fov_of_kind(67.0, FovKind.VERTICAL, 4 / 3) == 67.0
    h = fov_of_kind(67.0, FovKind.HORIZONTAL, 4 / 3)
    d = fov_of_kind(67.0, FovKind.DIAGONAL, 4 / 3)
    assert math.tan(math.radians(h) / 2) == pytest.approx(4 / 3 * math.tan(math.radians(33.5)))
    assert 67.0 < h < d
    # The planner's default: the description's (vertical) fovy, or a stated other kind.
    assert VisibilityConfig().half_angle == pytest.approx(math.radians(33.5))
    assert VisibilityConfig(fov_kind=FovKind.HORIZONTAL).resolved_fov_deg == pytest.approx(h)
    with pytest.raises(ValueError):
        VisibilityConfig(fov_deg=0.0)


def test_multistart_rescues_a_waypoint_where_one_slsqp_run_fails(kin, monkeypatch):
    # The tool at the target at the workspace's inner edge (from the Fig. 9 sweep). The run
    # from the warm start fails by construction (its result is replaced by SLSQP's iteration
    # limit, whatever this CPU's floating point would have made of it: where an optimiser stops
    # at its limit differs between machines); the restarts from the sampled starts must then
    # find a configuration with the target in view.
    from grasp_eval.jtp_bench import hover_waypoints
    from jtp_planner.visibility import WaypointResult

    target = np.array([0.26, -0.44, -0.55])
    thetas, ok = hover_waypoints(kin, target[None, :], np.array([0.0]))
    assert ok[0]
    theta = thetas[0]

    def failing_warm_start(opt):
        starts = []
        run = opt._run

        def first_fails(prob, theta_ref, start, before):
            starts.append(np.array(start))
            if len(starts) == 1:
                return WaypointResult(
                    theta_ref.copy(),
                    OptStatus.FALLBACK,
                    before,
                    before,
                    60,
                    "Iteration limit reached",
                )
            return run(prob, theta_ref, start, before)

        monkeypatch.setattr(opt, "_run", first_fails)
        return starts

    single = VisibilityOptimizer(kin, VisibilityConfig(fov_deg=67.0, restarts=0))
    failing_warm_start(single)
    assert single.process(theta, target, force=True).status is OptStatus.FALLBACK
    multi = VisibilityOptimizer(kin, VisibilityConfig(fov_deg=67.0))
    starts = failing_warm_start(multi)
    res = multi.process(theta, target, force=True)
    assert res.status is OptStatus.OPTIMISED, res.message
    assert np.array_equal(starts[0], theta[:4]) and 2 <= len(starts) <= 1 + 3  # rescued
    assert float(view_angle(kin, res.theta, target)) <= multi.config.half_angle + 1e-9
    assert kin.within_limits(res.theta) and res.theta[4] == theta[4]
    assert kin.camera_position(res.theta)[2] <= kin.camera_position(theta)[2] + 1e-6  # eq. 18
    again = VisibilityOptimizer(kin, VisibilityConfig(fov_deg=67.0))
    failing_warm_start(again)
    assert np.array_equal(again.process(theta, target, force=True).theta, res.theta)  # seeded


def test_multistart_config_is_validated():
    with pytest.raises(ValueError):
        VisibilityConfig(restarts=-1)
    with pytest.raises(ValueError):
        VisibilityConfig(start_samples=0)
