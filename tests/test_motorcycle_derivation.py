"""The derived Ch.2 equations against the printed (2.17)-(2.19), and against a second method.

The printed equations are typed here, in the test, as the outside reference
(they are the dissertation's text, not our code).  Every difference between
them and the derivation must equal a term recorded in docs/errata.md
(entries E1-E4), evaluated at dense random points.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from singletrack.models.ch2_motorcycle import derive_equations
from singletrack.models.lagrange import generalized_forces, multiplier_equations

# Table 2.1 geometry; inertias set per test.
GEOMETRY = dict(m=274.2, l_b=0.81, l=1.37, l_t=0.15, h_b=0.62, xi=np.deg2rad(26.1), g=9.81, C_d=0.18)
POINT_MASS = dict(I_xx=0.0, I_yy=0.0, I_zz=0.0, I_xz=0.0, J_s=0.0)
RIGID = dict(I_xx=25.0, I_yy=70.0, I_zz=60.0, I_xz=3.0, J_s=0.5)

# Residuals are O(1..100) in SI units at the sampled points; 1e-10 absolute is
# ~1e-12 relative, far above double rounding of these short expressions and far
# below any missing physical term (the smallest recorded erratum is O(1e-2) here).
TOL = 1e-10


def _residual_function(values, eliminate_psi=True):
    eqs = derive_equations(eliminate_psi=eliminate_psi)
    P = eqs.params
    pvec = ca.vertcat(*[P[k] for k in values])
    f = ca.Function("E", [eqs.state, eqs.control, eqs.acc, eqs.forces, pvec],
                    [eqs.residual, eqs.mass_matrix, eqs.force_matrix])
    return f, np.array(list(values.values()))


def _sample(rng, n):
    """Random states, controls, accelerations, forces (the identities are algebraic)."""
    for _ in range(n):
        x = rng.normal(size=8)
        x[3] = rng.uniform(-1.2, 1.2)       # phi_b
        x[5] = rng.uniform(0.5, 40.0)       # v_rx
        x[6] = rng.uniform(-3, 3)           # v_ry
        x[7] = rng.uniform(-0.8, 0.8)       # sigma
        u = np.array([rng.normal(), 0.0, 0.0])
        a = rng.normal(size=3) * 3
        F = rng.normal(size=4) * 2000
        yield x, u, a, F


def _printed(x, u, a, F, p):
    """(2.17)-(2.19) as printed, all terms moved to the left, forces in the text's convention.

    The text's F_tx is braking-positive along the front wheel, F_ty the front
    lateral force, F_rx traction-positive, F_ry positive to the LEFT (see E4).
    """
    m, lb, l, lt, h, xi, g, Cd = (p[k] for k in ("m", "l_b", "l", "l_t", "h_b", "xi", "g", "C_d"))
    phi, dphi, vx, vy, s = x[3], x[4], x[5], x[6], x[7]
    w = u[0]
    c, sn = np.cos(phi), np.sin(phi)
    ddphi, dvx, dvy = a
    Ftx, Fty, Frx, Fry = F
    q = 1 - h * s * sn / l
    rt = np.sqrt(1 + s * s)
    e17 = (lb * h * s / l * c * dvx + h * c * dvy + h * h * ddphi + q * h * s * c / l * vx**2
           - g * (h * sn + lt * lb * np.cos(xi) / l * s * c) + lb * h / l * c * vx * w)
    e18 = ((q**2 + lb**2 * s**2 / l**2) * dvx + lb * s / l * dvy + lb * h * s / l * c * ddphi
           - 2 * q * h * s / l * c * dphi * vx - lb * h * s / l * sn * dphi**2
           + (-2 * q * h / l * sn * vx + 2 * lb**2 * s / l**2 * vx + lb / l * vy + lb * h / l * c * dphi) * w
           - Frx / m + (Ftx + s * Fty) / (m * rt) + Cd * vx**2 / m)
    e19 = lb * s / l * dvx + dvy + h * c * ddphi - h * sn * dphi**2 + lb * vx / l * w + Fry / m - (Fty - s * Ftx) / (m * rt)
    return np.array([e17, e18, e19])


def _errata(x, u, a, F_sae, p):
    """derived - printed, term by term, as recorded in docs/errata.md (E1-E3, E5), point-mass frame."""
    m, lb, l, h = p["m"], p["l_b"], p["l"], p["h_b"]
    phi, dphi, vx, vy, s = x[3], x[4], x[5], x[6], x[7]
    w = u[0]
    sn = np.sin(phi)
    q = 1 - h * s * sn / l
    psid = s * vx / l
    F_fx, F_fy = F_sae[0], F_sae[1]
    rt = np.sqrt(1 + s * s)
    # E1: (2.18) misses the curvature term of (2.13): the omega_sigma coefficient is
    #     -(h_b/l) s_phi q v_rx + (l_b^2 sigma / l^2) v_rx, not B_omega's.
    printed_w = -2 * q * h / l * sn * vx + 2 * lb**2 * s / l**2 * vx + lb / l * vy + lb * h / l * np.cos(phi) * dphi
    derived_w = -h / l * sn * q * vx + lb**2 * s / l**2 * vx
    # E2: (2.18) misses the rotating-frame term -psi_dot v_ry q (v_rx, v_ry are quasi-velocities).
    # E3: the front-force yaw moment through the constraint, sigma (sigma F_fx + F_fy)/sqrt(1+sigma^2), is missing.
    # E5: drag acts at B along i (the text applies C_d v_rx^2 at C2); through psi_dot = sigma v_rx/l
    #     its generalized force is C_d v_rx|v_rx| q, not C_d v_rx^2.
    drag = p["C_d"] * vx * abs(vx) * (q - 1) / m
    e_lon = (derived_w - printed_w) * w - psid * vy * q - s * (s * F_fx + F_fy) / (m * rt) + drag
    # E2: (2.19) misses the centripetal term psi_dot v_rx q = sigma v_rx^2 q / l.
    e_lat = psid * vx * q
    return np.array([0.0, e_lon, e_lat])


def _to_printed_forces(F_sae):
    """SAE forces on the vehicle -> the text's (F_tx braking-positive, F_ty, F_rx, F_ry leftward)."""
    F_fx, F_fy, F_rx, F_ry = F_sae
    return np.array([-F_fx, F_fy, F_rx, -F_ry])


