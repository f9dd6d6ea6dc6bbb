"""Generic EKF and the Ch.5 rider filter: Kalman filter equivalence, AD Jacobians, consistency."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from singletrack.analysis.rides import NoiseLevels, RideOptions, synthetic_ride
from singletrack.errors import ConfigError, ModelError
from singletrack.models import rider_ch5 as rc
from singletrack.models.core import Model
from singletrack.mpc import estimation as es

P = rc.ch5_params()


def _linear_model():
    """x' = A x + B u with outputs C x + D u (a damped oscillator with a drift state)."""
    x, u = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    A = ca.DM([[0, 1, 0], [-4, -0.4, 0.5], [0, 0, -0.1]])
    B = ca.DM([[0, 0], [1, 0], [0, 1]])
    C = ca.DM([[1, 0, 0], [0, 0, 1]])
    D = ca.DM([[0.1, 0], [0, 0]])
    y = C @ x + D @ u
    m = Model.from_casadi("lin", x, u, A @ x + B @ u, state_names=["a", "b", "c"], control_names=["u1", "u2"],
                          outputs={"y1": (y[0], "1"), "y2": (y[1], "1")})
    return m, np.array(A), np.array(B), np.array(C), np.array(D)


def _reference_kf(A, B, C, D, dt, Qc, Gsig, R, U, Y, x0, P0):
    """Textbook KF for x(k) = Ad x(k-1) + Bd u(k-1), Ad = I + dt A (the EKF's Euler map)."""
    Ad, Bd = np.eye(3) + dt * A, dt * B
    x, Pm = x0.copy(), P0.copy()
    xs = []
    for k in range(len(U)):
        if k:
            x = Ad @ x + Bd @ U[k - 1]
            Pm = Ad @ Pm @ Ad.T + Qc + Bd[:, :1] @ np.diag(Gsig) @ Bd[:, :1].T
        S = C @ Pm @ C.T + R
        K = Pm @ C.T @ np.linalg.inv(S)
        x = x + K @ (Y[k] - C @ x - D @ U[k])
        Pm = (np.eye(3) - K @ C) @ Pm
        xs.append((x.copy(), Pm.copy()))
    return xs


@pytest.mark.parametrize("joseph", [True, False])
def test_ekf_on_linear_system_equals_kalman_filter(joseph):
    m, A, B, C, D = _linear_model()
    dt, n = 0.05, 200
    rng = np.random.default_rng(1)
    U = rng.normal(size=(n, 2))
    Y = rng.normal(size=(n, 2))
    Qc = np.diag([1e-4, 2e-4, 1e-5])
    R = np.array([[0.04, 0.01], [0.01, 0.09]])
    x0, P0 = np.array([0.1, -0.2, 0.3]), np.diag([1.0, 0.5, 2.0])
    ekf = es.DiscreteEKF(m, dt, ["y1", "y2"], R, Q=Qc, input_noise={"u1": 0.3},
                         options=es.EKFOptions(joseph=joseph))
    res = ekf.run(U, Y, x0, P0)
    ref = _reference_kf(A, B, C, D, dt, Qc, [0.09], R, U, Y, x0, P0)
    # Joseph and standard forms are algebraically equal with the optimal gain; both equal the KF
    # up to rounding of 200 steps of 3x3 algebra.
    np.testing.assert_allclose(res.x, np.array([r[0] for r in ref]), atol=1e-10)
    np.testing.assert_allclose(res.P, np.array([r[1] for r in ref]), atol=1e-10)


@pytest.mark.parametrize("disc", ["euler", "heun"])
def test_fused_step_equals_predict_and_update(disc):
    m = rc.ekf_model(P, True)
    rng = np.random.default_rng(0)
    ekf = es.DiscreteEKF(m, 0.02, rc.EKF_OUTPUTS, np.diag([2.0, 3.0, 1e-4, 1e-3]), Q=np.eye(7) * 1e-8,
                         input_noise={"w_hx": 0.01, "w_bz": 0.02}, options=es.EKFOptions(discretization=disc))
    x0 = np.array([-0.3, 1.0, 0.4, -0.1, 0.001, -0.002, 0.003])
    P0 = np.diag([0.01] * 4 + [1e-5] * 3)
    u0, u1 = _inputs(rng), _inputs(rng)
    y = np.array([40.0, 150.0, -0.1, 0.0])
    xk, Pk, nu, nis = ekf.step_function(x0, P0, u0, u1, y, ekf.p)
    ekf.reset(x0, P0)
    ekf.predict(u0, u1)
    nu2, nis2 = ekf.update(y, u1)
    np.testing.assert_allclose(np.array(xk).ravel(), ekf.x, atol=1e-12)
    np.testing.assert_allclose(np.array(Pk), ekf.P, atol=1e-12)
    assert float(nis) == pytest.approx(nis2, rel=1e-10)


