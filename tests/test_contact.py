"""Tests of models/contact: stick-slip QP/LCP vs Algorithm 1, physics checks,
Cattaneo-Mindlin on a half-space, pressure model, PSECR calibration."""

from __future__ import annotations

import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.models.contact.algorithm1 import Algorithm1Options, algorithm1
from singletrack.models.contact.beam_spring import beam_network, network_kkt, network_loads, solve_beam_spring
from singletrack.models.contact.cg import pk_cg_box
from singletrack.models.contact.halfspace import grid_compliance, halfspace_compliance
from singletrack.models.contact.pressure import fourier_michell, normal_pressure, patch_geometry, patch_radii
from singletrack.models.contact.psecr import K_HAT_X, calibrate, gamma, sigma_z
from singletrack.models.contact.tangential import solve_tangential
from singletrack.status import SolveStatus as ContactStatus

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


def _onset_force(net):
    """Smallest F_fx at which the all-stick state w = 0, f = -g stops being admissible.

    While every |g_i| <= mu f_z,i, w = 0 satisfies the KKT conditions exactly, so
    the first slip is where max_i |g_i(F)|/(mu f_z,i) reaches 1 (a scalar root)."""
    from scipy.optimize import brentq

    glim = net.mu * net.fz

    def ratio(F):
        f_b, f_dP, _ = network_loads(net, [F, 0.0])
        return np.max(np.linalg.norm(f_b + f_dP, axis=1) / glim) - 1.0

    return brentq(ratio, 1.0, net.mu * net.fz.sum() * 0.99, xtol=1e-12), ratio


def test_slip_starts_on_boundary(net):
    F0, ratio = _onset_force(net)
    below = solve_beam_spring(net, [0.99 * F0, 0.0])
    assert below.stick.all()  # all-stick is the exact solution below the onset
    assert below.kkt_residual < 1e-10  # certified by the KKT polish
    s = solve_beam_spring(net, [1.02 * F0, 0.0])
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


def test_qp_is_kkt_point_and_algorithm1_fixed_point(net, alg1):
    """The 12-beam difference at 89 N: both states are fixed points of Algorithm 1,
    only the QP's satisfies maximum dissipation (slip opposite friction)."""
    for k, F in enumerate((44.5, 89.0)):
        s = solve_beam_spring(net, [F, 0.0])
        q = network_kkt(net, [F, 0.0], s.w, s.f, s.stick)
        scale = (net.mu * net.fz).max()
        # QP: every KKT condition to rounding (1e-12 of the largest friction limit)
        assert q.equilibrium < 1e-12 * scale and q.coulomb_excess < 1e-12 * scale
        assert q.stick_slip == 0.0 and q.slip_saturation < 1e-12 * scale
        assert np.nanmax(q.misalignment) < 1e-6  # rad; Newton-polished to ~1e-8
        # ... and it is a fixed point of the printed Algorithm 1: one sweep, nothing moves
        r = algorithm1(net, [F], options=Algorithm1Options(dF=F, E_thresh=1e-11), initial=(s.w, s.stick))
        assert r.sweeps[0] == 1 and np.array_equal(r.stick[0], s.stick)
        assert np.abs(r.w[0] - s.w).max() < 1e-11  # below E_thresh
        # Algorithm 1's own fixed point: balanced and saturated, but not aligned
        a = network_kkt(net, [F, 0.0], alg1.w[k], alg1.f[k], alg1.stick[k])
        assert a.coulomb_excess < 1e-12 * scale
        assert a.equilibrium < 1e-4  # N: stopped on the step size E_thresh (k_e E_thresh ~ 1e-6 N/step)
        assert np.nanmax(a.misalignment) > np.radians(5)  # measured 8.4 and 15.5 deg
        assert a.energy > q.energy  # the QP state is the unique minimiser of J


@pytest.mark.slow
def test_aligned_flow_algorithm1_reproduces_qp(net):
    # Algorithm 1 with the maximum-dissipation slip rule is projected block Gauss-Seidel
    # on the same convex problem: identical stick sets, forces to its step tolerance
    r = algorithm1(net, [44.5, 89.0], options=Algorithm1Options(dF=44.5 / 4, E_thresh=1e-11, flow="aligned"))
    for k, F in enumerate((44.5, 89.0)):
        s = solve_beam_spring(net, [F, 0.0])
        assert np.array_equal(r.stick[k], s.stick)
        assert np.abs(r.f[k] - s.f).max() < 1e-4  # N; measured 4e-6 (E_thresh = 1e-11 m)


