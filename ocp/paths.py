"""Reference geometry (paths in arc length) and time-parameterized references.

Two kinds of objects, kept apart as in toppra:

* A **path** (`Path`) is pure geometry, parameterized by its arc length
  ``s`` (m) on ``[0, length]``.  Closed paths wrap: any real ``s`` is accepted
  and ``position(s + length) == position(s)``.  A path gives positions, the
  derivatives of the position with respect to ``s`` up to 4th order, the
  heading, the signed curvature and its derivatives.
* A **trajectory** (`Trajectory`) is a time-parameterized reference
  ``(X_d(t), Y_d(t))`` with its time derivatives up to 4th order (position,
  velocity, acceleration, jerk, snap): what the dissertation's EIC tracking
  controller consumes (eq. 2.50 uses ``X_d^{(3)}``; the dynamic inversion of
  App. C needs ``C^4``, Sec. 2.5.2 and its footnote 5).  `PathTrajectory`
  puts a path and a `SpeedProfile` together; `LissajousTrajectory` is the
  analytic family of eqs. (2.66)-(2.67).

Axes and signs (SAE, as the rest of the toolbox)
------------------------------------------------
X points forward, Y to the **right**, z down; a positive yaw angle turns to the
right.  The heading of a path is ``psi = atan2(dY/ds, dX/ds)`` (rad), reported
*unwrapped*: it is a continuous function of ``s``, and on a closed path
``heading(s + length) = heading(s) + turning`` with ``turning`` the total
turning of one lap (a multiple of 2 pi; 0 for an "8").  The curvature is
``kappa = d psi / ds`` (1/m): **positive curvature is a right turn** (the path
bends toward +Y, the side the unit normal ``n = (-sin psi, cos psi)`` points
to).  Plotted with X to the right and Y up, as the dissertation's figures do,
a right turn appears counter-clockwise.

Smoothness
----------
Every path and trajectory reports ``continuity``, its C^k class (position as a
function of ``s`` or ``t``), with `ANALYTIC` (99) for analytic ones.  A
`PathTrajectory` has ``continuity = min(path.continuity, speed.continuity + 1)``
because ``s(t)`` is one class smoother than ``v``.  `require_continuity` is the
check controllers call: the EIC needs C^4, so a `Polyline` (C^0) or a
`PiecewiseLinearSpeed` (C^0 speed, so a C^1 reference) is refused.

Accuracy and speed
------------------
All tables are built once, at construction.  Arc-length integrals use
Gauss-Legendre quadrature or exact power series on short panels (relative
error ~1e-15); the inverse maps (``s -> tau`` for `ParametricPath`,
``t -> s`` for `PathTrajectory`) are solved by Newton's method.  Every
derivative is exact for the function evaluated (chain rule and Faa di Bruno's
formula from analytic derivatives), so a finite difference of one order
reproduces the next.  A scalar ``PathTrajectory.evaluate(t)`` on a
`ClothoidSplinePath` costs some 35 microseconds (one point is evaluated in
Python scalars, arrays without Python loops over points; ``bench/fig_paths.py``
times it).  Internally positions are complex numbers ``X + iY``.
"""

from __future__ import annotations

import bisect
import cmath
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Literal, Union

import numpy as np
from scipy import interpolate, ndimage, optimize

from singletrack.errors import ConfigError

__all__ = [
    "ANALYTIC",
    "MAX_ORDER",
    "Path",
    "CirclePath",
    "ParametricPath",
    "Straight",
    "Arc",
    "ClothoidSplinePath",
    "Polyline",
    "SpeedProfile",
    "ConstantSpeed",
    "PiecewiseLinearSpeed",
    "SplineSpeed",
    "HarmonicSpeed",
    "CurvatureSpeedProfile",
    "Trajectory",
    "LissajousTrajectory",
    "PathTrajectory",
    "require_continuity",
    "smoothstep_coefficients",
    "circle_trajectory",
    "eight_2_66",
    "agile_eight_2_67",
    "GENERAL_HALF_LAYOUT",
    "general_path",
    "general_trajectory",
    "eight_25m_path",
    "eight_25m_trajectory",
]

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

# Degree-7 interpolation of s(t) on each time panel, at Chebyshev nodes of [-1, 1].
_CHEB_DEG = 7
_CHEB_X = np.cos(np.pi * (np.arange(_CHEB_DEG + 1) + 0.5) / (_CHEB_DEG + 1))[::-1]
_CHEB_VINV = np.linalg.inv(np.vander(_CHEB_X, _CHEB_DEG + 1, increasing=True))
_CHEB_POW = np.arange(_CHEB_DEG + 1)
for _a in (_GL8_X, _GL8_W, _GL8_X01, _GL8_W01, _GL16_X, _GL16_W, _GL16_X01, _GL16_W01, _CHEB_X, _CHEB_VINV,
           _CHEB_POW):
    _a.setflags(write=False)
del _a

# Degree of the per-panel Taylor polynomial of a clothoid spline's position.
_POS_DEG = 13


# --------------------------------------------------------------------------- helpers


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
        raise ConfigError(f"{name} must be a scalar or a 1-D array, got an array of shape {a.shape}")
    if not np.isfinite(a).all():
        raise ConfigError(f"{name} must be finite, got {x!r}")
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


def _check_order(order, max_order: int, name: str = "order") -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 0 <= order <= max_order:
        raise ConfigError(f"{name} must be an int in [0, {max_order}], got {order!r}")
    return int(order)


def _pos_float(value, name: str, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        accepted = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name} must be finite and {accepted}, got {value!r}")
    return v


