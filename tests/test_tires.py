"""Tests of singletrack.models.tires: the piecewise-linear law (2.28), its smooth
variant, the camber-equivalent slip and the coupled model (2.61)-(2.62)."""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from singletrack.errors import ConfigError, ModelError
from singletrack.models.params import coupled_tire_params
from singletrack.models.tires import (
    LAMBDA_GM_CLIP,
    PiecewiseLinearLaw,
    camber_equivalent_slip,
    coupled_forces,
    coupled_parameters,
    piecewise_coefficients,
    piecewise_linear_force,
    smooth_error_bound,
    smooth_piecewise_linear_force,
)

# Table-2.1-like longitudinal law: k_lambda = 41504 N, lambda_sm = 0.1 (Table 2.1);
# x_max = 0.5 and alpha = 0.8 as lambda_max, alpha_x of Sec. 2.6.1.
K, XM, XMAX, ALPHA = 41504.0, 0.1, 0.5, 0.8
LAW = PiecewiseLinearLaw(K, XM, XMAX, ALPHA)
FM = K * XM  # 4150.4 N
S2 = (ALPHA - 1.0) * K * XM / (XMAX - XM)  # -2075.2 N per unit slip


@dataclasses.dataclass(frozen=True)
class _CoupledTire:
    """The Sec. 2.6.1 constants (the text's second 'alpha_x = 0.9' is alpha_y).

    A plain duck-typed copy: the bad-parameter tests need an object that does not
    validate itself, so the checks of models.tires are the ones exercised.
    """

    k_0x: float = 30000.0
    k_0y: float = 24000.0
    a_1: float = -5.0 / 3.0
    a_2: float = -2.0
    a_3: float = 10.0
    lambda_sm0: float = 0.15
    lambda_max: float = 0.5
    alpha_x: float = 0.8
    lambda_gm0: float = 0.11
    x_max: float = 1.0
    alpha_y: float = 0.9


P = coupled_tire_params()


def test_params_file_matches_text():
    # The shipped Sec. 2.6.1 parameter set carries the constants printed in the text.
    assert dataclasses.asdict(_CoupledTire()) == pytest.approx(
        {f: getattr(P, f) for f in dataclasses.asdict(_CoupledTire())}, rel=1e-15)


def _grid(lo: float, hi: float, n: int, *extra: float) -> np.ndarray:
    """Dense grid that contains the kinks exactly."""
    return np.union1d(np.linspace(lo, hi, n), np.asarray(extra, dtype=float))


KINKS = (-XMAX, -XM, 0.0, XM, XMAX)
X = _grid(-2.0, 2.0, 40001, *KINKS)


# --------------------------------------------------------------------------- #
# Exact law
# --------------------------------------------------------------------------- #
def test_continuity_at_peak_and_end_of_sliding():
    h = 1e-9
    for c in (-XMAX, -XM, XM, XMAX):
        left, right = LAW.force(c - h), LAW.force(c + h)
        # Both limits differ by at most the largest slope times 2h, plus rounding
        # of forces ~4e3 N (1e-9 N is ~1e5 ulp of 4e3, generous).
        assert abs(right - left) <= 2 * h * K + 1e-9


def test_landmark_values():
    # Peak F_m = k x_m at x_m, alpha F_m at x_max, held constant beyond; odd.
    # 1e-9 N: a few ulp of forces of order 4e3 N.
    assert LAW.peak == pytest.approx(FM, abs=1e-9)
    assert LAW.force(XM) == pytest.approx(FM, abs=1e-9)
    assert LAW.force(XMAX) == pytest.approx(ALPHA * FM, abs=1e-9)
    beyond = np.array([0.5000001, 0.7, 2.0, 1e3])
    # Beyond x_max the ramps cancel k x; the cancellation of terms ~k|x| leaves
    # rounding ~k |x| eps = 1e-8 N at |x| = 1e3.
    np.testing.assert_allclose(LAW.force(beyond), ALPHA * FM, rtol=0, atol=1e-7)
    np.testing.assert_allclose(LAW.force(-beyond), -ALPHA * FM, rtol=0, atol=1e-7)
    # Midway on the sliding segment: F = F_m + s2 (0.3 - 0.1) = 4150.4 - 415.04.
    assert LAW.force(0.3) == pytest.approx(3735.36, abs=1e-9)
    assert LAW.force(0.05) == pytest.approx(2075.2, abs=1e-9)


