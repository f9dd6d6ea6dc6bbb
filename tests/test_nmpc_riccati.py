"""The RTI QP in OCP form for HPIPM (issue 16): the lifted QP against the original QP, and bad input.

Outside truth: the original (unlifted) QP solved by qrqp, CasADi's active-set solver, which ends on
the exact solution of its active set; and the discrete LQR gain (scipy's Riccati solution).
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

from singletrack.errors import ConfigError
from singletrack.models import motorcycle
from singletrack.models.ch2_motorcycle import steady_turn
from singletrack.mpc.nmpc import MultipleShootingProblem, NMPCOptions, NMPCTracking
from singletrack.ocp.paths import circle_trajectory

#: Through casadi's interface HPIPM gets every variable as a box, the free ones as +-1e8 (its
#: ``inf`` option); its complementarity residual then has a floor near 1e-8 (with res_m_max 1e-9 it
#: runs into the iteration cap even on the unconstrained double integrator), and that floor sets
#: the accuracy where bounds are active.
#: Without active bounds: "robust" mode (iterative refinement); measured distance to qpOASES'
#: active-set solution 5e-12 (LQR) / 8e-13 (with input rates); assert 1e-10.
FREE, AGREE_FREE = {"mode": "robust", "iter_max": 200}, 1e-10
#: With active bounds: complementarity 1e-8, measured distance 1.6e-7; assert 1e-6.
ACTIVE, AGREE_ACTIVE = {"mode": "speed", "res_m_max": 1e-8, "iter_max": 200}, 1e-6

DT, N = 0.1, 15
AD = np.array([[1.0, DT], [0.0, 1.0]])
BD = np.array([[0.5 * DT**2], [DT]])


def _double_integrator(qpsol, rate=0.0, umax=100.0, vmin=-10.0, hpipm_options=None, bad_coupling=False):
    """Double integrator, cost sum |x_k|_Q + |u_k|_R + rate |u_k - u_{k-1}|^2 + |x_N|_P (u_{-1} = q)."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    step = ca.Function("F", [x, u], [ca.mtimes(ca.DM(AD), x) + ca.mtimes(ca.DM(BD), u)])

    def residuals(X, U, q):
        r = [X[k] for k in range(N)] + [0.1 * U[k] for k in range(N)] + [3.0 * X[N]]
        r += [np.sqrt(rate) * (U[k] - (q if k == 0 else U[k - 1])) for k in range(N)]
        if bad_coupling:  # a row coupling stage 5 with stage 2's state: no OCP form
            r.append(X[5][0] - X[2][0])
        return ca.vertcat(*r)

    return MultipleShootingProblem(step, 2, 1, N, 1, residuals, lbu=[-umax], ubu=[umax],
                                   lbx=[-10.0, vmin], ubx=[10.0, 10.0], mode="rti", qpsol=qpsol,
                                   regularization=1e-3, qp_tolerance=1e-10, hpipm_options=hpipm_options)


@pytest.mark.parametrize(("umax", "vmin"), [(100.0, -10.0), (0.6, -0.47)])  # free; input and state bounds active
def test_lifted_qp_step_equals_the_original_qp(umax, vmin):
    """The lifted QP (v_k = u_{k-1} as a state) has the original QP's minimizer (`AGREE_FREE`, `AGREE_ACTIVE`).

    Reference: qpOASES (active set) on the original QP.  (qrqp is no reference here: on the
    constrained case it reported success on a point violating a state bound by 0.05.)
    """
    x0, p = np.array([1.0, -0.5]), np.array([1.0, -0.5, 0.3])
    ref = _double_integrator("qpoases", rate=2.0, umax=umax, vmin=vmin)
    hp = _double_integrator("hpipm", rate=2.0, umax=umax, vmin=vmin, hpipm_options=ACTIVE if umax < 1.0 else FREE)
    assert hp.lifted is not None and ref.lifted is None
    w_start = np.zeros(ref.nw)
    w_start[:2] = x0
    w_ref, st_ref = ref.rti_step(w_start, p)
    w_hp, st_hp = hp.rti_step(w_start, p)
    assert st_ref["success"] and st_hp["success"], (st_ref["status"], st_hp["status"])
    Xs, Us = ref.split(w_ref)
    assert np.all(np.abs(Us) <= umax + 1e-12) and np.all(Xs[1:, 1] >= vmin - 1e-12)  # the reference is feasible
    if umax < 1.0:  # the bounds are active somewhere (else the case would test nothing new)
        assert np.max(np.abs(Us)) == pytest.approx(umax, abs=1e-9) or np.min(Xs[1:, 1]) == pytest.approx(vmin)
    assert np.max(np.abs(w_hp - w_ref)) < (AGREE_ACTIVE if umax < 1.0 else AGREE_FREE)


