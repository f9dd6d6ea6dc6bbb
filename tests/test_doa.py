"""DOA toolkit against the time-reversed Van der Pol limit cycle and the SMC strip (3.11)."""

import math

import numpy as np
import pytest

from singletrack.analysis.doa import (
    estimate_region,
    simulate_batch,
    smc_closed_loop,
    van_der_pol,
    van_der_pol_true_area,
)
from singletrack.errors import ConfigError, ModelError


@pytest.fixture(scope="module")
def vdp_true():
    return van_der_pol_true_area()


@pytest.fixture(scope="module")
def vdp_sampled():
    # |x| <= 0.05 lies deep inside the certified quadratic region, so reaching it proves convergence;
    # the linearization decays as exp(-t/2): 2.5 -> 0.05 takes 7.8 s < 12 s
    return estimate_region(van_der_pol(), "sampling", n=160 * 160, t_final=12.0, dt=0.02, tol=0.05)


def test_vdp_true_area_independent_of_sampling(vdp_true, vdp_sampled):
    # shoelace over the forward limit cycle vs the fraction of converging grid points
    assert vdp_sampled.area == pytest.approx(vdp_true, rel=0.02)  # acceptance: within 2 %
    lo, hi = vdp_sampled.statistics["area_ci95"]
    assert lo <= vdp_true <= hi  # the Wilson 95 % interval covers the true area


def test_vdp_sos_quadratic_certified_and_inside_sampled(vdp_true, vdp_sampled):
    r = estimate_region(van_der_pol(), "sos", degree=2)
    assert r.certified
    assert 0.40 < r.area / vdp_true < 0.55  # the reference: quadratic level set ~ 47 %
    g = np.linspace(-3, 3, 121)
    P = np.array([(a, b) for a in g for b in g])
    inside = r.contains(P)
    # a certified point that does not converge in simulation would be a bug
    XT = simulate_batch(van_der_pol(), P[inside], 12.0, 0.02)
    assert np.all(np.max(np.abs(XT), axis=1) < 0.05)  # same criterion as the sampled fixture


@pytest.mark.slow
def test_vdp_sos_degree4_certifies_75_percent(vdp_true):
    # acceptance: degree-4 V certifies >= 75 % of the true area (bench/doa.py runs this, ~45 s)
    r = estimate_region(van_der_pol(), "sos", degree=4)
    assert r.certified
    assert r.area >= 0.75 * vdp_true
    g = np.linspace(-3, 3, 121)
    P = np.array([(a, b) for a in g for b in g])
    XT = simulate_batch(van_der_pol(), P[r.contains(P)], 12.0, 0.02)
    assert np.all(np.max(np.abs(XT), axis=1) < 0.05)  # certified points converge


def test_sos_certificate_check_rejects_a_false_claim():
    # x^4 - x^2 y^2 ... : the Motzkin-free simple case p = x1^2 - x2^2 is not PSD: the check must fail
    from singletrack.analysis.doa.polynomial import monomials as _monomials
    from singletrack.analysis.doa.sos import check_gram as _check_gram
    z = _monomials(2, 1, 1)
    pairs = {}
    for i in range(2):
        for j in range(2):
            pairs.setdefault(tuple(a + b for a, b in zip(z[i], z[j])), []).append((i, j))
    p = {(2, 0): 1.0, (0, 2): -1.0}
    assert not _check_gram(p, np.diag([-1.0, 1.0]), z, pairs)["passed"]
    assert _check_gram({(2, 0): 1.0, (0, 2): 2.0}, np.diag([2.0, 1.0]), z, pairs)["passed"]


def test_sos_refuses_non_polynomial_system():
    with pytest.raises(ModelError, match="not polynomial"):
        estimate_region(smc_closed_loop(), "sos")


def test_bad_options():
    with pytest.raises(ConfigError, match="method"):
        estimate_region(van_der_pol(), "monte-carlo")
    with pytest.raises(ConfigError, match="unknown options"):
        estimate_region(van_der_pol(), "sampling", horizon=3)
    with pytest.raises(ConfigError):
        estimate_region(van_der_pol(), "analytic")