def test_coefficient_form_equals_ramp_form():
    a1, a2 = piecewise_coefficients(np.abs(X), XM, XMAX, ALPHA)
    f_coeff = K * (a1 + a2 * np.abs(X)) * np.sign(X)
    # Same piecewise function, two evaluation orders: rounding of ~4e3 N forces.
    np.testing.assert_allclose(f_coeff, LAW.force(X), rtol=0, atol=1e-8)
    # Corrected a_1 on the sliding segment, by hand: 0.1*(0.5 - 0.08)/0.4 = 0.105.
    a1s, a2s = piecewise_coefficients(0.3, XM, XMAX, ALPHA)
    assert a1s == pytest.approx(0.105, rel=1e-14)  # exact up to rounding
    assert a2s == pytest.approx(-0.05, rel=1e-14)  # -(0.2)(0.1)/0.4
    assert piecewise_coefficients(0.05, XM, XMAX, ALPHA) == (0.0, 1.0)
    # Beyond x_max: a_1 = alpha x_m, a_2 = 0.
    a1b, a2b = piecewise_coefficients(3.0, XM, XMAX, ALPHA)
    assert (a1b, a2b) == (pytest.approx(ALPHA * XM, rel=1e-15), 0.0)


def test_printed_a1_is_wrong():
    # The printed a_1 = (x_max - x_m) x_m / (x_max - x_m) = x_m on (x_m, x_max].
    a1_printed = (XMAX - XM) * XM / (XMAX - XM)
    _, a2 = piecewise_coefficients(XM + 1e-12, XM, XMAX, ALPHA)
    f_right_printed = K * (a1_printed + a2 * XM)
    jump = f_right_printed - K * XM
    # Expected jump k a_2 x_m = -(1 - alpha) k x_m^2/(x_max - x_m) = -207.52 N.
    assert jump == pytest.approx(-207.52, abs=1e-8)
    # ...and the printed form misses alpha F_m at x_max by the same amount.
    assert K * (a1_printed + a2 * XMAX) - ALPHA * FM == pytest.approx(-207.52, abs=1e-8)
    # The corrected a_1 has no jump (1e-8 N: rounding of ~4e3 N forces).
    a1, _ = piecewise_coefficients(XM + 1e-12, XM, XMAX, ALPHA)
    assert K * (a1 + a2 * XM) - K * XM == pytest.approx(0.0, abs=1e-8)


law_params = st.tuples(
    st.floats(1.0, 1e5),  # k, N
    st.floats(1e-3, 1.0),  # x_m
    st.floats(1e-2, 10.0),  # (x_max - x_m)/x_m
    st.floats(0.0, 1.0),  # alpha
)


@settings(max_examples=200, deadline=None)
@given(law_params, st.lists(st.floats(-50.0, 50.0), min_size=1, max_size=20), st.floats(1e-1, 1e5))
def test_odd_symmetry(params, xs, b):
    k, x_m, ratio, alpha = params
    x_max = x_m * (1.0 + ratio)
    x = np.asarray(xs) * x_max
    beta = b / x_m
    # Bitwise: x -> -x swaps the two ramps of each pair, so the sum negates exactly.
    np.testing.assert_array_equal(piecewise_linear_force(-x, k, x_m, x_max, alpha),
                                  -piecewise_linear_force(x, k, x_m, x_max, alpha))
    np.testing.assert_array_equal(smooth_piecewise_linear_force(-x, k, x_m, x_max, alpha, beta),
                                  -smooth_piecewise_linear_force(x, k, x_m, x_max, alpha, beta))


# --------------------------------------------------------------------------- #
# Smooth law
# --------------------------------------------------------------------------- #
SHARPNESS = (10.0, 100.0, 1000.0, 1e4)


def test_smooth_within_bound_attained_and_converging():
    errors = []
    for beta in SHARPNESS:
        err = np.abs(LAW.smooth_force(X, beta) - LAW.force(X))
        bound = LAW.error_bound(beta)
        # The bound is strict; 1e-9 N covers rounding of ~4e3 N forces.
        assert err.max() <= bound + 1e-9
        # Not vacuous: attained within the factor (k - s2)/(k - 2 s2) >= 1/2
        # (here 0.955 once beta (x_max - x_m) >> 1; 0.78 at beta = 10).
        assert err.max() >= 0.5 * bound
        errors.append(err.max())
    assert all(a > b for a, b in zip(errors, errors[1:]))
    # O(1/beta) convergence to 0: the error times beta tends to |s2 - k| log 2.
    assert errors[-1] * SHARPNESS[-1] == pytest.approx(abs(S2 - K) * math.log(2), rel=1e-6)
    assert np.abs(LAW.smooth_force(X, 1e8) - LAW.force(X)).max() < 1e-3  # bound 3.2e-4 N


