"""Inputs of the tire laws: one formula for floats, numpy and CasADi; validation; ramp and softplus smoothing."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError, ModelError

LOG2 = math.log(2.0)


CASADI_TYPES = (ca.SX, ca.MX, ca.DM)

NUMPY_OPS = SimpleNamespace(
    where=np.where,
    fmax=np.maximum,
    fmin=np.minimum,
    fabs=np.abs,
    log1p=np.log1p,
    exp=np.exp,
    tanh=np.tanh,
    tan=np.tan,
)
CASADI_OPS = SimpleNamespace(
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
def is_casadi(value: Any) -> bool:
    return isinstance(value, CASADI_TYPES)


def prepare(*values: Any) -> tuple[SimpleNamespace, list[Any], bool]:
    """Pick the namespace from the input types and convert the inputs to it.

    Returns the namespace, the converted values and whether every input was a
    scalar (so numpy results are handed back as ``numpy.float64``).
    """
    if any(is_casadi(v) for v in values):
        out = []
        for v in values:
            if is_casadi(v):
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
        return CASADI_OPS, out, False
    arrays = [np.asarray(v, dtype=float) for v in values]
    return NUMPY_OPS, arrays, all(a.ndim == 0 for a in arrays)


def broadcast(*values: np.ndarray) -> list[np.ndarray]:
    """Writable copies of ``values`` broadcast to one shape."""
    return [np.array(v, dtype=float) for v in np.broadcast_arrays(*values)]


def finish(result: Any, scalar: bool) -> Any:
    if scalar and isinstance(result, np.ndarray):
        return np.float64(result[()])
    return result


def numeric(value: Any, name: str = "value") -> np.ndarray | None:
    """The numeric value of ``value``, or None if it is symbolic."""
    if isinstance(value, (ca.SX, ca.MX)):
        return None
    if isinstance(value, ca.DM):
        return np.asarray(value.full(), dtype=float)
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}={value!r} is not numeric; accepted: a finite real number") from exc


def fmt(arr: np.ndarray) -> str:
    """A short printable form of a numeric value for error messages."""
    return repr(float(arr)) if arr.ndim == 0 else np.array2string(arr, threshold=6)


def check_range(name: str, value: Any, *, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, hi_open: bool = False) -> None:
    """Raise ConfigError unless every element of a numeric ``value`` is in range.

    Symbolic values are not checked (they are known only when evaluated).
    """
    arr = numeric(value, name)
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
        shown = fmt(arr) if arr.ndim == 0 else f"{fmt(arr)} (offending element {float(arr[bad].flat[0])!r})"
        raise ConfigError(f"{name}={shown} is out of range; accepted: finite values in {accepted}")


def validate_law(k: Any, x_m: Any, x_max: Any, alpha: Any) -> None:
    check_range("k", k, lo=0.0, lo_open=True)
    check_range("x_m", x_m, lo=0.0, lo_open=True)
    check_range("x_max", x_max, lo=0.0, lo_open=True)
    check_range("alpha", alpha, lo=0.0, hi=1.0)
    xm, xx = numeric(x_m), numeric(x_max)
    if xm is not None and xx is not None and np.any(np.broadcast_arrays(xm, xx)[0] >= xx):
        raise ConfigError(
            f"x_m={fmt(xm)} must be smaller than x_max={fmt(xx)}; accepted: 0 < x_m < x_max"
        )


def validate_sharpness(sharpness: Any) -> None:
    if isinstance(sharpness, bool) or sharpness is None:
        raise ConfigError(f"sharpness={sharpness!r} is not a number; accepted: finite values in (0, inf)")
    check_range("sharpness", sharpness, lo=0.0, lo_open=True)


# --------------------------------------------------------------------------- #
# Ramp and softplus
# --------------------------------------------------------------------------- #
def ramp(ops: SimpleNamespace, z: Any) -> Any:
    return ops.fmax(z, 0.0)


def softplus(ops: SimpleNamespace, z: Any, beta: Any) -> Any:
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


def smooth_abs(ops: SimpleNamespace, z: Any, beta: Any) -> Any:
    """|z| ~ z tanh(beta z): analytic, even, exact at 0, 0 <= |z| - value < 0.28/beta."""
    return z * ops.tanh(beta * z)


def slide_slope(k: Any, x_m: Any, x_max: Any, alpha: Any) -> Any:
    """s2 = (alpha - 1) k x_m / (x_max - x_m), the slope of the sliding segment."""
    return (alpha - 1.0) * k * x_m / (x_max - x_m)


def piecewise_law(ops: SimpleNamespace, x: Any, k: Any, x_m: Any, x_max: Any, alpha: Any,
         beta: Any = None) -> Any:
    """Ramp form of (2.28): exact with r = max(., 0), smooth with r = softplus.

    F = k x + (s2 - k)[r(x - x_m) - r(-x - x_m)] - s2 [r(x - x_max) - r(-x - x_max)].
    Replacing x by -x swaps the two terms of each bracket, so F is odd bit for bit.
    """
    s2 = slide_slope(k, x_m, x_max, alpha)
    if beta is None:
        def r(z: Any) -> Any:
            return ramp(ops, z)
    else:
        def r(z: Any) -> Any:
            return softplus(ops, z, beta)
    return (k * x
            + (s2 - k) * (r(x - x_m) - r(-x - x_m))
            - s2 * (r(x - x_max) - r(-x - x_max)))
