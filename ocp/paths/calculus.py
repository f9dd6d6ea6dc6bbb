"""Derivative calculus and C^k bookkeeping shared by paths, speed profiles and trajectories.

* The C^k vocabulary: `ANALYTIC`, `MAX_ORDER` and `require_continuity`, the
  check controllers call (the EIC of Sec. 2.5.2 needs C^4, eq. 2.50 and
  App. C).
* Exact derivative rules on complex positions ``z = X + iY``: Faa di Bruno's
  formula for ``z(u(t))`` (`_compose`), the chain rule for the arc length
  ``s(t)`` driven by a speed ``v(s)`` (`_chain_s`), and the Frenet relations
  that give the position derivatives in arc length from the heading and the
  curvature (`_frenet`).  A single point is done in Python scalars, several
  times faster than numpy on arrays of length one.
* `_PiecewisePoly`, a piecewise polynomial with exact derivatives, and the
  Gauss-Legendre tables of the arc-length and time integrals.
* The checks of evaluation arguments (`_as_1d`, `_in_range`, `_point`).
"""

from __future__ import annotations

import cmath
import math

import numpy as np
from scipy import interpolate

from singletrack._validate import integer
from singletrack.errors import ConfigError

__all__ = ["ANALYTIC", "MAX_ORDER", "require_continuity"]

#: ``continuity`` reported by analytic (C^infinity) objects.
ANALYTIC = 99
#: Highest derivative order of positions returned by paths and trajectories.
MAX_ORDER = 4

_TWO_PI = 2.0 * math.pi

_GL8_X, _GL8_W = np.polynomial.legendre.leggauss(8)
_GL8_X01 = 0.5 * (_GL8_X + 1.0)  # nodes on [0, 1]
_GL8_W01 = 0.5 * _GL8_W  # weights on [0, 1]
_GL16_X, _GL16_W = np.polynomial.legendre.leggauss(16)
_GL16_X01 = 0.5 * (_GL16_X + 1.0)
_GL16_W01 = 0.5 * _GL16_W
for _a in (_GL8_X, _GL8_W, _GL8_X01, _GL8_W01, _GL16_X, _GL16_W, _GL16_X01, _GL16_W01):
    _a.setflags(write=False)
del _a


# --------------------------------------------------------------------------- arguments


def _set(obj, name: str, value) -> None:
    """Assign on a frozen dataclass (only inside its own __post_init__)."""
    object.__setattr__(obj, name, value)


def _as_1d(x, name: str) -> tuple[np.ndarray, bool]:
    """``x`` as a finite float array of shape (N,) and whether it was a scalar."""
    a = np.asarray(x, dtype=float)
    scalar = a.ndim == 0
    if scalar:
        a = a.reshape(1)
    elif a.ndim != 1:
        raise ConfigError(f"{name}: an array of shape {a.shape}; accepted: a scalar or a 1-D array")
    if not np.isfinite(a).all():
        raise ConfigError(f"{name} = {x!r}; accepted: finite values")
    return a, scalar


def _in_range(a: np.ndarray, lo: float, hi: float, what: str) -> np.ndarray:
    """``a`` clipped to ``[lo, hi]`` after checking it lies there up to 1e-9 relative."""
    tol = 1e-9 * max(1.0, abs(lo), abs(hi))
    if a.shape[0] == 1:
        v = float(a[0])
        if lo - tol <= v <= hi + tol:
            return a if lo <= v <= hi else np.array([min(max(v, lo), hi)])
        bad = v
    else:
        ok = (a >= lo - tol) & (a <= hi + tol)
        if ok.all():
            return np.clip(a, lo, hi)
        bad = float(a[~ok][0])
    raise ConfigError(f"{what} = {bad!r} is outside [{lo!r}, {hi!r}]")


def _point(value, name: str) -> tuple[float, float]:
    """``value`` as a finite pair of floats."""
    a = np.asarray(value, dtype=float)
    if a.shape != (2,) or not np.isfinite(a).all():
        raise ConfigError(f"{name} = {value!r}; accepted: a finite pair of floats")
    return (float(a[0]), float(a[1]))