def test_error_bound_closed_form():
    # (|s2 - k| + |s2|) log2/beta = (43579.2 + 2075.2) * 0.693147/100 = 316.4522 N.
    assert smooth_error_bound(K, XM, XMAX, ALPHA, 100.0) == pytest.approx(45654.4 * math.log(2) / 100, rel=1e-14)


@settings(max_examples=200, deadline=None)
@given(law_params, st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=20), st.floats(1e-1, 1e5))
def test_smooth_within_bound_random(params, xs, b):
    k, x_m, ratio, alpha = params
    x_max = x_m * (1.0 + ratio)
    x = np.append(np.asarray(xs) * x_max, [x_m, x_max, -x_m])
    beta = b / x_m
    err = np.abs(smooth_piecewise_linear_force(x, k, x_m, x_max, alpha, beta)
                 - piecewise_linear_force(x, k, x_m, x_max, alpha))
    # Rounding margin: ~100 ulp of the largest force scale k x_max (times the
    # ratio of the slopes, which is at most 1 + 2/0.01 here).
    margin = 1e-13 * k * x_max * 200
    assert np.all(err <= smooth_error_bound(k, x_m, x_max, alpha, beta) + margin)


def _f2_analytic(x, beta):
    """Second derivative of the smooth law: beta sigma(1 - sigma) per softplus."""
    def q(u):
        s = 1.0 / (1.0 + np.exp(-u))
        return s * (1.0 - s)
    return beta * ((S2 - K) * (q(beta * (x - XM)) - q(beta * (-x - XM)))
                   - S2 * (q(beta * (x - XMAX)) - q(beta * (-x - XMAX))))


@pytest.mark.parametrize("sym", [ca.SX, ca.MX])
def test_casadi_equals_numpy_and_hessian_exact_at_kinks(sym):
    x = sym.sym("x")
    beta = 200.0
    exact = ca.Function("f", [x], [LAW.force(x)])
    smooth = LAW.smooth_force(x, beta)
    hess = ca.Function("h", [x], [smooth, ca.gradient(smooth, x), ca.hessian(smooth, x)[0]])
    xs = _grid(-1.5, 1.5, 601, *KINKS)
    f_ca = np.array([float(exact(v)) for v in xs])
    # Same formula, CasADi vs numpy libm and operation order: ulp-level on ~4e3 N.
    np.testing.assert_allclose(f_ca, LAW.force(xs), rtol=0, atol=1e-9)
    vals = np.array([[float(o) for o in hess(v)] for v in xs])
    np.testing.assert_allclose(vals[:, 0], LAW.smooth_force(xs, beta), rtol=0, atol=1e-9)
    for c in KINKS:
        _, _, h = (float(o) for o in hess(c))
        assert math.isfinite(h)
        # AD must return the analytic curvature even exactly at the kinks (a
        # max/abs-based softplus gives 0 there); relative 1e-10: rounding of
        # beta^2-scaled terms.
        assert h == pytest.approx(_f2_analytic(c, beta), rel=1e-10, abs=1e-6)
    # At x_m the curvature is (s2 - k) beta/4 up to exponentially small terms.
    assert float(hess(XM)[2]) == pytest.approx((S2 - K) * beta / 4, rel=1e-6)


def test_smooth_derivatives_finite_for_extreme_arguments():
    # Overflow-free: no inf/nan for |beta z| far beyond exp's range (709).
    x = ca.SX.sym("x")
    f = LAW.smooth_force(x, 1e6)
    fn = ca.Function("f", [x], [f, ca.gradient(f, x), ca.hessian(f, x)[0]])
    for v in (-1e6, -10.0, -XM, 0.0, XM, 10.0, 1e6):
        assert all(math.isfinite(float(o)) for o in fn(v))
    assert np.all(np.isfinite(LAW.smooth_force(np.array([-1e300, 1e300]), 1e6)))