def _inputs(rng):
    u = np.zeros(13)
    u[0:6] = rng.normal(0, 0.3, 6)
    u[6:9] = [rng.normal(), rng.normal(), -9.0]
    u[9:12] = [rng.normal(), rng.normal(), -9.5]
    u[12] = 2.5
    return u


@pytest.mark.parametrize("bias,disc", [(True, "euler"), (False, "euler"), (True, "heun")])
def test_ad_jacobians_match_finite_differences(bias, disc):
    m = rc.ekf_model(P, bias)
    ekf = es.DiscreteEKF(m, 0.02, rc.EKF_OUTPUTS, np.eye(4), input_noise={"w_hx": 0.01},
                         options=es.EKFOptions(discretization=disc))
    rng = np.random.default_rng(4)
    for _ in range(5):
        x = np.array([rng.uniform(-0.4, 0.4), rng.uniform(0.7, 1.3), rng.uniform(-0.8, 0.8), rng.uniform(-0.3, 0.3)]
                     + ([0.002, -0.001, 0.003] if bias else []))
        u = _inputs(rng)
        xn, F, G = (np.array(a) for a in ekf.predict_function(x, u, u, ekf.p))
        h, H = (np.array(a) for a in ekf.measure_function(x, u, ekf.p))
        eps = 1e-6
        Ffd = np.zeros_like(F)
        Hfd = np.zeros_like(H)
        for j in range(m.nx):
            d = np.zeros(m.nx)
            d[j] = eps
            Ffd[:, j] = (np.array(ekf.predict_function(x + d, u, u, ekf.p)[0]) -
                         np.array(ekf.predict_function(x - d, u, u, ekf.p)[0])).ravel() / (2 * eps)
            Hfd[:, j] = (np.array(ekf.measure_function(x + d, u, ekf.p)[0]) -
                         np.array(ekf.measure_function(x - d, u, ekf.p)[0])).ravel() / (2 * eps)
        # Central differences: truncation eps^2 |f'''| ~ 1e-12 x O(1e3) N m, rounding
        # 1e-16 |h| / eps ~ 1e-16 * 300 / 1e-6 = 3e-8; tolerance 1e-5 relative to the entry scale.
        np.testing.assert_allclose(F, Ffd, atol=1e-7)
        np.testing.assert_allclose(H, Hfd, atol=1e-5 * max(1.0, np.abs(H).max()))
        du = np.zeros(m.nu)
        du[0] = eps
        Gfd = (np.array(ekf.predict_function(x, u + du, u + du, ekf.p)[0]) -
               np.array(ekf.predict_function(x, u - du, u - du, ekf.p)[0])).ravel() / (2 * eps)
        np.testing.assert_allclose(G[:, 0], Gfd, atol=1e-7)


def test_state_jacobian_matches_printed_5_19_where_the_print_is_right():
    """Bias columns of F_X (5.19): AD gives -f's rider-gyro map; the print's (1,7) sign differs."""
    m = rc.ekf_model(P, True)
    x, u = m.x.sym, m.u.sym
    FX = ca.Function("FX", [x, u, m.p.sym], [ca.jacobian(m.f(x, u, m.p.sym), x)])
    xv = np.array([-0.3, 0.9, 0.4, -0.1, 0.0, 0.0, 0.0])
    F = np.array(FX(xv, _inputs(np.random.default_rng(0)), m.p_default))
    th, ph = xv[1], xv[2]
    st, ct, sp, cp = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    printed_bias_cols = np.array([[0, -sp / st, cp / st], [0, -cp, sp], [-1, ct * sp / st, ct * cp / st]])
    expected = printed_bias_cols.copy()
    expected[0, 2] = -cp / st  # errata: (5.19) prints +c_phi/s_theta
    np.testing.assert_allclose(F[0:3, 4:7], expected, atol=1e-12)
    assert abs(F[0, 6] - printed_bias_cols[0, 2]) > 0.5  # the printed entry is wrong, not rounding
    np.testing.assert_allclose(F[3], 0.0, atol=1e-12)  # row 4 of (5.19): phi_b' = e_1 has no state dependence
    np.testing.assert_allclose(np.diag(F[4:, 4:]), -1 / P.assumptions.tau_b, rtol=1e-12)