@pytest.mark.parametrize("Ff", [[89.0, 0.0], [60.0, 60.0], [120.0, -40.0]])
def test_semismooth_newton_matches_interior_point(net, Ff):
    # two independent solvers of the same SOCP: semismooth Newton (default) and Clarabel + polish
    s = solve_beam_spring(net, Ff)
    r = solve_beam_spring(net, Ff, solver="clarabel")
    assert s.status is ContactStatus.OPTIMAL and s.kkt_residual < 1e-10
    assert np.array_equal(s.stick, r.stick)
    assert np.abs(s.f - r.f).max() < 1e-10 * (net.mu * net.fz).max()  # both certified to ~1e-13
    assert np.allclose(s.f.sum(axis=0), Ff, atol=1e-9)  # (4.14)


def test_tilted_pressure_mirrors_and_moves_stick_zone():
    from singletrack.models.contact.pressure import tilted_pressure

    Lx, Ly = patch_radii(69e3, FZ)
    pn = normal_pressure(Lx, Ly, FZ, fourier_michell(Lx, 0.128, h=0.0035))
    nets = {k: beam_network(Lx, Ly, tilted_pressure(pn, Lx, k), Fz=FZ) for k in (-0.2, 0.2)}
    s = {k: solve_beam_spring(nt, [170.0, 0.0]) for k, nt in nets.items()}
    # mirror symmetry x -> -x of the grid: kappa and -kappa give mirrored stick sets
    c = nets[0.2].centers
    mirror = np.lexsort((c[:, 1], -c[:, 0]))  # index of the mirror image, same ordering
    order = np.lexsort((c[:, 1], c[:, 0]))
    assert np.array_equal(s[0.2].stick[order], s[-0.2].stick[mirror])
    # the stick zone follows the higher pressure (Remark 4.2: toward the leading edge x > 0)
    assert c[s[0.2].stick, 0].mean() > 0.05 * Lx
    with pytest.raises(ConfigError):
        tilted_pressure(pn, Lx, 1.0)


def _disc_case(n):
    cen, h, fz, a, P = _hertz_grid(n=n)
    return cen, fz, halfspace_compliance(cen, (h / 2, h / 2), 1e9, 0.0)


def test_disc_polish_certifies_sets():
    # dense half-space compliance, 2-D load, exact disc: box CG seeds the Newton polish
    cen, fz, C = _disc_case(16)
    mu, Q = 0.5, np.array([1.2, 1.2])
    s = solve_tangential(C, fz, mu, Q=Q, method="cg", cone="disc")
    g = mu * fz
    v = s.shift[None, :] - s.u
    S = s.stick
    scale = np.abs(s.u).max()
    assert s.kkt_residual < 1e-10
    assert np.abs(v[S]).max() < 1e-10 * scale  # stick: u_i = shift
    assert np.abs(np.linalg.norm(s.f[~S], axis=1) - g[~S]).max() < 1e-12 * g.max()  # slip: saturated
    cross = v[~S, 0] * s.f[~S, 1] - v[~S, 1] * s.f[~S, 0]
    assert np.abs(cross).max() < 1e-10 * scale * g.max()  # slip parallel to the force
    assert np.all((v[~S] * s.f[~S]).sum(1) >= 0)  # ... and along it
    assert np.allclose(s.f.sum(axis=0), Q, atol=1e-12)
    # the box solution (a larger friction set) sticks at least as much
    b = solve_tangential(C, fz, mu, Q=Q, method="cg", cone="box")
    assert b.stick.sum() >= S.sum()


@pytest.mark.slow
def test_disc_socp_polish_matches_cg_disc():
    # the interior point alone leaves every cell ~1e-4 inside its disc (no slip found);
    # polished from it, the SOCP gives the sets of the CG-seeded polish
    cen, fz, C = _disc_case(12)
    mu, Q = 0.5, np.array([1.2, 1.2])
    raw = solve_tangential(C, fz, mu, Q=Q, method="socp", polish=False)
    s = solve_tangential(C, fz, mu, Q=Q, method="socp")
    r = solve_tangential(C, fz, mu, Q=Q, method="cg", cone="disc")
    assert s.kkt_residual < 1e-10 and r.kkt_residual < 1e-10
    assert np.array_equal(s.stick, r.stick) and not np.array_equal(raw.stick, r.stick)
    assert np.abs(s.f - r.f).max() < 1e-10 * fz.max()
    # scalar x problem: the polish is the active-set LCP warm-started
    sx = solve_tangential(C, fz, mu, Q=[1.5, 0.0], method="socp")
    lx = solve_tangential(C, fz, mu, Q=[1.5, 0.0], method="lcp")
    assert np.array_equal(sx.stick, lx.stick)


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