def test_derived_equals_printed_up_to_recorded_errata():
    values = {**GEOMETRY, **POINT_MASS}
    f, pn = _residual_function(values)
    rng = np.random.default_rng(20140101)
    for x, u, a, F in _sample(rng, 500):
        derived = np.array(f(x, u, a, F, pn)[0]).ravel()
        printed = _printed(x, u, a, _to_printed_forces(F), values)
        np.testing.assert_allclose(derived - printed, _errata(x, u, a, F, values), rtol=0, atol=TOL)


def test_roll_equation_is_exactly_2_17_for_the_point_mass():
    values = {**GEOMETRY, **POINT_MASS}
    f, pn = _residual_function(values)
    rng = np.random.default_rng(7)
    for x, u, a, F in _sample(rng, 200):
        derived = float(f(x, u, a, F, pn)[0][0])
        assert derived == pytest.approx(_printed(x, u, a, _to_printed_forces(F), values)[0], abs=TOL)


def test_recorded_errata_are_not_vacuous():
    """Each recorded term is large at typical points, so the comparison above can fail."""
    values = {**GEOMETRY, **POINT_MASS}
    x = np.array([0, 0, 0, 0.3, 0.1, 15.0, 0.5, 0.1])
    u = np.array([0.05, 0, 0])
    F = np.array([-300.0, 800.0, 200.0, 600.0])
    e = _errata(x, u, np.zeros(3), F, values)
    assert abs(e[1]) > 0.1 and abs(e[2]) > 1.0  # m/s^2: as large as the accelerations themselves


def test_residual_is_yaw_invariant():
    values = {**GEOMETRY, **RIGID}
    f_psi, pn = _residual_function(values, eliminate_psi=False)
    rng = np.random.default_rng(3)
    for x, u, a, F in _sample(rng, 100):
        r0 = np.array(f_psi(x, u, a, F, pn)[0]).ravel()
        x2 = x.copy()
        x2[2] = rng.uniform(-np.pi, np.pi)
        x2[0:2] = rng.normal(size=2) * 100
        np.testing.assert_allclose(np.array(f_psi(x2, u, a, F, pn)[0]).ravel(), r0, atol=TOL)


def test_point_mass_frame_is_singular_upright_and_inertia_cures_it():
    """DESIGN.md: with no roll inertia, row 1 = h_b * row 3 of M at phi_b = 0."""
    for values, singular in (({**GEOMETRY, **POINT_MASS}, True), ({**GEOMETRY, **RIGID}, False)):
        f, pn = _residual_function(values)
        x = np.array([0, 0, 0, 0.0, 0, 12.0, 0, 0.2])
        M = np.array(f(x, np.zeros(3), np.zeros(3), np.zeros(4), pn)[1])
        if singular:
            np.testing.assert_allclose(M[0], values["h_b"] * M[2], atol=1e-14)
        else:
            # I_xx/m = 0.09 m^2 is the smallest pivot: cond(M) stays moderate.
            assert np.linalg.cond(M) < 1e3