def test_smc_strip_versus_sampled_doa():
    cl = smc_closed_loop(K=20, lam=1.0, form="simplified", box=(math.radians(3), 0.1))
    strip = estimate_region(cl, "analytic", n_grid=81)
    g = np.linspace(-math.radians(3), math.radians(3), 81)
    h = np.linspace(-0.1, 0.1, 81)
    P = np.array([(a, b) for a in g for b in h])
    in_strip = strip.contains(P)
    XT = simulate_batch(cl, P[in_strip], 8.0, 2e-3)
    conv = np.max(np.abs(XT), axis=1) < 1e-4
    phi = P[in_strip, 0]
    # where the designed motion (3.10) stays unsaturated (near the origin) the strip is in the DOA
    assert np.all(conv[np.abs(phi) < math.radians(0.3)])
    # far along the strip it is not: the strip is not invariant under (3.10)
    assert not np.all(conv)


def _saturated_equilibrium():
    """phi_e with f1(phi) + f2(phi) (-pi/3) = 0 on (3.8): beyond it at rest no admissible steer can recover."""
    from scipy.optimize import brentq

    from singletrack.models.stationary_bicycle import stationary_bicycle
    m = stationary_bicycle(form="simplified")
    return brentq(lambda p: m.rhs([p, 0.0], [-math.pi / 3])[1], 1e-6, 0.2)


def test_maximal_region_at_zero_rate_is_the_saturated_equilibrium():
    phi_e = _saturated_equilibrium()
    cl = smc_closed_loop(box=(math.radians(3), 0.1))
    r = estimate_region(cl, "reachability", n_rays=2, bisections=12, approach="bisection")
    # bisection on [0, 3 deg] with 12 halvings resolves 7e-4 deg; horizon 8 s >> 1/sqrt(a) = 0.27 s
    assert abs(r.boundary[0, 0] - phi_e) < math.radians(2e-3)
    assert abs(r.boundary[1, 0] + phi_e) < math.radians(2e-3)


def test_maximal_region_by_ocp_layer_at_zero_rate():
    phi_e = _saturated_equilibrium()
    cl = smc_closed_loop(box=(math.radians(3), 0.1))
    r = estimate_region(cl, "reachability", n_rays=2, approach="ocp")
    assert r.statistics["statuses"] == {"solved": 2}
    # the escape from near phi_e at rate sqrt(a) ~ 3.7/s within 8 s costs exp(-29) in radius; what is left
    # is the Radau-3 discretization of 40 intervals (measured 1e-6 deg), bounded here by 1e-4 deg
    assert abs(r.boundary[0, 0] - phi_e) < math.radians(1e-4)
    assert abs(r.boundary[1, 0] + phi_e) < math.radians(1e-4)
    with pytest.raises(ConfigError, match="approach"):
        estimate_region(cl, "reachability", approach="hjb")


def test_smc_doa_at_zero_rate_reaches_the_maximal_bound():
    phi_e = _saturated_equilibrium()
    cl = smc_closed_loop(K=20, lam=1.0, box=(math.radians(3), 0.1))
    X0 = np.array([[0.99 * phi_e, 0.0], [1.01 * phi_e, 0.0]])
    XT = simulate_batch(cl, X0, 10.0, 1e-3)
    conv = np.max(np.abs(XT), axis=1) < 1e-4
    assert conv[0] and not conv[1]  # 1 % either side of the analytic bound


def _strip_invariant_points(cl, P, t_final=10.0):
    """Points of P whose (3.10) trajectory (the closed loop while unsaturated, solved by expm) never
    leaves the strip (3.11): exactly where the strip's assumption "phi_g stays unsaturated" holds."""
    from scipy.linalg import expm

    K, lam = cl.info["K"], cl.info["lam"]
    A = np.array([[0.0, 1.0], [-K / lam, -(1 / lam + K)]])
    strip = estimate_region(cl, "analytic", n_grid=11)
    ok = np.ones(len(P), dtype=bool)
    # dense while the fast mode -K decays (1/K = 0.05 s), then coarse along the slow mode -1/lam
    for t in np.r_[np.linspace(0, 0.5, 101), np.linspace(0.6, t_final, 95)]:
        ok &= strip.contains(P @ expm(A * t).T)
    return ok


