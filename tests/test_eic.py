"""EIC trajectory tracking (§2.5): AD versus App. C, the dynamic inverter, convergence, sigma = 0, bad references."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from singletrack.errors import ConfigError
from singletrack.models import IntegratorOptions, load_params, motorcycle
from singletrack.models.ch2_motorcycle import steady_turn
from singletrack.mpc.eic import EICGains, EICTracking, eic_symbolic
from singletrack.mpc.simulation import simulate
from singletrack.ocp.paths import circle_trajectory

PARAMS = load_params("motorcycle")
PLANT = motorcycle(tire="piecewise")
# The point-mass frame of (2.9) as a parameter vector (the loader refuses zero inertias for plants).
POINT_MASS_P = PLANT.parameters(I_xx=1e-9, I_yy=0.0, I_zz=0.0, I_xz=0.0, J_s=0.0)


class Straight:
    continuity = 99

    def __init__(self, speed):
        self.v = speed

    def evaluate(self, t, order=4):
        out = np.zeros((order + 1, 2))
        out[0, 0], out[1, 0] = self.v * t, self.v
        return out


class Polyline:
    continuity = 0

    def evaluate(self, t, order=4):
        return np.zeros((order + 1, 2))


def _random_point(rng):
    w = np.array([rng.normal() * 10, rng.normal() * 10, rng.uniform(-3, 3), rng.uniform(-0.5, 0.5),
                  rng.uniform(5, 25), rng.normal() * 0.3, rng.normal() * 0.5, rng.normal() * 0.5])
    ref = rng.normal(size=10) * np.array([10, 10, 3, 1, 0.3] * 2)
    return w, ref, rng.uniform(-0.8, 0.8)


def test_equilibrium_function_is_2_54_for_the_point_mass():
    sym = eic_symbolic(PLANT, POINT_MASS_P, EICGains())
    p = PARAMS
    rng = np.random.default_rng(1)
    for _ in range(100):
        w, ref, phi = _random_point(rng)
        r, v, a_ry = w[3], w[4], w[7]
        F_text = (p.g * (np.tan(phi) + p.l_b * p.l_t * r * np.cos(p.xi) / (p.h_b * v))
                  - (1 - p.h_b * r * np.sin(phi) / v) * r * v - a_ry)  # (2.54)
        # Same expression up to rounding; I_xx = 1e-9 kg m^2 keeps the roll row's phi_ddot coefficient nonzero.
        assert float(sym.equilibrium(phi, w, ref)[0]) == pytest.approx(F_text, abs=1e-9)


def test_ad_lie_derivatives_agree_with_appendix_c():
    """L_N phi_e (2.59) and L_N^2 phi_e (C.3) by AD equal the hand derivation, with h_b psi_dot^2 (erratum E17)."""
    gains = EICGains()
    sym = eic_symbolic(PLANT, POINT_MASS_P, gains)
    p = PARAMS
    b1, b2, b3 = gains.b
    rng = np.random.default_rng(2)
    printed_differs = 0
    for _ in range(200):
        w, ref, phi = _random_point(rng)
        X, Y, psi, r, v, vy, ax, ay = w
        u_r, u_ext, acc, _ = (np.array(z).ravel() for z in sym.external(w, ref))
        _, _, L1, L2 = (float(z) for z in sym.equilibrium(phi, w, ref))
        c, s = np.cos(psi), np.sin(psi)
        vel = np.array([c * v - s * vy, s * v + c * vy])
        # App. C: L_N u^ext = X_d'''' - b3 (u^ext - X_d''') - b2 (X'' - X_d'') - b1 (X' - X_d').
        Xd, Yd = ref[:5], ref[5:]
        Lu = np.array([Xd[4] - b3 * (u_ext[0] - Xd[3]) - b2 * (acc[0] - Xd[2]) - b1 * (vel[0] - Xd[1]),
                       Yd[4] - b3 * (u_ext[1] - Yd[3]) - b2 * (acc[1] - Yd[2]) - b1 * (vel[1] - Yd[1])])
        Lu_rx = ax * r**2 + (2 * u_r[1] - u_ext[0] * s + u_ext[1] * c) * r + Lu[0] * c + Lu[1] * s  # (C.1)
        Lu_ry = ay * r**2 - (2 * u_r[0] + u_ext[0] * c + u_ext[1] * s) * r - Lu[0] * s + Lu[1] * c  # (C.2)
        k = p.g * p.l_b * p.l_t * np.cos(p.xi) / p.h_b
        sec2 = 1 / np.cos(phi) ** 2
        den = p.g * sec2 + p.h_b * r**2 * np.cos(phi)
        L1_hand = (k * r * ax / v**2 + r * ax + u_r[1]) / den  # (2.59)
        L2_hand = (k * (r * u_r[0] / v**2 - 2 * ax**2 * r / v**3) + r * u_r[0] + Lu_ry
                   + (p.h_b * r**2 * np.sin(phi) - 2 * p.g * sec2 * np.tan(phi)) * L1_hand**2) / den  # (C.3)
        # Both are the same rational expressions; 1e-9 relative covers rounding in the AD graph.
        assert L1 == pytest.approx(L1_hand, rel=1e-9, abs=1e-12)
        assert L2 == pytest.approx(L2_hand, rel=1e-9, abs=1e-12)
        # The printed (2.59)/(C.3) have h_b psi_dot where h_b psi_dot^2 belongs (dimensionally wrong).
        den_printed = p.g * sec2 + p.h_b * r * np.cos(phi)
        printed_differs += abs((k * r * ax / v**2 + r * ax + u_r[1]) / den_printed - L1) > 1e-6 * (1 + abs(L1))
        del Lu_rx
    assert printed_differs > 150


def test_dynamic_inverter_converges_exponentially_to_the_root():
    """On a steady turn (N_ext leaves phi_e fixed), the inverter (2.60) is d e/dt = -beta F: rate beta dF/dphi."""
    gains = EICGains(inverter_gain=2.0)
    R, v = 40.0, 12.0
    turn = steady_turn(PLANT, v, PARAMS.l / R, POINT_MASS_P)
    ctrl = EICTracking(PLANT, circle_trajectory(R, v), gains=gains, p=POINT_MASS_P)
    w = ctrl._w(turn.state, np.zeros(2))
    sym = ctrl.sym
    # A reference met exactly by the steady turn (zero errors, jerk = U = -psi_dot^2 velocity): then
    # u_r^ext = 0, so N_ext leaves phi_e fixed and L_N phi_e = 0.
    _, _, acc, N_w = (np.array(z).ravel() for z in sym.external(w, np.zeros(10)))
    vel, r = N_w[:2], w[3]
    ref = np.array([w[0], vel[0], acc[0], -r**2 * vel[0], 0.0, w[1], vel[1], acc[1], -r**2 * vel[1], 0.0])
    assert np.abs(np.array(sym.external(w, ref)[0])).max() < 1e-12
    root = brentq(lambda ph: float(sym.equilibrium(ph, w, ref)[0]), -1.2, 1.2, xtol=1e-15)
    phi, h, errs = root + 0.2, 1e-3, []
    for _ in range(400):  # RK4 on 0.4 s
        def f(ph):
            F, _, L1, _ = (float(z) for z in sym.equilibrium(ph, w, ref))
            return -gains.inverter_gain * F + L1
        k1 = f(phi); k2 = f(phi + h / 2 * k1); k3 = f(phi + h / 2 * k2); k4 = f(phi + h * k3)
        phi += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        errs.append(abs(phi - root))
    rate = gains.inverter_gain * float(sym.equilibrium(root, w, ref)[1])
    # Late-time slope of log|e| equals the linearized rate; 2% allows for the residual curvature of F.
    slope = (np.log(errs[399]) - np.log(errs[299])) / (100 * h)
    assert slope == pytest.approx(-rate, rel=0.02)
    # Over the whole run (large initial error, F nonlinear) at least 90% of the linear rate.
    assert errs[-1] < 0.2 * np.exp(-0.9 * rate * 0.4)


def _run(controller, x0, t_final):
    return simulate(PLANT, controller, x0, t_final, 0.005, control_period=0.02,
                    integrator=IntegratorOptions("rk4", substeps=2),
                    stop_when=lambda t, x: "fall" if abs(x[3]) > 1.0 else None)


def test_eic_converges_on_a_circle_from_an_offset():
    """Theorem 2.1 with zero perturbation (constant speed on a circle): the tracking error goes to zero."""
    R, v = 40.0, 12.0
    turn = steady_turn(PLANT, v, PARAMS.l / R)
    x0 = turn.state.copy()
    x0[1] += 0.5
    ds = _run(EICTracking(PLANT, circle_trajectory(R, v)), x0, 30.0)
    assert ds.attrs["termination"] == "completed"
    e = ds["info_position_error"].values
    t = ds["control_time"].values
    # Triple pole at 0.8 1/s: the error envelope decays ~ t^2 exp(-0.8 t); after 30 s it is far below 1 cm.
    assert e[t > 25].max() < 0.01
    assert e[t > 25].max() < 0.05 * e[(t > 5) & (t < 10)].max()


def test_straight_line_runs_without_nan_or_input_jumps():
    """sigma = 0 (Remark 2.4): B_22 singular; the blended split keeps the inputs continuous."""
    x0 = np.zeros(8)
    x0[5] = 10.0
    x0[1] = 0.3  # lateral offset, m
    ds = _run(EICTracking(PLANT, Straight(10.0)), x0, 15.0)
    assert ds.attrs["termination"] == "completed"
    u = np.column_stack([ds[n].values for n in ("omega_sigma", "lambda_fs", "lambda_rs")])
    assert np.all(np.isfinite(u))
    jumps = np.abs(np.diff(u, axis=0)).max(axis=0)
    # Per 20 ms sample: steering rate changes < 0.05 1/s, slips < 0.005 (a tenth of lambda_sm).
    assert jumps[0] < 0.05 and jumps[1] < 0.005 and jumps[2] < 0.005
    assert abs(ds["Y"].values[-1]) < 0.05


def test_non_c4_reference_is_refused():
    with pytest.raises(ConfigError, match=r"C\^0 < C\^4 required"):
        EICTracking(PLANT, Polyline())
    with pytest.raises(ConfigError, match="evaluate"):
        EICTracking(PLANT, object())
