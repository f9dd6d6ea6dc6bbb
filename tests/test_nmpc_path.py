"""NMPC path following (issue 5): error geometry on a circle, monotone progress, fallback, closed loops.

The closed loops run at 50 Hz on the exact coupled-tire plant with the §2.6.3 noise, prediction model
``coupled_smooth``; runs of more than ~2 s are marked slow (an RTI step is ~50-100 ms here,
bench/nmpc_path.py times and scores the long runs).
"""

from __future__ import annotations

import math
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from singletrack.analysis.scenarios import SCENARIOS, scenario_initial_state, scenario_reference
from singletrack.errors import ConfigError
from singletrack.models import IntegratorOptions, motorcycle
from singletrack.mpc.nmpc import (
    NMPCOptions,
    NMPCPathFollowing,
    PathFollowingOptions,
    contouring_lag_errors,
    project_on_path,
)
from singletrack.mpc.simulation import MeasurementNoise, roll_limit, simulate
from singletrack.mpc.velocity_field import VelocityFieldOptions, VelocityFieldPathFollowing

PLANT = motorcycle(tire="coupled")
PRED = motorcycle(tire="coupled_smooth")


class _Circle:
    """``P(s) = R (cos s, sin s)``: the analytic outside truth of the error geometry."""

    continuity = 99
    period = 2 * math.pi

    def __init__(self, radius: float) -> None:
        self.R = radius

    def evaluate(self, s, order=2):
        s = np.asarray(s, dtype=float)
        rows = [np.stack([np.cos(s + k * math.pi / 2), np.sin(s + k * math.pi / 2)], axis=-1) * self.R
                for k in range(order + 1)]  # d^k/ds^k of (cos, sin) is a phase shift of k pi/2
        return np.stack(rows)


@pytest.mark.parametrize("kw", [dict(progress_rate=-0.1), dict(progress_rate=2.0, progress_rate_max=1.5),
                                dict(progress_rate_max=0.0), dict(progress_acceleration_max=float("inf")),
                                dict(lag=-1.0), dict(contouring=float("nan")), dict(s0=float("inf")),
                                dict(search_span=0.0), dict(reproject_window=-1.0),
                                dict(slack_weight=-1.0), dict(backup_qpsol="gurobi-not-here")])
def test_bad_path_options_raise(kw):
    with pytest.raises(ConfigError):
        PathFollowingOptions(**kw)


def test_path_without_period_needs_s0():
    class _Line:
        continuity = 99

        def evaluate(self, s, order=2):
            s = np.asarray(s, dtype=float)
            return np.stack([np.stack([s, 0 * s], -1), np.stack([1 + 0 * s, 0 * s], -1),
                             np.stack([0 * s, 0 * s], -1)])[: order + 1]

    with pytest.raises(ConfigError):
        NMPCPathFollowing(PRED, _Line(), NMPCOptions(horizon=2))


@pytest.mark.parametrize("R, r, theta, theta0", [(25.0, 24.0, 0.3, 0.25), (25.0, 27.5, -2.0, -1.9),
                                                 (10.0, 10.0, 1.0, 1.0), (40.0, 31.0, 3.0, 3.4)])
def test_contouring_and_lag_errors_on_a_circle(R, r, theta, theta0):
    """Point at polar (r, theta), path point at theta0 on the circle of radius R (counterclockwise in X-Y).

    Analytic: the tangent at theta0 is (-sin, cos) theta0, so e_lag = r sin(theta - theta0) and
    e_con = t x e = R - r cos(theta - theta0); their s-derivatives (s = theta0) are -r cos(theta - theta0)
    and -r sin(theta - theta0).  The second-order expansion used in the OCP must reproduce the values and
    the first derivatives exactly at delta = 0 (what the Gauss-Newton QP sees).
    """
    c = _Circle(R)
    X, Y = r * math.cos(theta), r * math.sin(theta)
    d = c.evaluate(theta0, 2)
    e_con, e_lag = contouring_lag_errors(X, Y, d[0], d[1], d[2])
    # 1e-12 m: a few ulps of the 10-40 m coordinates
    assert e_lag == pytest.approx(r * math.sin(theta - theta0), abs=1e-12)
    assert e_con == pytest.approx(R - r * math.cos(theta - theta0), abs=1e-12)
    assert e_con**2 + e_lag**2 == pytest.approx((X - d[0, 0]) ** 2 + (Y - d[0, 1]) ** 2, rel=1e-12)
    delta = ca.SX.sym("delta")
    ec, el = contouring_lag_errors(X, Y, ca.DM(d[0]), ca.DM(d[1]), ca.DM(d[2]), delta)
    jac = ca.Function("j", [delta], [ca.jacobian(ca.vertcat(ec, el), delta)])
    dcon, dlag = np.array(jac(0.0)).ravel()
    assert dcon == pytest.approx(-r * math.sin(theta - theta0), abs=1e-12)  # exact derivative algebra
    assert dlag == pytest.approx(-r * math.cos(theta - theta0), abs=1e-12)