def test_state_jacobian_equals_printed_5_19_with_recorded_corrections():
    """F_X of (5.19) by AD: rows 1-3, columns 1-4 as printed except s_phi_h -> s_phi_b in (1,4)
    and (2,4); the bias columns as printed except the sign of (1,7)."""
    m = rc.ekf_model(P, True)
    x, u, pp = m.x.sym, m.u.sym, m.p.sym
    FX = ca.Function("FX", [x, u, pp], [ca.jacobian(m.f(x, u, pp), x), m.f(x, u, pp)])
    rng = np.random.default_rng(11)
    s, c = np.sin, np.cos
    sa, cA = math.sin(P.alpha), math.cos(P.alpha)
    for _ in range(10):
        xv = np.r_[rng.uniform(-0.5, 0.5), rng.uniform(0.6, 1.3), rng.uniform(-1, 1), rng.uniform(-0.3, 0.3),
                   rng.normal(0, 0.01, 3)]
        uv = _inputs(rng)
        F, f = (np.array(a) for a in FX(xv, uv, m.p_default))
        ph, th, phi, pb = xv[:4]
        wh, wb = uv[0:3] - xv[4:7], uv[3:6]
        W = sa * wb[0] - cA * wb[2]
        dphi, dphih = f[2, 0], f[0, 0]
        printed = np.array([
            [c(th) * s(ph) * (-W) / (s(th) * c(pb)), (dphi - wh[0]) / s(th), (c(phi) * wh[1] - s(phi) * wh[2]) / s(th),
             s(pb) * c(th) * c(ph) * W / (c(pb) ** 2 * s(th))],  # printed s_phi_h in the numerator
            [c(ph) * W / c(pb), 0.0, -s(phi) * wh[1] - c(phi) * wh[2], s(pb) * s(ph) * W / c(pb) ** 2],  # idem
            [s(ph) * W / (c(pb) * s(th)), dphih / s(th), -c(th) * (c(phi) * wh[1] - s(phi) * wh[2]) / s(th),
             -s(pb) * c(ph) * W / (c(pb) ** 2 * s(th))]])
        np.testing.assert_allclose(F[:3, :4], printed, atol=1e-10)


def test_nees_and_chi2_band():
    rng = np.random.default_rng(0)
    Pm = np.array([[2.0, 0.3], [0.3, 1.0]])
    e = rng.multivariate_normal([0, 0], Pm, 4000)
    v = es.nees(e, np.repeat(Pm[None], 4000, 0))
    np.testing.assert_allclose(v, np.einsum("ni,ij,nj->n", e, np.linalg.inv(Pm), e), rtol=1e-12)
    lo, hi = es.chi2_band(2, 4000)
    assert lo < v.mean() < hi  # 95 % band; the draw is fixed by the seed
    lo1, hi1 = es.chi2_band(1, 1)
    assert lo1 == pytest.approx(0.000982, rel=1e-3) and hi1 == pytest.approx(5.024, rel=1e-3)  # chi2 tables


def _short(scenario="indoor-circle", style="mild", seed=0, duration=30.0):
    o = RideOptions(duration=duration)
    return synthetic_ride(scenario, style, seed, options=o), synthetic_ride(scenario, style, seed + 100, options=o)


def test_rider_filter_is_consistent_and_beats_strapdown_on_short_rides():
    means = []
    for seed in range(4):
        ds, cal = _short(seed=seed)
        ekf, res, x_sd, x_true = es.run_rider_filter(ds, cal, P)
        e = res.x - x_true
        means.append(es.nees(e, res.P).mean())
        rms = np.sqrt(np.mean(e[:, :4] ** 2, axis=0))
        rms_sd = np.sqrt(np.mean((x_sd - x_true[:, :4]) ** 2, axis=0))
        assert np.all(rms[:3] < rms_sd[:3])  # trunk angles: the rider gyro carries the bias
        # phi_b: the bicycle gyro has no random-walk bias (5.14); (5.13) pins it to ~0.1 deg.
        assert rms[3] < math.radians(0.2)
    # Consistency: E[NEES] = n_x = 7. The errors of the bias states are correlated over tens of
    # seconds, so 4 x 30 s hold few independent samples and the textbook chi^2 band would be
    # far too narrow; +-30 % of n_x is the a-priori consistency level of this short check (the
    # 20-run chi^2 band over 120 s is measured in bench/ekf.py).
    assert 0.7 * 7 < np.mean(means) < 1.3 * 7, means


