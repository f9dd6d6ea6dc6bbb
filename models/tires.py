"""Empirical tire force laws of Ch. 2: the piecewise-linear law and its coupled form.

The dissertation approximates every tire-road friction characteristic by one
piecewise-linear law F(x) of a slip variable x (Fig. 2.4, eq. 2.28): linear with
stiffness ``k`` up to the peak at ``x_m``, then a straight line down to
``alpha * F_m`` at ``x_max``.  Sec. 2.6.1 couples the longitudinal and lateral
laws by letting the stiffness and the peak slip of each depend on the other
slip (eqs. 2.61-2.62).

Every function here accepts python floats, numpy arrays (vectorized,
broadcasting) and CasADi ``SX``/``MX``/``DM`` values, and returns the same kind:
the formula is written once against a small namespace of primitives (``where``,
``fmax``, ``log1p``, ...) chosen from the type of the inputs.  CasADi results
are expressions the vehicle models embed directly.

Sign convention: these are the laws F(x) of the text, positive for positive
slip and odd in the slip.  The vehicle models apply the SAE signs of each
contact force themselves; nothing here knows about vehicles.

Choices made where the text is silent
-------------------------------------
* Beyond ``x_max`` the law holds the full-sliding value ``alpha * F_m``.  The
  text defines F(x) only on ``0 <= x <= x_max``.
* Negative slip: F(-x) = -F(x) (the ``sgn`` device of eqs. 2.29-2.30).
* The printed ``a_1`` of (2.28) on ``x_m < x <= x_max`` is wrong; see
  :func:`piecewise_coefficients` for the corrected value and its derivation.
* Coupled model: the text shows positive slips only; we use ``|lambda|`` in
  (2.61)-(2.62) so F_x is odd in lambda_s and even in lambda_gamma, and F_y odd
  in lambda_gamma and even in lambda_s.  The stiffness factors are guarded at
  zero, and ``lambda_gm`` is clipped below ``x_max``; see
  :func:`coupled_parameters`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real
from types import SimpleNamespace
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError, ModelError

__all__ = [
    "LAMBDA_GM_CLIP",
    "CoupledParameters",
    "PiecewiseLinearLaw",
    "camber_equivalent_slip",
    "coupled_forces",
    "coupled_parameters",
    "piecewise_coefficients",
    "piecewise_linear_force",
    "smooth_error_bound",
    "smooth_piecewise_linear_force",
]

LOG2 = math.log(2.0)

#: ``lambda_gm`` of (2.62) is clipped at this fraction of the lateral ``x_max``.
#: (2.62) lets ``lambda_gm = (a_3 |lambda_s| + 1) lambda_gm0`` grow without bound,
#: and the law (2.28) needs ``x_m < x_max``.  With the Sec. 2.6.1 constants the
#: clip acts only for ``|lambda_s| >= (0.99/0.11 - 1)/10 = 0.8``, where the
#: lateral guard already makes F_y identically zero (it does from |lambda_s| = 0.5).
LAMBDA_GM_CLIP = 0.99

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)

_NP = SimpleNamespace(
    where=np.where,
    fmax=np.maximum,
    fmin=np.minimum,
    fabs=np.abs,
    log1p=np.log1p,
    exp=np.exp,
    tanh=np.tanh,
    tan=np.tan,
)
_CA = SimpleNamespace(
    where=ca.if_else,
    fmax=ca.fmax,
    fmin=ca.fmin,
    fabs=ca.fabs,
    log1p=ca.log1p,
    exp=ca.exp,
    tanh=ca.tanh,
    tan=ca.tan,
)


# --------------------------------------------------------------------------- #
# Input handling and validation
# --------------------------------------------------------------------------- #
def _is_casadi(value: Any) -> bool:
    return isinstance(value, _CASADI_TYPES)


def _prepare(*values: Any) -> tuple[SimpleNamespace, list[Any], bool]:
    """Pick the namespace from the input types and convert the inputs to it.

    Returns the namespace, the converted values and whether every input was a
    scalar (so numpy results are handed back as ``numpy.float64``).
    """
    if any(_is_casadi(v) for v in values):
        out = []
        for v in values:
            if _is_casadi(v):
                out.append(v)
                continue
            arr = np.asarray(v, dtype=float)
            if arr.ndim != 0:
                # numpy broadcasting and CasADi's matrix semantics differ; refuse
                # to guess rather than produce a silently transposed result.
                raise ModelError(
                    f"cannot mix a numpy array of shape {arr.shape} with CasADi "
                    "inputs; pass a casadi.DM or a scalar instead"
                )
            out.append(float(arr))
        return _CA, out, False
    arrays = [np.asarray(v, dtype=float) for v in values]
    return _NP, arrays, all(a.ndim == 0 for a in arrays)


def _broadcast(*values: np.ndarray) -> list[np.ndarray]:
    """Writable copies of ``values`` broadcast to one shape."""
    return [np.array(v, dtype=float) for v in np.broadcast_arrays(*values)]


def _finish(result: Any, scalar: bool) -> Any:
    if scalar and isinstance(result, np.ndarray):
        return np.float64(result[()])
    return result


def _numeric(value: Any, name: str = "value") -> np.ndarray | None:
    """The numeric value of ``value``, or None if it is symbolic."""
    if isinstance(value, (ca.SX, ca.MX)):
        return None
    if isinstance(value, ca.DM):
        return np.asarray(value.full(), dtype=float)
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}={value!r} is not numeric; accepted: a finite real number") from exc


def _fmt(arr: np.ndarray) -> str:
    """A short printable form of a numeric value for error messages."""
    return repr(float(arr)) if arr.ndim == 0 else np.array2string(arr, threshold=6)


def _check(name: str, value: Any, *, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, hi_open: bool = False) -> None:
    """Raise ConfigError unless every element of a numeric ``value`` is in range.

    Symbolic values are not checked (they are known only when evaluated).
    """
    arr = _numeric(value, name)
    if arr is None:
        return
    lo_s = "-inf" if lo is None else repr(lo)
    hi_s = "inf" if hi is None else repr(hi)
    accepted = f"{'(' if lo_open or lo is None else '['}{lo_s}, {hi_s}{')' if hi_open or hi is None else ']'}"
    bad = ~np.isfinite(arr)
    if lo is not None:
        bad |= (arr <= lo) if lo_open else (arr < lo)
    if hi is not None:
        bad |= (arr >= hi) if hi_open else (arr > hi)
    if np.any(bad):
        shown = _fmt(arr) if arr.ndim == 0 else f"{_fmt(arr)} (offending element {float(arr[bad].flat[0])!r})"
        raise ConfigError(f"{name}={shown} is out of range; accepted: finite values in {accepted}")


def _validate_law(k: Any, x_m: Any, x_max: Any, alpha: Any) -> None:
    _check("k", k, lo=0.0, lo_open=True)
    _check("x_m", x_m, lo=0.0, lo_open=True)
    _check("x_max", x_max, lo=0.0, lo_open=True)
    _check("alpha", alpha, lo=0.0, hi=1.0)
    xm, xx = _numeric(x_m), _numeric(x_max)
    if xm is not None and xx is not None and np.any(np.broadcast_arrays(xm, xx)[0] >= xx):
        raise ConfigError(
            f"x_m={_fmt(xm)} must be smaller than x_max={_fmt(xx)}; accepted: 0 < x_m < x_max"
        )


def _validate_sharpness(sharpness: Any) -> None:
    if isinstance(sharpness, bool) or sharpness is None:
        raise ConfigError(f"sharpness={sharpness!r} is not a number; accepted: finite values in (0, inf)")
    _check("sharpness", sharpness, lo=0.0, lo_open=True)


# --------------------------------------------------------------------------- #
# Ramp and softplus
# --------------------------------------------------------------------------- #
def _ramp(ops: SimpleNamespace, z: Any) -> Any:
    return ops.fmax(z, 0.0)


def _softplus(ops: SimpleNamespace, z: Any, beta: Any) -> Any:
    """r_beta(z) = log(1 + exp(beta z)) / beta, overflow-free and AD-exact.

    Each branch is the exact analytic formula on its half-line, rewritten so its
    exponential never exceeds e: z + log1p(exp(-beta z))/beta for z > 0 and
    log1p(exp(beta z))/beta for z <= 0.  The clamps at -+1/beta sit strictly
    inside the branch that is *not* selected, so they never tie with the selected
    argument and automatic differentiation returns the exact derivatives of the
    analytic function at every z, including z = 0 (d2/dz2 = beta/4 there).
    A form such as max(z, 0) + log1p(exp(-beta|z|))/beta has the right values but
    CasADi differentiates its |z| and max as sign(0) = 0 and 1/2, which gives a
    wrong (zero) second derivative exactly at z = 0.
    """
    inv = 1.0 / beta
    pos = z + ops.log1p(ops.exp(-beta * ops.fmax(z, -inv))) * inv
    neg = ops.log1p(ops.exp(beta * ops.fmin(z, inv))) * inv
    return ops.where(z > 0, pos, neg)


def _smooth_abs(ops: SimpleNamespace, z: Any, beta: Any) -> Any:
    """|z| ~ z tanh(beta z): analytic, even, exact at 0, 0 <= |z| - value < 0.28/beta."""
    return z * ops.tanh(beta * z)


def _slide_slope(k: Any, x_m: Any, x_max: Any, alpha: Any) -> Any:
    """s2 = (alpha - 1) k x_m / (x_max - x_m), the slope of the sliding segment."""
    return (alpha - 1.0) * k * x_m / (x_max - x_m)


def _law(ops: SimpleNamespace, x: Any, k: Any, x_m: Any, x_max: Any, alpha: Any,
         beta: Any = None) -> Any:
    """Ramp form of (2.28): exact with r = max(., 0), smooth with r = softplus.

    F = k x + (s2 - k)[r(x - x_m) - r(-x - x_m)] - s2 [r(x - x_max) - r(-x - x_max)].
    Replacing x by -x swaps the two terms of each bracket, so F is odd bit for bit.
    """
    s2 = _slide_slope(k, x_m, x_max, alpha)
    if beta is None:
        def r(z: Any) -> Any:
            return _ramp(ops, z)
    else:
        def r(z: Any) -> Any:
            return _softplus(ops, z, beta)
    return (k * x
            + (s2 - k) * (r(x - x_m) - r(-x - x_m))
            - s2 * (r(x - x_max) - r(-x - x_max)))


# --------------------------------------------------------------------------- #
# Piecewise-linear law (2.28)
# --------------------------------------------------------------------------- #
def piecewise_coefficients(x_abs: Any, x_m: Any, x_max: Any, alpha: Any) -> tuple[Any, Any]:
    """Coefficients (a_1, a_2) of F(x) = k (a_1 + a_2 x) of eq. (2.28), corrected.

    Parameters
    ----------
    x_abs : float, array or CasADi expression
        Magnitude |x| of the slip variable, >= 0 (same units as ``x_m``).
    x_m, x_max : float
        Slip at the peak force and at the end of the sliding segment,
        0 < x_m < x_max.
    alpha : float
        F(x_max) / F_m, in [0, 1].

    Returns
    -------
    a1, a2 : same kind and broadcast shape as the inputs
        ``a1`` in units of x, ``a2`` dimensionless.

    Notes
    -----
    * 0 <= |x| <= x_m: a_1 = 0, a_2 = 1 (as printed).
    * x_m < |x| <= x_max: a_2 = -(1 - alpha) x_m / (x_max - x_m) (as printed) and
      a_1 = x_m (x_max - alpha x_m) / (x_max - x_m).
      **The printed a_1 = (x_max - x_m) x_m / (x_max - x_m) = x_m is wrong.**
      Derivation: continuity at x_m requires k (a_1 + a_2 x_m) = F_m = k x_m, so
      a_1 = x_m (1 - a_2) = x_m (x_max - x_m + (1 - alpha) x_m) / (x_max - x_m)
      = x_m (x_max - alpha x_m) / (x_max - x_m); then k (a_1 + a_2 x_max) =
      alpha k x_m as the text requires.  The printed value leaves a jump of
      k a_2 x_m = -(1 - alpha) k x_m^2 / (x_max - x_m) at x_m (the text's own
      line form F = (1 - alpha) F_m (x - x_m)/(x_m - x_max) + F_m agrees with the
      corrected value; the misprint looks like a dropped alpha).
    * |x| > x_max (not defined by the text): a_1 = alpha x_m, a_2 = 0, i.e. the
      force holds at alpha F_m (full sliding).
    """
    _validate_law(1.0, x_m, x_max, alpha)
    ops, (xa, xm, xx, al), scalar = _prepare(x_abs, x_m, x_max, alpha)
    arr = _numeric(xa)
    if arr is not None and np.any(~(arr >= 0.0)):
        raise ModelError(f"x_abs={_fmt(arr)} must be a magnitude; accepted: values >= 0")
    a2_slide = -(1.0 - al) * xm / (xx - xm)
    a1_slide = xm * (xx - al * xm) / (xx - xm)
    if ops is _NP:
        a1_slide, a2_slide, xa, xm, xx, al = _broadcast(a1_slide, a2_slide, xa, xm, xx, al)
        zero, one = np.zeros_like(xa), np.ones_like(xa)
    else:
        zero, one = 0.0 * xa, 1.0 + 0.0 * xa
    a1 = ops.where(xa <= xm, zero, ops.where(xa <= xx, a1_slide, al * xm))
    a2 = ops.where(xa <= xm, one, ops.where(xa <= xx, a2_slide, zero))
    return _finish(a1, scalar), _finish(a2, scalar)


def piecewise_linear_force(x: Any, k: Any, x_m: Any, x_max: Any, alpha: Any) -> Any:
    """Exact piecewise-linear tire force F(x) of eq. (2.28), odd in x.

    Parameters
    ----------
    x : float, array or CasADi expression
        Slip variable (lambda_s for F_x, lambda_gamma or lambda_eq for F_y).
    k : float, array or CasADi expression
        Stiffness, N per unit of x, > 0.
    x_m, x_max : float, array or CasADi expression
        Slip at the peak and at the end of the sliding segment, 0 < x_m < x_max.
    alpha : float, array or CasADi expression
        F(x_max)/F_m in [0, 1].

    Returns
    -------
    F : same kind and broadcast shape as the inputs, N.

    Notes
    -----
    F = k x on |x| <= x_m; the line from (x_m, F_m = k x_m) to (x_max, alpha F_m)
    on x_m < |x| <= x_max; alpha F_m beyond x_max (full sliding, our extension);
    F(-x) = -F(x).  Computed in the odd ramp form
    F = k x + (s2 - k)[r(x - x_m) - r(-x - x_m)] - s2 [r(x - x_max) - r(-x - x_max)],
    r = max(., 0), s2 = (alpha - 1) k x_m / (x_max - x_m), which equals
    k (a_1 + a_2 |x|) sgn(x) of (2.28)-(2.30) with the corrected a_1 of
    :func:`piecewise_coefficients`.  Numeric parameters are validated
    (ConfigError); symbolic ones are not.
    """
    _validate_law(k, x_m, x_max, alpha)
    ops, args, scalar = _prepare(x, k, x_m, x_max, alpha)
    return _finish(_law(ops, *args), scalar)


def smooth_piecewise_linear_force(x: Any, k: Any, x_m: Any, x_max: Any, alpha: Any,
                                  sharpness: Any) -> Any:
    """C-infinity approximation of :func:`piecewise_linear_force`, exactly odd.

    The ramp r(z) = max(z, 0) of the exact ramp form is replaced by the softplus
    r_beta(z) = log(1 + exp(beta z))/beta, beta = ``sharpness`` (units 1/[x]).

    Parameters
    ----------
    x, k, x_m, x_max, alpha
        As in :func:`piecewise_linear_force`.
    sharpness : float or CasADi expression
        beta > 0, units 1/[x].  A CasADi parameter may be passed for homotopy.

    Returns
    -------
    F : same kind and broadcast shape as the inputs, N.

    Notes
    -----
    |F_beta(x) - F(x)| < :func:`smooth_error_bound` for every x, and F_beta -> F
    uniformly as beta -> inf.  The expression is analytic in x and its CasADi
    derivatives of every order are exact and finite everywhere (also at
    x = 0, +-x_m, +-x_max).  Near the kinks the smooth law rounds the corners:
    it lies below the exact peak at x_m and above it at x_max.
    """
    _validate_law(k, x_m, x_max, alpha)
    _validate_sharpness(sharpness)
    ops, (xx, kk, xm, xM, al, beta), scalar = _prepare(x, k, x_m, x_max, alpha, sharpness)
    return _finish(_law(ops, xx, kk, xm, xM, al, beta), scalar)


def smooth_error_bound(k: Any, x_m: Any, x_max: Any, alpha: Any, sharpness: Any) -> Any:
    """Uniform bound on |smooth - exact| force, N: (|s2 - k| + |s2|) log(2)/beta.

    Proof.  e(z) := r_beta(z) - max(z, 0) = log1p(exp(-beta |z|))/beta lies in
    (0, L], L = log(2)/beta.  The error is
    F_beta - F = (s2 - k)[e(x - x_m) - e(-x - x_m)] - s2 [e(x - x_max) - e(-x - x_max)],
    and each bracket is a difference of two numbers in (0, L], hence in (-L, L).
    So |F_beta - F| < (|s2 - k| + |s2|) L.  With k > 0 and s2 <= 0 this is
    k (1 + 2 (1 - alpha) x_m/(x_max - x_m)) L.

    Tightness.  At x = x_m the first bracket is L - e(-2 x_m) and the second is
    e(x_m - x_max) - e(-x_m - x_max); both corrections vanish exponentially as
    beta grows, so the error tends to |s2 - k| L, i.e. the bound is attained up
    to the factor (k - s2)/(k - 2 s2), which lies in [1/2, 1].
    """
    _validate_law(k, x_m, x_max, alpha)
    _validate_sharpness(sharpness)
    ops, (kk, xm, xM, al, beta), scalar = _prepare(k, x_m, x_max, alpha, sharpness)
    s2 = _slide_slope(kk, xm, xM, al)
    return _finish((ops.fabs(s2 - kk) + ops.fabs(s2)) * LOG2 / beta, scalar)


@dataclass(frozen=True)
class PiecewiseLinearLaw:
    """One piecewise-linear tire characteristic of eq. (2.28), validated.

    Parameters
    ----------
    k : float
        Stiffness, N per unit of x, > 0.
    x_m : float
        Slip at the peak force F_m = k x_m, 0 < x_m < x_max.
    x_max : float
        Slip where the force has fallen to alpha F_m; held constant beyond.
    alpha : float
        F(x_max)/F_m in [0, 1].
    """

    k: float
    x_m: float
    x_max: float
    alpha: float

    def __post_init__(self) -> None:
        for name in ("k", "x_m", "x_max", "alpha"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, Real):
                raise ConfigError(f"{name}={value!r} is not a real number; accepted: a finite float")
            object.__setattr__(self, name, float(value))
        _validate_law(self.k, self.x_m, self.x_max, self.alpha)

    @property
    def peak(self) -> float:
        """F_m = k x_m, N."""
        return self.k * self.x_m

    @property
    def slide_slope(self) -> float:
        """Slope of the sliding segment s2 = (alpha - 1) k x_m/(x_max - x_m), N per unit x."""
        return _slide_slope(self.k, self.x_m, self.x_max, self.alpha)

    def force(self, x: Any) -> Any:
        """Exact law F(x), see :func:`piecewise_linear_force`."""
        return piecewise_linear_force(x, self.k, self.x_m, self.x_max, self.alpha)

    def smooth_force(self, x: Any, sharpness: Any) -> Any:
        """Smooth law, see :func:`smooth_piecewise_linear_force`."""
        return smooth_piecewise_linear_force(x, self.k, self.x_m, self.x_max, self.alpha, sharpness)

    def error_bound(self, sharpness: Any) -> Any:
        """Uniform |smooth - exact| bound, N, see :func:`smooth_error_bound`."""
        return smooth_error_bound(self.k, self.x_m, self.x_max, self.alpha, sharpness)


# --------------------------------------------------------------------------- #
# Camber-equivalent side slip (Sec. 2.4.2)
# --------------------------------------------------------------------------- #
def camber_equivalent_slip(lambda_gamma: Any, camber: Any, k_phi: Any, k_gamma: Any) -> Any:
    """Equivalent side slip ratio lambda_eq of Sec. 2.4.2 (below eq. 2.30).

    lambda_eq = tan(gamma + (k_phi/k_gamma) phi) is approximated, as in the text,
    by lambda_gamma + (k_phi/k_gamma) tan(phi).

    Parameters
    ----------
    lambda_gamma : float, array or CasADi expression
        Side slip ratio tan(gamma), dimensionless.
    camber : float, array or CasADi expression
        Camber angle of the wheel, rad (phi_b at the rear, phi_f at the front),
        |camber| < pi/2.
    k_phi : float
        Camber stiffness, N/rad, >= 0.
    k_gamma : float
        Cornering stiffness, N (per unit of lambda_gamma), > 0.

    Returns
    -------
    lambda_eq : same kind and broadcast shape as the inputs, dimensionless.
    """
    _check("k_phi", k_phi, lo=0.0)
    _check("k_gamma", k_gamma, lo=0.0, lo_open=True)
    ops, (lg, cb, kp, kg), scalar = _prepare(lambda_gamma, camber, k_phi, k_gamma)
    arr = _numeric(cb)
    if arr is not None and np.any(~(np.abs(arr) < math.pi / 2)):
        raise ModelError(f"camber={_fmt(arr)} rad is out of range; accepted: |camber| < pi/2")
    return _finish(lg + (kp / kg) * ops.tan(cb), scalar)


# --------------------------------------------------------------------------- #
# Coupled model (2.61)-(2.62)
# --------------------------------------------------------------------------- #
class CoupledParameters(NamedTuple):
    """Parameters of the two laws (2.28) after the coupling (2.61)-(2.62)."""

    k_x: Any
    """Longitudinal stiffness k_x, N."""
    lambda_sm: Any
    """Longitudinal peak slip lambda_sm (x_m of F_x)."""
    k_y: Any
    """Cornering stiffness k_y, N."""
    lambda_gm: Any
    """Lateral peak side slip lambda_gm (x_m of F_y)."""


_COUPLED_FIELDS = ("k_0x", "k_0y", "a_1", "a_2", "a_3", "lambda_sm0", "lambda_max",
                   "alpha_x", "lambda_gm0", "x_max", "alpha_y")


def _validate_coupled(p: Any) -> None:
    missing = [f for f in _COUPLED_FIELDS if not hasattr(p, f)]
    if missing:
        raise ConfigError(
            f"coupled tire parameters {type(p).__name__} lack {', '.join(missing)}; "
            f"accepted: an object with attributes {', '.join(_COUPLED_FIELDS)}"
        )
    if any(_numeric(getattr(p, f), f"p.{f}") is None for f in _COUPLED_FIELDS):
        return  # symbolic parameters (a model's p vector): validated where their values are loaded
    _check("p.k_0x", p.k_0x, lo=0.0, lo_open=True)
    _check("p.k_0y", p.k_0y, lo=0.0, lo_open=True)
    _check("p.a_1", p.a_1)
    _check("p.a_2", p.a_2)
    # a_3 < 0 would drive lambda_gm = (a_3|lambda_s| + 1) lambda_gm0 to zero at
    # |lambda_s| = -1/a_3 and k_y to a division by zero.
    _check("p.a_3", p.a_3, lo=0.0)
    _check("p.alpha_x", p.alpha_x, lo=0.0, hi=1.0)
    _check("p.alpha_y", p.alpha_y, lo=0.0, hi=1.0)
    _check("p.lambda_max", p.lambda_max, lo=0.0, lo_open=True)
    _check("p.x_max", p.x_max, lo=0.0, lo_open=True)
    _check("p.lambda_sm0", p.lambda_sm0, lo=0.0, hi=float(p.lambda_max), lo_open=True, hi_open=True)
    _check("p.lambda_gm0", p.lambda_gm0, lo=0.0, hi=LAMBDA_GM_CLIP * float(p.x_max),
           lo_open=True, hi_open=True)


def _coupled(ops: SimpleNamespace, ls: Any, lg: Any, p: Any, beta: Any) -> CoupledParameters:
    if beta is None:
        def absf(z: Any) -> Any:
            return ops.fabs(z)

        def pos(z: Any) -> Any:
            return ops.fmax(z, 0.0)

        def cap(z: Any, c: Any) -> Any:
            return ops.fmin(z, c)
    else:
        # Smooth |.|, max(., 0) and min(., c) so F_x, F_y are C-infinity in both
        # slips: otherwise |lambda_s| puts a kink in F_y at lambda_s = 0, the most
        # common operating point.  In the normal range (factors near 1, lambda_gm
        # far below the cap) the guards deviate by O(exp(-beta)/beta).
        def absf(z: Any) -> Any:
            return _smooth_abs(ops, z, beta)

        def pos(z: Any) -> Any:
            return _softplus(ops, z, beta)

        def cap(z: Any, c: Any) -> Any:
            return c - _softplus(ops, c - z, beta)

    abs_s, abs_g = absf(ls), absf(lg)
    k_x = p.k_0x * pos(p.a_1 * abs_g + 1.0)
    lambda_sm = p.lambda_sm0 + 0.0 * ls
    widen = p.a_3 * abs_s + 1.0
    lambda_gm = cap(widen * p.lambda_gm0, LAMBDA_GM_CLIP * p.x_max)
    # k_y = k_0y (a_2|ls| + 1)/(a_3|ls| + 1); guarding the numerator keeps both
    # k_y and the lateral peak k_y lambda_gm = k_0y (a_2|ls| + 1) lambda_gm0 >= 0.
    k_y = p.k_0y * pos(p.a_2 * abs_s + 1.0) / widen
    return CoupledParameters(k_x, lambda_sm, k_y, lambda_gm)


def coupled_parameters(lambda_s: Any, lambda_gamma: Any, p: Any, *,
                       sharpness: Any = None) -> CoupledParameters:
    """Coupled law parameters of eqs. (2.61)-(2.62).

    k_x = k_0x max(a_1 |lambda_gamma| + 1, 0),  lambda_sm = lambda_sm0,
    k_y = k_0y max(a_2 |lambda_s| + 1, 0) / (a_3 |lambda_s| + 1),
    lambda_gm = min((a_3 |lambda_s| + 1) lambda_gm0, LAMBDA_GM_CLIP x_max).

    Parameters
    ----------
    lambda_s : float, array or CasADi expression
        Longitudinal slip ratio (2.22), dimensionless.
    lambda_gamma : float, array or CasADi expression
        Side slip ratio tan(gamma) (or lambda_eq), dimensionless.
    p : object
        Attributes k_0x, k_0y (N), a_1, a_2, a_3, lambda_sm0, lambda_max, alpha_x,
        lambda_gm0, x_max, alpha_y (dimensionless), e.g.
        ``singletrack.models.params.CoupledTireParams``.
    sharpness : float or CasADi expression, optional
        None (default): the exact |.|, max and min above.  A value beta > 0:
        |z| -> z tanh(beta z), max(u, 0) -> softplus_beta(u),
        min(u, c) -> c - softplus_beta(c - u), so the result is C-infinity.

    Returns
    -------
    CoupledParameters
        (k_x [N], lambda_sm [-], k_y [N], lambda_gm [-]), broadcast to the inputs.

    Notes
    -----
    Choices where the text is silent:

    * The text writes (2.61)-(2.62) for positive slips only; |lambda| makes F_x
      odd in lambda_s and even in lambda_gamma, F_y odd in lambda_gamma and
      even in lambda_s.
    * With a_1 = -5/3, a_1|lambda_gamma| + 1 reaches 0 at |lambda_gamma| = 0.6 and
      would turn the longitudinal stiffness negative; it is guarded at 0.
    * With a_2 = -2 the lateral peak k_y lambda_gm = k_0y (a_2|lambda_s| + 1)
      lambda_gm0 reaches 0 at |lambda_s| = 0.5 = lambda_max; the factor
      a_2|lambda_s| + 1 is guarded at 0, so k_y >= 0 and F_y = 0 beyond.
    * lambda_gm must stay below x_max for (2.28) to exist; it is clipped at
      LAMBDA_GM_CLIP x_max = 0.99 x_max (active for |lambda_s| >= 0.8 with the
      Sec. 2.6.1 constants, where F_y is already 0).
    """
    _validate_coupled(p)
    if sharpness is not None:
        _validate_sharpness(sharpness)
    ops, (ls, lg, beta), scalar = _prepare(lambda_s, lambda_gamma, 1.0 if sharpness is None else sharpness)
    out = _coupled(ops, ls, lg, p, None if sharpness is None else beta)
    if ops is _NP:
        out = CoupledParameters(*_broadcast(*out))
    return CoupledParameters(*(_finish(v, scalar) for v in out))


def coupled_forces(lambda_s: Any, lambda_gamma: Any, p: Any,
                   sharpness: Any = None) -> tuple[Any, Any]:
    """Coupled longitudinal and lateral forces (2.28) with (2.61)-(2.62).

    F_x = F(lambda_s; k_x, lambda_sm, lambda_max, alpha_x) and
    F_y = F(lambda_gamma; k_y, lambda_gm, x_max, alpha_y), the parameters from
    :func:`coupled_parameters`.

    Parameters
    ----------
    lambda_s, lambda_gamma, p
        As in :func:`coupled_parameters`.
    sharpness : float or CasADi expression, optional
        None: exact piecewise-linear laws and exact guards (the plant).  A value
        beta > 0: the smooth laws of :func:`smooth_piecewise_linear_force` and
        the smooth guards of :func:`coupled_parameters`, all with this beta.

    Returns
    -------
    F_x, F_y : same kind and broadcast shape as the inputs, N
        The text's laws (positive for positive slip); no vehicle signs.
    """
    _validate_coupled(p)
    if sharpness is not None:
        _validate_sharpness(sharpness)
    ops, (ls, lg, beta), scalar = _prepare(lambda_s, lambda_gamma, 1.0 if sharpness is None else sharpness)
    beta = None if sharpness is None else beta
    c = _coupled(ops, ls, lg, p, beta)
    f_x = _law(ops, ls, c.k_x, c.lambda_sm, p.lambda_max, p.alpha_x, beta)
    f_y = _law(ops, lg, c.k_y, c.lambda_gm, p.x_max, p.alpha_y, beta)
    if ops is _NP:
        f_x, f_y = _broadcast(f_x, f_y)
    return _finish(f_x, scalar), _finish(f_y, scalar)