def test_projection_on_a_circle_is_the_polar_angle():
    """The nearest point of a circle to (r cos t, r sin t) is at angle t: e_lag there vanishes."""
    c = _Circle(20.0)
    for t in (0.1, 1.3, 2.9, 5.5):
        s = project_on_path(c, 17.0 * math.cos(t), 17.0 * math.sin(t), 0.0, 2 * math.pi)
        assert s == pytest.approx(t, abs=1e-9)  # Newton-refined; 1e-9 rad is 2e-8 m on this circle


def _scenario(name):
    spec = replace(SCENARIOS[name], v0=None)  # start on the path at its speed, as analysis.compare does
    ref = scenario_reference(name)
    return spec, ref, scenario_initial_state(PLANT, ref, spec)


def test_stage_sensitivities_are_the_interval_map_and_its_jacobian():
    """The compiled stage function (RK4 on the augmented ODE) equals `_dynamics` and its AD Jacobian.

    RK4 is exact for ``s'' = a_s`` with ``a_s`` held, so the two maps are the same arithmetic up to
    rounding: agreement to 1e-12 relative (values ~10, Jacobian entries up to ~1e2).
    """
    _, ref, x0 = _scenario("eight-path")
    c = NMPCPathFollowing(PRED, ref, NMPCOptions(horizon=5))
    F, FJ = c._dynamics(), c._dynamics_jacobian()
    xs, us = ca.MX.sym("x", c.nx + 2), ca.MX.sym("u", c.nu + 3)
    xn = F(xs, us)
    ad = ca.Function("ad", [xs, us], [xn, ca.jacobian(xn, xs), ca.jacobian(xn, us)])
    rng = np.random.default_rng(3)
    for _ in range(3):
        xa = np.concatenate([x0 + 0.05 * rng.standard_normal(c.nx), [1.3, 0.9]])
        ua = np.array([0.2 * rng.standard_normal(), 0.01, 0.02, 0.3, 0.0, 0.0])
        for a, b in zip(FJ(xa, ua), ad(xa, ua)):
            a, b = np.asarray(a), np.asarray(b)
            assert np.max(np.abs(a - b)) <= 1e-12 * max(1.0, np.max(np.abs(b)))


@pytest.mark.parametrize("qpsol", ["osqp", "qrqp"])
def test_infeasible_step_triggers_the_fallback_and_progress_stays_monotone(qpsol):
    """A measured roll of 75 deg rising at 2 rad/s cannot be within the 55 deg roll bound 50 ms later.

    The QP is infeasible: a flagged, counted fallback with a finite control in the limits, and the
    path parameter still advances monotonically along the shifted plan.  OSQP reports the
    infeasibility; qrqp reports "success" with a plan 2 rad past the roll bound, which the
    controller's bound check must turn into a fallback.
    """
    _, ref, x0 = _scenario("eight-path")
    opts = NMPCOptions(horizon=10, qpsol=qpsol)
    # hard constraints (slack weight 0), no second QP solver: the QP itself must be infeasible
    c = NMPCPathFollowing(PRED, ref, opts, PathFollowingOptions(slack_weight=0.0, backup_qpsol=None))
    c.reset(0.0, x0)
    x = x0.copy()
    x[3], x[4] = math.radians(75.0), 2.0
    taus = []
    for i in range(3):
        u, info = c.step(0.02 * (i + 1), x)
        assert info["fallback"] and not info["success"]
        assert info["failures"] == i + 1
        assert np.all(np.isfinite(u))
        assert np.all(u >= opts.limits.u_lower) and np.all(u <= opts.limits.u_upper)
        taus.append(info["tau"])
    assert np.all(np.diff(taus) > 0)  # the plan advanced at v_s ~ 1: strictly increasing


def test_nan_measurement_is_a_fallback_not_a_nan_control():
    """A NaN in the measurement (a sensor glitch) makes the QP data NaN: the step falls back, u stays finite."""
    _, ref, x0 = _scenario("eight-path")
    opts = NMPCOptions(horizon=10)
    c = NMPCPathFollowing(PRED, ref, opts)
    c.reset(0.0, x0)
    x = x0.copy()
    x[5] = np.nan  # v_rx
    u, info = c.step(0.02, x)
    assert info["fallback"] and info["failures"] == 1
    assert np.all(np.isfinite(u)) and np.all(u >= opts.limits.u_lower) and np.all(u <= opts.limits.u_upper)


def _distance_to_path(ds, ref, s_hi):
    """Independent error: distance of the plant's rear contact to the path by dense projection, m."""
    tc = ds.control_time.values
    X, Y = ds.X.sel(time=tc).values, ds.Y.sel(time=tc).values
    grid = np.linspace(0.0, s_hi, 20001)
    pts = np.asarray(ref.evaluate(grid, 0))[0]
    return np.array([np.hypot(pts[:, 0] - x, pts[:, 1] - y).min() for x, y in zip(X, Y)])


