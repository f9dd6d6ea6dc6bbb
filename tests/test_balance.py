"""Ch.3/Ch.6 balance models and controllers against conservation laws and designed dynamics."""

import math

import casadi as ca
import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.models.gyro_bicycle import gyro_bicycle
from singletrack.models.rider_bicycle import printed_f1, rider_bicycle
from singletrack.models.stationary_bicycle import phi_b_max_static, stationary_bicycle
from singletrack.mpc.balance import HSMCOptions, HierarchicalSMC, SlidingModeSteering
from singletrack.mpc.ndob import DisturbanceObserver, NDOBOptions
from singletrack.mpc.simulate import Disturbance, simulate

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
        q = m.metadata["params"]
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