def test_symbolic_sharpness_for_homotopy():
    b = ca.MX.sym("b")
    x = ca.MX.sym("x")
    fn = ca.Function("f", [x, b], [LAW.smooth_force(x, b)])
    # Same value as the numeric path (ulp-level on ~4e3 N).
    assert float(fn(0.12, 50.0)) == pytest.approx(LAW.smooth_force(0.12, 50.0), abs=1e-9)


def test_return_types():
    assert isinstance(LAW.force(0.3), float)
    assert isinstance(LAW.force(np.zeros(3)), np.ndarray) and LAW.force(np.zeros((2, 3))).shape == (2, 3)
    assert isinstance(LAW.smooth_force(ca.SX.sym("x"), 10.0), ca.SX)
    assert isinstance(LAW.force(ca.MX.sym("x")), ca.MX)
    assert isinstance(LAW.force(ca.DM(0.3)), ca.DM)


# --------------------------------------------------------------------------- #
# Camber-equivalent slip
# --------------------------------------------------------------------------- #
def test_camber_equivalent_slip():
    # 0.02 + (1000/20000) tan(0.1) = 0.02 + 0.05 * 0.1003346721 = 0.0250167336.
    assert camber_equivalent_slip(0.02, 0.1, 1000.0, 20000.0) == pytest.approx(0.0250167336, abs=1e-10)
    c = ca.SX.sym("c")
    fn = ca.Function("f", [c], [camber_equivalent_slip(0.02, c, 1000.0, 20000.0)])
    assert float(fn(0.1)) == pytest.approx(0.0250167336, abs=1e-10)  # 10-digit hand value
    # It approximates tan(gamma + (k_phi/k_gamma) phi) to second order in small angles.
    g, phi = 0.01, 0.02
    assert camber_equivalent_slip(math.tan(g), phi, 1000.0, 20000.0) == pytest.approx(
        math.tan(g + 0.05 * phi), abs=1e-5)  # error ~ g*(0.05 phi)*(g + 0.05 phi) ~ 2e-6


# --------------------------------------------------------------------------- #
# Coupled model
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize(
    "ls, lg, expected",
    [
        # k_x = 30000 (a_1|lg| + 1); k_y = 24000 (1 - 2|ls|)/(1 + 10|ls|); lgm = 0.11 (1 + 10|ls|)
        (0.0, 0.0, (30000.0, 0.15, 24000.0, 0.11)),
        (0.05, 0.1, (25000.0, 0.15, 14400.0, 0.165)),  # 30000*5/6; 24000*0.9/1.5; 0.11*1.5
        (-0.1, -0.3, (15000.0, 0.15, 9600.0, 0.22)),  # 30000*0.5; 24000*0.8/2; 0.11*2
        (0.6, 0.7, (0.0, 0.15, 0.0, 0.77)),  # both guards active: 1 - 7/6 < 0, 1 - 1.2 < 0
        (0.9, 0.0, (30000.0, 0.15, 0.0, LAMBDA_GM_CLIP)),  # 0.11*10 = 1.1 > clip 0.99
    ],
)
def test_coupled_parameters_hand_values(ls, lg, expected):
    got = coupled_parameters(ls, lg, P)
    # Hand values are exact decimals; rel 1e-12 covers rounding of a_1 = -5/3.
    for g, e in zip(got, expected):
        assert g == pytest.approx(e, rel=1e-12, abs=1e-12)


def test_coupled_forces_hand_values():
    # ls = 0.3, lg = 0.1: k_x = 25000, F_m = 3750, s2 = -0.2*3750/0.35 = -2142.857...;
    # F_x = 3750 - 2142.857*0.15 = 3428.5714...; k_y = 24000*0.4/4 = 2400, F_y = 240.
    fx, fy = coupled_forces(0.3, 0.1, P)
    assert fx == pytest.approx(3750.0 - 0.2 * 3750.0 / 0.35 * 0.15, rel=1e-12)
    assert fy == pytest.approx(240.0, rel=1e-12)
    # lg = 0.5 > lgm = 0.44: F_m = 1056, s2 = -0.1*1056/0.56, F_y = 1056 + s2*0.06 = 1044.6857...
    _, fy = coupled_forces(0.3, 0.5, P)
    assert fy == pytest.approx(1056.0 - 0.1 * 1056.0 / 0.56 * 0.06, rel=1e-12)
    # Odd/even symmetry through |.|; exact mode uses fabs, so bitwise.
    assert coupled_forces(-0.3, -0.5, P) == (-coupled_forces(0.3, 0.5, P)[0], -coupled_forces(0.3, 0.5, P)[1])


