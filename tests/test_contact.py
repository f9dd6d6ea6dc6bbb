"""Tests of models/contact: stick-slip QP/LCP vs Algorithm 1, physics checks,
Cattaneo-Mindlin on a half-space, pressure model, PSECR calibration."""

from __future__ import annotations

import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.models.contact.beam_spring import (
    Algorithm1Options, algorithm1, beam_network, network_loads, solve_beam_spring)
from singletrack.models.contact.pressure import (
    fourier_michell, normal_pressure, patch_geometry, patch_radii)
from singletrack.models.contact.psecr import (
    K_HAT_X, K_SE_X, calibrate, gamma, sigma_z)
from singletrack.models.contact.stick_slip import (
    ContactStatus, halfspace_compliance, solve_tangential)

FZ = 267.0
MU = 0.7


@pytest.fixture(scope="module")
def net():
    Lx, Ly = patch_radii(69e3, FZ)
    fm = fourier_michell(Lx, 0.128, h=0.0035)
    return beam_network(Lx, Ly, normal_pressure(Lx, Ly, FZ, fm), Fz=FZ)


@pytest.fixture(scope="module")
def alg1(net):
    # 133.5 N is covered by bench/contact.py (Algorithm 1 needs ~20 s more there)
    return algorithm1(net, [44.5, 89.0], options=Algorithm1Options(dF=44.5 / 4, E_thresh=1e-11))


def test_grid_matches_table_4_2(net):
    # default patch chosen so the c = 0.2 cm grid holds N = 591 beams (Table 4.2)
    assert net.n == 591
    assert np.isclose(net.fz.sum(), FZ, rtol=1e-12)  # rescaled to F_z exactly


def test_total_force_balance(net):
    for F in (44.5, 89.0, 133.5):
        s = solve_beam_spring(net, [F, 0.0])
        assert s.status is ContactStatus.OPTIMAL
        # (4.14): sum f_f = F_f holds identically (1^T K = 0); 1e-9 N is rounding headroom
        assert np.allclose(s.f.sum(axis=0), [F, 0.0], atol=1e-9)
        # Coulomb: |f_i| <= mu f_z,i to the interior-point tolerance (1e-6 relative)
        assert np.all(np.linalg.norm(s.f, axis=1) <= net.mu * net.fz * (1 + 1e-6))


def test_slip_starts_on_boundary(net):
    s = solve_beam_spring(net, [30.0, 0.0])
    slip = ~s.stick
    assert slip.any()
    assert np.all(net.boundary[slip])  # first slip only on dP (Sec. 4.5.4)
    s3 = solve_beam_spring(net, [133.5, 0.0])
    assert not np.any(s3.stick & net.boundary)


def test_full_slip_exactly_at_mu_Fz(net):
    cap = net.mu * net.fz.sum()
    for F in (cap, 1.2 * cap):
        s = solve_beam_spring(net, [F, 0.0])
        assert s.status is ContactStatus.FULL_SLIP
        assert np.allclose(s.f, np.column_stack([net.mu * net.fz, np.zeros(net.n)]), rtol=1e-14)
    s = solve_beam_spring(net, [cap * (1 - 1e-3), 0.0])
    assert s.status is ContactStatus.OPTIMAL
    # compliance form too: Q = mu P is full slip, not a solver failure
    C = np.eye(3) * 1e-6
    r = solve_tangential(C, [1.0, 2.0, 3.0], 0.5, Q=[3.0, 0.0])
    assert r.status is ContactStatus.FULL_SLIP and np.allclose(r.f[:, 0], [0.5, 1.0, 1.5])


def test_brush_limit(net):
    F = [89.0, 30.0]
    _, f_dP, delta = network_loads(net, F)
    glim = net.mu * net.fz
    # box friction set: per-component clip; f_dP also acts (only on boundary beams)
    s = solve_beam_spring(net, F, bending="spring", k_e=0.0, method="qp", cone="box")
    expect = np.clip(-(net.k_b * delta + f_dP), -glim[:, None], glim[:, None])
    assert np.allclose(s.f, expect, atol=1e-8 * glim.max())  # OSQP eps 1e-10 + polish
    # disc: radial clip
    s = solve_beam_spring(net, F, bending="spring", k_e=0.0, method="socp")
    t = -(net.k_b * delta + f_dP)
    tn = np.linalg.norm(t, axis=1)
    expect = t * np.minimum(1.0, glim / tn)[:, None]
    assert np.allclose(s.f, expect, atol=1e-6 * glim.max())  # Clarabel gap 1e-10 -> ~1e-7 on bounds


