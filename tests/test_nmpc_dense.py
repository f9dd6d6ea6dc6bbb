"""The condensed QP from one compiled function, solved by DAQP (issue 16, ``qpsol="daqp-condensed"``).

Outside truth:
* qpOASES on the sparse QP over all variables (states and inputs): an active-set method that ends
  on the exact solution of its active set.  The condensed QP (states eliminated inside the QP-data
  function, `singletrack.mpc.nmpc.dense_qp`) has the same minimizer, and DAQP (a dual active-set
  method) also ends on the exact solution of its working set, so the steps agree to rounding.
  The rounding is that of the least-distance transformation ``y = R du`` (``Hc = R'R``), of order
  eps * cond(Hc): on 109 recorded eight-tracking QPs cond(Hc) is 2.5e8 (median) to 7.9e8, so up to
  ~1.8e-7; measured step differences <= 3.7e-10 there and 1.2e-8 on a cold-started point; asserted
  `AGREE` = 1e-7.  On the double integrator cond(Hc) = 22 (eps * cond ~ 5e-15), measured 7e-16;
  asserted `AGREE_SMALL` = 1e-12.
* the discrete LQR (scipy's DARE on the RK4 matrices): the first move within 1e-6 (issue 16).
* the soft bound: the plan of the sparse formulation (qpOASES) with the same slacks.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.linalg
from test_nmpc_builder import A3, B3, Q3, R3, _linear_model, _pendulum, _rk4_matrices
from test_nmpc_condensing import AD, BD, N, _double_integrator

from singletrack.errors import ConfigError
from singletrack.models import motorcycle
from singletrack.models.ch2_motorcycle import steady_turn
from singletrack.mpc.nmpc import NMPC, MultipleShootingProblem, NMPCOptions, NMPCProblem, NMPCTracking
from singletrack.ocp.paths import circle_trajectory

AGREE_SMALL = 1e-12  # double integrator: cond(Hc) = 22, eps * cond ~ 5e-15; measured 7e-16
AGREE = 1e-7  # motorcycle: eps * cond(Hc) up to ~1.8e-7 (cond <= 7.9e8); measured <= 1.2e-8
@pytest.mark.parametrize(("umax", "vmin"), [(100.0, -10.0), (0.6, -0.47)])  # free; input and state bounds active
def test_dense_step_equals_the_sparse_qp(umax, vmin):
    """The condensed QP's step (DAQP) is the sparse QP's (qpOASES), with and without active bounds."""
    p = np.array([1.0, -0.5, 0.3])
    ref = _double_integrator("qpoases", umax=umax, vmin=vmin)
    dn = _double_integrator("daqp-condensed", umax=umax, vmin=vmin)
    assert dn.dense is not None and dn.dense.stagewise
    w = np.zeros(ref.nw)
    w[:2] = p[:2] + 0.1  # node 0 off the measurement: the x_0 = x_meas row enters
    w[5] = 0.2  # u_1 != 0: the gaps of stages 1, 2 are nonzero
    w_ref, st_ref = ref.rti_step(w, p)
    w_dn, st_dn = dn.rti_step(w, p)
    assert st_ref["success"] and st_dn["success"], (st_ref["status"], st_dn["status"])
    assert st_dn["cost"] == pytest.approx(st_ref["cost"], rel=1e-12)
    Xs, Us = ref.split(w_ref)
    if umax < 1.0:  # the bounds are active somewhere (else the case would test nothing new)
        assert np.max(np.abs(Us)) == pytest.approx(umax, abs=1e-9) or np.min(Xs[1:, 1]) == pytest.approx(vmin)
    assert np.max(np.abs(w_dn - w_ref)) < AGREE_SMALL


def test_motorcycle_rti_steps_dense_equal_sparse_qp():
    """Five successive RTI steps of the tracking NMPC (circle, 0.3 m off, N = 15): DAQP hot-started
    on the condensed QP against qpOASES on the sparse QP at the same linearization points."""
    pred = motorcycle(tire="smooth")
    ref = circle_trajectory(40.0, 12.0)
    base = NMPCOptions(horizon=15, init_iterations=5, codegen=False)
    a = NMPCTracking(pred, ref, NMPCOptions(**{**base.__dict__, "qpsol": "qpoases"}))
    b = NMPCTracking(pred, ref, NMPCOptions(**{**base.__dict__, "qpsol": "daqp-condensed"}))
    assert b.problem.dense is not None and b.problem.dense.nc > 0 and b.problem.dense.stagewise
    x0 = steady_turn(pred, 12.0, pred.p_default[pred.p.index("l")] / 40.0).state.copy()
    a.reset(0.0, x0)
    x1 = x0.copy()
    x1[1] += 0.3
    w = a._w.copy()
    p = a._problem_parameters(0.0, x1, w)
    b.problem.reset_warm_start()
    for _ in range(5):
        w_a, st_a = a.problem.rti_step(w, p)
        w_b, st_b = b.problem.rti_step(w, p)
        assert st_a["success"] and st_b["success"], (st_a["status"], st_b["status"])
        assert np.max(np.abs(w_b - w_a)) < AGREE
        w = w_a


def test_linear_model_first_move_equals_the_discrete_lqr():
    """Unconstrained LQ through DAQP on the condensed QP: the first move is -K x0 of scipy's DARE (1e-6)."""
    dt, sub = 0.1, 2
    Ad, Bd = _rk4_matrices(A3, B3, dt, sub)
    P = scipy.linalg.solve_discrete_are(Ad, Bd, np.diag(Q3 * dt), np.diag(R3 * dt))
    K = np.linalg.solve(np.diag(R3 * dt) + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    Lt = ca.DM(np.linalg.cholesky(P).T)
    problem = NMPCProblem(stage={"x0": Q3[0], "x1": Q3[1], "x2": Q3[2], "u0": R3[0], "u1": R3[1]},
                          terminal={"cost_to_go": 1.0},
                          residuals={"cost_to_go": lambda v: ca.mtimes(Lt, ca.vertcat(v["x0"], v["x1"], v["x2"]))})
    c = NMPC(_linear_model(A3, B3), problem, NMPCOptions(horizon=12, dt=dt, substeps=sub, qpsol="daqp-condensed",
                                                         regularization=0.0, codegen=False))
    assert c.problem.dense is not None
    x0 = np.array([0.3, -0.2, 0.5])
    u, info = c.step(0.0, x0)
    assert info["success"], info["status"]
    np.testing.assert_allclose(u, -K @ x0, rtol=0, atol=1e-6)


@pytest.mark.parametrize("weight", [1.0, 1e4])  # the soft bound exceeded; nearly held
def test_soft_bound_plan_equals_the_sparse_formulation(weight):
    """A soft output bound (slack inputs, path rows): the converged plans of the condensed QP (DAQP)
    and of the sparse QP (qpOASES) are the same problem's, so they agree to the Gauss-Newton
    iteration's convergence (the RTI initial iterations, `init_iterations`, end below 1e-10)."""
    model = _pendulum()
    plans = {}
    for qpsol in ("qpoases", "daqp-condensed"):
        prob = NMPCProblem(stage={"theta": 10.0, "torque": 1e-3}, terminal={"theta": 10.0},
                           soft_bounds={"omega": (-1.0, 1.0, weight)}, bounds={"torque": (-8.0, 8.0)})
        c = NMPC(model, prob, NMPCOptions(horizon=20, dt=0.05, qpsol=qpsol, regularization=0.0, codegen=False,
                                          init_iterations=30))
        c.set_reference(theta=1.5)
        c.reset(0.0, np.zeros(2))
        plans[qpsol] = c.plan()
    (Xa, Ua), (Xb, Ub) = plans.values()
    if weight == 1.0:
        assert np.max(np.abs(Xa[1:-1, 1])) > 1.1  # the bound is exceeded: the slacks are active
    assert np.all(Ub[:, 1] >= -1e-9)  # the slack is >= 0
    np.testing.assert_allclose(Xb, Xa, rtol=0, atol=1e-7)
    np.testing.assert_allclose(Ub, Ua, rtol=0, atol=1e-7)


def test_daqp_condensed_needs_structured_qp_data():
    with pytest.raises(ConfigError, match="qp_data"):
        NMPCOptions(qpsol="daqp-condensed", qp_data="monolithic")
    with pytest.raises(ConfigError, match="daqp-condensed"):
        _double_integrator_monolithic()


def _double_integrator_monolithic():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    step = ca.Function("F", [x, u], [ca.mtimes(ca.DM(AD), x) + ca.mtimes(ca.DM(BD), u)])
    return MultipleShootingProblem(step, 2, 1, N, 1, lambda X, U, q: ca.vertcat(*X), mode="rti",
                                   qpsol="daqp-condensed", qp_data="monolithic")


def test_failed_dense_qp_is_a_failed_step():
    """An infeasible QP (the path row's bounds crossed) gives a failed step (None), not an exception."""
    dn = _double_integrator("daqp-condensed", umax=0.01)
    p = np.array([1.0, 9.9, 0.0])  # v = 9.9 with |u| <= 0.01: the path row u + v <= 5 cannot hold
    w = np.zeros(dn.nw)
    w[:2] = p[:2]
    w_new, st = dn.rti_step(w, p)
    assert w_new is None and not st["success"], st


def test_dense_hessian_not_positive_definite_falls_back_to_the_sparse_qp():
    """Strongly unstable predicted dynamics (x' = 60 x, one RK4 step of 0.1 s: x grows 1.6e3-fold per
    interval, 1e64 over N = 20) overflow the condensed Hessian's Cholesky factor (dpotrf fails; the
    sparse QP is well conditioned: each stage couples only neighbours).  The step must be the sparse
    QP's, solved by the problem's OSQP, flagged ``sparse_fallback``; against qpOASES on the same
    sparse QP within 1e-6 (OSQP with polishing at eps 1e-10: its solution is the exact active set's)."""
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    f = ca.Function("f", [x, u], [60.0 * x + u])
    h = 0.1
    k1 = f(x, u)
    k2 = f(x + h / 2 * k1, u)
    k3 = f(x + h / 2 * k2, u)
    k4 = f(x + h * k3, u)
    step = ca.Function("F", [x, u], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    n = 20

    def build(qpsol):
        return MultipleShootingProblem(step, 1, 1, n, 0, lambda X, U, q: ca.vertcat(*X, *[0.1 * v for v in U]),
                                       lbu=[-50.0], ubu=[50.0], mode="rti", qpsol=qpsol, qp_tolerance=1e-10,
                                       regularization=1e-3)
    dn, ref = build("daqp-condensed"), build("qpoases")
    p = np.array([0.5])
    w = np.zeros(dn.nw)
    w_ref, st_ref = ref.rti_step(w, p)
    w_dn, st_dn = dn.rti_step(w, p)
    assert st_ref["success"], st_ref["status"]
    assert st_dn["success"] and st_dn["sparse_fallback"], st_dn["status"]
    assert "dpotrf" in st_dn["status"]
    assert np.max(np.abs(w_dn - w_ref)) < 1e-6