def test_coupled_reduces_to_uncoupled():
    ls = _grid(-1.0, 1.0, 2001, -0.5, -0.15, 0.15, 0.5)
    lg = _grid(-2.0, 2.0, 2001, -1.0, -0.11, 0.11, 1.0)
    fx, _ = coupled_forces(ls, 0.0, P)
    _, fy = coupled_forces(0.0, lg, P)
    # Same law with the uncoupled parameters: only rounding differs (N scale ~4e3).
    np.testing.assert_allclose(fx, piecewise_linear_force(ls, 30000.0, 0.15, 0.5, 0.8), atol=1e-9)
    np.testing.assert_allclose(fy, piecewise_linear_force(lg, 24000.0, 0.11, 1.0, 0.9), atol=1e-9)
    # Smooth mode: z tanh(beta z) is exact at 0 and the guard softplus(1) differs
    # from 1 by log1p(exp(-beta))/beta = 4e-46 at beta = 100: same as the smooth law.
    fxs, _ = coupled_forces(ls, 0.0, P, sharpness=100.0)
    _, fys = coupled_forces(0.0, lg, P, sharpness=100.0)
    np.testing.assert_allclose(fxs, smooth_piecewise_linear_force(ls, 30000.0, 0.15, 0.5, 0.8, 100.0), atol=1e-9)
    np.testing.assert_allclose(fys, smooth_piecewise_linear_force(lg, 24000.0, 0.11, 1.0, 0.9, 100.0), atol=1e-9)


def test_lateral_peak_decreases_with_longitudinal_slip():
    ls = np.linspace(0.0, 0.5, 501)
    c = coupled_parameters(ls, 0.0, P)
    peak = c.k_y * c.lambda_gm
    # Peak = k_0y (1 + a_2|ls|) lambda_gm0 = 2640 (1 - 2|ls|); rounding on 2640 N.
    np.testing.assert_allclose(peak, 2640.0 * (1.0 - 2.0 * ls), atol=1e-9)
    assert np.all(np.diff(peak) < 0)
    # And it is the maximum of F_y over lambda_gamma (sampled densely).
    lg = np.linspace(0.0, 1.0, 20001)
    for s in (0.0, 0.02, 0.1, 0.3):
        _, fy = coupled_forces(s, lg, P)
        assert fy.max() == pytest.approx(2640.0 * (1.0 - 2.0 * s), rel=1e-3)  # grid step 5e-5 vs lgm
    assert np.all(coupled_forces(0.7, lg, P)[1] == 0.0)  # guard: no lateral force beyond |ls| = 0.5


def test_smooth_coupled_converges_and_is_smooth():
    ls, lg = np.meshgrid(np.linspace(-0.6, 0.6, 121), np.linspace(-1.2, 1.2, 121))
    fx, fy = coupled_forces(ls, lg, P)
    errs = []
    for beta in (100.0, 1000.0, 1e4, 1e5):
        fxs, fys = coupled_forces(ls, lg, P, sharpness=beta)
        errs.append(max(np.abs(fxs - fx).max(), np.abs(fys - fy).max()))
    assert all(a > b for a, b in zip(errs, errs[1:]))
    assert errs[-1] < 5.0  # N, O(1/beta): ~ 0.1% of the ~4500 N peaks at beta = 1e5
    s, g = ca.SX.sym("s"), ca.SX.sym("g")
    v = ca.vertcat(s, g)
    fxs, fys = coupled_forces(s, g, P, sharpness=200.0)
    h = ca.Function("h", [v], [ca.hessian(fxs, v)[0], ca.hessian(fys, v)[0]])
    for point in [(0, 0), (0.15, 0), (0, 0.11), (0.5, 1.0), (-0.5, -1.0), (0.5, 0.6), (0.9, 0.3)]:
        hx, hy = h(ca.DM(point))
        assert np.all(np.isfinite(hx.full())) and np.all(np.isfinite(hy.full()))
    # CasADi equals numpy in the smooth coupled path too (ulp-level on ~4e3 N).
    f = ca.Function("f", [v], [fxs, fys])
    for point in [(0.3, 0.5), (-0.02, 0.2), (0.0, -0.05)]:
        a, b = f(ca.DM(point))
        np.testing.assert_allclose([float(a), float(b)], coupled_forces(*point, P, sharpness=200.0), atol=1e-9)