# --------------------------------------------------------------------------- derivative rules


def _fdb(P, d, order: int) -> list:
    """Faa di Bruno rows for sequences of scalars or arrays (see `_compose`)."""
    out = [P[0]]
    if order >= 1:
        d1 = d[1]
        out.append(P[1] * d1)
    if order >= 2:
        d2 = d[2]
        d11 = d1 * d1
        out.append(P[2] * d11 + P[1] * d2)
    if order >= 3:
        d3 = d[3]
        out.append(P[3] * (d11 * d1) + P[2] * (3.0 * d1 * d2) + P[1] * d3)
    if order >= 4:
        out.append(P[4] * (d11 * d11) + P[3] * (6.0 * d11 * d2) + P[2] * (3.0 * d2 * d2 + 4.0 * d1 * d3)
                   + P[1] * d[4])
    return out


def _compose(P: np.ndarray, d: np.ndarray, order: int) -> np.ndarray:
    """Faa di Bruno: derivatives of ``z(u(t))`` in ``t`` up to ``order`` (<= 4).

    ``P`` (order+1, N), complex ``X + iY``, holds ``d^k z / du^k`` at ``u(t)``;
    ``d`` (order+1, N) holds ``d^k u / dt^k`` (``d[0]`` unused).  A single
    point is done in Python scalars, which is several times faster than numpy
    on arrays of length one.
    """
    if P.shape[1] == 1:
        return np.array(_fdb(P[:, 0].tolist(), d[:, 0].tolist(), order), dtype=complex)[:, None]
    out = np.empty_like(P)
    for k, row in enumerate(_fdb(P, d, order)):
        out[k] = row
    return out


def _chain_s(v, order: int) -> list:
    """Time derivatives of s (orders 1..order) from v(s) and its s-derivatives (scalars or arrays)."""
    v0 = v[0]
    out = [v0]
    if order >= 2:
        v1 = v[1]
        out.append(v0 * v1)
    if order >= 3:
        v11 = v1 * v1
        out.append(v0 * (v0 * v[2] + v11))
    if order >= 4:
        out.append(v0 * (v0 * v0 * v[3] + 4.0 * v0 * v1 * v[2] + v11 * v1))
    return out


def _frenet_rows(pos, e, kd, order: int) -> list:
    """Rows of `_frenet` for scalars or arrays; ``e = exp(i psi)``."""
    out = [pos, e]
    if order >= 2:
        k = kd[0]
        out.append((1j * k) * e)
    if order >= 3:
        k1 = kd[1]
        out.append((1j * k1 - k * k) * e)
    if order >= 4:
        out.append((1j * (kd[2] - k * k * k) - 3.0 * k * k1) * e)
    return out


def _frenet(pos: np.ndarray, psi: np.ndarray, kd: np.ndarray, order: int) -> np.ndarray:
    """Complex position derivatives in arc length from the heading and curvature derivatives.

    With ``z = X + iY`` and ``z' = exp(i psi)``: ``z'' = i kappa z'``,
    ``z''' = (i kappa' - kappa^2) z'`` and
    ``z'''' = (i (kappa'' - kappa^3) - 3 kappa kappa') z'``.
    ``pos`` (N,) complex; ``kd`` (>= order-1, N) holds kappa, kappa', kappa''.
    """
    if order == 0:
        return pos[None].astype(complex)
    if pos.shape[0] == 1:
        rows = _frenet_rows(complex(pos[0]), cmath.exp(1j * float(psi[0])), kd[:, 0].tolist(), order)
        return np.array(rows, dtype=complex)[:, None]
    out = np.empty((order + 1, pos.shape[0]), dtype=complex)
    for k, row in enumerate(_frenet_rows(pos, np.exp(1j * psi), kd, order)):
        out[k] = row
    return out


def _to_real(z: np.ndarray) -> np.ndarray:
    """Complex (...,) -> real (..., 2) with columns (X, Y)."""
    z = np.ascontiguousarray(z, dtype=complex)
    return z.view(np.float64).reshape(z.shape + (2,))


# --------------------------------------------------------------------------- piecewise polynomials


