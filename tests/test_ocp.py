"""OCP layer against closed forms: minimum-time double integrator, brachistochrone, LQ/Riccati;
agreement of transcriptions and solvers; warm start; failure statuses; option validation."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

from singletrack.errors import ConfigError
from singletrack.models.core import Model
from singletrack.ocp.ocp import OCP, InitialGuess
from singletrack.ocp.solvers import solver_available
from singletrack.ocp.transcription import TranscriptionOptions, collocation_coefficients
from singletrack.status import SolveStatus as Status

RADAU = TranscriptionOptions(method="radau", degree=3)
HS = TranscriptionOptions(method="hermite-simpson")
MS_RK4 = TranscriptionOptions(method="multiple-shooting", integrator="rk4", substeps=2)


def double_integrator() -> Model:
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u")
    return Model.from_casadi("di", x, u, ca.vertcat(x[1], u), state_names=["q", "v"], control_names=["a"],
                             control_bounds=([-1.0], [1.0]))


def min_time_di(d: float, N: int, tr: TranscriptionOptions) -> OCP:
    ocp = OCP(double_integrator(), N, t_final=None, t_final_bounds=(0.1, 20.0), transcription=tr)
    ocp.fix_initial(q=0.0, v=0.0)
    ocp.fix_final(q=d, v=0.0)
    ocp.minimize_final_time()
    return ocp


@pytest.mark.parametrize("tr", [RADAU, HS, MS_RK4], ids=lambda t: t.label)
def test_min_time_double_integrator_bang_bang(tr):
    d = 1.7
    res = min_time_di(d, 40, tr).solve("ipopt", {"tol": 1e-12})
    assert res.status is Status.SOLVED, res.message
    # T = 2 sqrt(d) for |u| <= 1 rest-to-rest; the switch at T/2 falls on a node for even N,
    # so every scheme is exact for the piecewise-constant optimum: 1e-6 relative (acceptance).
    assert res.t_final == pytest.approx(2.0 * math.sqrt(d), rel=1e-6)
    # bang-bang: +1 on the first half, -1 on the second (1e-6: Ipopt's interior-point distance to the bound)
    np.testing.assert_allclose(res.u[:20, 0], 1.0, atol=1e-6)
    np.testing.assert_allclose(res.u[20:, 0], -1.0, atol=1e-6)
    v = res.verify(double_integrator())
    # the ODE is polynomial in t for constant u, so re-integration agrees to CVODES tolerance (1e-10 * scale)
    assert v.max_state_deviation < 1e-7
    assert v.max_constraint_violation < 1e-8  # Ipopt tol 1e-12 on scaled constraints


def brachistochrone() -> Model:
    # x' = v sin(theta), y' = v cos(theta) (y downward), v' = g cos(theta); control theta
    x = ca.SX.sym("x", 3)
    th = ca.SX.sym("th")
    g = 9.81
    return Model.from_casadi("brach", x, th, ca.vertcat(x[2] * ca.sin(th), x[2] * ca.cos(th), g * ca.cos(th)),
                             state_names=["x", "y", "v"], control_names=["theta"],
                             control_bounds=([0.0], [math.pi]))


def cycloid_time(xf: float, yf: float, g: float = 9.81) -> float:
    """Descent time on the cycloid x = r(t - sin t), y = r(1 - cos t) through (xf, yf)."""
    th = scipy.optimize.brentq(lambda t: (t - math.sin(t)) / (1 - math.cos(t)) - xf / yf, 1e-6, 2 * math.pi - 1e-6)
    r = yf / (1 - math.cos(th))
    return th * math.sqrt(r / g)


def _brach_time(N: int) -> float:
    xf, yf = 2.0, 1.0
    ocp = OCP(brachistochrone(), N, t_final=None, t_final_bounds=(0.05, 5.0), t_final_guess=1.0,
              transcription=RADAU)
    ocp.fix_initial(x=0.0, y=0.0, v=0.0)
    ocp.fix_final(x=xf, y=yf)
    ocp.minimize_final_time()
    guess = InitialGuess(np.linspace(0, 1, 11), np.column_stack([np.linspace(0, xf, 11), np.linspace(0, yf, 11),
                                                                 np.linspace(0, 4, 11)]), np.full((11, 1), 1.0))
    res = ocp.solve("ipopt", {"tol": 1e-12}, initial_guess=guess)
    assert res.status is Status.SOLVED, res.message
    return res.t_final


def test_brachistochrone_free_time_matches_cycloid():
    T_star = cycloid_time(2.0, 1.0)
    T60, T120 = _brach_time(60), _brach_time(120)
    # controls are piecewise constant while the optimal theta(t) is linear in t: a restriction of the
    # continuous problem, so T_N >= T* (minus Ipopt's tol) and T_N - T* = O(h^2) (the Radau error is O(h^5))
    assert T60 >= T_star - 1e-9 and T120 >= T_star - 1e-9
    assert (T60 - T_star) / (T120 - T_star) == pytest.approx(4.0, rel=0.15)  # second order; 15%: O(h^3) terms
    assert T120 == pytest.approx(T_star, rel=2e-5)  # 60 -> 120 intervals: 3.6e-5 / 4 measured, bound 2e-5


def lq_model() -> Model:
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u")
    A = np.array([[0.0, 1.0], [-2.0, -0.3]])
    return Model.from_casadi("lq", x, u, ca.mtimes(ca.DM(A), x) + ca.vertcat(0, u), state_names=["a", "b"],
                             control_names=["u"])


def riccati_cost(x0, T):
    """Optimal cost x0' P(0) x0 of min int x'Qx + u'Ru with P from the Riccati ODE (backwards)."""
    A = np.array([[0.0, 1.0], [-2.0, -0.3]])
    B = np.array([[0.0], [1.0]])
    Q, R = np.diag([1.0, 0.5]), np.array([[0.1]])

    def rhs(t, p):
        P = p.reshape(2, 2)
        return -(A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T) @ P + Q).ravel()

    sol = scipy.integrate.solve_ivp(rhs, (T, 0.0), np.zeros(4), rtol=1e-12, atol=1e-12)
    P0 = sol.y[:, -1].reshape(2, 2)
    return float(x0 @ P0 @ x0)


