"""Tests of the Meijaard et al. (2007) linearized Whipple benchmark bicycle.

Outside truth: Meijaard, Papadopoulos, Ruina and Schwab (2007), Proc. R. Soc. A
463:1955-1982, Table 1 (parameters), eq. (A 20)-(A 23) numeric values of the
matrices (Appendix A) and Table 2 (critical speeds and eigenvalues), all
printed with 14 decimals.  The Table 2 numbers typed below agree with the
independent transcriptions in D. L. Peterson's gyrostat-based Whipple code
(tests of 2010/2011) and the SymPy bicycle example, and every one of them is
re-derived here by a second method that does not use the code under test:
roots of det(M s^2 + v C1 s + g K0 + v^2 K2) built from the *published*
matrices, the closed-form capsize speed det(g K0 + v^2 K2) = 0, and the
weave speed as the root of the Hurwitz determinant.

Note: several "known values" circulated with the work order were wrong
(v=0: +-3.13216939152714; v=5: -0.77526651873650 +- 4.46486771378823i,
-0.32287083947654; weave 4.292382799038321 m/s, capsize 6.024262015114298
m/s).  The eigenvalues miss the nearest root of the published characteristic
polynomial by 5e-4, 8e-5 and 4e-6; the speeds miss the Hurwitz root and the
closed-form capsize speed by 2.6e-7 and 2.7e-10 m/s.  The published values are
3.13164324790656; -0.77534188219585 +- 4.46486771378823i, -0.32286642900409;
4.29238253634111 and 6.02426201538837 m/s, and they are what is tested.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from singletrack.errors import ConfigError, ModelError
from singletrack.models.whipple import (
    PARAMETER_INFO,
    CriticalSpeeds,
    WhippleBenchmark,
    whipple_benchmark,
)

# --- published values -------------------------------------------------------

G = 9.81  # m/s^2, Table 1

# Meijaard 2007 Table 1, SI units (m, kg, kg m^2, rad).
TABLE_1 = {
    "w": 1.02, "c": 0.08, "lam": math.pi / 10, "g": 9.81,
    "rR": 0.3, "mR": 2.0, "IRxx": 0.0603, "IRyy": 0.12,
    "xB": 0.3, "zB": -0.9, "mB": 85.0,
    "IBxx": 9.2, "IBxz": 2.4, "IByy": 11.0, "IBzz": 2.8,
    "xH": 0.9, "zH": -0.7, "mH": 4.0,
    "IHxx": 0.05892, "IHxz": -0.00756, "IHyy": 0.06, "IHzz": 0.00708,
    "rF": 0.35, "mF": 3.0, "IFxx": 0.1405, "IFyy": 0.28,
}

# Appendix A, numeric values printed after (A 20)-(A 23).
M_PUB = np.array([[80.81722, 2.31941332208709], [2.31941332208709, 0.29784188199686]])
C1_PUB = np.array([[0.0, 33.86641391492494], [-0.85035641456978, 1.68540397397560]])
K0_PUB = np.array([[-80.95, -2.59951685249872], [-2.59951685249872, -0.80329488458618]])
K2_PUB = np.array([[0.0, 76.59734589573222], [0.0, 2.65431523794604]])

# Table 2(b),(c): eigenvalues (1/s) at the listed speeds (m/s).
TABLE_2_EIG = {
    0.0: [-5.53094371765393, -3.13164324790656, 3.13164324790656, 5.53094371765393],
    1.0: [-7.11008014637442, -3.13423125066578,
          3.52696170990070 - 0.80774027519930j, 3.52696170990070 + 0.80774027519930j],
    5.0: [-14.07838969279822, -0.77534188219585 - 4.46486771378823j,
          -0.77534188219585 + 4.46486771378823j, -0.32286642900409],
    10.0: [-24.62459635017404, -3.72016840437287 - 10.90681139476287j,
           -3.72016840437287 + 10.90681139476287j, 0.16105338653172],
}
# Table 2(a): weave and capsize speeds (m/s) and the weave frequency at the
# weave speed (rad/s).
WEAVE_SPEED_PUB = 4.29238253634111
CAPSIZE_SPEED_PUB = 6.02426201538837
WEAVE_FREQ_PUB = 3.43503384866144

# --- tolerances ---------------------------------------------------------------

# Published matrix entries carry 14-15 significant digits (rounding <= 2e-14
# relative); 1e-12 leaves room for the few-ulp round-off of A1-A24.
MATRIX_RTOL = 1e-12
# Table 2 prints 14 decimals (rounding 5e-15); a 4x4 eigen-solve with
# |A| ~ 1e2 loses ~1e-13.  Measured agreement is ~1e-14.
EIG_ATOL = 1e-10
# Critical speeds: 14 printed decimals; brentq to 1e-14 on a real part whose
# slope is O(1) 1/s per m/s.  Measured agreement is ~1e-14.
SPEED_ATOL = 1e-10
# The independent polynomial method (np.roots of a quartic) is itself good to
# ~1e-12 on these well-separated roots.
POLY_ATOL = 1e-10


# --- an independent second method (no code under test) -----------------------


def _char_poly(M, C1, K0, K2, v, g=G):
    """Coefficients (highest first) of det(M s^2 + v C1 s + g K0 + v^2 K2)."""
    K = g * K0 + v**2 * K2
    entry = lambda i, j: np.array([M[i, j], v * C1[i, j], K[i, j]])  # noqa: E731
    return np.polysub(np.polymul(entry(0, 0), entry(1, 1)), np.polymul(entry(0, 1), entry(1, 0)))


def _hurwitz_3(v):
    """Third Hurwitz determinant; zero where a root pair is +-i omega (Hopf)."""
    a4, a3, a2, a1, a0 = _char_poly(M_PUB, C1_PUB, K0_PUB, K2_PUB, v)
    return a3 * a2 * a1 - a4 * a1**2 - a0 * a3**2


def _assert_same_spectrum(actual, expected, atol):
    np.testing.assert_allclose(np.sort_complex(actual), np.sort_complex(expected), rtol=0, atol=atol)


@pytest.mark.parametrize("v", sorted(TABLE_2_EIG))
def test_typed_table_2_eigenvalues_are_roots_of_the_published_polynomial(v):
    roots = np.roots(_char_poly(M_PUB, C1_PUB, K0_PUB, K2_PUB, v))
    _assert_same_spectrum(roots, TABLE_2_EIG[v], POLY_ATOL)


def test_typed_table_2_speeds_follow_from_the_published_matrices():
    (k0pp, k0pd), (k0dp, k0dd) = K0_PUB
    k2pd, k2dd = K2_PUB[0, 1], K2_PUB[1, 1]
    # det(g K0 + v^2 K2) = 0 is linear in v^2 because K2's first column is zero.
    capsize = math.sqrt(G * (k0pd * k0dp - k0pp * k0dd) / (k0pp * k2dd - k2pd * k0dp))
    assert capsize == pytest.approx(CAPSIZE_SPEED_PUB, abs=POLY_ATOL)
    weave = brentq(_hurwitz_3, 3.0, 5.0, xtol=1e-15)
    assert weave == pytest.approx(WEAVE_SPEED_PUB, abs=POLY_ATOL)
    a4, a3, a2, a1, a0 = _char_poly(M_PUB, C1_PUB, K0_PUB, K2_PUB, weave)
    assert math.sqrt(a1 / a3) == pytest.approx(WEAVE_FREQ_PUB, abs=POLY_ATOL)


# --- the code against published truth -----------------------------------------


@pytest.fixture(scope="module")
def bike() -> WhippleBenchmark:
    return whipple_benchmark()


def test_default_parameters_are_table_1(bike):
    assert list(bike.params) == list(PARAMETER_INFO)
    assert set(bike.params) == set(TABLE_1)
    for key, value in TABLE_1.items():
        assert bike.params[key] == value, key


def test_matrices_match_published(bike):
    for got, want in zip(bike.matrices(), (M_PUB, C1_PUB, K0_PUB, K2_PUB)):
        assert got.shape == (2, 2) and got.dtype == np.float64
        np.testing.assert_allclose(got, want, rtol=MATRIX_RTOL, atol=0.0)


@pytest.mark.parametrize("v", sorted(TABLE_2_EIG))
def test_eigenvalues_match_table_2(bike, v):
    eig = bike.eigenvalues(v)
    assert eig.shape == (4,) and eig.dtype == np.complex128
    np.testing.assert_allclose(eig, np.sort_complex(TABLE_2_EIG[v]), rtol=0, atol=EIG_ATOL)


def test_critical_speeds_match_table_2(bike):
    speeds = bike.critical_speeds()
    assert isinstance(speeds, CriticalSpeeds)
    assert speeds.weave == pytest.approx(WEAVE_SPEED_PUB, abs=SPEED_ATOL)
    assert speeds.capsize == pytest.approx(CAPSIZE_SPEED_PUB, abs=SPEED_ATOL)
    # At the weave speed the pair is +-i omega with the published omega.
    eig = bike.eigenvalues(speeds.weave)
    weave_pair = eig[eig.imag != 0]
    np.testing.assert_allclose(weave_pair, [-1j * WEAVE_FREQ_PUB, 1j * WEAVE_FREQ_PUB], atol=EIG_ATOL)
    # Self-stable strictly between the two, unstable just outside.
    assert np.all(bike.eigenvalues(np.linspace(speeds.weave + 1e-6, speeds.capsize - 1e-6, 50)).real < 0)
    assert bike.eigenvalues(speeds.weave - 1e-6).real.max() > 0
    assert bike.eigenvalues(speeds.capsize + 1e-6).real.max() > 0


def test_state_matrix_structure_and_bicycleparameters_ab_matrix(bike):
    from bicycleparameters.bicycle import ab_matrix

    for v in (0.0, 3.3, 7.0):
        A_ref, B_ref = ab_matrix(M_PUB, C1_PUB, K0_PUB, K2_PUB, v, G)
        A = bike.state_matrix(v)
        assert A.shape == (4, 4)
        np.testing.assert_allclose(A, A_ref, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(bike.input_matrix(), B_ref, rtol=1e-11, atol=1e-12)


def test_vectorized_over_speed(bike):
    speeds = np.linspace(-2.0, 12.0, 29)
    A = bike.state_matrix(speeds)
    eig = bike.eigenvalues(speeds)
    assert A.shape == (29, 4, 4) and eig.shape == (29, 4)
    for k, v in enumerate(speeds):
        np.testing.assert_array_equal(A[k], bike.state_matrix(v))
        np.testing.assert_allclose(eig[k], bike.eigenvalues(v), rtol=0, atol=1e-12)
    # Each row is sorted by (real, imag).
    np.testing.assert_array_equal(eig, np.sort_complex(eig))


def test_bad_speed_raises(bike):
    with pytest.raises(ModelError, match="finite"):
        bike.eigenvalues(float("nan"))
    with pytest.raises(ModelError, match="shape"):
        bike.state_matrix(np.zeros((2, 2)))
    with pytest.raises(ModelError, match="no weave speed"):
        bike.critical_speeds(v_max=3.0)
    with pytest.raises(ConfigError, match="v_max"):
        bike.critical_speeds(v_max=-1.0)


# --- invariances (a second check of the overrides path) ------------------------


@settings(max_examples=15, deadline=None)
@given(g=st.floats(1.0, 30.0))
def test_gravity_scaling(g):
    # M l^2 + v C1 l + g K0 + v^2 K2: with g -> s^2 g, v -> s v, l -> s l the
    # polynomial scales by s^2, so critical speeds scale by s = sqrt(g/9.81).
    s = math.sqrt(g / G)
    bike = whipple_benchmark({"g": g})
    speeds = bike.critical_speeds(v_max=20.0 * max(s, 1.0))
    assert speeds.weave == pytest.approx(s * WEAVE_SPEED_PUB, rel=1e-10)
    assert speeds.capsize == pytest.approx(s * CAPSIZE_SPEED_PUB, rel=1e-10)
    np.testing.assert_allclose(bike.eigenvalues(5.0 * s), s * np.sort_complex(TABLE_2_EIG[5.0]), atol=1e-9)


@settings(max_examples=15, deadline=None)
@given(k=st.floats(0.05, 20.0))
def test_mass_scaling_leaves_dynamics_unchanged(k):
    keys = [key for key, info in PARAMETER_INFO.items() if info.unit in ("kg", "kg m^2")]
    bike = whipple_benchmark({key: k * TABLE_1[key] for key in keys})
    np.testing.assert_allclose(bike.eigenvalues(5.0), np.sort_complex(TABLE_2_EIG[5.0]), atol=1e-9)


def test_overrides_are_local_and_inputs_untouched(bike):
    override = {"mB": 100.0}
    heavy = whipple_benchmark(override)
    assert override == {"mB": 100.0}  # bicycleparameters writes IRzz/IFzz into its input
    assert heavy.params["mB"] == 100.0 and heavy != bike
    np.testing.assert_allclose(whipple_benchmark().matrices()[0], M_PUB, rtol=MATRIX_RTOL)
    assert whipple_benchmark() == bike and hash(whipple_benchmark()) == hash(bike)
    with pytest.raises(TypeError):
        bike.params["mB"] = 1.0
    with pytest.raises(ValueError):
        bike.matrices()[0][0, 0] = 1.0


# --- bad parameters -------------------------------------------------------------

MASS_KEYS = ["mR", "mB", "mH", "mF"]


def test_unknown_key_names_key_and_accepted_keys():
    with pytest.raises(ConfigError) as info:
        whipple_benchmark({"lambda": 0.3})
    message = str(info.value)
    assert "'lambda'" in message
    assert all(key in message for key in PARAMETER_INFO)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(MASS_KEYS), mass=st.floats(max_value=0.0, allow_nan=False))
def test_nonpositive_mass_raises(key, mass):
    with pytest.raises(ConfigError) as info:
        whipple_benchmark({key: mass})
    assert repr(key) in str(info.value) and repr(float(mass)) in str(info.value)
    assert "(0, inf) kg" in str(info.value)


@pytest.mark.parametrize("key", ["rR", "rF", "w", "g"])
@pytest.mark.parametrize("value", [0.0, -0.3])
def test_nonpositive_length_or_gravity_raises(key, value):
    with pytest.raises(ConfigError, match=rf"'{key}'.*{value!r}"):
        whipple_benchmark({key: value})


@pytest.mark.parametrize("key", list(PARAMETER_INFO))
@pytest.mark.parametrize("value", [float("nan"), float("inf"), "1.0", True, 1 + 0j])
def test_non_finite_or_non_real_raises(key, value):
    with pytest.raises(ConfigError, match=repr(key)):
        whipple_benchmark({key: value})


@pytest.mark.parametrize(
    "override, match",
    [
        ({"IBxx": -1.0}, "'IBxx'"),
        ({"IBxz": 6.0}, "negative principal moment"),  # 9.2 * 2.8 < 6^2
        ({"IRyy": 0.2}, "triangle inequality"),  # wheel: Iyy > 2 Ixx
        ({"IByy": 13.0}, "triangle inequality"),  # principal (2, 10, 13)
        ({"lam": math.pi / 2}, "'lam'"),
    ],
)
def test_non_physical_inertia_or_geometry_raises(override, match):
    with pytest.raises(ConfigError, match=match):
        whipple_benchmark(override)


def test_direct_construction_requires_all_keys_and_mapping():
    with pytest.raises(ConfigError, match="missing"):
        WhippleBenchmark({"w": 1.0})
    with pytest.raises(ConfigError, match="mapping"):
        whipple_benchmark([("mB", 1.0)])
    assert WhippleBenchmark(dict(TABLE_1)) == whipple_benchmark()
