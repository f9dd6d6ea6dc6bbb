"""Geometric paths parameterized by arc length: the `Path` interface and the plain curves.

A path is pure geometry on ``s`` (m) in ``[0, length]``; closed paths wrap.
This module holds the interface every path implements (`Path`) and the
curves that are not built from a curvature profile: `CirclePath` (analytic),
`ParametricPath` (any regular curve ``p(tau)`` re-parameterized by arc
length) and `Polyline` (C^0, refused by controllers that need C^4).  The
clothoid splines are in `singletrack.ocp.paths.clothoid`.  Signs follow SAE
axes: positive curvature is a right turn (see `singletrack.ocp.paths`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from singletrack._validate import finite, integer, positive
from singletrack.errors import ConfigError
from singletrack.ocp.paths.calculus import (
    _GL8_W01,
    _GL8_X01,
    _GL16_W01,
    _GL16_X01,
    _TWO_PI,
    ANALYTIC,
    MAX_ORDER,
    _as_1d,
    _compose,
    _frenet,
    _in_range,
    _point,
    _set,
    _to_real,
)

__all__ = ["Path", "CirclePath", "ParametricPath", "Polyline"]


def _direction(value) -> int:
    """The sense of travel of a circle: +1 (right turn, SAE) or -1 (left turn)."""
    if isinstance(value, bool) or value not in (1, -1):
        raise ConfigError(f"direction = {value!r}; accepted: +1 (right turn, SAE) or -1 (left turn)")
    return int(value)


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
        order = integer("order", order, minimum=0, maximum=MAX_ORDER)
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
        order = integer("order", order, minimum=0, maximum=self._max_curvature_order)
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
        _set(self, "radius", positive("radius", self.radius, unit="m"))
        _set(self, "center", _point(self.center, "center (m)"))
        _set(self, "start_angle", finite("start_angle", self.start_angle, unit="rad"))
        _set(self, "direction", _direction(self.direction))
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
            raise ConfigError(f"fn = {self.fn!r}; accepted: a callable fn(tau, order) -> (order+1, N, 2)")
        t0, t1 = _point(self.tau_range, "tau_range")
        if not t1 > t0:
            raise ConfigError(f"tau_range = {self.tau_range!r}; accepted: (tau_0, tau_1) with tau_0 < tau_1")
        _set(self, "tau_range", (t0, t1))
        _set(self, "continuity", integer("continuity", self.continuity, minimum=0))
        n = integer("n_panels", self.n_panels, minimum=8)
        knots = np.linspace(t0, t1, n + 1)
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
            raise ConfigError(f"points: an array of shape {p.shape}; "
                              "accepted: a finite array of shape (M >= 2, 2) in m")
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