def lq_ocp(tr, N=50):
    ocp = OCP(lq_model(), N, t_final=2.0, transcription=tr)
    ocp.fix_initial(a=1.0, b=0.0)
    ocp.set_lagrange(lambda x, u, p: x[0] ** 2 + 0.5 * x[1] ** 2 + 0.1 * u[0] ** 2)
    return ocp


@pytest.mark.parametrize("tr", [RADAU, MS_RK4], ids=lambda t: t.label)
def test_lq_against_riccati(tr):
    res = lq_ocp(tr, 100).solve("ipopt", {"tol": 1e-12})
    assert res.status is Status.SOLVED
    # piecewise-constant controls on 100 intervals approximate the continuous optimal u(t) with O(h^2)
    # cost error (h = 0.02 s, cost ~0.5): 1e-3 relative; the discrete optimum is above the continuous one
    J = riccati_cost(np.array([1.0, 0.0]), 2.0)
    assert res.cost == pytest.approx(J, rel=1e-3)
    assert res.cost >= J - 1e-9


def test_radau_and_multiple_shooting_agree():
    a = lq_ocp(RADAU, 40).solve("ipopt", {"tol": 1e-12})
    b = lq_ocp(TranscriptionOptions(method="multiple-shooting", integrator="cvodes"), 40).solve("ipopt", {"tol": 1e-12})
    # both transcribe the same piecewise-constant-control problem: Radau-3 (order 5) vs CVODES (1e-10):
    # states agree to the Radau local error h^5 ~ 3e-7 per step
    np.testing.assert_allclose(a.x, b.x, atol=1e-5)
    np.testing.assert_allclose(a.u, b.u, atol=1e-4)  # controls: 1/R amplification of the state error


