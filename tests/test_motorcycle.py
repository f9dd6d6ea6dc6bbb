"""The assembled Ch.2 motorcycle Model: symmetry, energy, steady turns, loads, low speed, bad input."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq, fsolve

from singletrack.errors import ConfigError, ModelError
from singletrack.models import tires
from singletrack.models.ch2_motorcycle import (
    MotorcycleOptions,
    derive_equations,
    motorcycle,
    motorcycle_state,
    split_braking_traction,
)
from singletrack.models.core import IntegratorOptions
from singletrack.models.params import load_params

PARAMS = load_params("motorcycle")
MODELS = {kind: motorcycle(tire=kind) for kind in ("piecewise", "smooth", "coupled", "coupled_smooth")}
IDX = {n: i for i, n in enumerate(MODELS["piecewise"].state_names)}

finite = dict(allow_nan=False, allow_infinity=False)
states = st.tuples(
    st.floats(-100, 100, **finite), st.floats(-100, 100, **finite), st.floats(-4, 4, **finite),
    st.floats(-1.2, 1.2, **finite), st.floats(-3, 3, **finite), st.floats(-5, 60, **finite),
    st.floats(-5, 5, **finite), st.floats(-0.8, 0.8, **finite),
)
controls = st.tuples(st.floats(-2, 2, **finite), st.floats(-0.8, 0.8, **finite), st.floats(-0.8, 0.8, **finite))


@pytest.mark.parametrize("kind", sorted(MODELS))
@settings(max_examples=1000, deadline=None)
@given(x=states, u=controls)
def test_mirror_symmetry(kind, x, u):
    """f(Mx, Mu) = M f(x, u). Flipped: Y, psi, phi_b, dphi_b, v_ry, sigma, omega_sigma."""
    model = MODELS[kind]
    x, u = np.array(x), np.array(u)
    lhs = model.rhs(model.mirror.state(x), model.mirror.control(u))
    rhs = model.mirror.state(model.rhs(x, u))
    # Exact in real arithmetic; the expressions differ only by signs of odd terms, so the
    # mismatch is rounding: 1e-9 relative to the largest derivative.
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9 * (1 + np.abs(rhs).max()))


def test_mirror_flips_the_documented_variables():
    m = MODELS["piecewise"]
    flipped = {n for n, s in zip(m.state_names, m.mirror.state_sign) if s < 0}
    assert flipped == {"Y", "psi", "phi_b", "dphi_b", "v_ry", "sigma"}
    assert {n for n, s in zip(m.control_names, m.mirror.control_sign) if s < 0} == {"omega_sigma"}


def _bare_model(**overrides):
    """No tire forces, no drag: the constrained rigid frame under gravity only."""
    return motorcycle(dataclasses.replace(PARAMS, C_d=0.0, **overrides), tire="none")


def test_energy_rate_vanishes_pointwise():
    """dE/dt = grad(E) . f = 0 with omega_sigma = 0: the yaw constraint does no work."""
    model = _bare_model()
    x, u = model.x.sym, model.u.sym
    E = model.output_function(x, u, model.p.sym)[model.output_names.index("energy")]
    dE = ca.Function("dE", [x, u, model.p.sym], [ca.jtimes(E, x, model.f(x, u, model.p.sym))])
    rng = np.random.default_rng(5)
    for _ in range(300):
        xs = motorcycle_state(psi=rng.uniform(-3, 3), phi_b=rng.uniform(-1.2, 1.2), dphi_b=rng.normal(),
                              v_rx=rng.uniform(0, 40), v_ry=rng.normal(), sigma=rng.uniform(-0.8, 0.8))
        # E ~ 1e5 J and its terms ~1e5 W at these states; rounding is ~1e-10 of that.
        assert abs(float(dE(xs, [0, 0, 0], model.p_default))) < 1e-6


def test_energy_is_conserved_over_10_s():
    model = _bare_model()
    x0 = motorcycle_state(phi_b=0.2, dphi_b=0.1, v_rx=12.0, v_ry=0.3, sigma=0.05)
    t = np.linspace(0, 10, 201)
    integ = model.integrator(t, IntegratorOptions(method="cvodes", abstol=1e-13, reltol=1e-13))
    xs = np.array(integ(x0=x0, p=np.concatenate([[0, 0, 0], model.p_default]))["xf"]).T
    xs = np.vstack([x0, xs])
    E = model.outputs(xs, np.zeros(3))["energy"]
    drift = np.abs(E - E[0]).max() / abs(E[0])
    # Acceptance threshold of the issue; CVODES at 1e-13 gives ~1e-11.
    assert drift < 1e-8
    # Not a trivial trajectory: the frame falls through large roll and trades energy.
    kinetic_change = np.ptp(0.5 * PARAMS.m * xs[:, IDX["v_rx"]] ** 2)
    assert np.ptp(xs[:, IDX["phi_b"]]) > 1.0 and kinetic_change > 0.01 * abs(E[0])


def _roll_equilibrium_2_54(v, sigma, p):
    """Root of F_phi (2.54) with a_ry = 0, written from the text, plus the rigid-frame term (E6)."""
    psid = sigma * v / p.l

    def F(phi):
        printed = (p.g * (np.tan(phi) + p.l_b * p.l_t * psid * np.cos(p.xi) / (p.h_b * v))
                   - (1 - p.h_b * psid * np.sin(phi) / v) * psid * v)
        # The rigid frame adds (I_zz - I_yy) psi_dot^2 s c / m to the roll row (2.17) = -h_b c F_phi.
        return printed - (p.I_zz - p.I_yy) * psid**2 * np.sin(phi) / (p.m * p.h_b)

    return brentq(F, -1.4, 1.4, xtol=1e-15)


@pytest.mark.parametrize("inertia", ["I_yy=I_zz", "table"])
@pytest.mark.parametrize("v, sigma", [(8.0, 0.1), (12.0, 0.05), (25.0, -0.02)])
def test_steady_turn_matches_roll_equilibrium_2_54(inertia, v, sigma):
    params = PARAMS if inertia == "table" else dataclasses.replace(PARAMS, I_yy=PARAMS.I_zz)
    model = motorcycle(params, tire="piecewise")

    def residual(z):
        phi, v_ry, lam_rs = z
        x = motorcycle_state(phi_b=phi, v_rx=v, v_ry=v_ry, sigma=sigma)
        return model.rhs(x, [0.0, 0.0, lam_rs])[[IDX["dphi_b"], IDX["v_rx"], IDX["v_ry"]]]

    z, info, ok, msg = fsolve(residual, [np.arctan(sigma * v**2 / (params.l * params.g)), 0.0, -0.005],
                              full_output=True, xtol=1e-13)
    # The equilibrium is certified by its residual (fsolve may stop at "no further improvement").
    assert np.abs(residual(z)).max() < 1e-9, msg
    expected = _roll_equilibrium_2_54(v, sigma, params)
    # fsolve converged to 1e-14 in z; 1e-10 rad leaves room for the conditioning of the 3x3 system.
    assert z[0] == pytest.approx(expected, abs=1e-10)


def test_loads_close_the_acceleration_loop_exactly():
    """Forces computed from the reported loads reproduce the accelerations (2.31) + App. B, no iteration."""
    model = MODELS["piecewise"]
    eqs = derive_equations()
    names = [k for k in eqs.params]
    f = ca.Function("E", [eqs.state, eqs.control, eqs.acc, eqs.forces, ca.vertcat(*[eqs.params[k] for k in names])],
                    [eqs.residual])
    pn = [getattr(PARAMS, k) for k in names]
    rng = np.random.default_rng(2)
    for _ in range(50):
        x = motorcycle_state(phi_b=rng.uniform(-0.8, 0.8), dphi_b=rng.normal(), v_rx=rng.uniform(3, 40),
                             v_ry=rng.normal() * 0.3, sigma=rng.uniform(-0.3, 0.3))
        u = np.array([rng.normal() * 0.2, rng.uniform(0, 0.2), rng.uniform(-0.2, 0.2)])
        out = model.outputs(x, u)
        acc = np.array([model.rhs(x, u)[IDX["dphi_b"]], out["dv_rx"], out["dv_ry"]])
        # Recompute every tire force from the reported load with the tire law, independently of the model graph.
        scale_f, scale_r = out["F_fz"] / PARAMS.F_z_nominal, out["F_rz"] / PARAMS.F_z_nominal
        law_x = tires.PiecewiseLinearLaw(PARAMS.k_lambda, PARAMS.lambda_sm, PARAMS.lambda_max, PARAMS.alpha_x)
        law_y = tires.PiecewiseLinearLaw(PARAMS.k_gamma, np.tan(PARAMS.lambda_gm), PARAMS.gamma_ratio_max,
                                         PARAMS.alpha_y)
        F = np.array([-scale_f * law_x.force(u[1]), scale_f * law_y.force(out["lambda_feq"]),
                      -scale_r * law_x.force(u[2]), scale_r * law_y.force(out["lambda_req"])])
        np.testing.assert_allclose(F, [out["F_fx"], out["F_fy"], out["F_rx"], out["F_ry"]], rtol=1e-12, atol=1e-9)
        # ... and those forces satisfy the equations of motion with the model's accelerations.
        assert np.abs(np.array(f(x, u, acc, F, pn))).max() < 1e-9
        # Loads sum to the weight: (2.31) transfers load, it does not create it.
        assert out["F_fz"] + out["F_rz"] == pytest.approx(PARAMS.m * PARAMS.g, rel=1e-12)


def test_com_acceleration_equals_appendix_b():
    """a_Bx from the rotating-frame derivation equals the i-component printed in App. B."""
    model = MODELS["piecewise"]
    p = PARAMS
    rng = np.random.default_rng(9)
    for _ in range(50):
        x = motorcycle_state(phi_b=rng.uniform(-1, 1), dphi_b=rng.normal(), v_rx=rng.uniform(1, 30),
                             v_ry=rng.normal(), sigma=rng.uniform(-0.5, 0.5))
        u = np.array([rng.normal(), rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)])
        out = model.outputs(x, u)
        phi, dphi, vx, vy, s = (x[IDX[k]] for k in ("phi_b", "dphi_b", "v_rx", "v_ry", "sigma"))
        psid = s * vx / p.l
        psidd = (u[0] * vx + s * out["dv_rx"]) / p.l
        app_b = (out["dv_rx"] - vy * psid - p.h_b * psidd * np.sin(phi) - p.l_b * psid**2
                 - 2 * p.h_b * psid * dphi * np.cos(phi))
        assert out["a_Bx"] == pytest.approx(app_b, rel=1e-12, abs=1e-12)


def test_steering_angle_and_moment_outputs_follow_2_2_and_2_12():
    model = MODELS["piecewise"]
    p = PARAMS
    x = motorcycle_state(phi_b=0.4, v_rx=10, v_ry=-0.2, sigma=0.15)
    out = model.outputs(x, [0.1, 0.02, -0.01])
    assert np.tan(out["phi_s"]) * np.cos(p.xi) == pytest.approx(0.15 * np.cos(0.4), rel=1e-14)  # (2.2)
    camber = 0.4 + out["phi_s"] * np.sin(p.xi)  # (2.7)
    M_s = p.l_t / np.sqrt(1 + (p.l_t / p.R_t) ** 2) * (out["F_fy"] * np.cos(camber) - out["F_fz"] * np.sin(camber))
    assert out["M_s"] == pytest.approx(M_s, rel=1e-12)


def test_low_speed_is_finite_and_regularization_is_small_at_speed():
    model = MODELS["piecewise"]
    for v in (0.0, 1e-9, 0.05):
        xdot = model.rhs(motorcycle_state(v_rx=v, v_ry=0.1, phi_b=0.05, sigma=0.0), [0.3, 0.0, 0.0])
        assert np.all(np.isfinite(xdot))
    v_eps = MotorcycleOptions().v_eps
    for v in (10.0, 20.0, 40.0):
        out = model.outputs(motorcycle_state(v_rx=v, v_ry=-0.3), np.zeros(3))
        exact = 0.3 / v
        # sqrt(v^2 + eps^2) = v (1 + eps^2/(2 v^2) + ...): relative error below eps^2/(2 v^2).
        assert abs(out["lambda_rgamma"] - exact) <= exact * v_eps**2 / (2 * v**2)


def test_smooth_model_converges_to_exact_model():
    x = motorcycle_state(phi_b=0.3, dphi_b=0.2, v_rx=14, v_ry=-0.4, sigma=0.08)
    u = np.array([0.05, 0.09, -0.02])  # front slip near its peak 0.1: the kink region
    exact = MODELS["piecewise"].rhs(x, u)
    errors = [np.abs(motorcycle(options=MotorcycleOptions(tire="smooth", sharpness=b)).rhs(x, u) - exact).max()
              for b in (50.0, 200.0, 1000.0, 5000.0)]
    assert all(e2 < e1 for e1, e2 in zip(errors, errors[1:]))
    assert errors[-1] < 0.05 * errors[0]


def test_split_braking_traction_follows_remark_2_3():
    assert split_braking_traction(500.0, 1000.0) == (0.0, 500.0)       # traction: rear only
    assert split_braking_traction(-600.0, 1000.0) == (-600.0, 0.0)     # front brakes first
    assert split_braking_traction(-1500.0, 1000.0) == (-1000.0, -500.0)  # then the rear
    with pytest.raises(ConfigError, match="front_capacity"):
        split_braking_traction(-1.0, -5.0)
    with pytest.raises(ConfigError, match="force_total"):
        split_braking_traction(float("nan"), 5.0)


def test_bad_shapes_and_options_raise():
    model = MODELS["piecewise"]
    with pytest.raises(ModelError, match=r"x has shape \(7,\), expected \(8,\)"):
        model.rhs(np.zeros(7), np.zeros(3))
    with pytest.raises(ModelError, match=r"u has shape \(2,\), expected \(3,\)"):
        model.rhs(np.zeros(8), np.zeros(2))
    with pytest.raises(ConfigError, match="tire"):
        MotorcycleOptions(tire="magic")
    with pytest.raises(ConfigError, match="v_eps"):
        MotorcycleOptions(v_eps=0.0)
    with pytest.raises(ConfigError, match="MotorcycleParams"):
        motorcycle(params={"m": 1.0})
    with pytest.raises(ConfigError, match="unknown state"):
        motorcycle_state(speed=3.0)


def test_names_and_parameters_are_reachable_by_name():
    model = MODELS["coupled"]
    assert model.state_names == ("X", "Y", "psi", "phi_b", "dphi_b", "v_rx", "v_ry", "sigma")
    assert model.control_names == ("omega_sigma", "lambda_fs", "lambda_rs")
    assert model.x["phi_b"].unit == "rad"
    assert model.p_default[model.p.index("k_0x")] == 30000.0
    heavier = model.rhs(motorcycle_state(v_rx=10, phi_b=0.1), np.zeros(3), model.parameters(m=300.0))
    assert np.all(np.isfinite(heavier))