@pytest.mark.parametrize("ratio", [0.3, 0.7])
def test_cattaneo_mindlin_cg_fft(hertz, ratio):
    cen, h, fz, a, P, G, nu, C = hertz
    mu = 0.5
    Cg = grid_compliance(cen, h, G, nu)
    # the FFT operator is the dense Cerruti matrix (1e-12: rounding of the FFT)
    assert np.abs(Cg.toarray() - C).max() < 1e-12 * C.max()
    s = solve_tangential(Cg, fz, mu, Q=[ratio * mu * P, 0.0], method="cg")
    assert s.status is ContactStatus.OPTIMAL and s.kkt_residual < 1e-10
    c_num = np.sqrt(s.stick.sum() * h * h / np.pi)
    assert abs(c_num / a / (1 - ratio) ** (1 / 3) - 1) < 0.03  # issue tolerance
    delta = 3 * mu * P * (2 - nu) / (16 * G * a) * (1 - (1 - ratio) ** (2 / 3))  # Johnson 7.43
    assert abs(s.shift[0] / delta - 1) < 0.02  # issue tolerance
    assert abs(s.f[:, 0].sum() - ratio * mu * P) < 1e-9
    # independent method: the active-set LCP gives the same sets and forces
    ref = solve_tangential(C, fz, mu, Q=[ratio * mu * P, 0.0], method="lcp")
    assert np.array_equal(ref.stick, s.stick)
    assert np.abs(ref.f - s.f).max() < 1e-8 * fz.max()  # both at 1e-10 KKT tolerance
    # the multiplier is the shift: prescribing it gives back the total force
    t = solve_tangential(Cg, fz, mu, shift=[s.shift[0], 0.0], method="cg")
    assert abs(t.f[:, 0].sum() / (ratio * mu * P) - 1) < 1e-8  # 1e-10 KKT / compliance conditioning


def test_pk_cg_box_two_groups_matches_exact_solution():
    # a 2-cell problem solved by hand: C = [[2, 1], [1, 2]], |f_i| <= (1, 0.2), sum f = 1
    C = np.array([[2.0, 1.0], [1.0, 2.0]])
    r = pk_cg_box(lambda v: C @ v, [1.0, 0.2], Q=[1.0])
    # unconstrained minimiser (0.5, 0.5) violates cell 2: f_2 = 0.2, f_1 = 0.8
    assert np.allclose(r.f, [0.8, 0.2], atol=1e-14) and r.converged
    assert np.array_equal(r.stick, [True, False])
    assert np.isclose(r.shift[0], 2 * 0.8 + 0.2)  # u_1 = shift on the stick cell
    # two groups (x, y) with a block-diagonal C reproduce the two scalar solutions
    Cb = np.kron(np.eye(2), C)
    r2 = pk_cg_box(lambda v: Cb @ v, [1.0, 0.2, 1.0, 0.2], groups=[0, 0, 1, 1], Q=[1.0, -1.0])
    assert np.allclose(r2.f, [0.8, 0.2, -0.8, -0.2], atol=1e-14)


def test_box_sum_projection_matches_bisection():
    from singletrack.models.contact.cg import _project_sum

    rng = np.random.default_rng(3)
    for _ in range(20):
        m = int(rng.integers(1, 40))
        hi = rng.uniform(0.0, 2.0, m)
        lo = -hi
        z = rng.normal(0.0, 2.0, m)
        target = rng.uniform(lo.sum(), hi.sum())
        f = _project_sum(z, lo, hi, target)
        # reference: f = clip(z + lam) with sum f(lam) = target, lam by bisection (monotone)
        a, b = -10.0, 10.0
        for _k in range(200):
            lam = 0.5 * (a + b)
            a, b = (lam, b) if np.clip(z + lam, lo, hi).sum() < target else (a, lam)
        ref = np.clip(z + 0.5 * (a + b), lo, hi)
        assert np.abs(f - ref).max() < 1e-12  # bisection to 2^-200 of the bracket; rounding
        assert abs(f.sum() - target) < 1e-12 and np.all(f >= lo) and np.all(f <= hi)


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
