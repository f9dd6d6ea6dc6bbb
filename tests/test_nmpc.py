"""NMPC tracking (issue 5, experimental): option validation, the failure path, the shifted warm start.

The full-NLP closed loop (~150 ms per step) is marked slow; bench/nmpc.py runs it.
"""

from __future__ import annotations

import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.models import IntegratorOptions, motorcycle
from singletrack.models.ch2_motorcycle import steady_turn
from singletrack.mpc.nmpc import NMPCOptions, NMPCTracking
from singletrack.mpc.simulate import simulate
from singletrack.ocp.paths import circle_trajectory

PLANT = motorcycle(tire="piecewise")
PRED = motorcycle(tire="smooth")
R, V = 40.0, 12.0


def _start(offset=0.5):
    st = steady_turn(PLANT, V, PLANT.p_default[PLANT.p.index("l")] / R)
    x0 = st.state.copy()
    x0[1] += offset
    return x0


@pytest.mark.parametrize("kw", [dict(horizon=1), dict(horizon=2.5), dict(dt=0.0), dict(dt=float("nan")),
                                dict(mode="dms"), dict(solver="snopt"), dict(qpsol="gurobi"),
                                dict(max_iter=0), dict(substeps=0), dict(hessian="bfgs"),
                                dict(max_cpu_time=-1.0), dict(hessian="gauss-newton", mode="nlp")])
def test_bad_options_raise(kw):
    with pytest.raises(ConfigError):
        NMPCOptions(**kw)


def test_non_motorcycle_model_is_refused():
    import casadi as ca
    from singletrack.models.core import Model
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    m = Model.from_casadi("osc", x, u, ca.vertcat(x[1], -x[0] + u), state_names=["q", "v"], control_names=["f"])
    with pytest.raises(ConfigError):
        NMPCTracking(m, circle_trajectory(R, V))


def test_shift_regrids_the_plan_in_time():
    """Shifting a plan whose states are linear in time by 0.02 s moves every node by exactly 0.02 s of it."""
    c = NMPCTracking(PRED, circle_trajectory(R, V), NMPCOptions(horizon=5, dt=0.05, max_iter=1))
    nx, nu, N = PRED.nx, PRED.nu, 5
    tk = 0.05 * np.arange(N + 1)
    Xs = np.outer(tk, np.arange(1, nx + 1))  # x_j(t) = (j+1) t
    Us = np.outer(np.arange(N), np.ones(nu))  # u on interval k = k
    w = np.concatenate([np.hstack([Xs[:-1], Us]).ravel(), Xs[-1]])
    Xn, Un = c._plan(c._shift(w, 0.02))
    expected = np.outer(np.minimum(tk + 0.02, tk[-1]), np.arange(1, nx + 1))
    assert np.allclose(Xn, expected, atol=1e-12)  # linear interpolation of a linear function: exact up to rounding
    # node k + 0.02 s lies in interval k (0.02 < dt): the controls are unchanged, the last one held
    assert np.array_equal(Un[:, 0], np.arange(N))
    Xn, Un = c._plan(c._shift(w, 0.06))
    assert np.array_equal(Un[:, 0], [1, 2, 3, 4, 4])  # 0.06 s = one interval + 0.01 s; last control held


def test_failed_solves_apply_the_shifted_plan_and_never_nan():
    """max_iter = 1 makes every Ipopt solve fail: each step is flagged, counted, finite and within limits."""
    opts = NMPCOptions(horizon=10, max_iter=1)
    c = NMPCTracking(PRED, circle_trajectory(R, V), opts)
    x0 = _start()
    c.reset(0.0, x0)
    plan0 = c._plan(c._w)[1]
    lim = opts.limits
    for i in range(4):
        u, info = c.step(0.02 * i, x0)
        assert not info["success"] and info["fallback"]
        assert info["failures"] == i + 1
        assert np.all(np.isfinite(u))
        assert np.all(u >= [-lim.omega_sigma_max, 0.0, -lim.lambda_rear_max])
        assert np.all(u <= [lim.omega_sigma_max, lim.lambda_front_max, lim.lambda_rear_max])
        k = int(np.floor(0.02 * i / opts.dt + 1e-9))
        assert np.array_equal(u, plan0[k])  # the initial plan's control at time t (no successful solve yet)