def test_collocation_convergence_order():
    # xdot = -x + sin(t) as an autonomous system; Radau IIA of degree d has order 2d-1 at the nodes
    errs = []
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u")
    m = Model.from_casadi("ode", x, u, ca.vertcat(-x[0] + ca.sin(x[1]), 1.0), state_names=["y", "t"],
                          control_names=["u"])
    exact = lambda t: 0.5 * (math.sin(t) - math.cos(t)) + 1.5 * math.exp(-t)  # noqa: E731  y(0) = 1
    for N in (4, 8):
        ocp = OCP(m, N, t_final=4.0, transcription=TranscriptionOptions(method="radau", degree=2))
        ocp.fix_initial(y=1.0, t=0.0)
        ocp.set_control_bounds(u=(0.0, 0.0))
        res = ocp.solve("ipopt", {"tol": 1e-14})
        errs.append(abs(res.x[-1, 0] - exact(4.0)))
    order = math.log2(errs[0] / errs[1])
    assert order == pytest.approx(3.0, abs=0.4)  # 2d-1 = 3; +-0.4: pre-asymptotic at N=4


def test_warm_start_reduces_iterations():
    cold = min_time_di(1.0, 30, RADAU).solve("ipopt")
    nxt = min_time_di(1.05, 30, RADAU)
    c2 = nxt.solve("ipopt")
    w2 = nxt.solve("ipopt", initial_guess=cold)
    assert w2.status is Status.SOLVED and c2.status is Status.SOLVED
    assert w2.t_final == pytest.approx(2 * math.sqrt(1.05), rel=1e-6)
    assert w2.iterations < c2.iterations


def test_infeasible_returns_status_and_best_iterate():
    ocp = OCP(double_integrator(), 20, t_final=1.0)  # |u| <= 1 reaches at most 0.25 at rest in 1 s
    ocp.fix_initial(q=0.0, v=0.0)
    ocp.fix_final(q=1.0, v=0.0)
    ocp.set_lagrange(lambda x, u, p: u[0] ** 2)
    res = ocp.solve("ipopt")
    assert res.status is Status.INFEASIBLE
    assert "Infeasible" in res.message
    assert res.x.shape == (21, 2) and np.all(np.isfinite(res.x))


def test_max_iterations_status():
    res = min_time_di(1.0, 30, RADAU).solve("ipopt", {"max_iter": 2})
    assert res.status is Status.MAX_ITERATIONS
    assert res.iterations == 2


def test_unknown_options_raise():
    with pytest.raises(ConfigError):
        min_time_di(1.0, 10, RADAU).solve("ipopt", {"no_such_option": 1})
    with pytest.raises(ConfigError):
        min_time_di(1.0, 10, RADAU).solve("sqpmethod", {"no_such_option": 1})
    with pytest.raises(ConfigError):
        min_time_di(1.0, 10, RADAU).solve("fatrop", {"no_such_option": 1})
    with pytest.raises(ConfigError):
        min_time_di(1.0, 10, RADAU).solve("snopt")
    with pytest.raises(ConfigError):
        TranscriptionOptions(method="gauss")


@pytest.mark.skipif(not solver_available("fatrop"), reason="this CasADi build has no fatrop plugin")
@pytest.mark.parametrize("tr", [RADAU, HS, MS_RK4], ids=lambda t: t.label)
def test_fatrop_matches_ipopt(tr):
    a = min_time_di(1.3, 30, tr).solve("ipopt", {"tol": 1e-10})
    b = min_time_di(1.3, 30, tr).solve("fatrop", {"tol": 1e-10})
    assert b.status is Status.SOLVED, b.message
    assert b.t_final == pytest.approx(a.t_final, rel=1e-7)  # same NLP, both to tol 1e-10


def periodic_min_time_di(N: int, tr: TranscriptionOptions) -> OCP:
    """q: 0 -> 1 with |v| <= 1 and v(T) = v(0), min T: the optimum is v = 1 throughout, T = 1 s."""
    ocp = OCP(double_integrator(), N, t_final=None, t_final_bounds=(0.1, 10.0), t_final_guess=2.0,
              transcription=tr)
    ocp.set_state_bounds(v=(-1.0, 1.0))
    ocp.fix_initial(q=0.0)
    ocp.fix_final(q=1.0)
    ocp.periodic("v")
    ocp.minimize_final_time()
    return ocp


