"""Ch.3/Ch.6 balance models and controllers against conservation laws and designed dynamics."""

import math

import casadi as ca
import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.models.gyro_bicycle import gyro_bicycle
from singletrack.models.rider_bicycle import printed_f1, rider_bicycle
from singletrack.models.stationary_bicycle import phi_b_max_static, stationary_bicycle
from singletrack.mpc.balance import HierarchicalSMC, HSMCOptions, SlidingModeSteering
from singletrack.mpc.ndob import DisturbanceObserver, NDOBOptions
from singletrack.mpc.simulation import Disturbance, simulate

RNG = np.random.default_rng(1)


def _lie(model, expr_name, x, u):
    """d(output)/dt = grad(output) . f at (x, u), by CasADi AD."""
    xs = model.x.sym
    out = model.output_function(xs, model.u.sym, model.p.sym)[model.output_names.index(expr_name)]
    J = ca.Function("J", [xs, model.u.sym, model.p.sym], [ca.jacobian(out, xs) @ model.f(xs, model.u.sym, model.p.sym)])
    return float(J(x, u, model.p_default))


def test_stationary_bicycle_conserves_energy_for_frozen_steering():
    m = stationary_bicycle(form="exact")
    phi_g = 0.3
    A, B = (float(v) for v in (m.rhs([math.pi / 2, 0], [phi_g])[1], m.rhs([0, 0], [phi_g])[1]))  # A sin + B cos
    F = m.integrator([0, 2.0])
    x0 = np.array([0.01, 0.0])
    x1 = np.array(F(x0=x0, p=np.r_[phi_g, m.p_default])["xf"]).ravel()
    E = lambda x: 0.5 * x[1] ** 2 + A * math.cos(x[0]) - B * math.sin(x[0])
    assert abs(E(x1) - E(x0)) < 1e-7  # CVODES at 1e-10 tolerances over 2 s


def test_mirror_symmetry_of_all_models():
    for m in (stationary_bicycle(), gyro_bicycle(form="torque"), gyro_bicycle(), rider_bicycle()):
        x, u = RNG.normal(size=m.nx) * 0.3, RNG.normal(size=m.nu) * 0.3
        S = m.mirror
        assert np.allclose(m.rhs(S.state(x), S.control(u)), S.state(m.rhs(x, u)), atol=1e-12)  # exact odd symmetry


def test_static_limit_3_7_is_not_4_deg():
    # (3.7) with Table 3.1 and beta_g = pi/3: atan(0.27*0.06*cos20/(0.64*1.1)*pi/3) by hand = 1.297 deg
    assert math.degrees(phi_b_max_static()) == pytest.approx(1.297, abs=1e-3)  # hand value to 4 digits


@pytest.mark.parametrize("form", ["velocity", "torque"])
def test_gyro_roll_momentum_obeys_3_19(form):
    m = gyro_bicycle(form=form)
    q = dict(zip(m.parameter_names, m.p_default))
    for _ in range(5):
        x = RNG.normal(size=m.nx) * np.r_[0.1, 0.2, 0.5, 0.5][: m.nx]
        u = RNG.normal(size=1)
        lhs = _lie(m, "p_x", x, u) if form == "velocity" else None
        if form == "torque":
            # p_x depends on dphi_w only through s_w; d/dt via the chain rule in the Lie derivative
            lhs = _lie(m, "p_x", x, u)
        assert lhs == pytest.approx(q["m"] * q["g"] * q["h_b"] * math.sin(x[0]), rel=1e-9)  # identity, rounding only


def test_rider_bicycle_energy_and_printed_terms():
    m = rider_bicycle()
    for _ in range(5):
        x = RNG.normal(size=4) * 0.3
        assert abs(_lie(m, "energy", x, [0.0, 0.0])) < 1e-9  # Lagrangian system without inputs: dE/dt = 0
        out = m.outputs(x, [0.0, 0.0])
        q = m.info.params
        M, s13, c13 = q.m + q.m_h, math.sin(x[0] - x[2]), math.cos(x[0] - x[2])
        Mx = q.m + q.m_h * s13**2
        f2 = ((math.sin(x[2]) - math.sin(x[0]) * c13) * M * q.g * q.h_b
              + (M * q.h_b * x[1] ** 2 + q.m_h * q.h_h * x[3] ** 2 * c13) * q.h_b * s13) / (Mx * q.h_b * q.h_h)
        assert out["f2"] == pytest.approx(f2, rel=1e-10)  # (6.4) as printed
        assert out["b2w"] == pytest.approx(M / (q.m_h * Mx * q.h_h**2), rel=1e-10)
    x = [0.0, 0.5, 0.0, 0.0]
    x = [0.2, 0.5, 0.0, 0.8]
    assert abs(m.outputs(x, [0, 0])["f1"] - printed_f1(x)) > 1e-3  # the printed extra h_h factor matters