def test_tiny_time_limit_is_a_flagged_failure_not_an_exception():
    """Ipopt's max_cpu_time of 1 microsecond cannot be met: the step falls back, flagged, finite."""
    c = NMPCTracking(PRED, circle_trajectory(R, V), NMPCOptions(horizon=10, max_cpu_time=1e-6))
    u, info = c.step(0.0, _start())
    assert info["fallback"] and info["failures"] == 1
    assert np.all(np.isfinite(u)) and np.isnan(info["cost"])  # cost NaN marks "no solution"; u never NaN


def test_one_solve_from_the_offset_succeeds_and_respects_limits():
    """A single full NLP solve from the steady turn with a 0.5 m offset converges (Ipopt tolerance 1e-6)."""
    opts = NMPCOptions(horizon=20, max_iter=200)
    c = NMPCTracking(PRED, circle_trajectory(R, V), opts)
    u, info = c.step(0.0, _start())
    assert info["success"], info["status"]
    assert np.isfinite(info["cost"]) and info["solve_time"] > 0
    Xs, Us = c._plan(c._w)
    lim = opts.limits
    assert np.all(np.abs(Xs[:, c._ix["sigma"]]) <= lim.sigma_max + 1e-6)  # Ipopt bound tolerance
    assert np.all(np.abs(Xs[:, c._ix["phi_b"]]) <= lim.roll_max + 1e-6)
    # the plan closes its shooting gaps: x_{k+1} = RK4(x_k, u_k) within the solver's constraint tolerance
    step = PRED.discretize(opts.dt, IntegratorOptions("rk4", substeps=opts.substeps))
    for k in range(opts.horizon):
        xk1 = np.array(step(Xs[k], Us[k], PRED.p_default)).ravel()
        assert np.allclose(xk1, Xs[k + 1], atol=1e-5)  # Ipopt constr_viol_tol 1e-4 default, tol 1e-6


def test_rti_converges_on_the_circle_from_an_offset():
    """RTI (one SQP step per sample, OSQP, Gauss-Newton Hessian) on the exact piecewise-tire plant: 0.5 m offset, 20 s, 50 Hz.

    Outside truth: the steady turn of the plant (`steady_turn`) is the motion that tracks the circle
    exactly; from 0.5 m off it the error must go below 5 cm (issue 5 goal) without a fall and without
    any fallback.  The EIC baseline does the same in tests/test_eic.py.
    """
    ctrl = NMPCTracking(PRED, circle_trajectory(R, V), NMPCOptions(mode="rti"))
    ds = simulate(PLANT, ctrl, _start(), 20.0, 0.005, control_period=0.02,
                  integrator=IntegratorOptions("rk4", substeps=2),
                  stop_when=lambda t, x: "fall" if abs(x[3]) > 1.0 else None)
    assert float(ds.time[-1]) == pytest.approx(20.0)  # no fall
    e = ds.info_position_error.values
    assert e[-1] < 0.05  # issue 5 goal: 5 cm after 20 s
    assert e[-50:].max() < 0.05  # and it stays there over the last second (not a crossing)
    assert int(ds.info_failures.values[-1]) == 0
    assert np.all(np.isfinite(ds.info_solve_time.values))


@pytest.mark.slow
def test_full_nlp_converges_on_the_circle_from_an_offset():
    """Same as the RTI test with the full Ipopt solve per step (~150 ms per step: slow; bench/nmpc.py)."""
    ctrl = NMPCTracking(PRED, circle_trajectory(R, V), NMPCOptions(mode="nlp"))
    ds = simulate(PLANT, ctrl, _start(), 20.0, 0.005, control_period=0.02,
                  integrator=IntegratorOptions("rk4", substeps=2),
                  stop_when=lambda t, x: "fall" if abs(x[3]) > 1.0 else None)
    assert float(ds.time[-1]) == pytest.approx(20.0)  # no fall
    assert ds.info_position_error.values[-1] < 0.05  # issue 5 goal: 5 cm after 20 s