class _PiecewisePoly:
    """Piecewise polynomial with exact derivatives, evaluated without Python loops.

    Interval ``i`` is ``[breaks[i], breaks[i+1]]`` and the polynomial is written
    in the normalized local variable ``xi = (x - breaks[i]) / width_i``
    (lowest power first), which keeps high-degree pieces well conditioned.
    Points outside ``[breaks[0], breaks[-1]]`` use the end pieces.
    """

    def __init__(self, breaks: np.ndarray, coeffs: np.ndarray, max_deriv: int):
        self.breaks = np.ascontiguousarray(breaks, dtype=float)
        coeffs = np.asarray(coeffs, dtype=float)
        n, m = coeffs.shape
        width = np.diff(self.breaks)
        self.inner = self.breaks[1:-1].copy()
        self.inv_width = 1.0 / width
        self.n = n
        self.deg = m - 1
        # D[i, d, j]: coefficient of xi^j in the d-th derivative with respect to x.
        D = np.zeros((n, max_deriv + 1, m))
        for d in range(min(max_deriv, m - 1) + 1):
            for j in range(m - d):
                D[:, d, j] = coeffs[:, j + d] * (math.factorial(j + d) / math.factorial(j)) / width**d
        self.D = D
        self.pows = np.arange(m)

    def index(self, x: np.ndarray) -> np.ndarray:
        return np.searchsorted(self.inner, x, side="right")

    def eval(self, x: np.ndarray, order: int, idx: np.ndarray | None = None) -> np.ndarray:
        """Values and derivatives 0..order, shape (order+1,) + x.shape."""
        if idx is None:
            idx = self.index(x)
        xi = (x - self.breaks[idx]) * self.inv_width[idx]
        return np.einsum("...mk,...k->m...", self.D[idx, : order + 1, :], xi[..., None] ** self.pows)

    def value(self, x: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """Values only (Horner), shape of ``x``."""
        if idx is None:
            idx = self.index(x)
        xi = (x - self.breaks[idx]) * self.inv_width[idx]
        c = self.D[idx, 0, :]
        out = c[..., self.deg]
        for j in range(self.deg - 1, -1, -1):
            out = out * xi + c[..., j]
        return out

    @classmethod
    def from_ppoly(cls, pp: interpolate.PPoly, max_deriv: int) -> _PiecewisePoly:
        w = np.diff(pp.x)
        keep = w > 0  # repeated spline knots give empty intervals
        x = np.append(pp.x[:-1][keep], pp.x[1:][keep][-1])
        w = w[keep]
        c = pp.c[::-1, keep].T  # (n, k+1), lowest power of (x - x_i) first
        c = c * w[:, None] ** np.arange(c.shape[1])
        return cls(x, c, max_deriv)


# --------------------------------------------------------------------------- C^k classes


def require_continuity(ref, k: int, who: str) -> None:
    """Refuse a reference that is not C^k.

    Parameters
    ----------
    ref : Path or Trajectory
        Anything with an int ``continuity``.
    k : int
        Required C^k class (the EIC of Sec. 2.5.2 needs 4).
    who : str
        Name of the caller, the first word of the message.

    Raises
    ------
    ConfigError
        If ``ref.continuity < k``; the message says why and what to use.
    """
    k = integer("k", k, minimum=0)
    c = getattr(ref, "continuity", None)
    if isinstance(c, bool) or not isinstance(c, (int, np.integer)):
        raise ConfigError(f"{who}: the reference {type(ref).__name__} has no int 'continuity' attribute")
    if c < k:
        # a composite reference (`PathTrajectory`) says which of its parts sets the class
        detail = getattr(ref, "_continuity_detail", "")
        raise ConfigError(
            f"{who}: reference continuity C^{c} < C^{k} required (eq. 2.50/App. C needs C^4); a polyline or a "
            "piecewise-linear speed profile is not smooth enough — use a ClothoidSplinePath, CirclePath or "
            "ParametricPath with ConstantSpeed, SplineSpeed, HarmonicSpeed or CurvatureSpeedProfile "
            f"(got a {type(ref).__name__}{detail})"
        )