def test_hpipm_first_move_is_the_lqr_gain():
    """Unconstrained linear problem, terminal weight = the Riccati solution P: u_0 = -K x_0 (1e-10)."""
    Q, Rw = np.eye(2), np.array([[0.01]])
    P = scipy.linalg.solve_discrete_are(AD, BD, Q, Rw)
    K = np.linalg.solve(Rw + BD.T @ P @ BD, BD.T @ P @ AD)
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    step = ca.Function("F", [x, u], [ca.mtimes(ca.DM(AD), x) + ca.mtimes(ca.DM(BD), u)])
    Lp = np.linalg.cholesky(P).T

    def residuals(X, U, q):
        return ca.vertcat(*X[:N], *[0.1 * U[k] for k in range(N)], ca.mtimes(ca.DM(Lp), X[N]))

    pb = MultipleShootingProblem(step, 2, 1, N, 0, residuals, lbu=[-100.0], ubu=[100.0], mode="rti",
                                 qpsol="hpipm", regularization=0.0, hpipm_options=FREE)
    x0 = np.array([1.0, -0.5])
    w, st = pb.rti_step(np.zeros(pb.nw), x0)
    assert st["success"], st["status"]
    # no bound active: HPIPM ends on the solution to rounding (`AGREE_FREE`)
    assert pb.split(w)[1][0, 0] == pytest.approx(float(-(K @ x0)[0]), abs=AGREE_FREE)


def test_motorcycle_rti_step_hpipm_equals_active_set_qp():
    """One RTI step of the tracking NMPC (circle, 0.3 m off, N = 15) with the default HPIPM options:
    HPIPM on the lifted QP against qpOASES on the original QP at the same linearization point.

    HPIPM stops at residuals 1e-6 (`HPIPM_DEFAULTS`), so its point is interior by about that
    complementarity gap: the objective excess is at most the gap times the number of bounds
    (~1e-6 x 2e2 active-or-near rows; asserted 1e-5), and the steps agree to 1e-3 (the accuracy
    class of OSQP's eps 1e-4 that the controller runs with).
    """
    pred = motorcycle(tire="smooth")
    ref = circle_trajectory(40.0, 12.0)
    base = NMPCOptions(horizon=15, init_iterations=5, codegen=False)
    a = NMPCTracking(pred, ref, replace(base, qpsol="qpoases"))
    b = NMPCTracking(pred, ref, replace(base, qpsol="hpipm"))
    x0 = steady_turn(pred, 12.0, pred.p_default[pred.p.index("l")] / 40.0).state.copy()
    a.reset(0.0, x0)
    x1 = x0.copy()
    x1[1] += 0.3
    w_start = a._w.copy()
    w_start[: x1.size] = x1
    p = a._problem_parameters(0.0, x1, w_start)
    wa, sa = a.problem.rti_step(w_start, p)
    wb, sb = b.problem.rti_step(w_start, p)
    assert sa["success"] and sb["success"], (sa["status"], sb["status"])
    assert np.max(np.abs(wa - w_start)) > 1e-2  # a real step
    H, g = (np.array(v) for v in a.problem.qp_data(w_start, p)[:2])

    def f(w):
        d = w - w_start
        return 0.5 * d @ H @ d + g.ravel() @ d
    assert abs(f(wb) - f(wa)) < 1e-5
    assert np.max(np.abs(wb - wa)) < 1e-3


def test_cross_stage_residual_is_refused_for_hpipm():
    with pytest.raises(ConfigError, match="couples stages"):
        _double_integrator("hpipm", rate=1.0, bad_coupling=True)
    _double_integrator("qrqp", rate=1.0, bad_coupling=True)  # the general QP solvers take it


@pytest.mark.parametrize("kw", [dict(qpsol="hpipm", qp_data="monolithic"), dict(hpipm_options=3),
                                dict(hpipm_options=(("mode",),))])
def test_bad_hpipm_options_raise(kw):
    with pytest.raises(ConfigError):
        NMPCOptions(**kw)


def test_hpipm_options_stay_hashable():
    o = NMPCOptions(qpsol="hpipm", hpipm_options={"mode": "balance"})
    assert o.hpipm_options == (("mode", "balance"),)
    hash(o)