def test_qp_vs_algorithm1(net, alg1):
    glim = net.mu * net.fz
    for k, F in enumerate((44.5, 89.0)):
        s = solve_beam_spring(net, [F, 0.0])
        a_stick = alg1.stick[k]
        # Algorithm 1 flags slip irreversibly (A(i): 1 -> 0) whenever a Gauss-Seidel
        # iterate exceeds mu f_z, so its slip set can only be larger than the QP's ...
        assert np.all(a_stick <= s.stick), F
        extra = s.stick & ~a_stick
        if k == 0:
            assert not extra.any()  # 44.5 N: identical sets
        # ... and the extra beams sit on the rim of the QP slip zone (a transient
        # overshoot of a neighbour), never deep inside the stick zone
        slip_qp = ~s.stick
        nb_slip = np.zeros(net.n, bool)
        for i, j in net.edges:
            nb_slip[i] |= slip_qp[j]
            nb_slip[j] |= slip_qp[i]
        assert np.all(nb_slip[extra])
        assert extra.sum() <= 0.03 * net.n  # measured 12 of 591 at 89 N (bench/contact.py)
        # the inner loop stops on step size; at E_thresh = 1e-11 m the force defect is
        # bounded by k_e * E_thresh * (sweeps to converge ~1e3) ~ 1e-3 N
        assert np.allclose(alg1.f[k].sum(axis=0), [F, 0.0], atol=1e-3)
        # slipping beams carry mu f_z in both methods
        slip = ~a_stick & ~s.stick
        assert np.allclose(np.linalg.norm(alg1.f[k][slip], axis=1), glim[slip], rtol=1e-6)
        # interior point: complementarity gap / smallest slip (~1e-7 m) -> ~1e-5 relative
        assert np.allclose(np.linalg.norm(s.f[slip], axis=1), glim[slip], rtol=1e-4)


def test_cone_variants_agree(net):
    s_disc = solve_beam_spring(net, [89.0, 0.0], method="socp")
    s_box = solve_beam_spring(net, [89.0, 0.0], method="qp", cone="box")
    # box circumscribes the disc: it carries more per beam, so it sticks at least as much
    assert s_box.stick.sum() >= s_disc.stick.sum()


def _hertz_grid(n=40, a=1e-3, P=10.0):
    h = 2 * a / n
    xs = (np.arange(n) - n / 2 + 0.5) * h
    X, Y = np.meshgrid(xs, xs)
    m = X ** 2 + Y ** 2 < a * a
    cen = np.column_stack([X[m], Y[m]])
    p0 = 3 * P / (2 * np.pi * a * a)
    fz = p0 * np.sqrt(1 - (cen ** 2).sum(1) / a ** 2) * h * h
    return cen, h, fz * (P / fz.sum()), a, P


@pytest.fixture(scope="module")
def hertz():
    cen, h, fz, a, P = _hertz_grid()
    G, nu = 1e9, 0.0  # nu = 0: Cattaneo-Mindlin is exact (no x-y coupling)
    return cen, h, fz, a, P, G, nu, halfspace_compliance(cen, (h / 2, h / 2), G, nu)


@pytest.mark.parametrize("ratio", [0.3, 0.7])
@pytest.mark.parametrize("method", ["qp", "lcp"])
def test_cattaneo_mindlin(hertz, ratio, method):
    cen, h, fz, a, P, G, nu, C = hertz
    assert len(cen) >= 1000
    mu = 0.5
    s = solve_tangential(C, fz, mu, Q=[ratio * mu * P, 0.0], method=method)
    assert s.status is ContactStatus.OPTIMAL
    c_num = np.sqrt(s.stick.sum() * h * h / np.pi)
    assert abs(c_num / a / (1 - ratio) ** (1 / 3) - 1) < 0.03  # issue tolerance (grid h/a = 0.05)
    delta = 3 * mu * P * (2 - nu) / (16 * G * a) * (1 - (1 - ratio) ** (2 / 3))  # Johnson 7.43
    assert abs(s.shift[0] / delta - 1) < 0.02  # issue tolerance
    assert abs(s.f[:, 0].sum() - ratio * mu * P) < 1e-9


def test_halfspace_reciprocity_and_point_limit():
    cen = np.array([[0.0, 0.0], [0.01, 0.0], [0.0, 0.01]])
    C = halfspace_compliance(cen, (1e-5, 1e-5), 1e6, 0.3)
    assert np.allclose(C, C.T, rtol=1e-8)  # Maxwell-Betti
    # far field = Cerruti point force: u_x = (2(1-nu)/r + 2 nu x^2/r^3)/(4 pi G)
    assert np.isclose(C[1, 0], (2 * 0.7 / 0.01 + 2 * 0.3 / 0.01) / (4 * np.pi * 1e6), rtol=1e-5)
    assert np.isclose(C[2, 0], (2 * 0.7 / 0.01) / (4 * np.pi * 1e6), rtol=1e-5)