def test_closed_loop_on_eight_path_short_run():
    """1.5 s of ``eight-path`` (2.66) at 50 Hz, N = 15, exact coupled plant, §2.6.3 noise (seed 0).

    Outside truth: the path's distance by an independent dense projection.  Bounds: below 5 cm
    throughout (the issue's tracking goal, as in test_nmpc's circle) and at most half the velocity
    field's (§2.6.2, "augmented" variant, same plant, noise and start; the issue's "half the
    baseline" goal); the path parameter never decreases; no fallback.
    """
    spec, ref, x0 = _scenario("eight-path")
    T = 1.5
    noise = MeasurementNoise.dissertation(PLANT)
    sim = dict(control_period=0.02, noise=noise, seed=0, integrator=IntegratorOptions("rk4", substeps=2),
               stop_when=roll_limit(PLANT, 60.0))
    ctrl = NMPCPathFollowing(PRED, ref, NMPCOptions(horizon=15))
    ds = simulate(PLANT, ctrl, x0, T, 0.005, **sim)
    assert float(ds.time[-1]) == pytest.approx(T)  # no fall
    tau = ds.info_tau.values
    assert np.all(np.diff(tau) >= 0)
    assert tau[-1] > 0.5 * T  # it progresses (v_s,ref = 1 on a path feasible at that pace)
    assert int(ds.info_failures.values[-1]) == 0
    dist = _distance_to_path(ds, ref, 2 * T)
    assert dist.max() < 0.05
    vf = VelocityFieldPathFollowing(PLANT, ref, VelocityFieldOptions(beta_1=spec.beta_1, beta_2=spec.beta_2,
                                                                     feedforward_acceleration=True,
                                                                     error_length=10.0, h=3.0))
    ds_vf = simulate(PLANT, vf, x0, T, 0.005, **sim)
    assert dist.max() <= 0.5 * _distance_to_path(ds_vf, ref, 2 * T).max()


@pytest.mark.slow
def test_agile_eight_two_laps_without_a_fall():
    """Two laps of the agile "8" (2.67) (tau = 16), where tracking it in time falls (63 deg of roll needed).

    The self-paced NMPC must stay up (|phi_b| < 60 deg), progress monotonically through two laps, and stay
    within 0.5 m of the path (the lane-keeping scale; the issue's success criterion is 5 m).
    """
    _, ref, x0 = _scenario("agile-eight")
    ctrl = NMPCPathFollowing(PRED, ref)
    T = 2 * ref.period * 1.35  # laps at v_s down to ~0.75 (see bench/nmpc_path.py)
    ds = simulate(PLANT, ctrl, x0, T, 0.005, control_period=0.02, noise=MeasurementNoise.dissertation(PLANT),
                  seed=0, integrator=IntegratorOptions("rk4", substeps=2), stop_when=roll_limit(PLANT, 60.0))
    assert str(ds.attrs["termination"]) == "completed"
    tau = ds.info_tau.values
    assert np.all(np.diff(tau) >= 0)
    assert tau[-1] >= 2 * ref.period
    assert _distance_to_path(ds, ref, tau[-1] + 1.0).max() < 0.5


@pytest.mark.parametrize("cap", [1, 30])
def test_failed_qp_goes_to_the_capped_backup_and_a_failed_backup_is_a_flagged_fallback(cap):
    """The first QP fails (forced): the second solver (proxqp) re-solves it within
    `PathFollowingOptions.backup_max_iter` outer iterations.  This QP (eight-path, N = 10, 0.2 m off)
    needs 11-15 proxqp iterations: with a cap of 1 the second try stops (PROXQP_MAX_ITER_REACHED) and
    the step is a flagged, counted fallback with a finite control in the limits; with the default cap
    it is solved.  Under the former cap of 1000 a QP on which proxqp does not converge ran ~100 s CPU
    (0.1 s per iteration, docs of `backup_max_iter`): the cap is what bounds the second try."""
    _, ref, x0 = _scenario("eight-path")
    opts = NMPCOptions(horizon=10)
    c = NMPCPathFollowing(PRED, ref, opts, PathFollowingOptions(backup_max_iter=cap))
    assert PathFollowingOptions().backup_max_iter == 30
    c.reset(0.0, x0)
    pb = c.problem
    first = type(pb).rti_step

    def failing_first(w, p, qp=None):
        return (None, {"status": "forced failure", "success": False}) if qp is None else first(pb, w, p, qp=qp)
    pb.rti_step = failing_first
    x = x0.copy()
    x[1] += 0.2
    u, info = c.step(0.02, x)
    assert info["backup_qp"]
    if cap == 1:
        assert info["fallback"] and not info["success"] and info["failures"] == 1
        assert "PROXQP_MAX_ITER_REACHED" in info["status"], info["status"]
    else:
        assert info["success"] and not info["fallback"], info["status"]
        assert "PROXQP_SOLVED" in info["status"]
    assert np.all(np.isfinite(u)) and np.all(u >= opts.limits.u_lower) and np.all(u <= opts.limits.u_upper)


def test_backup_max_iter_is_validated():
    with pytest.raises(ConfigError, match="backup_max_iter"):
        PathFollowingOptions(backup_max_iter=0)