@pytest.mark.skipif(not solver_available("fatrop"), reason="this CasADi build has no fatrop plugin")
@pytest.mark.parametrize("tr", [RADAU, MS_RK4], ids=lambda t: t.label)
def test_fatrop_periodic_free_time_structure(tr):
    # the free-time copies T_k and the periodic copies c_k of x(0) are stage states: FATROP's manual
    # structure (N stages) is accepted and it reaches Ipopt's optimum
    a = periodic_min_time_di(20, tr).solve("ipopt", {"tol": 1e-10})
    b = periodic_min_time_di(20, tr).solve("fatrop", {"tol": 1e-10})
    assert a.status is Status.SOLVED and b.status is Status.SOLVED, (a.message, b.message)
    assert b.stats["N"] == 20  # FATROP ran on our 20 stages, not a fallback to one dense stage
    # both relax v <= 1 by bound_relax_factor 1e-8, so T = 1/(1 + 1e-8): 1e-7 is 10x that relaxation
    assert a.t_final == pytest.approx(1.0, rel=1e-7)
    # same NLP, same optimum: the acceptance (1e-6 relative) with margin; both stop at tol 1e-10
    assert b.t_final == pytest.approx(a.t_final, rel=1e-9)
    np.testing.assert_allclose(b.x[:, 1], 1.0, atol=1e-6)  # v = 1 at every node (bound-relaxation level)


@pytest.mark.skipif(not solver_available("fatrop"), reason="this CasADi build has no fatrop plugin")
def test_fatrop_status_and_options():
    res = min_time_di(1.0, 30, RADAU).solve("fatrop", {"max_iter": 2})
    assert res.status is Status.MAX_ITERATIONS and res.message == "MaxIterExceeded"
    # options are checked against the FATROP CasADi links: a misspelt one names itself in the error
    with pytest.raises(ConfigError, match="max_iters"):
        min_time_di(1.0, 10, RADAU).solve("fatrop", {"max_iters": 5})
    # an option FATROP does take passes (mu_init exists in FATROP 0.x and 1.x)
    ok = min_time_di(1.3, 30, RADAU).solve("fatrop", {"mu_init": 0.1, "tol": 1e-10})
    assert ok.status is Status.SOLVED
    assert ok.t_final == pytest.approx(2.0 * math.sqrt(1.3), rel=1e-6)  # bang-bang optimum, cf. above
    assert ok.stats["fatrop.compute_sd_time"] > 0.0  # FATROP's own timers reach OCPResult.stats


@pytest.mark.skipif(not solver_available("sqpmethod", "qpoases"), reason="no qpoases conic in this CasADi build")
def test_sqpmethod_lq_one_newton_step():
    a = lq_ocp(MS_RK4, 20).solve("ipopt", {"tol": 1e-12})
    b = lq_ocp(MS_RK4, 20).solve("sqpmethod", {"qpsol": "qpoases"})
    assert b.status is Status.SOLVED, b.message
    # an LQ problem is one QP: SQP converges in one step (<= 2 counting the check)
    assert b.iterations <= 2
    assert b.cost == pytest.approx(a.cost, rel=1e-8)


@pytest.mark.skipif(not solver_available("sqpmethod", "hpipm"), reason="no hpipm conic in this CasADi build")
def test_sqpmethod_hpipm_structure():
    a = lq_ocp(MS_RK4, 20).solve("ipopt", {"tol": 1e-12})
    b = lq_ocp(MS_RK4, 20).solve("sqpmethod", {"qpsol": "hpipm"})
    assert b.status is Status.SOLVED, b.message
    assert b.cost == pytest.approx(a.cost, rel=1e-6)  # HPIPM's default QP tolerance ~1e-8


def test_collocation_coefficients_integrate_polynomials():
    tau, C, B = collocation_coefficients(3)
    assert B.sum() == pytest.approx(1.0, abs=1e-14)  # quadrature of 1 over [0, 1]
    # Radau with 3 points integrates degree 2*3-2 = 4 exactly
    assert float(B @ tau**4) == pytest.approx(0.2, abs=1e-14)
    # derivative matrix is exact on t^3: sum_r C[r, j] tau_r^3 = 3 tau_j^2
    np.testing.assert_allclose(C.T @ tau**3, 3 * tau**2, atol=1e-12)


def test_to_dataset_roundtrip_and_verify_detects_wrong_model():
    res = lq_ocp(RADAU, 10).solve("ipopt")
    ds = res.to_dataset(lq_model())
    assert ds["a"].shape == (11,) and ds["u"].shape == (10,)
    assert ds.attrs["status"] == "solved"
    with pytest.raises(ConfigError):
        res.verify(double_integrator())
