"""The piecewise-linear law (2.28), its smooth variant and the camber-equivalent side slip (Sec. 2.4.2)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real
from typing import Any

import numpy as np

from singletrack.errors import ConfigError, ModelError
from singletrack.models.tires.backend import (
    LOG2,
    NUMPY_OPS,
    broadcast,
    check_range,
    finish,
    fmt,
    numeric,
    piecewise_law,
    prepare,
    slide_slope,
    validate_law,
    validate_sharpness,
)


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
    validate_law(1.0, x_m, x_max, alpha)
    ops, (xa, xm, xx, al), scalar = prepare(x_abs, x_m, x_max, alpha)
    arr = numeric(xa)
    if arr is not None and np.any(~(arr >= 0.0)):
        raise ModelError(f"x_abs={fmt(arr)} must be a magnitude; accepted: values >= 0")
    a2_slide = -(1.0 - al) * xm / (xx - xm)
    a1_slide = xm * (xx - al * xm) / (xx - xm)
    if ops is NUMPY_OPS:
        a1_slide, a2_slide, xa, xm, xx, al = broadcast(a1_slide, a2_slide, xa, xm, xx, al)
        zero, one = np.zeros_like(xa), np.ones_like(xa)
    else:
        zero, one = 0.0 * xa, 1.0 + 0.0 * xa
    a1 = ops.where(xa <= xm, zero, ops.where(xa <= xx, a1_slide, al * xm))
    a2 = ops.where(xa <= xm, one, ops.where(xa <= xx, a2_slide, zero))
    return finish(a1, scalar), finish(a2, scalar)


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
    validate_law(k, x_m, x_max, alpha)
    ops, args, scalar = prepare(x, k, x_m, x_max, alpha)
    return finish(piecewise_law(ops, *args), scalar)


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
    validate_law(k, x_m, x_max, alpha)
    validate_sharpness(sharpness)
    ops, (xx, kk, xm, xM, al, beta), scalar = prepare(x, k, x_m, x_max, alpha, sharpness)
    return finish(piecewise_law(ops, xx, kk, xm, xM, al, beta), scalar)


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
    validate_law(k, x_m, x_max, alpha)
    validate_sharpness(sharpness)
    ops, (kk, xm, xM, al, beta), scalar = prepare(k, x_m, x_max, alpha, sharpness)
    s2 = slide_slope(kk, xm, xM, al)
    return finish((ops.fabs(s2 - kk) + ops.fabs(s2)) * LOG2 / beta, scalar)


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
        validate_law(self.k, self.x_m, self.x_max, self.alpha)

    @property
    def peak(self) -> float:
        """F_m = k x_m, N."""
        return self.k * self.x_m

    @property
    def slide_slope(self) -> float:
        """Slope of the sliding segment s2 = (alpha - 1) k x_m/(x_max - x_m), N per unit x."""
        return slide_slope(self.k, self.x_m, self.x_max, self.alpha)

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
    check_range("k_phi", k_phi, lo=0.0)
    check_range("k_gamma", k_gamma, lo=0.0, lo_open=True)
    ops, (lg, cb, kp, kg), scalar = prepare(lambda_gamma, camber, k_phi, k_gamma)
    arr = numeric(cb)
    if arr is not None and np.any(~(np.abs(arr) < math.pi / 2)):
        raise ModelError(f"camber={fmt(arr)} rad is out of range; accepted: |camber| < pi/2")
    return finish(lg + (kp / kg) * ops.tan(cb), scalar)