def _multiplier_accelerations(values):
    """Accelerations by the Lagrange-multiplier method on q = (X, Y, psi, phi_b, sigma): a second derivation."""
    P = {k: ca.SX.sym(k) for k in values}
    m, l_b, l, l_t, h, xi = P["m"], P["l_b"], P["l"], P["l_t"], P["h_b"], P["xi"]
    q = ca.SX.sym("q", 5)
    qd = ca.SX.sym("qd", 5)
    qdd = ca.SX.sym("qdd", 5)
    X, Y, psi, phi, sigma = (q[i] for i in range(5))
    Xd, Yd, psid, phid, sigmad = (qd[i] for i in range(5))
    c, s = ca.cos(phi), ca.sin(phi)
    # Inertial CoM position, built independently of the body-frame velocity formula.
    e_x = ca.vertcat(ca.cos(psi), ca.sin(psi), 0)
    e_y = ca.vertcat(-ca.sin(psi), ca.cos(psi), 0)
    e_z = ca.vertcat(0, 0, 1)
    rB = ca.vertcat(X, Y, 0) + l_b * e_x + h * s * e_y - h * c * e_z
    vB = ca.jtimes(rB, q, qd)
    # Body angular velocity in body axes, from R = Rz(psi) Rx(phi): omega_hat = R^T Rdot.
    Rz = ca.blockcat([[ca.cos(psi), -ca.sin(psi), 0], [ca.sin(psi), ca.cos(psi), 0], [0, 0, 1]])
    Rx = ca.blockcat([[1, 0, 0], [0, c, -s], [0, s, c]])
    R = ca.mtimes(Rz, Rx)
    Rdot = ca.reshape(ca.jtimes(ca.reshape(R, 9, 1), q, qd), 3, 3)
    W = ca.mtimes(R.T, Rdot)
    omega = ca.vertcat(W[2, 1], W[0, 2], W[1, 0])
    I = ca.blockcat([[P["I_xx"], 0, -P["I_xz"]], [0, P["I_yy"], 0], [-P["I_xz"], 0, P["I_zz"]]])
    T = 0.5 * m * ca.dot(vB, vB) + 0.5 * ca.mtimes([omega.T, I, omega]) + 0.5 * P["J_s"] * (sigmad * c / ca.cos(xi)) ** 2
    V = m * P["g"] * (h * c - l_b * l_t * sigma * ca.cos(xi) / l * s)
    L = T - V
    # Forces: contact velocities in the plane, front heading tan(phi_g) = sigma.
    F = ca.SX.sym("F", 4)
    vC2 = ca.vertcat(Xd, Yd, 0)
    vC1 = ca.jtimes(ca.vertcat(X, Y, 0) + l * e_x, q, qd)
    root = ca.sqrt(1 + sigma**2)
    i_f = (e_x + sigma * e_y) / root
    j_f = (-sigma * e_x + e_y) / root
    drag = P["C_d"] * ca.dot(vC2, e_x) * ca.fabs(ca.dot(vC2, e_x))
    power = F[0] * ca.dot(vC1, i_f) + F[1] * ca.dot(vC1, j_f) + F[2] * ca.dot(vC2, e_x) + F[3] * ca.dot(vC2, e_y)
    Q = generalized_forces(power, qd) - drag * ca.jacobian(ca.dot(vB, e_x), qd).T
    # Constraints: psi_dot = sigma v_rx / l (2.4); sigma_dot = omega_sigma (driven, d/dt omega_sigma = 0 here).
    Wc = ca.vertcat(ca.horzcat(-sigma / l * ca.cos(psi), -sigma / l * ca.sin(psi), 1, 0, 0), ca.horzcat(0, 0, 0, 0, 1))
    K, b = multiplier_equations(L, q, qd, qdd, Wc, Q)
    sol = ca.solve(K, b)
    pvec = ca.vertcat(*[P[k] for k in values])
    return ca.Function("acc", [q, qd, F, pvec], [sol[:5]])


def test_bloch_method_equals_multiplier_method_with_inertia():
    """Two independent derivations give the same accelerations (full rigid frame, forces, drag)."""
    values = {**GEOMETRY, **RIGID}
    f, pn = _residual_function(values)
    acc_mult = _multiplier_accelerations(values)
    rng = np.random.default_rng(11)
    for x, u, _, F in _sample(rng, 200):
        x[2] = rng.uniform(-3, 3)
        # Bloch: solve M a = -(b + J_F F).
        R0, M, JF = (np.array(v) for v in f(x, u, np.zeros(3), F, pn))
        a_bloch = np.linalg.solve(M, -(R0.ravel()))
        psi, phi_dot, vx, vy, sigma = x[2], x[4], x[5], x[6], x[7]
        l = values["l"]
        Xd = np.cos(psi) * vx - np.sin(psi) * vy
        Yd = np.sin(psi) * vx + np.cos(psi) * vy
        qd = np.array([Xd, Yd, sigma * vx / l, phi_dot, u[0]])
        qv = np.array([x[0], x[1], psi, x[3], sigma])
        qdd = np.array(acc_mult(qv, qd, F, pn)).ravel()
        psid = qd[2]
        dvx = np.cos(psi) * qdd[0] + np.sin(psi) * qdd[1] + psid * vy
        dvy = -np.sin(psi) * qdd[0] + np.cos(psi) * qdd[1] - psid * vx
        # Accelerations up to ~50 m/s^2; both are LU solves of 3x3/7x7 systems with cond < 1e4.
        np.testing.assert_allclose(a_bloch, [qdd[3], dvx, dvy], rtol=1e-9, atol=1e-9)