def test_rider_filter_converges_from_30_deg_error():
    ds, cal = _short(duration=15.0)
    x0 = np.r_[ds.phi_h.values[0] + math.radians(30), ds.theta.values[0], ds.phi.values[0], ds.phi_b.values[0],
               np.zeros(3)]
    P0 = np.diag([math.radians(30) ** 2, math.radians(5) ** 2, math.radians(5) ** 2, math.radians(2) ** 2]
                 + [P.assumptions.sigma_b ** 2] * 3)
    _, res, _, x_true = es.run_rider_filter(ds, cal, P, x0=x0, P0=P0)
    err = np.degrees(np.abs(res.x[:, 0] - x_true[:, 0]))
    assert err[0] < 30  # the first update already moves it (phi_h is observed through gravity in (5.9))
    assert np.all(err[ds.time.values > 10.0] < 2.0)  # text: converges within ~6 s


def test_measurements_from_sensors_equal_truth_without_noise():
    quiet = NoiseLevels(gyro=0, gyro_offset=0, accel=0, speed=0, force=0, torque=0, load_cell=0, handlebar=0)
    ds = synthetic_ride("outdoor", "aggressive", 1, noise=quiet, options=RideOptions(duration=5.0))
    Y = es.rider_measurements(ds, P)
    c = np.cos(ds.phi_b.values - ds.phi_h.values)
    np.testing.assert_allclose(Y[:, 0], ds.tau_phi_h.values, atol=1e-8)
    np.testing.assert_allclose(Y[:, 1], ds.tau_theta.values * c, atol=1e-8)
    np.testing.assert_allclose(Y[:, 2], ds.phi_b.values, atol=1e-12)
    # And h(x_true, u) equals them up to the phi_b'' = 0 approximation of the text.
    m = rc.ekf_model(P, True)
    U = es.rider_inputs(ds)
    X = np.column_stack([ds[k].values for k in ("phi_h", "theta", "phi", "phi_b", "b_x", "b_y", "b_z")])
    n = len(U)
    out = m.output_function.map(n)(x=X.T, u=U.T, p=np.repeat(m.p_default[:, None], n, 1))
    np.testing.assert_allclose(np.array(out["ddpsi"]).ravel(), ds.ddpsi.values,
                               atol=P.p_z / P.p_x * np.abs(ds.ddphi_b.values).max() * 1.01)


def test_validation_errors():
    m, *_ = _linear_model()
    with pytest.raises(ConfigError, match="measurements"):
        es.DiscreteEKF(m, 0.1, ["nope"], np.eye(1))
    with pytest.raises(ConfigError, match="dt"):
        es.DiscreteEKF(m, -0.1, ["y1"], np.eye(1))
    with pytest.raises(ConfigError, match="positive"):
        es.DiscreteEKF(m, 0.1, ["y1"], -np.eye(1))
    with pytest.raises(ConfigError, match="input_noise"):
        es.DiscreteEKF(m, 0.1, ["y1"], np.eye(1), input_noise={"zz": 1.0})
    ekf = es.DiscreteEKF(m, 0.1, ["y1"], np.eye(1))
    with pytest.raises(ModelError, match="reset"):
        ekf.predict([0.0, 0.0])
    with pytest.raises(ConfigError, match="discretization"):
        es.EKFOptions(discretization="trapezoid")
    with pytest.raises(ConfigError, match="scenario"):
        synthetic_ride("moon", "mild")
    with pytest.raises(ConfigError, match="style"):
        synthetic_ride("outdoor", "wild")


def test_run_estimate_writes_results(tmp_path):
    from singletrack.analysis.estimate_report import run_estimate
    from singletrack.analysis.io import load_dataset, load_json

    m = run_estimate("indoor-circle", "mild", "off", tmp_path, seed=3, convergence_window_s=10.0,
                     ride_options=RideOptions(duration=20.0))
    for f in ("estimates.nc", "metrics.json", "fig_5_6.png", "fig_5_7.png", "fig_5_8.png", "fig_5_10.png"):
        assert (tmp_path / f).is_file()
    j = load_json(tmp_path / "metrics.json")
    assert set(j["rms_deg"]) == set(j["strapdown_rms_deg"]) == set(es.ANGLES)
    assert j["bias_model"] == "off" and j["nees_dof"] == 4
    assert isinstance(j["convergence_time_s"], float) and isinstance(j["nees_mean"], float)
    ds = load_dataset(tmp_path / "estimates.nc")
    assert ds.sizes["time"] == 20 * 50 + 1
    assert m["rms_deg"] == j["rms_deg"]
    with pytest.raises(ConfigError, match="bias_model"):
        run_estimate("indoor-circle", "mild", "maybe", None)