def test_smc_on_exact_model_matches_designed_closed_loop_3_10():
    m = stationary_bicycle(form="exact")
    ctrl = SlidingModeSteering(m)
    phi0 = math.radians(0.3)
    ds = simulate(m, ctrl, [phi0, 0.0], 3.0, 1e-3)
    K, lam = 20.0, 1.0
    # (3.10): phidd = -K/lam phi - (1/lam + K) phid, roots -K and -1/lam (lam=1: -20, -1)
    r1, r2 = -K, -1 / lam
    c2 = phi0 * r1 / (r1 - r2)
    c1 = phi0 - c2
    t = ds.time.values
    ref = c1 * np.exp(r1 * t) + c2 * np.exp(r2 * t)
    assert not ds.info_saturated.values.any()
    # alpha(phi_g) in (3.5) vs 0.05 in (3.8) changes f1 by < 0.05*R_t*l_b/(l*h_b) = 0.6 %; its effect
    # on phi is bounded by 1 % of phi0 (RK4 error at 1 ms is ~1e-10)
    assert np.max(np.abs(ds.phi_b.values - ref)) < 0.01 * phi0


def test_ndob_constant_disturbance_converges_at_rate_6_7():
    m = rider_bicycle()
    ctrl = HierarchicalSMC(m, HSMCOptions(gamma=3.0, switching=False))
    ds = simulate(m, ctrl, [0.05, 0, 0.02, 0], 4.0, 1e-3, disturbance=Disturbance(control=lambda t, x: np.array([0, 3.0])))
    assert str(ds.attrs["termination"]) == "completed"
    err = 3.0 - ds.info_d_hat.values
    b1w = ds.b1w.values[: err.size]
    beta = -3.0 * b1w
    t = ds.control_time.values
    i0, i1 = 200, 2000
    predicted = err[i0] * math.exp(-np.trapezoid(beta[i0:i1], t[i0:i1]))
    assert err[i1] == pytest.approx(predicted, rel=0.05)  # 1 ms sample-and-hold lag on u and x in (6.6)


def test_ndob_rejects_diverging_gamma():
    with pytest.raises(ConfigError, match="gamma"):
        HierarchicalSMC(rider_bicycle(), HSMCOptions(gamma=-3.0))
    with pytest.raises(ConfigError, match="gamma"):
        DisturbanceObserver(NDOBOptions(-10.0), -0.43)
    with pytest.raises(ConfigError):
        stationary_bicycle(form="approximate")


def _gyro_run(form, options, t_final=60.0):
    from singletrack.mpc.balance import GyroEnergyShaping

    m = gyro_bicycle(form=form)
    c = GyroEnergyShaping(m, options)
    x = ca.SX.sym("x", 3)
    grid = np.arange(0, t_final + 1e-9, 0.01)
    F = ca.integrator("F", "cvodes", {"x": x, "ode": m.f(x, c.law(x), m.p_default)}, 0, grid[1:],
                      {"abstol": 1e-10, "reltol": 1e-8, "max_num_steps": 100000})
    x0 = [math.radians(3.0), 0.0, 0.0]
    X = np.vstack([x0, np.array(F(x0=x0)["xf"]).T])
    return c, grid, X


def test_gyro_orbit_converges_to_target_amplitude_on_3_20():
    from singletrack.mpc.balance import GyroOptions

    c, t, X = _gyro_run("simplified", GyroOptions())
    peak = math.degrees(np.max(np.abs(X[t > 50, 0])))
    # on (3.20) the design is exact: the roll peaks of the last 10 s sit on the 2 deg orbit (3.21); 0.01 deg
    # is the CVODES tolerance and the 10 ms sampling of the peak (x2 * dt = 0.04 deg/s * 0.01 s)
    assert peak == pytest.approx(2.0, abs=0.01)
    assert float(c._V(X[-1])) < 1e-3 * float(c._V(X[0]))  # V of Sec. 3.3.3 went to ~0
    assert c.loop_rates(math.radians(3.0))["ratio"] < 1.0  # the time-scale argument behind k1 = 0.01


