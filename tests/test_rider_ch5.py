"""Ch.5 sensor and trunk models: derivations against independent routes and the printed equations."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from singletrack.errors import ConfigError, ModelError
from singletrack.models import rider_ch5 as rc

P = rc.ch5_params()
PV = P.vector()
S = rc.kinematic_symbols()
RNG = np.random.default_rng(2014)
# Machine-precision agreement of two closed forms of the same quantity (a few hundred flops).
EXACT = 1e-9


def _random_state(rng, n=50):
    """Random (q, dq, ddq, v, dv) around riding conditions: theta near 55 deg, moderate rates."""
    for _ in range(n):
        q = np.array([rng.uniform(-0.6, 0.6), rng.uniform(0.5, 1.4), rng.uniform(-1, 1),
                      rng.uniform(-0.4, 0.4), rng.uniform(-3, 3)])
        yield q, rng.normal(size=5), rng.normal(size=5) * 2, rng.uniform(0.5, 6), rng.normal()


def _fun(*outs):
    return ca.Function("f", [S.q, S.dq, S.ddq, S.v, S.dv, S.p], list(outs))


def test_gyro_kinematics_invert_exactly_and_match_printed_5_3_5_4():
    wb = rc.gyro_bicycle(S.q[3], S.dq[3], S.dq[4], S.p)
    wh = rc.gyro_rider(S.q[0:3], S.dq[0:3], S.dq[4])
    dqb = rc.qb_dot(S.q[3], wb, S.p)
    dqh = rc.qh_dot(S.q[0:3], wh, dqb[1])
    printed = rc.printed_qh_dot(S.q[0:3], S.q[3], wh, wb, S.p)
    J, _ = rc._rider_gyro_parts(S.q[0:3])
    f = _fun(dqb, dqh, printed, ca.inv(J))
    Jf = ca.Function("J", [S.q], [J])
    for q, dq, ddq, v, dv in _random_state(RNG):
        b, h, pr, Jinv = (np.array(a) for a in f(q, dq, ddq, v, dv, PV))
        np.testing.assert_allclose(b.ravel(), dq[3:5], atol=EXACT)   # (5.3) inverts (5.1)
        np.testing.assert_allclose(h.ravel(), dq[0:3], atol=EXACT)   # (5.4) inverts (5.2)
        np.testing.assert_allclose(pr.ravel(), h.ravel(), atol=EXACT)  # printed (5.4) confirmed
        np.testing.assert_allclose(Jinv @ np.array(Jf(q)), np.eye(3), atol=EXACT)


def test_trunk_dynamics_equal_printed_F1_term_by_term():
    tau = rc.trunk_dynamics(S)
    printed = rc.printed_trunk_dynamics(S)
    cd, cp = rc.trunk_coefficients(tau, S), rc.trunk_coefficients(printed, S)
    coeffs = ca.Function("c", [S.q, S.p], [ca.horzcat(*[cd[k] - cp[k] for k in cd])])
    full = _fun(tau - printed)
    for q, dq, ddq, v, dv in _random_state(RNG, 30):
        assert np.max(np.abs(np.array(coeffs(q, PV)))) < EXACT
        assert np.max(np.abs(np.array(full(q, dq, ddq, v, dv, PV)))) < EXACT


def test_trunk_dynamics_equal_dalembert_newton_route():
    """Independent route: tau_i = (dH/dq_i) . m_h (a_H - g), a_H by the rotating-frame formula."""
    tau = rc.trunk_dynamics(S)
    p = rc._p(S.p)
    r_H = rc.seat_position(S) + p["h_h"] * rc.trunk_axis(S.q)
    a_H = rc._point_acceleration_R(r_H, S)
    J = ca.jacobian(r_H, S.q[0:2])  # psi-rotation of R does not move H relative to R
    tau_n = J.T @ (p["m_h"] * (a_H - rc._g_R(S.p)))
    f = _fun(tau - tau_n)
    for q, dq, ddq, v, dv in _random_state(RNG, 30):
        assert np.max(np.abs(np.array(f(q, dq, ddq, v, dv, PV)))) < EXACT


def test_trunk_dynamics_static_is_gravity_only_and_scales_with_mass():
    f = _fun(rc.trunk_dynamics(S))
    q = np.array([0.2, 1.0, 0.0, -0.1, 0.0])
    z = np.zeros(5)
    tau = np.array(f(q, z, z, 0.0, 0.0, PV)).ravel()
    m, hh, g = P.m_h, P.h_h, P.g
    np.testing.assert_allclose(tau, [-m * g * hh * math.sin(0.2) * math.sin(1.0),
                                     m * g * hh * math.cos(0.2) * math.cos(1.0)], rtol=EXACT)


def _ride_truth(dt=1e-3, t0=10.0, n=5):
    from singletrack.analysis.rides import ride_truth_function

    T = ride_truth_function("outdoor", "aggressive", np.random.default_rng(3))
    return T, [t0 + dt * k for k in range(n)], dt


@pytest.mark.parametrize("which", ["bicycle", "rider"])
def test_accelerometers_equal_finite_differences_of_ground_positions(which):
    """Specific force from double finite differences of the IMU position in the ground frame."""
    T, ts, dt = _ride_truth()
    p = rc._p(S.p)
    if which == "bicycle":
        r_R = rc.bicycle_imu_position(S)
        Rs = rc.Rx(S.q[3]) @ rc.Ry(p["alpha"])
        acc = rc.accel_bicycle(S)
    else:
        r_R = rc.seat_position(S) + p["h"] * rc.trunk_axis(S.q)
        Rs = rc.Rx(S.q[0]) @ rc.Ry(S.q[1]) @ rc.Rx(S.q[2])
        acc = rc.accel_rider(S)
    xy = ca.SX.sym("xy", 2)
    pos = ca.Function("pos", [S.q, xy, S.p], [ca.vertcat(xy, 0) + rc.Rz(S.q[4]) @ r_R])
    rot = ca.Function("rot", [S.q, S.p], [rc.Rz(S.q[4]) @ Rs])
    f = _fun(acc)
    for t in ts:
        pts = []
        for tk in (t - dt, t, t + dt):
            q, dq, ddq, v, dv, XY = T(tk)
            pts.append(np.array(pos(q, XY, PV)).ravel())
        a_N = (pts[0] - 2 * pts[1] + pts[2]) / dt**2
        q, dq, ddq, v, dv, XY = T(t)
        expect = np.array(rot(q, PV)).T @ (a_N - np.array([0, 0, P.g]))
        got = np.array(f(q, dq, ddq, v, dv, PV)).ravel()
        # Central difference: O(dt^2 x jerk-derivative) ~ 1e-6 x O(100) m/s^4 plus rounding
        # eps |p|/dt^2 ~ 2e-16 * 20 m / 1e-6 s^2 ~ 4e-3 m/s^2.
        np.testing.assert_allclose(got, expect, atol=2e-2)


def test_accelerometer_inverses_recover_the_accelerations():
    ab = rc.accel_bicycle(S)
    ah = rc.accel_rider(S)
    inv_b = rc.bicycle_accel_inverse(S, ab)
    inv_h = rc.rider_accel_inverse(S, ah)
    f = _fun(inv_b, inv_h)
    for q, dq, ddq, v, dv in _random_state(RNG, 20):
        ddq = ddq.copy()
        ddq[3] = 0.0  # the text's phi_b'' = 0, under which the inverses are exact
        b, h = (np.array(a).ravel() for a in f(q, dq, ddq, v, dv, PV))
        np.testing.assert_allclose(b, [dv, ddq[4]], atol=EXACT)
        np.testing.assert_allclose(h, ddq[0:2], atol=1e-8)  # 2x2 solve of O(1) conditioned rows


def test_printed_5_6_is_the_derivation_with_recorded_errata():
    """(5.6) = derived specific force with p_z -> -p_z, g -> -g, v psidot dropped, without the
    transport term psidot phidot_b e_y x r, and with s_alpha for c_alpha in a_bz phidot_b^2."""
    sv = S.v
    derived = ca.substitute(rc.accel_bicycle(S), sv, 0)
    printed = rc.printed_accel_bicycle(S.q[3], S.dq[3], S.ddq[3], S.dq[4], S.ddq[4], S.dv, S.p)
    p = rc._p(S.p)
    r_up = rc.Rx(S.q[3]) @ ca.vertcat(p["p_x"], 0, p["p_z"])
    transport = (rc.Rx(S.q[3]) @ rc.Ry(p["alpha"])).T @ ca.cross(S.dq[4] * S.dq[3] * ca.DM([0, 1, 0]), r_up)
    typo = ca.vertcat(0, 0, (ca.cos(p["alpha"]) - ca.sin(p["alpha"])) * p["p_z"] * S.dq[3] ** 2)
    f = _fun(derived, printed - typo + transport)
    flip = PV.copy()
    flip[rc.PARAM_NAMES.index("p_z")] *= -1
    flip[rc.PARAM_NAMES.index("g")] *= -1
    for q, dq, ddq, v, dv in _random_state(RNG, 30):
        d = np.array(f(q, dq, ddq, v, dv, flip)[0]).ravel()
        pr = np.array(_fun(printed - typo + transport)(q, dq, ddq, v, dv, PV)).ravel()
        np.testing.assert_allclose(d, pr, atol=EXACT)


def test_seat_sensor_models_invert_forces_torques_forces():
    n = 40
    rng = np.random.default_rng(5)
    R_h = np.column_stack([rng.normal(0, 50, n), rng.normal(0, 50, n), rng.uniform(300, 700, n)])
    M_h = rng.normal(0, 20, (n, 3))
    x_C, y_C = rng.uniform(-0.02, 0.12, n), rng.uniform(-0.02, 0.02, n)
    F_s, T_s = rc.sensor_from_seat_wrench(R_h, M_h, x_C, y_C, P)
    R2, M2 = rc.seat_wrench_from_sensor(F_s, T_s, x_C, y_C, P)
    np.testing.assert_allclose(R2, R_h, atol=1e-9)
    np.testing.assert_allclose(M2, M_h, atol=1e-9)
    # The rotation preserves the force magnitude; the torque transfer is r_c x R_h.
    np.testing.assert_allclose(np.linalg.norm(F_s, axis=1), np.linalg.norm(R_h, axis=1), rtol=1e-12)
    Pc = rc.load_cells_from_cop(x_C, y_C, R_h[:, 2], P)
    x2, y2 = rc.center_of_pressure(Pc, P)
    np.testing.assert_allclose(np.c_[x2, y2], np.c_[x_C, y_C], atol=1e-12)
    np.testing.assert_allclose(Pc.sum(axis=1), R_h[:, 2], rtol=1e-12)
    t1, t2 = rng.normal(0, 50, n), rng.normal(100, 30, n)
    F_hx, F_hz = rng.normal(15, 5, n), rng.normal(40, 5, n)
    M_x, M_y = rc.seat_moments_from_torques(t1, t2, R_h[:, 2], x_C, y_C, F_hx, F_hz, P)
    e1, e2 = rc.torque_estimates(R_h, np.c_[M_x, M_y, M_h[:, 2]], x_C, y_C, F_hx, F_hz, P)
    np.testing.assert_allclose(np.c_[e1, e2], np.c_[t1, t2], atol=1e-9)


def test_roll_from_seat_force_and_cop_validation():
    phi = np.array([-0.3, 0.0, 0.2])
    R = np.c_[np.zeros(3), 600 * np.tan(phi), 600 * np.ones(3)]
    np.testing.assert_allclose(rc.roll_from_seat_force(R), phi, atol=1e-14)
    with pytest.raises(ModelError, match="load-cell sum"):
        rc.center_of_pressure([[1.0, -2.0, 0.5]], P)


def test_level_shoulder_is_vertical_component_of_shoulder_axis():
    f = ca.Function("s", [S.q], [rc.level_shoulder(S.q) - (rc.Rx(S.q[0]) @ rc.Ry(S.q[1]) @ rc.Rx(S.q[2]))[2, 1]])
    for q, *_ in _random_state(RNG, 20):
        assert abs(float(f(q))) < EXACT


def test_parameters_sources_and_validation():
    assert P.m_h == 65.0 and P.h_h == 0.47  # Table 6.1
    assert P.alpha == pytest.approx(math.radians(10))  # Table 5.1
    assert PV.shape == (len(rc.PARAM_NAMES),)
    with pytest.raises(ConfigError, match="h"):
        rc.Ch5Assumptions(h=-1.0)
    with pytest.raises(ConfigError, match="m_h"):
        rc.Ch5Params(P.sensing, -1.0, 0.47)


def test_output_jacobian_matches_printed_5_20_where_the_print_is_right():
    """dtau/dq at fixed rates, phi_b'' = 0 (as the print): H11, H12, H21, H22 confirmed; H14 is
    d tau_phi_h / d phidot_b (wrong variable); H24's psidot^2 term needs h_s c_phi_b for h_h s_phi_b."""
    tau = ca.substitute(rc.trunk_dynamics(S), S.ddq[3], 0)
    Jq = ca.jacobian(tau, S.q)
    pr = rc.printed_output_jacobian(S)
    p = rc._p(S.p)
    mh, hh, hs = p["m_h"], p["h_h"], p["h_s"]
    ph, th, pb, dps = S.q[0], S.q[1], S.q[3], S.dq[4]
    h24_fix = (mh * hh * hh * ca.sin(pb) - mh * hs * hh * ca.cos(pb)) * ca.sin(ph) * ca.cos(th) * dps**2
    diffs = ca.vertcat(Jq[0, 0] - pr["H11"], Jq[0, 1] - pr["H12"], Jq[1, 0] - pr["H21"], Jq[1, 1] - pr["H22"],
                       ca.jacobian(tau[0], S.dq[3]) - pr["H14"], Jq[1, 3] - (pr["H24"] + h24_fix),
                       Jq[0, 2], Jq[1, 2])  # the spin phi does not enter (5.9): H13 = H23 = 0
    f = _fun(diffs)
    wrong = _fun(Jq[0, 3] - pr["H14"])
    for q, dq, ddq, v, dv in _random_state(RNG, 30):
        assert np.max(np.abs(np.array(f(q, dq, ddq, v, dv, PV)))) < EXACT
    q, dq, ddq, v, dv = next(_random_state(np.random.default_rng(9), 1))
    assert abs(float(wrong(q, dq, ddq, v, dv, PV))) > 0.1  # printed H14 is not dtau/dphi_b


def test_printed_5_7_solves_printed_5_6_with_zero_roll_acceleration():
    """(5.7) is the a_by row of (5.6) solved for psi'' with phi_b'' = 0 (consistent as printed)."""
    p = rc._p(S.p)
    a = rc.printed_accel_bicycle(S.q[3], S.dq[3], 0, S.dq[4], S.ddq[4], S.dv, S.p)
    sb, cb = ca.sin(S.q[3]), ca.cos(S.q[3])
    px, pz, g = p["p_x"], p["p_z"], p["g"]
    psi_dd = a[1] / (px * cb) - sb * pz / px * S.dq[4] ** 2 - sb / cb * S.dq[4] * S.dq[3] - sb * g / (cb * px)
    f = _fun(psi_dd - S.ddq[4])
    for q, dq, ddq, v, dv in _random_state(RNG, 20):
        assert abs(float(f(q, dq, ddq, v, dv, PV))) < EXACT
