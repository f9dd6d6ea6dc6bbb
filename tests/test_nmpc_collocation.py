"""Radau IIA interval maps with IFT sensitivities (`singletrack.mpc.nmpc.collocation`, issue 16) against outside truth.

Outside truth: the closed-form Radau IIA tableaux (Hairer & Wanner, Solving ODEs II, Table IV.5.5);
its stability function ``R(z) = (1 + z/3) / (1 - 2z/3 + z^2/6)`` (2 stages) evaluated in numpy on
linear systems; the local error order against a fine RK4 reference; numpy's dense solve; the
sensitivities of the converged collocation map; the full NLP as the RTI iteration's fixed point.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.models.core import Model
from singletrack.mpc.nmpc import NMPC, NMPCOptions, NMPCProblem
from singletrack.mpc.nmpc.collocation import radau_functions, radau_tableau, sparse_lu_solve


def test_radau_tableaux_are_the_closed_forms():
    c, a, b = radau_tableau(2)
    np.testing.assert_allclose(c, [1 / 3, 1.0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(a, [[5 / 12, -1 / 12], [3 / 4, 1 / 4]], rtol=0, atol=1e-14)
    np.testing.assert_allclose(b, [3 / 4, 1 / 4], rtol=0, atol=1e-14)
    r6 = np.sqrt(6.0)
    c, a, b = radau_tableau(3)
    np.testing.assert_allclose(c, [(4 - r6) / 10, (4 + r6) / 10, 1.0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(a[0], [(88 - 7 * r6) / 360, (296 - 169 * r6) / 1800, (-2 + 3 * r6) / 225],
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(b, a[-1], rtol=0, atol=1e-15)  # stiffly accurate


def test_sparse_lu_solve_equals_numpy():
    """Elimination on the structural nonzeros against numpy's LAPACK solve (1e-12: rounding of a
    well-conditioned 16 x 16 system, cond ~ 10)."""
    rng = np.random.default_rng(1)
    n, m = 16, 5
    mask = rng.random((n, n)) < 0.3
    Mv = np.where(mask, rng.normal(size=(n, n)), 0.0) * 0.2 + np.eye(n) * 2.0
    Bv = rng.normal(size=(n, m))
    Ms = ca.SX.sym("M", ca.sparsify(ca.DM(Mv)).sparsity())
    Bs = ca.SX.sym("B", n, m)
    f = ca.Function("lu", [Ms, Bs], [sparse_lu_solve(Ms, Bs)])
    X = np.array(f(ca.DM(Mv), Bv))
    np.testing.assert_allclose(X, np.linalg.solve(Mv, Bv), rtol=0, atol=1e-12)


def _linear_model(A, B):
    nx, nu = B.shape
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    return ca.Function("f", [x, u, ca.SX.sym("p", 0)], [ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u)])


@pytest.mark.parametrize("steps", [1, 3])
def test_linear_system_map_is_the_stability_function(steps):
    """On ``x' = A x + B u`` (u held) the collocation equations are linear: the predictor solves them,
    and the map is ``R(h A_aug)`` of the augmented system ``(x, u)' = [[A, B], [0, 0]] (x, u)``, R the
    2-stage Radau IIA stability function, evaluated in numpy; stiff eigenvalue -800 with h = 0.05
    (|lambda h| = 40: explicit RK4 would diverge).  1e-12: rounding."""
    A = np.array([[0.0, 1.0, 0.0], [-4.0, -0.4, 2.0], [0.0, 0.0, -800.0]])
    B = np.array([[0.0], [1.0], [300.0]])
    h = 0.05
    step, jac = radau_functions(_linear_model(A, B), [], h, steps, stages=2, newton=1)
    Aa = np.zeros((4, 4))
    Aa[:3, :3], Aa[:3, 3:] = A, B
    Z = h / steps * Aa
    R = np.linalg.solve(np.eye(4) - 2 * Z / 3 + Z @ Z / 6, np.eye(4) + Z / 3)
    R = np.linalg.matrix_power(R, steps)
    x0, u0 = np.array([0.3, -0.1, 0.2]), np.array([0.7])
    xn, Ad, Bd = (np.array(v) for v in jac(x0, u0))
    np.testing.assert_allclose(xn.ravel(), R[:3] @ np.concatenate([x0, u0]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(Ad, R[:3, :3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(Bd, R[:3, 3:], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.array(step(x0, u0)), xn)  # the same expression in both functions
    assert np.max(np.abs(np.linalg.eigvals(Ad))) < 1.0  # L-stable: the stiff mode is damped


def _pendulum_f():
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 0)
    return ca.Function("f", [x, u, p], [ca.vertcat(x[1], -9.81 * ca.sin(x[0]) - 0.1 * x[1] + u)])


def _rk4_fine(f, x, u, h, n=2000):
    for _ in range(n):
        k1 = np.array(f(x, u, [])).ravel()
        k2 = np.array(f(x + h / n / 2 * k1, u, [])).ravel()
        k3 = np.array(f(x + h / n / 2 * k2, u, [])).ravel()
        k4 = np.array(f(x + h / n * k3, u, [])).ravel()
        x = x + h / n / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_local_error_has_order_three():
    """2-stage Radau IIA has order 3: the local error is ``C h^4 (1 + O(h))``, so halving h divides it by
    16 in the limit.  Measured ratios at h = 0.1 ... 0.00625: 21.3, 19.2, 17.7, 16.9, falling toward 16;
    asserted: they decrease and the last is within 10 % of 16 (order 2 would give 8, order 4 32)."""
    f = _pendulum_f()
    x0, u0 = np.array([1.2, -0.5]), np.array([0.4])
    errs = []
    for h in (0.025, 0.0125, 0.00625):
        step, _ = radau_functions(f, [], h, 1, stages=2, newton=3)
        errs.append(np.max(np.abs(np.array(step(x0, u0)).ravel() - _rk4_fine(f, x0, u0, h, 400))))
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert ratios[0] > ratios[1] and abs(ratios[1] / 16 - 1) < 0.1, ratios


def test_ift_sensitivities_are_the_converged_maps_derivatives():
    """The IFT sensitivities after 1 Newton iteration against AD of the map with 6 iterations (the
    collocation equations solved to rounding, whose exact derivative the IFT gives): within 1e-7,
    the size of the Newton residual left after one iteration on this pendulum at h = 0.05 (measured
    ~1e-9); the map values within the same."""
    f = _pendulum_f()
    step6, _ = radau_functions(f, [], 0.05, 2, stages=2, newton=6)
    _, jac1 = radau_functions(f, [], 0.05, 2, stages=2, newton=1)
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    xn = step6(x, u)
    ad = ca.Function("ad", [x, u], [xn, ca.jacobian(xn, x), ca.jacobian(xn, u)])
    for x0, u0 in (([1.2, -0.5], [0.4]), ([2.9, 3.0], [-2.0]), ([0.0, 0.0], [0.0])):
        for v1, v6 in zip(jac1(x0, u0), ad(x0, u0)):
            np.testing.assert_allclose(np.array(v1), np.array(v6), rtol=0, atol=1e-7)


def _pendulum_model():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    return Model.from_casadi("pendulum", x, u, ca.vertcat(x[1], -9.81 * ca.sin(x[0]) - 0.1 * x[1] + u),
                             state_names=["theta", "omega"], control_names=["torque"])


def test_rti_with_radau_converges_to_the_full_nlp_with_radau():
    """The RTI fixed point (IFT sensitivities, qpOASES, regularization 0) against Ipopt on the NLP
    whose dynamics are the same truncated-Newton Radau map: 1e-5 (Ipopt's tol 1e-6 on the scaled KKT
    error; the IFT Jacobians differ from the map's derivative by ~1e-9, far below)."""
    problem = NMPCProblem(stage={"theta": 10.0, "omega": 1.0, "torque": 0.01}, terminal={"theta": 50.0, "omega": 5.0},
                          input_rates={"torque": 0.05}, bounds={"torque": (-3.0, 3.0)})
    kw = dict(horizon=20, dt=0.05, integrator="radau", substeps=2)
    rti = NMPC(_pendulum_model(), problem, NMPCOptions(qpsol="qpoases", regularization=0.0, **kw))
    nlp = NMPC(_pendulum_model(), problem, NMPCOptions(mode="nlp", **kw))
    x0 = np.array([2.5, 0.0])
    for c in (rti, nlp):
        c.set_reference(theta=np.pi)
    p = rti.parameter_vector(x0)
    w = rti._fresh_plan(0.0, x0)
    for _ in range(80):
        w_new, st = rti.problem.rti_step(w, p)
        assert st["success"], st["status"]
        done = np.max(np.abs(w_new - w)) < 1e-11
        w = w_new
        if done:
            break
    assert done
    w_nlp, st = nlp.problem.solve_nlp(nlp._fresh_plan(0.0, x0), p)
    assert st["success"], st["status"]
    assert np.max(np.abs(w - w_nlp)) < 1e-5
    assert np.isclose(np.max(np.abs(rti.problem.split(w)[1])), 3.0, atol=1e-9)  # the bound is active


@pytest.mark.parametrize("kw, match", [({"integrator": "euler"}, "NMPCOptions.integrator"),
                                       ({"collocation_stages": 0}, "NMPCOptions.collocation_stages"),
                                       ({"newton_iterations": -1}, "NMPCOptions.newton_iterations")])
def test_bad_integrator_options_raise(kw, match):
    with pytest.raises(ConfigError, match=match):
        NMPCOptions(**kw)