def test_gyro_k1_one_is_the_slow_regime_predicted_by_loop_rates():
    from singletrack.mpc.balance import GyroOptions

    c, t, X = _gyro_run("simplified", GyroOptions(k1=1.0))
    rates = c.loop_rates(math.radians(3.0))
    assert rates["ratio"] > 50  # the w-loop is much faster than the energy loop
    # so V hardly decreases in 60 s (it does decrease: (3.25) holds on (3.20) without clipping)
    V = [float(c._V(x)) for x in X[:: 1000]]
    assert np.all(np.diff(V) <= 1e-12) and V[-1] > 0.8 * V[0]


def test_gyro_on_full_model_balances_within_2_to_3_deg():
    from singletrack.mpc.balance import GyroOptions

    _, t, X = _gyro_run("velocity", GyroOptions())
    peak = math.degrees(np.max(np.abs(X[t > 50, 0])))
    # (3.14)-(3.15) differ from (3.20) by I_s vs m h_b^2 (12 %): the orbit settles off target, inside the
    # "2-3 degs" the text reports for the experiment
    assert 2.0 < peak < 3.0
    assert np.max(np.abs(X[:, 2])) < math.sin(math.radians(60))  # pivot limit (3.16) never reached


def test_hsmc_symbolic_law_equals_runtime_step():
    m = rider_bicycle()
    for gamma in (3.0, None):
        c = HierarchicalSMC(m, HSMCOptions(gamma=gamma, switching=True))
        for _ in range(5):
            x = RNG.normal(size=4) * 0.2
            c.reset(0.0, x)  # d_hat = 0 at the first step
            assert float(c.law(ca.DM(x))) == pytest.approx(c.step(0.0, x)[0][0], rel=1e-12)  # same formula


def test_hsmc_sliding_dynamics_stable_for_plus_lam0_unstable_for_minus():
    c = HierarchicalSMC(rider_bicycle(), HSMCOptions(gamma=None, switching=False))
    ev_p, ev_m = c.sliding_eigenvalues(), c.sliding_eigenvalues(-0.4)
    # the reaching mode of S is exactly -K (Sdot = -K S by (6.10) without the NDOB term)
    assert np.min(np.abs(ev_p + 25.0)) < 1e-9 and np.min(np.abs(ev_m + 25.0)) < 1e-9
    assert np.max(ev_p.real) < 0 < np.max(ev_m.real)


def test_switching_lambda_6_13_chatters_on_s2_and_the_bicycle_falls():
    # with (6.13), lambda s1 s2 >= 0 and S = 0 imply s1 = s2 = 0, so S = 0 cannot be reached by sliding;
    # the loop chatters on s2 = 0, where the input holds the rider's surface and the bicycle roll is free
    m = rider_bicycle()
    c = HierarchicalSMC(m, HSMCOptions(gamma=3.0, switching=True))
    ds = simulate(m, c, [0.21, 0, 0.087, 0], 0.6, 1e-3)
    x = np.c_[ds.phi_b.values, ds.dphi_b.values, ds.phi_h.values, ds.dphi_h.values]
    s1, s2 = 0.4 * x[:, 0] + x[:, 1], x[:, 2] + x[:, 3]
    lam = ds.info_lam.values
    late = ds.time.values > 0.1
    assert np.count_nonzero(np.diff(lam[-100:])) > 30  # > 30 switches in the last 100 samples (0.1 s)
    # held on s2 = 0 up to the chatter of the 1 ms sample-and-hold loop (max |s2| is 0.04 here) ...
    assert np.sqrt(np.mean(s2[late] ** 2)) < 0.05 * np.sqrt(np.mean(s1[late] ** 2))
    assert abs(s1[-1]) > 2 * abs(s1[0]) and x[-1, 0] > x[0, 0]  # ... while s1 grows and the roll increases


def test_constant_rider_torque_equilibrium_is_not_upright():
    m = rider_bicycle()
    c = HierarchicalSMC(m, HSMCOptions(gamma=3.0, switching=False))
    xe = c.equilibrium(3.0)
    ds = simulate(m, c, [0.21, 0, 0.087, 0], 20.0, 2e-3, disturbance=Disturbance(control=lambda t, x: np.array([0, 3.0])))
    xf = np.array([ds[k].values[-1] for k in ("phi_b", "dphi_b", "phi_h", "dphi_h")])
    # statics of (6.3) + S = 0: phi_h = asin(-tau_h/(m_h g h_h)) = -0.574 deg, phi_b = 3.585 deg; the slowest
    # closed-loop mode is -0.41 /s, exp(-0.41*20) = 3e-4 of the initial 12 deg: 0.02 deg
    assert np.degrees(np.abs(xf[[0, 2]] - xe[[0, 2]])).max() < 0.02
