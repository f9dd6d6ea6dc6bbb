"""Tests of singletrack.ocp.paths: geometric paths, speed profiles, trajectories, scenarios.

Derivative checks use central differences ``(f(x+h) - f(x-h)) / 2h``.  Their
error is ``h^2/6 |f'''|`` (truncation) plus ``~eps |f| / h`` (rounding), so
each check's tolerance is built from those two terms: ``|f'''|`` -- the size of
the derivative two orders above the one compared -- is estimated from a
coarse second difference of the compared derivative, and the rounding term
from the largest value of ``f``.  Any real error in a derivative formula is
O(1) relative and far above these bounds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from singletrack.errors import ConfigError
from singletrack.ocp.paths import (
    ANALYTIC,
    Arc,
    CirclePath,
    ClothoidSplinePath,
    ConstantSpeed,
    CurvatureSpeedProfile,
    HarmonicSpeed,
    LissajousTrajectory,
    ParametricPath,
    PathTrajectory,
    PiecewiseLinearSpeed,
    Polyline,
    SplineSpeed,
    Straight,
    agile_eight_2_67,
    circle_trajectory,
    eight_2_66,
    eight_25m_path,
    eight_25m_trajectory,
    general_path,
    general_trajectory,
    require_continuity,
    smoothstep_coefficients,
)

EPS = np.finfo(float).eps


# ----------------------------------------------------------------------------- fixtures

@pytest.fixture(scope="module")
def general():
    return general_trajectory()


@pytest.fixture(scope="module")
def eight():
    return eight_25m_trajectory()


def _open_clothoid():
    return ClothoidSplinePath([Straight(40.0), Arc(30.0, 1.2), Arc(20.0, -2.0), Straight(25.0)],
                              transition_length=[10.0, 6.0, 8.0], start=(3.0, -2.0), start_heading=0.4)


def _spline_path():
    """A non-Lissajous parametric curve (open): a quartic-in-tau planar curve."""
    def fn(tau, order):
        tau = np.asarray(tau, dtype=float)
        c = np.array([[0.0, 10.0, 2.0, -0.3, 0.01], [0.0, 1.0, 3.0, 0.2, -0.02]])  # X, Y coefficients
        out = np.zeros((order + 1, tau.shape[0], 2))
        for k in range(order + 1):
            for j in range(k, 5):
                out[k, :, :] += (math.factorial(j) / math.factorial(j - k)) * np.outer(tau ** (j - k), c[:, j])
        return out
    return ParametricPath(fn, (0.0, 5.0), n_panels=256)


PATHS = {
    "circle": lambda: CirclePath(12.0, center=(1.0, 2.0), start_angle=0.3, direction=-1),
    "clothoid_open": _open_clothoid,
    "general_path": general_path,
    "eight_path": eight_25m_path,
    "lissajous_path": lambda: LissajousTrajectory.eight_2_66().path(),
    "parametric_open": _spline_path,
}


def _fd_check(f, x, order, h, h2):
    """Central-difference check of every derivative order of ``f(x, order) -> (order+1, N, ...)``."""
    F = f(x, order)
    Fp, Fm = f(x + h, order), f(x - h, order)
    Gp, Gm = f(x + h2, order), f(x - h2, order)
    for k in range(order):
        fd = (Fp[k] - Fm[k]) / (2 * h)
        # |f_k'''| = |f_{k+1}''| estimated by a coarse second difference of f_{k+1}
        third = np.abs(Gp[k + 1] - 2 * F[k + 1] + Gm[k + 1]).max() / h2**2
        tol = 2.0 * (h * h / 6.0 * third + 1e3 * EPS * np.abs(F[k]).max() / h) + 1e-13 * np.abs(F[k + 1]).max()
        err = np.abs(fd - F[k + 1]).max()
        assert err <= tol, f"derivative order {k + 1}: FD error {err:.3g} > tol {tol:.3g}"


# ----------------------------------------------------------------------------- paths


@pytest.mark.parametrize("name", sorted(PATHS))
def test_path_derivatives_match_finite_differences(name):
    p = PATHS[name]()
    rng = np.random.default_rng(1)
    h = 1e-3 * min(1.0, p.length / 100)
    s = rng.uniform(0.1, p.length - 0.1, 25)
    _fd_check(lambda x, o: p.derivatives(x, o), s, 4, h, 20 * h)
    # curvature derivatives and curvature = d(heading)/ds
    _fd_check(lambda x, o: p.curvature_derivatives(x, o), s, 2, h, 20 * h)
    dpsi = (p.heading(s + h) - p.heading(s - h)) / (2 * h)
    np.testing.assert_allclose(dpsi, p.curvature(s), atol=1e-7, rtol=0)
    # arc-length parameterization: unit tangent, curvature = p' x p''
    D = p.derivatives(s, 2)
    np.testing.assert_allclose(np.hypot(D[1, :, 0], D[1, :, 1]), 1.0, atol=1e-12)
    np.testing.assert_allclose(D[1, :, 0] * D[2, :, 1] - D[1, :, 1] * D[2, :, 0], p.curvature(s), atol=1e-12)
    # heading agrees with the tangent direction
    psi = p.heading(s)
    np.testing.assert_allclose(np.cos(psi), D[1, :, 0], atol=1e-12)
    np.testing.assert_allclose(np.sin(psi), D[1, :, 1], atol=1e-12)
    assert p.continuity >= 4


def test_scalar_and_vector_shapes():
    p = general_path()
    assert p.position(3.0).shape == (2,)
    assert p.derivatives(3.0).shape == (5, 2)
    assert p.derivatives([1.0, 2.0, 3.0], 2).shape == (3, 3, 2)
    assert isinstance(p.heading(3.0), float) and isinstance(p.curvature(3.0), float)
    assert p.curvature_derivatives(3.0, 4).shape == (5,)
    assert p.curvature_derivatives(np.zeros(4), 1).shape == (2, 4)
    tr = general_trajectory()
    assert tr.evaluate(1.0).shape == (5, 2)
    assert tr.evaluate([1.0, 2.0], 3).shape == (4, 2, 2)
    np.testing.assert_allclose(tr.evaluate([1.0, 2.0])[:, 1], tr.evaluate(2.0), rtol=0, atol=1e-12)
    with pytest.raises(ConfigError, match="order"):
        p.derivatives(1.0, 5)
    with pytest.raises(ConfigError, match="1-D"):
        p.position(np.zeros((2, 2)))
    with pytest.raises(ConfigError, match="finite"):
        tr.evaluate(float("nan"))


def test_circle_length_curvature_and_sense():
    for direction in (1, -1):
        c = CirclePath(25.0, direction=direction)
        assert c.length == pytest.approx(2 * math.pi * 25.0, rel=1e-15)
        np.testing.assert_allclose(c.curvature(np.linspace(0, 300, 7)), direction / 25.0, rtol=1e-15)
        assert c.closed and c.continuity == ANALYTIC
        # positive curvature turns toward +Y (right in SAE): the tangent rotates counter-clockwise in X-Y
        t0, t1 = c.tangent(0.0), c.tangent(1.0)
        assert np.sign(t0[0] * t1[1] - t0[1] * t1[0]) == direction
        # unwrapped heading: one lap adds direction * 2 pi
        assert c.heading(c.length + 1.0) - c.heading(1.0) == pytest.approx(direction * 2 * math.pi)
        np.testing.assert_allclose(c.position(c.length + 3.0), c.position(3.0), atol=1e-12)
    with pytest.raises(ConfigError, match="radius"):
        CirclePath(-1.0)
    with pytest.raises(ConfigError, match="direction"):
        CirclePath(1.0, direction=2)


def test_lissajous_arc_length_against_quad():
    tr = LissajousTrajectory.eight_2_66()
    p = tr.path()
    ref, _ = integrate.quad(lambda t: np.hypot(*tr.evaluate(t, 1)[1]), 0.0, 40.0, limit=400,
                            epsabs=1e-12, epsrel=1e-13)
    assert p.length == pytest.approx(ref, rel=1e-12)
    # s -> tau -> s round trip, and position consistency with the tau parameterization
    s = np.linspace(0.0, p.length, 11)
    tau = p.tau_of_s(s)
    np.testing.assert_allclose(p.position(s), tr.evaluate_tau(tau, 0)[0], atol=1e-9)
    assert p.tau_of_s(120.0) == pytest.approx(_brentq_tau(tr, 120.0), abs=1e-9)
    assert p.closed and p.heading(p.length + 1.0) == pytest.approx(p.heading(1.0), abs=1e-9)  # an "8" turns 0


def _brentq_tau(tr, s_target):
    from scipy.optimize import brentq

    def arc(x):
        return integrate.quad(lambda t: np.hypot(*tr.evaluate(t, 1)[1]), 0, x, epsabs=1e-13, epsrel=1e-13)[0]

    return brentq(lambda x: arc(x) - s_target, 0.0, 40.0, xtol=1e-14)


def test_parametric_path_validation():
    with pytest.raises(ConfigError, match="regular"):
        ParametricPath(lambda tau, o: np.zeros((o + 1, np.size(tau), 2)), (0.0, 1.0))
    with pytest.raises(ConfigError, match="close"):
        ParametricPath(lambda tau, o: np.stack([np.stack([tau, 0 * tau], -1)] +
                                               [np.stack([np.ones_like(tau) * (k == 1), 0 * tau], -1)
                                                for k in range(1, o + 1)]), (0.0, 1.0), closed=True)
    with pytest.raises(ConfigError, match="shape"):
        ParametricPath(lambda tau, o: np.zeros(3), (0.0, 1.0))


def test_clothoid_position_against_independent_integration():
    p = _open_clothoid()
    bp = p.breakpoints
    for s in (5.0, 47.3, 90.0, p.length):
        pts = bp[(bp > 0) & (bp < s)]
        x = integrate.quad(lambda u: math.cos(p.heading(u)), 0.0, s, points=pts, limit=200, epsabs=1e-13)[0]
        y = integrate.quad(lambda u: math.sin(p.heading(u)), 0.0, s, points=pts, limit=200, epsabs=1e-13)[0]
        np.testing.assert_allclose(p.position(s), np.array([3.0 + x, -2.0 + y]), atol=1e-10)
    # total turning = sum of arc angles; nominal length = sum of primitive lengths
    assert p.heading(p.length) - p.heading(0.0) == pytest.approx(1.2 - 2.0, abs=1e-13)
    assert p.length == pytest.approx(40.0 + 30.0 * 1.2 + 20.0 * 2.0 + 25.0, rel=1e-14)
    assert p.continuity == 5 and p.heading(0.0) == pytest.approx(0.4)
    # the curvature levels and a C^3 transition: kappa reaches 1/30 inside the first arc
    assert p.curvature(40.0 + 5.0 + 10.0) == pytest.approx(1 / 30, rel=1e-13)
    assert p.curvature(2.0) == 0.0
    with pytest.raises(ConfigError, match="outside"):
        p.position(p.length + 1.0)


def test_clothoid_options_and_validation():
    jump = ClothoidSplinePath([Straight(10.0), Arc(10.0, 1.0)], transition_length=0.0)
    assert jump.continuity == 1
    smooth4 = ClothoidSplinePath([Straight(10.0), Arc(10.0, 1.0)], transition_length=4.0, smoothness=4)
    assert smooth4.continuity == 6
    with pytest.raises(ConfigError, match="shorter than"):
        ClothoidSplinePath([Straight(5.0), Arc(10.0, 1.0)], transition_length=20.0)
    with pytest.raises(ConfigError, match="does not close"):
        ClothoidSplinePath([Straight(10.0), Arc(10.0, math.pi)], transition_length=2.0, closed=True)
    with pytest.raises(ConfigError, match="transition_length needs"):
        ClothoidSplinePath([Straight(10.0), Arc(10.0, 1.0)], transition_length=[1.0, 2.0])
    with pytest.raises(ConfigError, match="Arc.angle"):
        Arc(10.0, 0.0)
    # smoothstep: S(0)=0, S(1)=1, symmetric, and vanishing end derivatives
    for n in (1, 2, 3, 4):
        c = smoothstep_coefficients(n)
        poly = np.polynomial.Polynomial(c)
        assert poly(0.0) == 0.0 and poly(1.0) == pytest.approx(1.0)
        assert poly(0.3) + poly(0.7) == pytest.approx(1.0)
        for k in range(1, n + 1):
            assert abs(poly.deriv(k)(0.0)) < 1e-12 and abs(poly.deriv(k)(1.0)) < 1e-9


def test_closed_clothoid_wraps():
    p = general_path()
    s = np.array([-30.0, 3.0, 1200.0])
    np.testing.assert_allclose(p.position(s + p.length), p.position(s), atol=1e-9)
    np.testing.assert_allclose(p.derivatives(s + 2 * p.length), p.derivatives(s), atol=1e-9)
    np.testing.assert_allclose(p.heading(s + p.length), p.heading(s) + 2 * math.pi, atol=1e-12)
    np.testing.assert_allclose(p.position(0.0), [0.0, 0.0], atol=1e-12)


def test_polyline_is_c0():
    pl = Polyline([[0, 0], [10, 0], [10, 10]])
    assert pl.continuity == 0 and pl.length == pytest.approx(20.0)
    np.testing.assert_allclose(pl.position(15.0), [10.0, 5.0])
    np.testing.assert_allclose(pl.tangent(15.0), [0.0, 1.0])
    np.testing.assert_allclose(pl.heading([5.0, 15.0]), [0.0, math.pi / 2])
    assert pl.curvature(5.0) == 0.0
    D = pl.derivatives(np.array([3.0, 14.0]), 4)
    fd = (pl.position(np.array([3.0, 14.0]) + 1e-6) - pl.position(np.array([3.0, 14.0]) - 1e-6)) / 2e-6
    np.testing.assert_allclose(fd, D[1], atol=1e-8)
    closed = Polyline([[0, 0], [10, 0], [10, 10], [0, 10]], closed=True)
    assert closed.length == pytest.approx(40.0)
    assert closed.heading(41.0) == pytest.approx(closed.heading(1.0) + 2 * math.pi)
    with pytest.raises(ConfigError, match="coincide"):
        Polyline([[0, 0], [0, 0], [1, 1]])


# ----------------------------------------------------------------------------- speed profiles


def test_speed_profile_derivatives_and_continuity():
    p = general_path()
    profiles = {
        "harmonic": HarmonicSpeed(10.0, 3.0, 50.0, phase=0.3),
        "spline": SplineSpeed(np.linspace(0, 100, 11), 10 + np.sin(np.linspace(0, 3, 11))),
        "spline_periodic": SplineSpeed(np.linspace(0, 100, 11), 10 + np.sin(np.linspace(0, 2 * np.pi, 11)),
                                       periodic=True),
        "curvature": CurvatureSpeedProfile(p, 20.0, 3.0, 60.0),
    }
    for name, sp in profiles.items():
        x = np.random.default_rng(2).uniform(1.0, 99.0, 30) if name != "curvature" else \
            np.linspace(1.0, p.length - 1.0, 40)
        h = 1e-3
        _fd_check(lambda xx, o: sp.derivatives(xx, o), x, 3, h, 20 * h)
        assert sp.continuity >= 4, name
    pl = PiecewiseLinearSpeed([0.0, 10.0, 30.0], [5.0, 7.0, 6.0])
    assert pl.continuity == 0
    np.testing.assert_allclose(pl.derivatives([5.0, 20.0], 1), [[6.0, 6.5], [0.2, -0.05]])
    with pytest.raises(ConfigError, match="support"):
        pl.speed(31.0)
    with pytest.raises(ConfigError, match="speeds"):
        PiecewiseLinearSpeed([0.0, 1.0], [1.0, 0.0])
    with pytest.raises(ConfigError, match="amplitude"):
        HarmonicSpeed(1.0, 2.0, 10.0)


def test_curvature_speed_profile_bounds():
    p = general_path()
    sp = CurvatureSpeedProfile(p, 20.0, 3.0, 60.0)
    s = np.linspace(0.0, p.length, 50001)
    v = sp.speed(s)
    a_lat = v**2 * np.abs(p.curvature(s))
    assert a_lat.max() < 3.0
    assert v.max() == pytest.approx(20.0, abs=1e-9) and v.max() <= 20.0 + 1e-9
    assert sp.speed(130.0) == pytest.approx(20.0, abs=1e-9)  # mid of the 400 m straight through s = 0
    # slower in the tightest turn: R = 60 m gives 1/sqrt(1/400 + 1/180) m/s
    assert v.min() == pytest.approx(1 / math.sqrt(1 / 400 + 1 / (60 * 3.0)), rel=1e-6)


# ----------------------------------------------------------------------------- trajectories


TRAJ = {
    "lissajous_2_66": lambda: LissajousTrajectory.eight_2_66(),
    "lissajous_2_67": lambda: LissajousTrajectory.agile_eight_2_67(),
    "circle": lambda: circle_trajectory(25.0, 8.0),
    "general": general_trajectory,
    "eight": eight_25m_trajectory,
    "open_spline_speed": lambda: PathTrajectory(_open_clothoid(), SplineSpeed(
        np.linspace(0.0, _open_clothoid().length, 8), [4.0, 6.0, 9.0, 7.0, 5.0, 6.0, 8.0, 8.5])),
    "parametric_time_domain": lambda: PathTrajectory(_spline_path(), SplineSpeed(
        np.linspace(0.0, 5.0, 6), [3.0, 4.0, 5.0, 5.0, 4.0, 3.0], domain="t")),
}


@pytest.mark.parametrize("name", sorted(TRAJ))
def test_trajectory_derivatives_match_finite_differences(name):
    tr = TRAJ[name]()
    T = tr.duration if tr.duration is not None else tr.period
    t = np.random.default_rng(3).uniform(0.05 * T, 0.95 * T, 25)
    _fd_check(lambda x, o: tr.evaluate(x, o), t, 4, 1e-4, 2e-3)
    assert tr.continuity >= 4


@pytest.mark.parametrize("name", ["general", "eight", "open_spline_speed", "circle"])
def test_path_trajectory_speed_and_progress(name):
    tr = TRAJ[name]()
    T = tr.duration if tr.duration is not None else tr.period
    t = np.linspace(0.0, T, 301)
    d = tr.evaluate(t, 1)
    sd = tr.progress(t, 1)
    s_lap = np.mod(sd[0], tr.path.length) if tr.path.closed else sd[0]
    np.testing.assert_allclose(np.hypot(d[1, :, 0], d[1, :, 1]), tr.speed.speed(s_lap), rtol=1e-12)
    np.testing.assert_allclose(d[1], tr.path.tangent(sd[0]) * sd[1][:, None], atol=1e-11)
    np.testing.assert_allclose(d[0], tr.path.position(sd[0]), atol=1e-9)
    # s(t) inverts t(s): t(s) by an independent quadrature of 1/v
    for tt in (0.3 * T, 0.77 * T):
        s = tr.progress(tt, 0)[0]
        ref = integrate.quad(lambda u: 1.0 / tr.speed.speed(u), 0.0, s, limit=400, epsabs=1e-12)[0]
        assert ref == pytest.approx(tt, abs=1e-8)
        assert tr.time_at(s) == pytest.approx(tt, abs=1e-10)


def test_periodic_and_bounded_time():
    g = general_trajectory()
    assert g.duration is None and g.period == pytest.approx(g.time_at(g.path.length))
    np.testing.assert_allclose(g.evaluate(10.0 + g.period), g.evaluate(10.0), atol=1e-8)
    np.testing.assert_allclose(g.progress(10.0 + 2 * g.period, 0)[0], g.progress(10.0, 0)[0] + 2 * g.path.length)
    o = TRAJ["open_spline_speed"]()
    assert o.period is None and o.duration > 0
    with pytest.raises(ConfigError, match="outside"):
        o.evaluate(o.duration + 1.0)
    np.testing.assert_allclose(o.evaluate(o.duration)[0], o.path.position(o.path.length), atol=1e-9)
    lis = LissajousTrajectory.eight_2_66()
    assert lis.period == pytest.approx(40.0) and lis.duration is None
    np.testing.assert_allclose(lis.evaluate(3.0 + 40.0), lis.evaluate(3.0), atol=1e-9)


def test_lissajous_equations_2_66_2_67():
    a = LissajousTrajectory.eight_2_66()
    tau = 7.3
    np.testing.assert_allclose(a.evaluate_tau(tau, 0)[0],
                               [25 * math.sin(0.1 * math.pi * tau), 40 * math.cos(0.05 * math.pi * tau)])
    np.testing.assert_allclose(a.evaluate_tau(0.0, 0)[0], [0.0, 40.0], atol=1e-12)  # start point of Fig. 2.13
    np.testing.assert_allclose(a.evaluate_tau(tau), a.evaluate(tau))
    b = LissajousTrajectory.agile_eight_2_67()
    np.testing.assert_allclose(b.evaluate(0.0, 0)[0], [0.0, 15.0], atol=1e-12)
    assert b.period == pytest.approx(8.0)
    np.testing.assert_allclose(b.evaluate(1.0, 1)[1], [7.5 * 0.5 * math.pi * math.cos(0.5 * math.pi),
                                                       -15 * 0.25 * math.pi * math.sin(0.25 * math.pi)], atol=1e-12)
    assert LissajousTrajectory(1.0, 1.0, 1.0, math.sqrt(2.0)).period is None
    np.testing.assert_array_equal(eight_2_66().evaluate(0.3), a.evaluate(0.3))  # module-level aliases
    np.testing.assert_array_equal(agile_eight_2_67().evaluate(0.3), b.evaluate(0.3))


def test_time_domain_speed_profile():
    tr = TRAJ["parametric_time_domain"]()
    assert tr.duration == pytest.approx(5.0)
    t = np.array([0.5, 2.0, 4.5])
    sd = tr.progress(t, 2)
    np.testing.assert_allclose(sd[1], tr.speed.speed(t), rtol=1e-13)
    ref = [integrate.quad(tr.speed.speed, 0.0, x, epsabs=1e-13)[0] for x in t]
    np.testing.assert_allclose(sd[0], ref, atol=1e-10)
    with pytest.raises(ConfigError, match="outside the open path"):
        PathTrajectory(_open_clothoid(), PiecewiseLinearSpeed([0.0, 100.0], [5.0, 5.0], domain="t"))


# ----------------------------------------------------------------------------- continuity


def test_continuity_classes_and_require_continuity(general):
    pl = Polyline([[0, 0], [50, 0], [50, 50]])
    assert pl.continuity == 0
    traj_pl = PathTrajectory(pl, ConstantSpeed(5.0))
    assert traj_pl.continuity == 0
    pw = PathTrajectory(general_path(), PiecewiseLinearSpeed([0.0, 1000.0, general_path().length],
                                                             [15.0, 18.0, 15.0]))
    assert pw.continuity <= 1
    assert general.continuity >= 4 and circle_trajectory(10.0, 5.0).continuity >= 4
    assert LissajousTrajectory.eight_2_66().continuity == ANALYTIC
    require_continuity(general, 4, "EIC")
    require_continuity(LissajousTrajectory.eight_2_66(), 4, "EIC")
    for ref in (pl, traj_pl, pw):
        with pytest.raises(ConfigError) as e:
            require_continuity(ref, 4, "EICTracking")
        msg = str(e.value)
        assert msg.startswith("EICTracking: reference continuity C^")
        assert "< C^4 required (eq. 2.50/App. C needs C^4)" in msg
        assert "polyline or a piecewise-linear speed profile" in msg and "use a ClothoidSplinePath" in msg
    # a closed path whose speed does not match across the seam is refused / downgraded
    with pytest.raises(ConfigError, match="seam"):
        PathTrajectory(general_path(), PiecewiseLinearSpeed([0.0, general_path().length], [15.0, 18.0]))
    # v matches at the seam but v' does not: the speed is C^0 there, the reference C^1
    seam = PathTrajectory(CirclePath(10.0), HarmonicSpeed(5.0, 1.0, 2 * math.pi * 10.0 / 1.5, phase=math.pi / 2))
    assert seam.continuity == 1
    assert PathTrajectory(CirclePath(10.0), HarmonicSpeed(5.0, 1.0, 2 * math.pi * 10.0 / 3)).continuity == ANALYTIC


# ----------------------------------------------------------------------------- scenarios


def test_general_trajectory_numbers(general):
    p = general.path
    assert 1500.0 <= p.length <= 2500.0
    assert p.closed and general.period == pytest.approx(168.2, abs=0.1)
    t = np.linspace(0.0, general.period, 20001)
    d = general.evaluate(t, 2)
    v = np.hypot(d[1, :, 0], d[1, :, 1])
    assert v.min() >= 8.0 and v.max() <= 20.0 + 1e-9
    a_lat = np.abs(d[1, :, 0] * d[2, :, 1] - d[1, :, 1] * d[2, :, 0]) / v
    assert a_lat.max() <= 3.0
    s = np.linspace(0.0, p.length, 20001)
    r_min = 1.0 / np.abs(p.curvature(s)).max()
    assert r_min == pytest.approx(60.0, rel=1e-12)
    np.testing.assert_allclose(general.evaluate(0.0, 0)[0], [0.0, 0.0], atol=1e-12)


def test_eight_25m_numbers(eight):
    p = eight.path
    np.testing.assert_allclose(eight.evaluate(0.0, 0)[0], [0.0, 0.0], atol=1e-12)  # starts at the origin
    np.testing.assert_allclose(p.position(p.length / 2), [0.0, 0.0], atol=1e-9)  # and crosses it again
    np.testing.assert_allclose(p.position(p.length), [0.0, 0.0], atol=1e-9)
    s = np.linspace(0.0, p.length, 20001)
    k = p.curvature(s)
    assert np.abs(k).max() == pytest.approx(1 / 25.0, rel=1e-12)
    # on each loop's arc the centre of curvature is fixed: a circle of radius 25 m
    arc = s[(s > 10) & (s < p.length / 2 - 10)]
    centre = p.position(arc) + p.derivatives(arc, 2)[2] / p.curvature(arc)[:, None] ** 2
    assert np.ptp(centre, axis=0).max() < 1e-9
    assert abs(centre[0, 1] - 25.0) < 1.5 and abs(centre[0, 0]) < 1.5
    # first loop to the right (+Y in SAE), second to the left; the far sides are ~50 m out
    assert p.position(p.length / 4)[1] == pytest.approx(50.0, abs=0.1)
    assert p.position(3 * p.length / 4)[1] == pytest.approx(-50.0, abs=0.1)
    assert abs(p.heading(p.length / 2) - 2 * math.pi) < math.radians(5)  # passes cross at a small angle
    v = eight.speed.speed(s)
    assert v.min() == pytest.approx(5.0) and v.max() == pytest.approx(8.0)
    assert eight.period == pytest.approx(integrate.quad(lambda u: 1 / eight.speed.speed(u), 0, p.length)[0])
    with pytest.raises(ConfigError, match="v_max"):
        eight_25m_trajectory(v_min=9.0, v_max=8.0)