def test_pressure_converges_and_shapes():
    Lx, Ly = patch_radii(69e3, FZ)
    x = np.linspace(0, 0.95 * Lx, 20)
    for rho in (0.945, 0.86):
        ref = -fourier_michell(Lx, 0.128, rho=rho, n_nodes=160, n_terms=200).sigma_rr_x(x)
        errs = [np.abs(-fourier_michell(Lx, 0.128, rho=rho, n_nodes=m, n_terms=t).sigma_rr_x(x) - ref).max()
                for m, t in ((12, 15), (24, 30), (48, 60))]
        assert errs[2] < errs[0]  # refinement converges (nodes and Legendre terms together)
        assert errs[1] < 1e-4 * np.abs(ref).max()  # default-size solution converged to 1e-4
        b = ref
        assert np.all(b > 0)  # compressive contact stress
        if rho > 0.9:
            assert np.argmax(b) > len(x) // 2  # peak near the edge (Fig. 4.13, thin layer)
        else:
            assert b[0] > b[-1] and np.argmax(b) < len(x) // 2  # central peak (rho = 0.86)
    pn = normal_pressure(Lx, Ly, FZ, fourier_michell(Lx, 0.128, h=0.0035))
    X, Y = np.meshgrid(np.linspace(-Lx, Lx, 801), np.linspace(-Ly, Ly, 801))
    tot = pn(X, Y).sum() * (2 * Lx / 800) * (2 * Ly / 800)
    assert abs(tot / FZ - 1) < 5e-3  # (4.8) closes F_z; grid quadrature error of the ellipse edge


def test_patch_geometry():
    H, Rc = patch_geometry(0.03, 0.02, 0.128)
    assert np.isclose(H, np.sqrt(0.128 ** 2 - 0.03 ** 2))
    d = 0.128 - H
    # circle through the patch edge (+-Ly, 0) and the tread crown at depth d
    assert np.isclose((Rc - d) ** 2 + 0.02 ** 2, Rc ** 2)


def test_psecr_sigma_z_boundaries():
    h, Pn, Pa = 3.5e-3, 1.1e5, 6.9e4
    assert np.isclose(sigma_z(h, Pn, Pa, h), -Pn)  # road side carries -P_n
    assert np.isclose(sigma_z(-h, Pn, Pa, h), -Pa)  # inner side carries -P_air
    assert np.isclose(gamma(3.5e-3, 3.5e-3), 1.0)


def test_psecr_calibration_recovers_K():
    rng = np.random.default_rng(0)
    M1 = M2 = 60
    sx = rng.uniform(-1e5, 1e5, M1)
    tp = rng.uniform(0, 1e5, M2)
    noise = 0.01  # V
    Vs = K_HAT_X @ np.vstack([sx, np.zeros(M1)]) + noise * rng.standard_normal((2, M1))
    Vt = K_HAT_X @ np.vstack([np.zeros(M2), tp]) + noise * rng.standard_normal((2, M2))
    cal = calibrate(sx, tp, Vs, Vt)
    z = (cal.K - K_HAT_X) / cal.se
    assert np.all(np.abs(z) < 3.5)  # 3.5 standard errors: a 2x2 family-wise false alarm < 0.2%
    # kappa |sigma_x0|^m of Sec. 4.5.3: 29.74 * (6e4)^0.68 = 5.27e4 Pa as printed
    assert np.isclose(29.74 * 6e4 ** 0.68, 5.27e4, rtol=5e-3)


def test_bad_input():
    with pytest.raises(ConfigError):
        solve_tangential(np.eye(2), [1, 1], 0.5)
    with pytest.raises(ConfigError):
        solve_tangential(np.eye(2), [1, 1], -0.5, Q=[0.1, 0])
    with pytest.raises(ConfigError):
        Algorithm1Options(eta=1.5)


def test_restoring_sign_friction_along_load(net):
    # with f_b = -k_b delta every beam's friction points along F_f (Fig. 4.16(c) is > 0)
    s = solve_beam_spring(net, [89.0, 0.0], bending_sign="restoring")
    assert np.allclose(s.f.sum(axis=0), [89.0, 0.0], atol=1e-9)  # (4.14) still closes
    assert np.all(s.f[:, 0] > 0)
    p = solve_beam_spring(net, [89.0, 0.0])
    centre = np.argmin(np.linalg.norm(net.centers, axis=1))
    # printed sign: the stuck patch centre carries f_f = -f_b, against F_f
    assert p.stick[centre] and p.f[centre, 0] < 0