def test_smc_doa_contains_strip_wherever_its_assumption_holds():
    cl = smc_closed_loop(K=20, lam=1.0, form="simplified", box=(math.radians(3), 0.1))
    g = np.linspace(-math.radians(3), math.radians(3), 61)
    h = np.linspace(-0.1, 0.1, 61)
    P = np.array([(a, b) for a in g for b in h])
    keep = _strip_invariant_points(cl, P)
    assert keep.sum() > 50  # the invariant part of the strip is not empty
    XT = simulate_batch(cl, P[keep], 8.0, 2e-3)
    # on (3.8) the unsaturated closed loop is exactly the linear (3.10): |x| <= 0.1 decays to 1e-4 by exp(-t)
    # in 6.9 s < 8 s
    assert np.all(np.max(np.abs(XT), axis=1) < 1e-4)


# the exact-model case takes ~12 s (two vertex fields); bench/doa.py runs it too
@pytest.mark.parametrize("form", ["simplified", pytest.param("exact", marks=pytest.mark.slow)])
def test_bicycle_sos_certificate_inside_strip_and_sampled_doa(form):
    box = (math.radians(3), 0.1)
    cl = smc_closed_loop(K=20, lam=1.0, form=form, box=box, polynomialize=True)
    r = estimate_region(cl, "sos", degree=2, iterations=3)
    assert r.certified
    assert all(c["passed"] for c in r.statistics["checks"].values())  # eigenvalues and residuals, a posteriori
    g = np.linspace(-box[0], box[0], 81)
    h = np.linspace(-box[1], box[1], 81)
    P = np.array([(a, b) for a in g for b in h])
    ins = r.contains(P)
    assert ins.sum() > 20  # a non-trivial region (about 2 % of the box)
    # certified => in the strip (the model's domain) and converging in simulation of the true closed loop
    assert np.all(estimate_region(cl, "analytic", n_grid=11).contains(P[ins]))
    XT = simulate_batch(cl, P[ins], 8.0, 2e-3)
    assert np.all(np.max(np.abs(XT), axis=1) < 1e-4)  # same criterion as the Fig. 3.4 sampling
    # ... and inside the part of the strip where (3.10) holds for all time (an independent, linear check)
    assert np.all(_strip_invariant_points(cl, P[ins]))


def test_sos_without_polynomialization_names_the_way_out():
    with pytest.raises(ModelError, match="polynomialize=True"):
        estimate_region(smc_closed_loop(form="exact"), "sos")


def test_gyro_closed_loop_orbit_distance_and_batch_convergence():
    from singletrack.analysis.doa import gyro_closed_loop

    cl = gyro_closed_loop("simplified")
    phi_d = cl.info["phi_d"]
    assert float(cl.distance([phi_d, 0.0, 0.0])) < 1e-12  # a turning point of the target orbit (3.21)
    XT = simulate_batch(cl, np.array([[math.radians(3.0), 0.0, 0.0]]), 60.0, 5e-3)
    # the RK4 batch agrees with the CVODES run of test_balance: on the 2 deg orbit within 0.01 deg
    assert float(cl.distance(XT[0])) < math.radians(0.01)


def test_rider_closed_loop_from_the_text_initial_state():
    from singletrack.analysis.doa import rider_closed_loop
    from singletrack.mpc.balance import HSMCOptions

    x0 = np.array([[0.21, 0.0, 0.087, 0.0]])  # Sec. 6.2.3
    fixed = simulate_batch(rider_closed_loop(HSMCOptions(switching=False)), x0, 20.0, 5e-3)
    # slowest closed-loop mode -0.41 /s: 0.21 * exp(-8.2) = 6e-5 rad after 20 s
    assert np.max(np.abs(fixed)) < 1e-3
    switching = simulate_batch(rider_closed_loop(HSMCOptions(switching=True)), x0, 20.0, 5e-3)
    assert not np.max(np.abs(switching)) < 1e-3  # (6.13) does not converge (test_balance: why)


def test_doa_report_systems_and_methods():
    from singletrack.analysis.doa_report import build_system

    assert build_system("gyro-bicycle").n == 3 and build_system("rider-bicycle").n == 4
    assert build_system("stationary-bicycle", "sos").polynomial_model is not None
    with pytest.raises(ConfigError, match="accepted for this system"):
        build_system("rider-bicycle", "sos")
    with pytest.raises(ConfigError, match="accepted"):
        build_system("unicycle")