def test_coupled_symmetry():
    ls = np.linspace(-0.7, 0.7, 57)[:, None]
    lg = np.linspace(-1.3, 1.3, 61)[None, :]
    for beta in (None, 300.0):
        fx, fy = coupled_forces(ls, lg, P, beta)
        fx_m, fy_m = coupled_forces(-ls, lg, P, beta)
        fx_g, fy_g = coupled_forces(ls, -lg, P, beta)
        # Odd in its own slip, even in the other; 1e-9 N allows libm tanh not
        # being bitwise odd in the smooth |.|.
        np.testing.assert_allclose(fx_m, -fx, atol=1e-9)
        np.testing.assert_allclose(fy_m, fy, atol=1e-9)
        np.testing.assert_allclose(fx_g, fx, atol=1e-9)
        np.testing.assert_allclose(fy_g, -fy, atol=1e-9)


# --------------------------------------------------------------------------- #
# Bad input
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(k=0.0), "k"),
        (dict(k=-1.0), "k"),
        (dict(k=float("nan")), "k"),
        (dict(x_m=0.0), "x_m"),
        (dict(x_m=0.6), "x_m"),
        (dict(x_max=float("inf")), "x_max"),
        (dict(alpha=-0.1), "alpha"),
        (dict(alpha=1.1), "alpha"),
    ],
)
def test_bad_law_parameters(kwargs, name):
    args = dict(k=K, x_m=XM, x_max=XMAX, alpha=ALPHA) | kwargs
    with pytest.raises(ConfigError, match=rf"\b{name}="):
        PiecewiseLinearLaw(**args)
    with pytest.raises(ConfigError, match=rf"\b{name}="):
        piecewise_linear_force(0.1, **args)
    with pytest.raises(ConfigError, match=rf"\b{name}="):
        smooth_piecewise_linear_force(0.1, **args, sharpness=10.0)
    with pytest.raises(ConfigError, match=rf"\b{name}="):
        smooth_error_bound(**args, sharpness=10.0)


@pytest.mark.parametrize("sharpness", [0.0, -5.0, float("inf"), None, True])
def test_bad_sharpness(sharpness):
    with pytest.raises(ConfigError, match="sharpness="):
        LAW.smooth_force(0.1, sharpness)
    if sharpness is not None:
        with pytest.raises(ConfigError, match="sharpness="):
            coupled_forces(0.1, 0.1, P, sharpness)


def test_bad_inputs_other():
    with pytest.raises(ConfigError, match="k="):
        PiecewiseLinearLaw("stiff", XM, XMAX, ALPHA)
    with pytest.raises(ModelError, match="x_abs="):
        piecewise_coefficients(-0.1, XM, XMAX, ALPHA)
    with pytest.raises(ConfigError, match="k_gamma="):
        camber_equivalent_slip(0.0, 0.1, 1000.0, 0.0)
    with pytest.raises(ConfigError, match="k_phi="):
        camber_equivalent_slip(0.0, 0.1, -1.0, 100.0)
    with pytest.raises(ModelError, match="camber="):
        camber_equivalent_slip(0.0, math.pi / 2, 1000.0, 100.0)
    with pytest.raises(ModelError, match="numpy array"):
        piecewise_linear_force(ca.SX.sym("x"), np.array([1.0, 2.0]), XM, XMAX, ALPHA)


@pytest.mark.parametrize(
    "field, value",
    [("k_0x", 0.0), ("k_0y", -1.0), ("a_3", -1.0), ("alpha_x", 1.5), ("alpha_y", -0.1),
     ("lambda_sm0", 0.5), ("lambda_gm0", 0.995), ("lambda_max", 0.0), ("a_1", float("nan"))],
)
def test_bad_coupled_parameters(field, value):
    bad = dataclasses.replace(_CoupledTire(), **{field: value})
    with pytest.raises(ConfigError, match=rf"p\.{field}="):
        coupled_forces(0.1, 0.1, bad)
    with pytest.raises(ConfigError, match=rf"p\.{field}="):
        coupled_parameters(0.1, 0.1, bad)


def test_coupled_parameters_missing_attribute():
    @dataclasses.dataclass(frozen=True)
    class Partial:
        k_0x: float = 1.0

    with pytest.raises(ConfigError, match="lambda_gm0"):
        coupled_forces(0.1, 0.1, Partial())