def _real(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    return v


def _point(value, name: str) -> tuple[float, float]:
    a = np.asarray(value, dtype=float)
    if a.shape != (2,) or not np.isfinite(a).all():
        raise ConfigError(f"{name} must be a finite pair of floats, got {value!r}")
    return (float(a[0]), float(a[1]))


def _cont_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ConfigError(f"{name} must be an int >= 0 (the C^k class), got {value!r}")
    return int(value)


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


def smoothstep_coefficients(smoothness: int) -> np.ndarray:
    """Coefficients (lowest power first) of the smoothstep polynomial S on [0, 1].

    ``S(0) = 0``, ``S(1) = 1`` and the derivatives of orders 1..``smoothness``
    vanish at both ends; the degree is ``2 smoothness + 1`` (``smoothness = 3``
    gives the 7th-order ``35x^4 - 84x^5 + 70x^6 - 20x^7``).
    ``S(1 - x) = 1 - S(x)``.

    Parameters
    ----------
    smoothness : int
        Number of vanishing end derivatives, 1..6.

    Returns
    -------
    numpy.ndarray, shape (2 smoothness + 2,)
    """
    if isinstance(smoothness, bool) or not isinstance(smoothness, (int, np.integer)) or not 1 <= smoothness <= 6:
        raise ConfigError(f"smoothness must be an int in [1, 6], got {smoothness!r}")
    n = int(smoothness)
    c = np.zeros(2 * n + 2)
    for k in range(n + 1):
        c[n + 1 + k] = math.comb(n + k, k) * math.comb(2 * n + 1, n - k) * (-1.0) ** k
    return c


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


# --------------------------------------------------------------------------- paths


class Path(ABC):
    """Geometric path parameterized by arc length ``s`` in m.

    Attributes
    ----------
    length : float
        Arc length of the path (of one lap if closed), m.
    closed : bool
        True if the path is periodic in ``s`` with period ``length``; then every
        method accepts any real ``s``.  Open paths accept ``s`` in
        ``[0, length]`` (an excursion of 1e-9 relative is clipped) and raise
        `ConfigError` otherwise.
    continuity : int
        C^k class of the position as a function of ``s`` (`ANALYTIC` = 99 for
        analytic paths, 0 for a polyline).

    Notes
    -----
    Every method is vectorized over ``s`` of shape (N,); a scalar ``s`` gives
    the shapes listed with the ``N`` axis dropped.  Signs follow SAE axes
    (module docstring): positive curvature is a right turn.

    A new kind of path subclasses `Path`, sets the three attributes and
    implements ``_eval(s, order)`` (complex ``X + iY`` derivatives, shape
    (order+1, N), at ``s`` already reduced to one lap) and ``_heading(s)``;
    `PathTrajectory` and the public methods build on those two.
    """

    length: float
    closed: bool
    continuity: int

    #: highest ``order`` accepted by `curvature_derivatives`.
    _max_curvature_order = MAX_ORDER - 2
    #: start of the one-lap domain of a closed path (a clothoid spline starts mid-transition)
    _s_start = 0.0
    #: total turning of one lap, rad (closed paths)
    _turning = 0.0

    # -- to implement
    @abstractmethod
    def _eval(self, s: np.ndarray, order: int) -> np.ndarray:
        """Complex position derivatives (order+1, N) at wrapped ``s`` (N,)."""

    @abstractmethod
    def _heading(self, s: np.ndarray) -> np.ndarray:
        """Unwrapped heading (N,) at wrapped ``s`` (within one lap)."""

    def _curvatures(self, s: np.ndarray, order: int) -> np.ndarray:
        """kappa and its s-derivatives (order+1, N) at wrapped ``s``; generic, order <= 2."""
        D = self._eval(s, order + 2)

        def cross(a, b):
            return (np.conj(a) * b).imag

        # |p'| = 1 in arc length, so kappa = p' x p'' and its derivatives follow.
        out = np.empty((order + 1, s.shape[0]))
        out[0] = cross(D[1], D[2])
        if order >= 1:
            out[1] = cross(D[1], D[3])
        if order >= 2:
            out[2] = cross(D[2], D[3]) + cross(D[1], D[4])
        return out

    # -- shared machinery
    def _wrap(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray | float]:
        """Arc length reduced to one lap (closed) or checked/clipped (open), and the lap count."""
        if self.closed:
            L = self.length
            rel = a - self._s_start
            laps = np.floor(rel * (1.0 / L))
            return self._s_start + (rel - laps * L), laps
        return _in_range(a, 0.0, self.length, f"s (m) on the open {type(self).__name__} of length"), 0.0

    def _prepare(self, s) -> tuple[np.ndarray, bool, np.ndarray | float]:
        a, scalar = _as_1d(s, "s")
        w, laps = self._wrap(a)
        return w, scalar, laps

    def derivatives(self, s, order: int = MAX_ORDER) -> np.ndarray:
        """Position and its derivatives with respect to arc length.

        Parameters
        ----------
        s : float or array_like, shape (N,)
            Arc length, m.
        order : int, default 4
            Highest derivative, 0..4.

        Returns
        -------
        numpy.ndarray, shape (order+1, N, 2) (or (order+1, 2) for scalar ``s``)
            ``[p, dp/ds, d2p/ds2, ...]`` with columns (X, Y): m, 1, 1/m,
            1/m^2, 1/m^3.  ``dp/ds`` is the unit tangent.
        """
        order = _check_order(order, MAX_ORDER)
        w, scalar, _ = self._prepare(s)
        out = _to_real(self._eval(w, order))
        return out[:, 0, :] if scalar else out

    def position(self, s) -> np.ndarray:
        """Position (X, Y) in m, shape (N, 2) (or (2,) for scalar ``s`` in m)."""
        w, scalar, _ = self._prepare(s)
        out = _to_real(self._eval(w, 0)[0])
        return out[0] if scalar else out

    def tangent(self, s) -> np.ndarray:
        """Unit tangent ``dp/ds``, shape (N, 2) (or (2,) for scalar ``s`` in m)."""
        w, scalar, _ = self._prepare(s)
        out = _to_real(self._eval(w, 1)[1])
        return out[0] if scalar else out

    def heading(self, s) -> np.ndarray | float:
        """Heading ``psi = atan2(dY/ds, dX/ds)`` in rad, unwrapped (continuous in ``s``).

        Shape (N,) (float for scalar ``s`` in m).  On a closed path
        ``heading(s + length) = heading(s) + turning``.
        """
        w, scalar, laps = self._prepare(s)
        out = self._heading(w) + laps * self._turning
        return float(out[0]) if scalar else out

    def curvature(self, s) -> np.ndarray | float:
        """Signed curvature ``d psi / ds`` in 1/m (positive = right turn, SAE), shape (N,)."""
        w, scalar, _ = self._prepare(s)
        out = self._curvatures(w, 0)[0]
        return float(out[0]) if scalar else out

    def curvature_derivatives(self, s, order: int = 2) -> np.ndarray:
        """Curvature and its arc-length derivatives.

        Parameters
        ----------
        s : float or array_like, shape (N,)
            Arc length, m.
        order : int, default 2
            Highest derivative: 2 for every path, 4 for `CirclePath` and
            `ClothoidSplinePath`.

        Returns
        -------
        numpy.ndarray, shape (order+1, N) (or (order+1,) for scalar ``s``)
            ``[kappa, dkappa/ds, ...]`` in 1/m, 1/m^2, ...
        """
        order = _check_order(order, self._max_curvature_order)
        w, scalar, _ = self._prepare(s)
        out = self._curvatures(w, order)
        return out[:, 0] if scalar else out


@dataclass(frozen=True, eq=False)
class CirclePath(Path):
    """Circle of radius ``radius`` traversed once per lap (closed, analytic).

    ``p(s) = center + radius (cos theta, sin theta)`` with
    ``theta = start_angle + direction s / radius``.  ``direction = +1`` makes
    theta increase: the path turns toward +Y, a **right** turn in SAE axes
    (curvature ``+1/radius``); ``direction = -1`` is a left turn.

    Parameters
    ----------
    radius : float
        Radius, m (> 0).
    center : (float, float), default (0, 0)
        Center (X, Y), m.
    start_angle : float, default 0
        Polar angle theta of the point ``s = 0`` about the center, rad.
    direction : {+1, -1}, default +1
        Sense of travel (+1 right turn, -1 left turn).
    """

    radius: float
    center: tuple[float, float] = (0.0, 0.0)
    start_angle: float = 0.0
    direction: int = 1
    length: float = field(init=False)
    closed: bool = field(init=False, default=True)
    continuity: int = field(init=False, default=ANALYTIC)

    _max_curvature_order = MAX_ORDER

    def __post_init__(self):
        _set(self, "radius", _pos_float(self.radius, "radius"))
        _set(self, "center", _point(self.center, "center (m)"))
        _set(self, "start_angle", _real(self.start_angle, "start_angle"))
        if isinstance(self.direction, bool) or self.direction not in (1, -1):
            raise ConfigError(f"direction must be +1 (right turn, SAE) or -1 (left turn), got {self.direction!r}")
        _set(self, "direction", int(self.direction))
        _set(self, "length", _TWO_PI * self.radius)
        _set(self, "_turning", self.direction * _TWO_PI)
        _set(self, "_c", complex(*self.center))

    def _theta(self, s):
        return self.start_angle + (self.direction / self.radius) * s

    def _eval(self, s, order):
        th = self._theta(s)
        pos = self._c + self.radius * np.exp(1j * th)
        k = np.zeros((3, s.shape[0]))
        k[0] = self.direction / self.radius
        return _frenet(pos, th + self.direction * 0.5 * math.pi, k, order)

    def _heading(self, s):
        return self._theta(s) + self.direction * 0.5 * math.pi

    def _curvatures(self, s, order):
        out = np.zeros((order + 1, s.shape[0]))
        out[0] = self.direction / self.radius
        return out


@dataclass(frozen=True, eq=False)
class ParametricPath(Path):
    """A regular parametric curve ``p(tau)`` re-parameterized by arc length.

    Parameters
    ----------
    fn : callable ``fn(tau, order) -> array (order+1, N, 2)``
        The curve (X, Y) and its exact derivatives with respect to ``tau`` up
        to ``order`` (called with ``order <= 4``), vectorized over ``tau`` of
        shape (N,).  Units m, m per unit tau, ...
    tau_range : (float, float)
        Parameter interval ``[tau_0, tau_1]``, ``tau_0 < tau_1``.
    closed : bool, default False
        The curve is periodic with period ``tau_1 - tau_0`` (checked: the ends
        must meet with the same tangent direction).
    continuity : int, default `ANALYTIC`
        C^k class of ``fn`` (trusted; re-parameterizing a regular curve by
        arc length preserves it).
    n_panels : int, default 1024
        Panels of the arc-length table.

    Notes
    -----
    ``s(tau) = int |p'(tau)| dtau`` is tabulated with 16-point Gauss-Legendre
    quadrature per panel.  ``tau(s)`` is a cubic-Hermite guess on the table,
    refined by Newton's method (each residual integral by 8-point
    Gauss-Legendre from the panel knot) to ~1e-15 relative.  Derivatives with
    respect to ``s`` follow from the ``tau``-derivatives by the
    inverse-function rule and Faa di Bruno's formula, so they need ``fn`` up
    to 4th order.  An evaluation costs three or four vectorized calls of
    ``fn``.
    """

    fn: Callable[[np.ndarray, int], np.ndarray]
    tau_range: tuple[float, float]
    closed: bool = False
    continuity: int = ANALYTIC
    n_panels: int = 1024
    length: float = field(init=False)

    def __post_init__(self):
        if not callable(self.fn):
            raise ConfigError(f"fn must be callable as fn(tau, order) -> (order+1, N, 2), got {self.fn!r}")
        t0, t1 = _point(self.tau_range, "tau_range")
        if not t1 > t0:
            raise ConfigError(f"tau_range must satisfy tau_0 < tau_1, got {self.tau_range!r}")
        _set(self, "tau_range", (t0, t1))
        _set(self, "continuity", _cont_int(self.continuity, "continuity"))
        n = self.n_panels
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 8:
            raise ConfigError(f"n_panels must be an int >= 8, got {n!r}")
        knots = np.linspace(t0, t1, int(n) + 1)
        h = np.diff(knots)
        nodes = knots[:-1, None] + h[:, None] * _GL16_X01
        sig_nodes = self._sigma(nodes.ravel()).reshape(nodes.shape)
        s_knots = np.concatenate([[0.0], np.cumsum(h * (sig_nodes @ _GL16_W01))])
        D = self._call(knots, 1)
        sig_knots = np.abs(D[1])
        smin = min(sig_nodes.min(), sig_knots.min())
        if not smin > 1e-9 * sig_knots.max():
            bad = knots[np.argmin(sig_knots)]
            raise ConfigError(f"fn is not a regular curve: |dp/dtau| ~ {float(smin):.3g} near tau = {float(bad):.6g}; "
                              "arc length needs dp/dtau != 0 on tau_range")
        head = np.unwrap(np.angle(D[1]))
        L = float(s_knots[-1])
        if self.closed:
            gap = float(abs(D[0, -1] - D[0, 0]))
            dturn = head[-1] - head[0]
            k = round(dturn / _TWO_PI)
            if gap > 1e-8 * max(1.0, L) or abs(dturn - _TWO_PI * k) > 1e-8:
                raise ConfigError(f"closed=True but the curve does not close over tau_range {self.tau_range!r}: "
                                  f"end gap {gap:.3g} m, tangent-direction mismatch {dturn - _TWO_PI * k:.3g} rad")
            _set(self, "_turning", _TWO_PI * k)
        _set(self, "length", L)
        _set(self, "_tk", knots)
        _set(self, "_sk", s_knots)
        _set(self, "_sk_inner", s_knots[1:-1].copy())
        _set(self, "_sigk", sig_knots)
        _set(self, "_headk", head)

    def _call(self, tau: np.ndarray, order: int) -> np.ndarray:
        """fn as complex (order+1, N)."""
        out = np.asarray(self.fn(tau, order), dtype=float)
        if out.shape != (order + 1, tau.shape[0], 2):
            raise ConfigError(f"fn(tau, {order}) must return an array of shape ({order + 1}, {tau.shape[0]}, 2), "
                              f"got {out.shape}")
        return out[..., 0] + 1j * out[..., 1]

    def _sigma(self, tau: np.ndarray) -> np.ndarray:
        return np.abs(self._call(tau, 1)[1])

    def tau_of_s(self, s) -> np.ndarray | float:
        """Curve parameter ``tau`` at arc length ``s`` (m); shape of ``s``."""
        w, scalar, laps = self._prepare(s)
        tau = self._tau(w) + laps * (self.tau_range[1] - self.tau_range[0])
        return float(tau[0]) if scalar else tau

    def _tau(self, s: np.ndarray) -> np.ndarray:
        sk, tk, gk = self._sk, self._tk, self._sigk
        j = np.searchsorted(self._sk_inner, s, side="right")
        hs = sk[j + 1] - sk[j]
        x = (s - sk[j]) / hs
        # cubic Hermite guess of tau(s), dtau/ds = 1/sigma at the knots
        h00 = (1 + 2 * x) * (1 - x) ** 2
        h10 = x * (1 - x) ** 2
        h01 = x * x * (3 - 2 * x)
        h11 = x * x * (x - 1)
        tau = h00 * tk[j] + h10 * hs / gk[j] + h01 * tk[j + 1] + h11 * hs / gk[j + 1]
        n = s.shape[0]
        for _ in range(8):
            dt = tau - tk[j]
            nodes = tk[j][:, None] + dt[:, None] * _GL8_X01
            sig = self._sigma(np.concatenate([nodes.ravel(), tau]))
            resid = sk[j] + dt * (sig[: 8 * n].reshape(n, 8) @ _GL8_W01) - s
            tau = tau - resid / sig[8 * n:]
            # Newton is quadratic: after a correction this small the error is ~ kappa * resid^2
            if np.abs(resid).max() < 1e-7:
                break
        return tau

    def _eval(self, s, order):
        tau = self._tau(s)
        P = self._call(tau, max(order, 1))
        if order == 0:
            return P[:1]
        P1 = P[1]
        sig = np.abs(P1)
        d = np.zeros((order + 1, s.shape[0]))
        d[1] = 1.0 / sig
        # derivatives of sigma = |p'| in tau, from q = |p'|^2
        if order >= 2:
            P2 = P[2]
            f2 = (np.conj(P1) * P2).real / sig
            d[2] = -f2 / sig**3
        if order >= 3:
            P3 = P[3]
            q2 = 2.0 * (np.abs(P2) ** 2 + (np.conj(P1) * P3).real)
            f3 = (0.5 * q2 - f2 * f2) / sig
            d[3] = (3.0 * f2 * f2 - sig * f3) / sig**5
        if order >= 4:
            q3 = 2.0 * (3.0 * (np.conj(P2) * P3).real + (np.conj(P1) * P[4]).real)
            f4 = (0.5 * q3 - 3.0 * f2 * f3) / sig
            d[4] = (-15.0 * f2**3 + 10.0 * sig * f2 * f3 - sig * sig * f4) / sig**7
        return _compose(P[: order + 1], d, order)

    def _heading(self, s):
        a = np.angle(self._call(self._tau(s), 1)[1])
        ref = np.interp(s, self._sk, self._headk)
        return a + _TWO_PI * np.round((ref - a) / _TWO_PI)


@dataclass(frozen=True)
class Straight:
    """Straight primitive of a `ClothoidSplinePath`.

    Parameters
    ----------
    length : float
        Nominal length, m (> 0); half of each adjacent transition counts in it.
    """

    length: float

    def __post_init__(self):
        _set(self, "length", _pos_float(self.length, "Straight.length"))

    @property
    def curvature(self) -> float:
        """0 (1/m)."""
        return 0.0

    @property
    def nominal_length(self) -> float:
        """Nominal length, m."""
        return self.length


@dataclass(frozen=True)
class Arc:
    """Circular-arc primitive of a `ClothoidSplinePath`.

    Parameters
    ----------
    radius : float
        Radius, m (> 0).
    angle : float
        Signed turning angle, rad: positive = right turn (SAE).  It counts
        half of each adjacent transition, so the heading change over a whole
        layout is exactly the sum of its arcs' angles.
    """

    radius: float
    angle: float

    def __post_init__(self):
        _set(self, "radius", _pos_float(self.radius, "Arc.radius"))
        a = _real(self.angle, "Arc.angle")
        if a == 0.0:
            raise ConfigError("Arc.angle must be nonzero (rad, positive = right turn); use Straight for a straight")
        _set(self, "angle", a)

    @property
    def curvature(self) -> float:
        """Signed curvature ``sign(angle)/radius``, 1/m."""
        return math.copysign(1.0 / self.radius, self.angle)

    @property
    def nominal_length(self) -> float:
        """``radius |angle|``, m."""
        return self.radius * abs(self.angle)


Primitive = Union[Straight, Arc]


@dataclass(frozen=True, eq=False)
class ClothoidSplinePath(Path):
    """Path defined by a piecewise curvature profile: straights, arcs and smooth transitions.

    Between consecutive primitives the curvature moves from one level to the
    next along a smoothstep polynomial (`smoothstep_coefficients`) over
    ``transition_length``: ``kappa = k_a + (k_b - k_a) S(u / L_t)``.  With the
    default ``smoothness = 3`` (7th-order smoothstep) kappa is C^3, the
    heading C^4 and the position C^5 in ``s``: ``continuity = smoothness + 2``
    (1 if some transition between different curvatures has zero length).

    Half of a transition is counted in each of the two primitives it joins
    (exact for the heading, since the smoothstep is symmetric): the path's
    length is the sum of the nominal lengths and its heading change the sum
    of the arcs' angles.  The transitions do move the positions slightly away
    from the ideal straight-and-arc layout.

    The heading is a piecewise polynomial, integrated exactly.  The position
    is stored per panel (at most ``panel_length`` long) as its Taylor
    polynomial of degree 13 about the panel center, computed exactly from the
    heading polynomial by power-series exponentiation (truncation error below
    1e-15 m for ``|kappa| panel_length < 0.5``).  Derivatives are exact:
    ``p' = (cos psi, sin psi)``, ``p'' = kappa n``, ...

    Parameters
    ----------
    primitives : sequence of `Straight` / `Arc`
        The layout, in order of travel.
    transition_length : float or sequence of float, default 20.0
        Length of each transition, m (>= 0): one value for all, or one per
        junction (``len(primitives) - 1`` if open, ``len(primitives)`` if
        closed, the last one joining the last primitive to the first).
    start : (float, float), default (0, 0)
        Position at ``s = 0``, m.
    start_heading : float, default 0
        Heading at ``s = 0``, rad.
    closed : bool, default False
        Periodic layout; ``s = 0`` is then the middle of the closing
        transition.  The layout must close (end gap within ``closure_tol``
        and heading change a multiple of 2 pi) or `ConfigError` is raised.
    smoothness : int, default 3
        Vanishing end derivatives of the smoothstep, 1..4.
    closure_tol : float, default 1e-6
        Accepted closing gap, m (``math.inf`` skips the check, e.g. inside a
        closure solve).
    panel_length : float, default 2.0
        Maximum panel length of the position table, m.
    """

    primitives: Sequence[Primitive]
    transition_length: float | Sequence[float] = 20.0
    start: tuple[float, float] = (0.0, 0.0)
    start_heading: float = 0.0
    closed: bool = False
    smoothness: int = 3
    closure_tol: float = 1e-6
    panel_length: float = 2.0
    length: float = field(init=False)
    continuity: int = field(init=False)

    _max_curvature_order = MAX_ORDER

    def __post_init__(self):
        prims = tuple(self.primitives)
        if not prims or not all(isinstance(p, (Straight, Arc)) for p in prims):
            raise ConfigError(f"primitives must be a non-empty sequence of Straight/Arc, got {self.primitives!r}")
        _set(self, "primitives", prims)
        n = len(prims)
        nj = n if self.closed else n - 1
        tl = self.transition_length
        if np.ndim(tl) == 0:
            lt = [_pos_float(tl, "transition_length", allow_zero=True)] * nj
        else:
            lt = [_pos_float(v, f"transition_length[{i}]", allow_zero=True) for i, v in enumerate(tl)]
            if len(lt) != nj:
                raise ConfigError(f"transition_length needs {nj} values for a {'closed' if self.closed else 'open'} "
                                  f"layout of {n} primitives, got {len(lt)}")
            _set(self, "transition_length", tuple(lt))
        smooth = self.smoothness
        if isinstance(smooth, bool) or not isinstance(smooth, (int, np.integer)) or not 1 <= smooth <= 4:
            raise ConfigError(f"smoothness must be an int in [1, 4], got {smooth!r}")
        _set(self, "start", _point(self.start, "start (m)"))
        _set(self, "start_heading", _real(self.start_heading, "start_heading"))
        ct = self.closure_tol
        if isinstance(ct, bool) or not isinstance(ct, (int, float, np.integer, np.floating)) or not ct >= 0:
            raise ConfigError(f"closure_tol must be a float >= 0 (m; math.inf skips the check), got {ct!r}")
        _set(self, "closure_tol", float(ct))
        _set(self, "panel_length", _pos_float(self.panel_length, "panel_length"))

        # curvature pieces: (width, kappa coefficients in xi = u/width, lowest power first)
        S = smoothstep_coefficients(int(smooth))
        kap = [p.curvature for p in prims]
        t_in = [lt[i - 1] if i > 0 else (lt[-1] if self.closed else 0.0) for i in range(n)]
        t_out = [lt[i] if (i < n - 1 or self.closed) else 0.0 for i in range(n)]
        kdeg = S.shape[0]
        pieces: list[tuple[float, np.ndarray]] = []

        def add(width, ka, kb):
            c = np.zeros(kdeg)
            c[:] = (kb - ka) * S
            c[0] += ka
            pieces.append((width, c))

        if self.closed and lt[-1] > 0.0:
            add(lt[-1], kap[-1], kap[0])
        for i, p in enumerate(prims):
            const = p.nominal_length - 0.5 * (t_in[i] + t_out[i])
            if const < -1e-9 * p.nominal_length:
                raise ConfigError(f"primitive {i} ({p!r}) has nominal length {p.nominal_length:.6g} m, shorter than "
                                  f"half its transitions ({0.5 * (t_in[i] + t_out[i]):.6g} m); shorten "
                                  "transition_length or lengthen the primitive")
            if const > 1e-9 * p.nominal_length:
                add(const, kap[i], kap[i])
            if i < n - 1 and lt[i] > 0.0:
                add(lt[i], kap[i], kap[i + 1])
        s_start = -0.5 * lt[-1] if self.closed else 0.0
        widths = np.array([w for w, _ in pieces])
        breaks = s_start + np.concatenate([[0.0], np.cumsum(widths)])
        L = float(breaks[-1] - s_start)
        # heading: psi = psi_i + width * int_0^xi kappa, so coefficients are kappa's divided by the power
        kc = np.array([c for _, c in pieces])
        pc = np.zeros((len(pieces), kdeg + 1))
        pc[:, 1:] = widths[:, None] * kc / np.arange(1, kdeg + 1)
        ends = pc[:, 1:].sum(1)
        pc[:, 0] = np.concatenate([[0.0], np.cumsum(ends)[:-1]])
        psi0 = _PiecewisePoly(breaks, pc, 0).value(np.array([0.0]))[0]
        pc[:, 0] += self.start_heading - psi0
        pdeg = kdeg  # degree of the heading polynomial
        psi_pp = _PiecewisePoly(breaks, pc, pdeg)

        # panels (no longer than panel_length) inside the pieces
        pk = [breaks[:1]]
        owner = []
        for i in range(len(pieces)):
            m = max(1, math.ceil(widths[i] / self.panel_length))
            pk.append(breaks[i] + widths[i] * np.arange(1, m + 1) / m)
            owner.extend([i] * m)
        pk = np.concatenate(pk)
        pk[-1] = breaks[-1]
        owner = np.array(owner)
        sc = 0.5 * (pk[:-1] + pk[1:])
        hh = 0.5 * np.diff(pk)
        # Taylor coefficients of psi about the panel centers, in eta = (s - sc)/hh on [-1, 1]
        der = psi_pp.eval(sc, pdeg, owner)  # (pdeg+1, n_panels)
        m_ = np.arange(pdeg + 1)[:, None]
        g = der * hh**m_ / np.array([math.factorial(k) for k in range(pdeg + 1)])[:, None]
        # exp(i (psi - g0)) as a power series in eta: f_q = (1/q) sum_k k (i g_k) f_{q-k}
        nf = _POS_DEG
        f = np.zeros((nf, sc.shape[0]), dtype=complex)
        f[0] = 1.0
        for q in range(1, nf):
            acc = np.zeros(sc.shape[0], dtype=complex)
            for k in range(1, min(q, pdeg) + 1):
                acc += k * (1j * g[k]) * f[q - k]
            f[q] = acc / q
        z = np.zeros((nf + 1, sc.shape[0]), dtype=complex)  # position offset from the center
        z[1:] = hh * np.exp(1j * g[0]) * f / np.arange(1, nf + 1)[:, None]
        sgn = (-1.0) ** np.arange(nf + 1)[:, None]
        z_left = (z * sgn).sum(0)  # offset of the panel start
        z_right = z.sum(0)
        starts = np.concatenate([[0.0], np.cumsum(z_right - z_left)])
        zc = starts[:-1] - z_left
        # per-panel tensor: rows X, Y offsets, then psi and its s-derivatives 0..5 as polynomials in eta
        nrow = 2 + MAX_ORDER + 2
        C = np.zeros((sc.shape[0], nrow, nf + 1))
        C[:, 0, :] = z.real.T
        C[:, 1, :] = z.imag.T
        gpad = np.zeros((nf + 1, sc.shape[0]))
        gpad[: pdeg + 1] = g
        for d in range(MAX_ORDER + 2):
            for j in range(nf + 1 - d):
                C[:, 2 + d, j] = gpad[j + d] * (math.factorial(j + d) / math.factorial(j)) / hh**d
        _set(self, "_pk_inner", pk[1:-1].copy())
        _set(self, "_sc", sc)
        _set(self, "_inv_hh", 1.0 / hh)
        _set(self, "_C", C)
        _set(self, "_zc", zc)
        _set(self, "_pows", np.arange(nf + 1))
        _set(self, "_breaks", breaks)
        _set(self, "_s_start", s_start)
        _set(self, "length", L)
        p0 = self._table(np.array([0.0]), 0)[0][0]
        _set(self, "_zc", zc + (complex(*self.start) - p0))
        turning = float(ends.sum())
        if self.closed:
            gap = float(abs(starts[-1] - starts[0]))
            k = round(turning / _TWO_PI)
            if gap > self.closure_tol or abs(turning - _TWO_PI * k) > 1e-9:
                raise ConfigError(f"closed=True but the layout does not close: end gap {gap:.6g} m "
                                  f"(closure_tol {self.closure_tol:g} m), heading change {turning:.12g} rad "
                                  "(needs a multiple of 2 pi)")
            turning = _TWO_PI * k
        _set(self, "_turning", turning)
        jumps = any(lt[i] == 0.0 and kap[i] != kap[(i + 1) % n] for i in range(nj))
        _set(self, "continuity", 1 if jumps else int(smooth) + 2)

    @property
    def breakpoints(self) -> np.ndarray:
        """Arc lengths where the curvature polynomial changes, m, shape (n_pieces + 1,).

        On a closed path they span one lap starting at ``-transition/2``.
        """
        return self._breaks.copy()

    @property
    def turning(self) -> float:
        """Total heading change over the path (one lap), rad."""
        return self._turning

    def _table(self, s: np.ndarray, nrows_psi: int) -> tuple[np.ndarray, np.ndarray]:
        """Complex position (N,) and psi-derivative rows (nrows_psi, N) at wrapped ``s``."""
        j = np.searchsorted(self._pk_inner, s, side="right")
        eta = (s - self._sc[j]) * self._inv_hh[j]
        R = np.einsum("nrk,nk->rn", self._C[j, : 2 + nrows_psi], eta[:, None] ** self._pows)
        return self._zc[j] + (R[0] + 1j * R[1]), R[2:]

    def _eval(self, s, order):
        pos, q = self._table(s, order)
        if order == 0:
            return pos[None]
        return _frenet(pos, q[0], q[1:], order)

    def _heading(self, s):
        return self._table(s, 1)[1][0]

    def _curvatures(self, s, order):
        return self._table(s, order + 2)[1][1:]


@dataclass(frozen=True, eq=False)
class Polyline(Path):
    """Piecewise-linear path through ``points`` (C^0: controllers needing C^4 refuse it).

    The tangent jumps at the vertices (the segment starting at a vertex is
    used there); higher derivatives and the curvature are reported as 0
    (the curvature at a vertex is a Dirac impulse and is not represented).
    The heading is the segment heading, unwrapped along the polyline.

    Parameters
    ----------
    points : array_like, shape (M, 2)
        Vertices (X, Y), m; consecutive points distinct, M >= 2.
    closed : bool, default False
        Join the last point back to the first.
    """

    points: np.ndarray
    closed: bool = False
    length: float = field(init=False)
    continuity: int = field(init=False, default=0)

    def __post_init__(self):
        p = np.array(self.points, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2 or not np.isfinite(p).all():
            raise ConfigError(f"points must be a finite array of shape (M >= 2, 2) in m, got shape {p.shape}")
        if self.closed:
            if np.array_equal(p[0], p[-1]):
                p = p[:-1]
            p = np.vstack([p, p[:1]])
        seg = np.diff(p, axis=0)
        ln = np.hypot(seg[:, 0], seg[:, 1])
        if not (ln > 0).all():
            i = int(np.argmin(ln))
            raise ConfigError(f"points {i} and {i + 1} coincide ({p[i].tolist()}); consecutive points must differ")
        p.setflags(write=False)
        _set(self, "points", p)
        sk = np.concatenate([[0.0], np.cumsum(ln)])
        _set(self, "_sk_inner", sk[1:-1].copy())
        _set(self, "_sk", sk)
        _set(self, "_z", p[:, 0] + 1j * p[:, 1])
        _set(self, "_dir", (seg[:, 0] + 1j * seg[:, 1]) / ln)
        h = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
        if self.closed:
            ext = np.unwrap(np.append(h, h[0]))
            _set(self, "_turning", float(ext[-1] - ext[0]))
        _set(self, "_head", h)
        _set(self, "length", float(sk[-1]))

    def _eval(self, s, order):
        j = np.searchsorted(self._sk_inner, s, side="right")
        out = np.zeros((order + 1, s.shape[0]), dtype=complex)
        out[0] = self._z[j] + (s - self._sk[j]) * self._dir[j]
        if order >= 1:
            out[1] = self._dir[j]
        return out

    def _heading(self, s):
        return self._head[np.searchsorted(self._sk_inner, s, side="right")]

    def _curvatures(self, s, order):
        return np.zeros((order + 1, s.shape[0]))


# --------------------------------------------------------------------------- speed profiles

Domain = Literal["s", "t"]


class SpeedProfile(ABC):
    """Speed ``v`` (m/s) as a function of arc length (``domain = "s"``, m) or time (``"t"``, s).

    Attributes
    ----------
    domain : {"s", "t"}
        Independent variable.
    continuity : int
        C^k class of ``v`` in its variable.
    support : (float, float) or None
        Interval where ``v`` is defined (None: every real).
    breakpoints : numpy.ndarray
        Points where a derivative of ``v`` jumps (quadrature panels are split
        there); empty for smooth profiles.
    """

    domain: Domain
    continuity: int
    support: tuple[float, float] | None = None

    @property
    def breakpoints(self) -> np.ndarray:
        return np.empty(0)

    @abstractmethod
    def _derivs(self, x: np.ndarray, order: int) -> np.ndarray:
        """v and its derivatives (order+1,) + x.shape at validated ``x``."""

    def _check(self, x):
        a, scalar = _as_1d(x, self.domain)
        if self.support is not None:
            a = _in_range(a, *self.support, f"{self.domain} in the support of {type(self).__name__}")
        return a, scalar

    def derivatives(self, x, order: int = 3) -> np.ndarray:
        """Speed and its derivatives.

        Parameters
        ----------
        x : float or array_like, shape (N,)
            Arc length (m) or time (s), per ``domain``.
        order : int, default 3
            Highest derivative, 0..3.

        Returns
        -------
        numpy.ndarray, shape (order+1, N) (or (order+1,) for scalar ``x``)
            ``[v, dv/dx, d2v/dx2, ...]``: m/s, then 1/s, 1/(m s), ... (domain
            "s") or m/s^2, m/s^3, ... (domain "t").
        """
        order = _check_order(order, MAX_ORDER - 1)
        a, scalar = self._check(x)
        out = self._derivs(a, order)
        return out[:, 0] if scalar else out

    def speed(self, x) -> np.ndarray | float:
        """Speed in m/s at ``x`` (m or s), shape of ``x``."""
        a, scalar = self._check(x)
        out = self._derivs(a, 0)[0]
        return float(out[0]) if scalar else out


def _domain(value) -> Domain:
    if value not in ("s", "t"):
        raise ConfigError(f"domain must be 's' (arc length) or 't' (time), got {value!r}")
    return value


@dataclass(frozen=True, eq=False)
class ConstantSpeed(SpeedProfile):
    """Constant speed ``v`` (m/s, > 0); analytic.  ``domain`` is "s" (the same in time)."""

    v: float
    domain: Domain = field(init=False, default="s")
    continuity: int = field(init=False, default=ANALYTIC)

    def __post_init__(self):
        _set(self, "v", _pos_float(self.v, "v"))

    def _derivs(self, x, order):
        out = np.zeros((order + 1,) + x.shape)
        out[0] = self.v
        return out


def _knots_speeds(points, speeds, domain):
    x = np.array(points, dtype=float)
    v = np.array(speeds, dtype=float)
    if x.ndim != 1 or x.shape[0] < 2 or v.shape != x.shape or not (np.isfinite(x).all() and np.isfinite(v).all()):
        raise ConfigError(f"points and speeds must be finite 1-D arrays of equal length >= 2, got shapes "
                          f"{x.shape} and {v.shape}")
    if not (np.diff(x) > 0).all():
        raise ConfigError("points must be strictly increasing")
    if (domain == "s" and not (v > 0).all()) or (domain == "t" and not (v >= 0).all()):
        raise ConfigError(f"speeds must be {'> 0' if domain == 's' else '>= 0'} m/s for domain {domain!r}, got "
                          f"min {float(v.min()):.6g}")
    x.setflags(write=False)
    v.setflags(write=False)
    return x, v


@dataclass(frozen=True, eq=False)
class PiecewiseLinearSpeed(SpeedProfile):
    """Speed interpolated linearly between ``(points, speeds)``; C^0 (refusable).

    A `PathTrajectory` with it is only C^1 in time: the EIC (C^4) refuses it.

    Parameters
    ----------
    points : array_like, shape (M,)
        Strictly increasing arc lengths (m) or times (s), M >= 2; the support.
    speeds : array_like, shape (M,)
        Speeds, m/s (> 0 for ``domain = "s"``, >= 0 for "t").
    domain : {"s", "t"}, default "s"
    """

    points: np.ndarray
    speeds: np.ndarray
    domain: Domain = "s"
    continuity: int = field(init=False, default=0)
    support: tuple[float, float] = field(init=False)

    def __post_init__(self):
        _set(self, "domain", _domain(self.domain))
        x, v = _knots_speeds(self.points, self.speeds, self.domain)
        _set(self, "points", x)
        _set(self, "speeds", v)
        _set(self, "support", (float(x[0]), float(x[-1])))
        _set(self, "_slope", np.diff(v) / np.diff(x))
        _set(self, "_inner", x[1:-1].copy())

    @property
    def breakpoints(self) -> np.ndarray:
        return self.points[1:-1].copy()

    def _derivs(self, x, order):
        j = np.searchsorted(self._inner, x, side="right")
        out = np.zeros((order + 1,) + x.shape)
        out[0] = self.speeds[j] + self._slope[j] * (x - self.points[j])
        if order >= 1:
            out[1] = self._slope[j]
        return out


@dataclass(frozen=True, eq=False)
class SplineSpeed(SpeedProfile):
    """Quintic interpolating spline through ``(points, speeds)``; C^4.

    Parameters
    ----------
    points : array_like, shape (M,)
        Strictly increasing arc lengths (m) or times (s), M >= 6; the support.
    speeds : array_like, shape (M,)
        Speeds, m/s.  For ``domain = "s"`` the spline must stay > 0 (checked
        on a fine sample).
    domain : {"s", "t"}, default "s"
    periodic : bool, default False
        Periodic spline (needs ``speeds[0] == speeds[-1]``), e.g. on a closed
        path of length ``points[-1] - points[0]``; then every ``x`` is
        accepted.
    """

    points: np.ndarray
    speeds: np.ndarray
    domain: Domain = "s"
    periodic: bool = False
    continuity: int = field(init=False, default=4)
    support: tuple[float, float] | None = field(init=False)

    def __post_init__(self):
        _set(self, "domain", _domain(self.domain))
        x, v = _knots_speeds(self.points, self.speeds, self.domain)
        if x.shape[0] < 6:
            raise ConfigError(f"SplineSpeed needs >= 6 points for a quintic spline, got {x.shape[0]}")
        if self.periodic and v[0] != v[-1]:
            raise ConfigError(f"periodic=True needs speeds[0] == speeds[-1], got {v[0]!r} and {v[-1]!r}")
        _set(self, "points", x)
        _set(self, "speeds", v)
        spl = interpolate.make_interp_spline(x, v, k=5, bc_type="periodic" if self.periodic else None)
        _set(self, "_pp", _PiecewisePoly.from_ppoly(interpolate.PPoly.from_spline(spl), MAX_ORDER - 1))
        _set(self, "support", None if self.periodic else (float(x[0]), float(x[-1])))
        _set(self, "_period", float(x[-1] - x[0]) if self.periodic else None)
        fine = np.linspace(x[0], x[-1], 20 * x.shape[0] + 1)
        vmin = self._derivs(fine, 0)[0].min()
        if self.domain == "s" and not vmin > 0:
            raise ConfigError(f"the quintic spline through speeds dips to {float(vmin):.6g} m/s; it must stay > 0")

    def _derivs(self, x, order):
        if self._period is not None:
            x0 = self.points[0]
            x = x0 + np.mod(x - x0, self._period)
        return self._pp.eval(x, order)


@dataclass(frozen=True, eq=False)
class HarmonicSpeed(SpeedProfile):
    """``v(x) = mean + amplitude cos(2 pi x / period + phase)``; analytic.

    Parameters
    ----------
    mean, amplitude : float
        m/s; ``mean > |amplitude|`` for ``domain = "s"`` (so v > 0).
    period : float
        Period in m (or s), > 0.  On a closed path it should divide the path
        length, else the speed has a seam (see `PathTrajectory`).
    phase : float, default 0
        rad.
    domain : {"s", "t"}, default "s"
    """

    mean: float
    amplitude: float
    period: float
    phase: float = 0.0
    domain: Domain = "s"
    continuity: int = field(init=False, default=ANALYTIC)

    def __post_init__(self):
        _set(self, "domain", _domain(self.domain))
        _set(self, "mean", _real(self.mean, "mean"))
        _set(self, "amplitude", _real(self.amplitude, "amplitude"))
        _set(self, "period", _pos_float(self.period, "period"))
        _set(self, "phase", _real(self.phase, "phase"))
        if not self.mean > abs(self.amplitude):
            raise ConfigError(f"mean must exceed |amplitude| so that v > 0, got mean={self.mean!r}, "
                              f"amplitude={self.amplitude!r}")

    def _derivs(self, x, order):
        w = _TWO_PI / self.period
        k = np.arange(order + 1).reshape((-1,) + (1,) * x.ndim)
        out = self.amplitude * w**k * np.cos(w * x + self.phase + 0.5 * math.pi * k)
        out[0] += self.mean
        return out


@dataclass(frozen=True, eq=False)
class CurvatureSpeedProfile(SpeedProfile):
    """Smooth speed that slows down in curves: ``v(s)^-2 = v_max^-2 + kappa_env(s) / a_lat_max``.

    ``kappa_env`` is a smooth upper envelope of ``|kappa(s)|``: a running
    maximum of ``|kappa|`` over ``[s - w, s + w]`` (``w = smoothing_length``)
    followed by a moving average with weight ``(1 - (u/w)^2)^4`` over the
    same half-width.  Every point of the averaging window lies within ``w`` of
    ``s``, so its running maximum is >= ``|kappa(s)|``: hence
    ``kappa_env >= |kappa|`` and the lateral acceleration obeys
    ``v^2 |kappa| <= a_lat_max kappa_env / (a_lat_max / v_max^2 + kappa_env) < a_lat_max``
    (up to the table's interpolation error).  Braking starts up to ``2 w``
    before a curve and the speed recovers over ``2 w`` after it; on straights
    farther than ``2 w`` from any curve ``v = v_max``.  The speed is tabulated
    every ``spacing`` m and interpolated by a quintic spline (periodic on a
    closed path), so ``continuity = 4``.

    Parameters
    ----------
    path : Path
        The path whose curvature sets the speed.
    v_max : float
        Speed on straights, m/s.
    a_lat_max : float
        Lateral-acceleration scale, m/s^2 (the bound above).
    smoothing_length : float, default 30
        Half-width ``w`` of the envelope, m (> 0).
    spacing : float, default 0.5
        Table spacing, m.
    """

    path: Path
    v_max: float
    a_lat_max: float
    smoothing_length: float = 30.0
    spacing: float = 0.5
    domain: Domain = field(init=False, default="s")
    continuity: int = field(init=False, default=4)
    support: tuple[float, float] | None = field(init=False)

    def __post_init__(self):
        if not isinstance(self.path, Path):
            raise ConfigError(f"path must be a Path, got {type(self.path).__name__}")
        _set(self, "v_max", _pos_float(self.v_max, "v_max"))
        _set(self, "a_lat_max", _pos_float(self.a_lat_max, "a_lat_max"))
        _set(self, "smoothing_length", _pos_float(self.smoothing_length, "smoothing_length"))
        _set(self, "spacing", _pos_float(self.spacing, "spacing"))
        L = self.path.length
        n = max(64, math.ceil(L / self.spacing))
        s = np.linspace(0.0, L, n + 1)
        k = np.abs(self.path.curvature(s))
        m = max(1, round(self.smoothing_length / (L / n)))
        u = np.linspace(-1.0, 1.0, 2 * m + 1)
        wts = (1.0 - u * u) ** 4
        wts /= wts.sum()
        closed = self.path.closed
        if closed:
            env = ndimage.maximum_filter1d(k[:-1], size=2 * m + 1, mode="wrap")
            env = ndimage.convolve1d(env, wts, mode="wrap")
            env = np.append(env, env[0])
        else:
            env = ndimage.maximum_filter1d(k, size=2 * m + 1, mode="nearest")
            env = ndimage.convolve1d(env, wts, mode="nearest")
        v = 1.0 / np.sqrt(1.0 / self.v_max**2 + env / self.a_lat_max)
        spl = interpolate.make_interp_spline(s, v, k=5, bc_type="periodic" if closed else None)
        _set(self, "_pp", _PiecewisePoly.from_ppoly(interpolate.PPoly.from_spline(spl), MAX_ORDER - 1))
        _set(self, "support", None if closed else (0.0, L))
        _set(self, "_L", L)
        _set(self, "_closed", closed)

    def _derivs(self, x, order):
        if self._closed:
            x = np.mod(x, self._L)
        return self._pp.eval(x, order)


# --------------------------------------------------------------------------- trajectories


class Trajectory(ABC):
    """Time-parameterized planar reference ``(X_d(t), Y_d(t))`` with derivatives.

    Attributes
    ----------
    duration : float or None
        The reference is defined on ``[0, duration]`` (s); None if it is
        defined for every ``t`` (periodic).
    period : float or None
        Period, s, if the reference repeats.
    continuity : int
        C^k class in time.
    """

    duration: float | None
    period: float | None
    continuity: int

    @abstractmethod
    def _evaluate(self, t: np.ndarray, order: int) -> np.ndarray:
        """Complex (order+1, N) at validated ``t``."""

    def _prepare_t(self, t) -> tuple[np.ndarray, bool]:
        a, scalar = _as_1d(t, "t")
        if self.duration is not None:
            a = _in_range(a, 0.0, self.duration, f"t (s) on the {type(self).__name__} of duration")
        return a, scalar

    def evaluate(self, t, order: int = MAX_ORDER) -> np.ndarray:
        """Reference position and its time derivatives.

        Parameters
        ----------
        t : float or array_like, shape (N,)
            Time, s.
        order : int, default 4
            Highest derivative, 0..4.

        Returns
        -------
        numpy.ndarray, shape (order+1, 2) for scalar ``t``, else (order+1, N, 2)
            ``[position (m), velocity (m/s), acceleration (m/s^2), jerk
            (m/s^3), snap (m/s^4)]`` of ``(X_d, Y_d)``.
        """
        order = _check_order(order, MAX_ORDER)
        a, scalar = self._prepare_t(t)
        out = _to_real(self._evaluate(a, order))
        return out[:, 0, :] if scalar else out

    def position(self, t) -> np.ndarray:
        """``(X_d, Y_d)`` in m, shape (N, 2) (or (2,) for scalar ``t`` in s)."""
        return self.evaluate(t, 0)[0]


@dataclass(frozen=True, eq=False)
class LissajousTrajectory(Trajectory):
    """``X_d = c_X + a_x sin(w_x tau + phase_x)``, ``Y_d = c_Y + a_y cos(w_y tau + phase_y)``; analytic.

    The dissertation's "8" references (2.66)-(2.67) are written in a
    parameter ``tau`` that is *not* time: the velocity-field controller of
    Sec. 2.6.2 advances ``tau`` by ``dtau/dt = lambda_1`` (2.65).  One object
    serves both uses: `evaluate` takes time and `evaluate_tau` takes ``tau``;
    they are the same function (tau plays the role of t, exactly so when
    ``lambda_1 = 1``).

    Parameters
    ----------
    a_x, a_y : float
        Amplitudes, m.
    w_x, w_y : float
        Angular rates, rad per unit tau (rad/s), > 0.
    phase_x, phase_y : float, default 0
        rad.
    center : (float, float), default (0, 0)
        Offset (c_X, c_Y), m.

    Attributes
    ----------
    period : float or None
        Common period ``2 pi p / w_x`` when ``w_x / w_y = p/q`` is rational
        (denominator <= 1000), else None.
    """

    a_x: float
    w_x: float
    a_y: float
    w_y: float
    phase_x: float = 0.0
    phase_y: float = 0.0
    center: tuple[float, float] = (0.0, 0.0)
    duration: float | None = field(init=False, default=None)
    period: float | None = field(init=False)
    continuity: int = field(init=False, default=ANALYTIC)

    def __post_init__(self):
        for name in ("a_x", "a_y", "phase_x", "phase_y"):
            _set(self, name, _real(getattr(self, name), name))
        for name in ("w_x", "w_y"):
            _set(self, name, _pos_float(getattr(self, name), name))
        _set(self, "center", _point(self.center, "center (m)"))
        r = self.w_x / self.w_y
        fr = Fraction(r).limit_denominator(1000)
        period = _TWO_PI * fr.numerator / self.w_x if abs(float(fr) - r) <= 1e-12 * r else None
        _set(self, "period", period)

    @classmethod
    def eight_2_66(cls) -> LissajousTrajectory:
        """The "8" of eq. (2.66): ``(25 sin(0.1 pi tau), 40 cos(0.05 pi tau))``; period 40, start (0, 40) m."""
        return cls(a_x=25.0, w_x=0.1 * math.pi, a_y=40.0, w_y=0.05 * math.pi)

    @classmethod
    def agile_eight_2_67(cls) -> LissajousTrajectory:
        """The agile "8" of eq. (2.67): ``(7.5 sin(0.5 pi tau), 15 cos(0.25 pi tau))``; period 8, start (0, 15) m."""
        return cls(a_x=7.5, w_x=0.5 * math.pi, a_y=15.0, w_y=0.25 * math.pi)

    def _evaluate(self, t, order):
        k = np.arange(order + 1)[:, None]
        half = 0.5 * math.pi * k
        out = (self.a_x * self.w_x**k) * np.sin(self.w_x * t + (self.phase_x + half)) \
            + 1j * ((self.a_y * self.w_y**k) * np.cos(self.w_y * t + (self.phase_y + half)))
        out[0] += complex(*self.center)
        return out

    def evaluate_tau(self, tau, order: int = MAX_ORDER) -> np.ndarray:
        """`evaluate` with the path parameter ``tau`` of (2.64)-(2.66) in place of time.

        Returns ``[X_d, dX_d/dtau, ...]``, shape (order+1, 2) or (order+1, N, 2).
        """
        return self.evaluate(tau, order)

    def path(self, n_panels: int = 1024) -> ParametricPath:
        """The geometric curve of one period as a closed `ParametricPath` (arc length in m)."""
        if self.period is None:
            raise ConfigError("path() needs commensurate w_x, w_y (a periodic curve); "
                              f"got w_x/w_y = {self.w_x / self.w_y!r}")

        def fn(tau, order):
            return _to_real(self._evaluate(np.asarray(tau, dtype=float), order))

        return ParametricPath(fn, (0.0, self.period), closed=True, n_panels=n_panels)


@dataclass(frozen=True, eq=False)
class PathTrajectory(Trajectory):
    """A path traversed with a speed profile: ``X_d(t) = p(s(t))``.

    * ``speed.domain == "s"``: ``ds/dt = v(s)``.  The times of the panel knots,
      ``t(s) = int ds / v(s)``, are tabulated by 16-point Gauss-Legendre
      quadrature, and ``s(t)`` is stored per time panel as a degree-7
      interpolant at Chebyshev nodes (the nodes solved by Newton's method),
      error ~1e-11 m over a 2.4 km lap.  At evaluation ``s`` comes from that interpolant and
      its derivatives from the exact chain rule ``s' = v``, ``s'' = v v_s``,
      ``s''' = v (v v_ss + v_s^2)``,
      ``s'''' = v (v^2 v_sss + 4 v v_s v_ss + v_s^3)``.
      Open path: ``duration = t(length)``.  Closed path: ``period = t(length)``,
      ``duration = None``, and the reference repeats lap after lap.
    * ``speed.domain == "t"``: ``s(t) = int_0^t v dt`` (same tables) and
      ``s^(k) = v^(k-1)(t)``; ``duration`` is the end of the speed's support.

    ``X_d^(k)`` then follows from the path's ``s``-derivatives by Faa di
    Bruno's formula, and ``continuity = min(path.continuity,
    speed.continuity + 1)``.  On a closed path the speed (domain "s") must be
    continuous across the seam ``s = 0 = length``; each derivative that
    mismatches there lowers the class.

    Parameters
    ----------
    path : Path
    speed : SpeedProfile
        Must cover ``[0, path.length]`` (domain "s"), or ``[0, T]`` with
        ``0 <= s(t) <= length`` on an open path (domain "t").
    panel_length : float, default 0.5
        Arc-length (domain "s", m) or time (domain "t", s) panel of the tables.
    """

    path: Path
    speed: SpeedProfile
    panel_length: float = 0.5
    duration: float | None = field(init=False)
    period: float | None = field(init=False)
    continuity: int = field(init=False)

    def __post_init__(self):
        if not isinstance(self.path, Path):
            raise ConfigError(f"path must be a Path, got {type(self.path).__name__}")
        if not isinstance(self.speed, SpeedProfile):
            raise ConfigError(f"speed must be a SpeedProfile, got {type(self.speed).__name__}")
        _set(self, "panel_length", _pos_float(self.panel_length, "panel_length"))
        L = self.path.length
        sp = self.speed
        cont = sp.continuity
        if sp.domain == "s":
            if sp.support is not None:
                lo, hi = sp.support
                if lo > 1e-9 * L or hi < L * (1 - 1e-12):
                    raise ConfigError(f"speed support [{lo!r}, {hi!r}] m must cover the path [0, {L!r}] m")
            knots = self._knots(0.0, L, sp.breakpoints)
            h = np.diff(knots)
            nodes = knots[:-1, None] + h[:, None] * _GL16_X01
            v_n = sp._derivs(nodes, 0)[0]
            if not (v_n > 0).all():
                raise ConfigError(f"speed must be > 0 on the path (min {float(v_n.min()):.6g} m/s), since ds/dt = v(s)")
            tk = np.concatenate([[0.0], np.cumsum(h * ((1.0 / v_n) @ _GL16_W01))])
            if self.path.closed:
                cont = min(cont, self._seam(sp, L))
            # s at the Chebyshev nodes of each time panel, by Newton's method on t(s)
            dt = np.diff(tk)
            tc = tk[:-1, None] + 0.5 * dt[:, None] * (_CHEB_X + 1.0)
            j = np.broadcast_to(np.arange(h.shape[0])[:, None], tc.shape).ravel()
            tc = tc.ravel()
            s = knots[j] + h[j] * (tc - tk[j]) / dt[j]
            for _ in range(30):
                ds = s - knots[j]
                nd = knots[j][:, None] + ds[:, None] * _GL16_X01
                F = tk[j] + ds * ((1.0 / sp._derivs(nd, 0)[0]) @ _GL16_W01) - tc
                s_new = np.clip(s - F * sp._derivs(s, 0)[0], knots[j], knots[j + 1])
                step = np.abs(s_new - s).max()
                s = s_new
                if step < 1e-14 * max(1.0, L):
                    break
            vals = s.reshape(-1, _CHEB_DEG + 1)
            T = float(tk[-1])
            duration, period = (None, T) if self.path.closed else (T, None)
        else:
            if sp.support is None:
                raise ConfigError("a time-domain speed profile needs a bounded support [0, T] (s)")
            lo, hi = sp.support
            if lo > 0.0:
                raise ConfigError(f"time-domain speed support [{lo!r}, {hi!r}] s must start at t <= 0")
            tk = self._knots(0.0, hi, sp.breakpoints)
            dt = np.diff(tk)
            nd = tk[:-1, None] + dt[:, None] * _GL16_X01
            knots = np.concatenate([[0.0], np.cumsum(dt * (sp._derivs(nd, 0)[0] @ _GL16_W01))])
            part = 0.5 * dt[:, None] * (_CHEB_X + 1.0)  # offsets of the Chebyshev nodes in each panel
            ndc = tk[:-1, None, None] + part[..., None] * _GL16_X01
            vals = knots[:-1, None] + part * (sp._derivs(ndc, 0)[0] @ _GL16_W01)
            if not self.path.closed and (knots.min() < -1e-9 * L or knots.max() > L * (1 + 1e-9)):
                raise ConfigError(f"the time-domain speed drives s over [{knots.min():.6g}, {knots.max():.6g}] m, "
                                  f"outside the open path [0, {L:.6g}] m")
            duration, period = float(hi), None
        _set(self, "_tk", tk)
        _set(self, "_tk_inner", tk[1:-1].copy())
        _set(self, "_inv_dt", 2.0 / np.diff(tk))
        _set(self, "_sk", knots)
        _set(self, "_coef", vals @ _CHEB_VINV.T)
        # Python copies for the one-point fast path (bisect into the interior knots; Horner, highest power first)
        _set(self, "_tk_inner_list", tk[1:-1].tolist())
        _set(self, "_tk_list", tk[:-1].tolist())
        _set(self, "_inv_dt_list", self._inv_dt.tolist())
        _set(self, "_coef_list", self._coef[:, ::-1].tolist())
        _set(self, "duration", duration)
        _set(self, "period", period)
        _set(self, "continuity", min(self.path.continuity, cont + 1))

    def _knots(self, a, b, extra):
        n = max(1, math.ceil((b - a) / self.panel_length))
        k = np.linspace(a, b, n + 1)
        extra = np.asarray(extra, dtype=float)
        extra = extra[(extra > a) & (extra < b)]
        if extra.size:
            k = np.unique(np.concatenate([k, extra]))
            keep = np.concatenate([[True], np.diff(k) > 1e-9 * max(1.0, b - a)])
            keep[-1] = True
            k = k[keep]
        return k

    @staticmethod
    def _seam(sp: SpeedProfile, L: float) -> int:
        """C^k class of the speed across the seam s = 0 = L of a closed path."""
        a = sp._derivs(np.array([0.0, L]), 3)
        scale = np.abs(sp._derivs(np.linspace(0.0, L, 257), 3)).max(axis=1) + 1e-300
        for k in range(4):
            if abs(a[k, 0] - a[k, 1]) > 1e-7 * scale[k]:
                if k == 0:
                    raise ConfigError(f"closed path: the speed must match across the seam, v(0) = {float(a[0, 0]):.12g} m/s "
                                      f"but v(length) = {float(a[0, 1]):.12g} m/s")
                return k - 1
        return ANALYTIC

    @property
    def length(self) -> float:
        """Arc length of the path, m."""
        return self.path.length

    def _progress(self, t: np.ndarray, order: int) -> np.ndarray:
        """s(t) (counted over laps) and its time derivatives, (order+1, N)."""
        sp = self.speed
        if t.shape[0] == 1:
            # one point (a control step): Python scalars, several times faster than numpy here
            tt = float(t[0])
            laps = 0.0
            if self.period is not None:
                laps = math.floor(tt / self.period)
                tt -= laps * self.period
            j = bisect.bisect_right(self._tk_inner_list, tt)
            x = (tt - self._tk_list[j]) * self._inv_dt_list[j] - 1.0
            s = 0.0
            for c in self._coef_list[j]:
                s = s * x + c
            rows = [s]
            if order >= 1:
                if sp.domain == "s":
                    rows += _chain_s(sp._derivs(np.array([s]), order - 1)[:, 0].tolist(), order)
                else:
                    rows += sp._derivs(np.array([tt]), order - 1)[:, 0].tolist()
            rows[0] += laps * self.path.length
            return np.array(rows)[:, None]
        laps = 0.0
        if self.period is not None:
            laps = np.floor(t * (1.0 / self.period))
            t = t - laps * self.period
        j = np.searchsorted(self._tk_inner, t, side="right")
        x = (t - self._tk[j]) * self._inv_dt[j] - 1.0
        s = (self._coef[j] * x[:, None] ** _CHEB_POW).sum(-1)
        out = np.empty((order + 1, t.shape[0]))
        out[0] = s
        if order >= 1:
            if sp.domain == "s":
                for k, row in enumerate(_chain_s(sp._derivs(s, order - 1), order)):
                    out[k + 1] = row
            else:
                out[1:] = sp._derivs(t, order - 1)
        if self.period is not None:
            out[0] += laps * self.path.length
        return out

    def progress(self, t, order: int = MAX_ORDER) -> np.ndarray:
        """Arc length ``s(t)`` (m, counted over laps) and its time derivatives.

        Returns
        -------
        numpy.ndarray, shape (order+1,) for scalar ``t`` (s), else (order+1, N)
            ``[s (m), ds/dt (m/s), d2s/dt2 (m/s^2), ...]``.
        """
        order = _check_order(order, MAX_ORDER)
        a, scalar = self._prepare_t(t)
        out = self._progress(a, order)
        return out[:, 0] if scalar else out

    def time_at(self, s) -> np.ndarray | float:
        """Time (s) at which arc length ``s`` (m, on ``[0, length]``) is reached; domain "s" only."""
        if self.speed.domain != "s":
            raise ConfigError("time_at needs a speed profile of domain 's'")
        a, scalar = _as_1d(s, "s")
        a = _in_range(a, 0.0, self.path.length, "s (m) on the path of length")
        j = np.clip(np.searchsorted(self._sk, a, side="right") - 1, 0, self._sk.shape[0] - 2)
        ds = a - self._sk[j]
        nd = self._sk[j][:, None] + ds[:, None] * _GL16_X01
        out = self._tk[j] + ds * ((1.0 / self.speed._derivs(nd, 0)[0]) @ _GL16_W01)
        return float(out[0]) if scalar else out

    def _evaluate(self, t, order):
        d = self._progress(t, order)
        return _compose(self.path._eval(self.path._wrap(d[0])[0], order), d, order)


# --------------------------------------------------------------------------- checks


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
    k = _cont_int(k, "k")
    c = getattr(ref, "continuity", None)
    if isinstance(c, bool) or not isinstance(c, (int, np.integer)):
        raise ConfigError(f"{who}: the reference {type(ref).__name__} has no int 'continuity' attribute")
    if c < k:
        detail = ""
        if isinstance(ref, PathTrajectory):
            detail = (f" of a {type(ref.path).__name__} (C^{ref.path.continuity}) at {type(ref.speed).__name__} "
                      f"(speed C^{ref.speed.continuity})")
        raise ConfigError(
            f"{who}: reference continuity C^{c} < C^{k} required (eq. 2.50/App. C needs C^4); a polyline or a "
            "piecewise-linear speed profile is not smooth enough — use a ClothoidSplinePath, CirclePath or "
            "ParametricPath with ConstantSpeed, SplineSpeed, HarmonicSpeed or CurvatureSpeedProfile "
            f"(got a {type(ref).__name__}{detail})"
        )


# --------------------------------------------------------------------------- scenarios


def circle_trajectory(radius: float, speed: float, direction: int = 1) -> PathTrajectory:
    """Circle of ``radius`` (m) at constant ``speed`` (m/s), from the origin heading +X.

    ``direction = +1`` turns right (SAE; center ``(0, radius)``), -1 left
    (center ``(0, -radius)``).  Period ``2 pi radius / speed``; analytic.
    """
    r = _pos_float(radius, "radius")
    if isinstance(direction, bool) or direction not in (1, -1):
        raise ConfigError(f"direction must be +1 (right turn, SAE) or -1 (left turn), got {direction!r}")
    path = CirclePath(r, center=(0.0, direction * r), start_angle=-direction * 0.5 * math.pi, direction=direction)
    return PathTrajectory(path, ConstantSpeed(speed))


def eight_2_66() -> LissajousTrajectory:
    """The "8" of eq. (2.66) (Sec. 2.6.3, Fig. 2.13); same as `LissajousTrajectory.eight_2_66`."""
    return LissajousTrajectory.eight_2_66()


def agile_eight_2_67() -> LissajousTrajectory:
    """The agile "8" of eq. (2.67) (Fig. 2.17); same as `LissajousTrajectory.agile_eight_2_67`."""
    return LissajousTrajectory.agile_eight_2_67()


#: Half of the general course (net turn pi to the right); `general_path` repeats it twice.
GENERAL_HALF_LAYOUT: tuple[Primitive, ...] = (
    Straight(300.0),
    Arc(150.0, math.radians(90.0)),
    Straight(200.0),
    Arc(80.0, math.radians(-60.0)),
    Straight(120.0),
    Arc(60.0, math.radians(150.0)),
    Straight(100.0),
)


def general_path(transition_length: float = 30.0) -> ClothoidSplinePath:
    """Geometry of `general_trajectory`: a closed C^5 course of straights and arcs.

    `GENERAL_HALF_LAYOUT` (300 m straight; 90 deg right turn of R = 150 m;
    200 m; 60 deg left of R = 80 m; 120 m; 150 deg right of R = 60 m; 100 m:
    net turn 180 deg right) repeated twice.  The second half is the first
    rotated by pi, so the course closes exactly whatever the transitions do.
    Starts at the origin heading +X, in the middle of the transition that
    closes the lap (which joins two straights, so it is a plain straight).
    """
    return ClothoidSplinePath(GENERAL_HALF_LAYOUT * 2, transition_length=transition_length, closed=True)


def general_trajectory(v_max: float = 20.0, a_lat_max: float = 3.0, smoothing_length: float = 60.0
                       ) -> PathTrajectory:
    """The "general motorcycle trajectory" of Sec. 2.5.3 (Figs. 2.7-2.9), re-designed.

    What the dissertation gives: figures only.  The course comes from its
    ref. [26]; the tracking error stays within 1 m; the motorcycle runs
    straight most of the time with some turns; the desired speed is
    "determined by the curvature of the trajectory"; it accelerates around
    120 s; the roll and steering angles are "small for such a small-curvature
    trajectory" (smaller than the ~15 deg of the 25 m "8").

    What we chose: the closed course `general_path` (2393 m per lap: radii
    150, 80 and 60 m, straights of 100-300 m, 30 m C^3 curvature transitions)
    at the `CurvatureSpeedProfile` speed with ``v_max = 20`` m/s,
    ``a_lat_max = 3`` m/s^2 and a 60 m envelope.  One lap takes 168.2 s; the
    speed stays within 11.14-20 m/s, the lateral acceleration below
    2.07 m/s^2 (steady roll 11.9 deg, less than the 25 m "8"'s 14.6 deg) and
    the longitudinal one within -2.76..+3.16 m/s^2, with acceleration peaks
    at 37, 83, 121 and 167 s (the text's event "around 120 s").
    ``bench/fig_paths.py`` prints these numbers.  Continuity C^5; periodic
    (``period`` is the lap time).
    """
    path = general_path()
    return PathTrajectory(path, CurvatureSpeedProfile(path, v_max, a_lat_max, smoothing_length))


def eight_25m_path(radius: float = 25.0, transition_length: float = 4.0) -> ClothoidSplinePath:
    """Geometry of `eight_25m_trajectory`: two loops of ``radius`` (m) through the origin.

    Layout ``[Arc(radius, +theta), Arc(radius, -theta)]``, closed, with a C^3
    curvature transition of ``transition_length`` m at both junctions (both at
    the crossing, where kappa goes +1/R -> -1/R).  ``theta`` (a little over
    2 pi) is solved so the curve closes: the curvature is odd about ``s = 0``
    and ``s = L/2`` and even about ``L/4``, so the "8" closes exactly when the
    origin lies on the normal at ``s = L/4``.  The price of the C^3 crossing
    is that the two passes through the origin cross at a small angle (+-
    ``heading(L/2) / 2``, 1.25 deg for the defaults) instead of touching, and
    each loop is tilted by about that angle; the arcs keep exactly
    ``radius``.  ``s = 0`` is the origin, heading +X, the first loop turning
    right (toward +Y, SAE).
    """
    r = _pos_float(radius, "radius")
    lt = _pos_float(transition_length, "transition_length")
    if not lt < 0.5 * math.pi * r:
        raise ConfigError(f"transition_length must be < pi radius / 2 = {0.5 * math.pi * r:.6g} m, got {lt!r}")

    def build(theta, tol):
        return ClothoidSplinePath([Arc(r, theta), Arc(r, -theta)], transition_length=lt, closed=True,
                                  closure_tol=tol)

    def resid(theta):
        p = build(theta, math.inf)
        q = p.length / 4.0
        return float(p.position(q) @ p.tangent(q)) / r

    theta = optimize.brentq(resid, _TWO_PI - 0.5, _TWO_PI + 0.5, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    return build(theta, 1e-6 * r)


def eight_25m_trajectory(radius: float = 25.0, v_min: float = 5.0, v_max: float = 8.0,
                         speed_cycles_per_lap: int = 4, transition_length: float = 4.0) -> PathTrajectory:
    """The "8" of Sec. 2.5.3 with circular radius 25 m (Figs. 2.10-2.11), re-designed.

    What the dissertation gives: an "8" of circular radius 25 m that starts
    at the origin; a desired speed "designed to be varying significantly"
    (Fig. 2.10(c), values not given); tracking errors larger than on the
    general course "mainly due to the quick change of the desired velocity
    profile"; a maximum roll angle of about 15 deg.

    What we chose: `eight_25m_path` (two R = 25 m loops, 4 m C^3 crossing
    transition, 314.2 m per lap) at
    ``v(s) = (v_min + v_max)/2 - (v_max - v_min)/2 cos(2 pi n s / L)`` with
    ``n = speed_cycles_per_lap`` (`HarmonicSpeed`): the speed swings between
    ``v_min = 5`` and ``v_max = 8`` m/s twice per loop, slowest at the
    crossing and at the far side of each loop.  8 m/s on 25 m is 2.56 m/s^2
    of lateral acceleration, a steady roll ``atan(v^2 / (g R))`` of 14.6 deg,
    as the text's ~15 deg; much faster speeds (14 m/s: 38.6 deg) would
    contradict it.  Continuity C^5; periodic.
    """
    path = eight_25m_path(radius, transition_length)
    lo = _pos_float(v_min, "v_min")
    hi = _pos_float(v_max, "v_max")
    if not hi >= lo:
        raise ConfigError(f"v_max must be >= v_min, got v_min={v_min!r}, v_max={v_max!r}")
    n = speed_cycles_per_lap
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ConfigError(f"speed_cycles_per_lap must be an int >= 1, got {n!r}")
    if hi == lo:
        return PathTrajectory(path, ConstantSpeed(lo))
    return PathTrajectory(path, HarmonicSpeed(0.5 * (lo + hi), -0.5 * (hi - lo), path.length / int(n)))
