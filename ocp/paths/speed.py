"""Speed profiles: the speed ``v`` (m/s) along a path, in arc length or in time.

A `PathTrajectory` (`singletrack.ocp.paths.trajectory`) puts a path and a
profile together; the reference is one class smoother in time than the
speed, so ``continuity`` here is the C^k class of ``v`` itself.  Profiles:
`ConstantSpeed` and `HarmonicSpeed` (analytic), `SplineSpeed` (quintic,
C^4), `CurvatureSpeedProfile` (slows down in curves, C^4) and
`PiecewiseLinearSpeed` (C^0, refused by controllers that need C^4).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy import interpolate, ndimage

from singletrack._validate import finite, instance_of, integer, one_of, positive
from singletrack.errors import ConfigError
from singletrack.ocp.paths.calculus import _TWO_PI, ANALYTIC, MAX_ORDER, _as_1d, _in_range, _PiecewisePoly, _set
from singletrack.ocp.paths.curves import Path

__all__ = ["Domain", "SpeedProfile", "ConstantSpeed", "PiecewiseLinearSpeed", "SplineSpeed", "HarmonicSpeed",
           "CurvatureSpeedProfile"]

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
        order = integer("order", order, minimum=0, maximum=MAX_ORDER - 1)
        a, scalar = self._check(x)
        out = self._derivs(a, order)
        return out[:, 0] if scalar else out

    def speed(self, x) -> np.ndarray | float:
        """Speed in m/s at ``x`` (m or s), shape of ``x``."""
        a, scalar = self._check(x)
        out = self._derivs(a, 0)[0]
        return float(out[0]) if scalar else out


@dataclass(frozen=True, eq=False)
class ConstantSpeed(SpeedProfile):
    """Constant speed ``v`` (m/s, > 0); analytic.  ``domain`` is "s" (the same in time)."""

    v: float
    domain: Domain = field(init=False, default="s")
    continuity: int = field(init=False, default=ANALYTIC)

    def __post_init__(self):
        _set(self, "v", positive("v", self.v, unit="m/s"))

    def _derivs(self, x, order):
        out = np.zeros((order + 1,) + x.shape)
        out[0] = self.v
        return out


def _knots_speeds(points, speeds, domain):
    """``(points, speeds)`` as read-only float arrays of shape (M,), checked for ``domain``."""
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


class _QuinticSpline:
    """Quintic interpolating spline through ``(x, v)`` with derivatives up to 3rd order.

    ``periodic``: periodic boundary conditions (needs ``v[0] == v[-1]``), and
    any ``x`` is reduced to ``[x[0], x[-1])`` before evaluation.
    """

    def __init__(self, x: np.ndarray, v: np.ndarray, periodic: bool):
        spl = interpolate.make_interp_spline(x, v, k=5, bc_type="periodic" if periodic else None)
        self.pp = _PiecewisePoly.from_ppoly(interpolate.PPoly.from_spline(spl), MAX_ORDER - 1)
        self.x0 = float(x[0])
        self.period = float(x[-1] - x[0]) if periodic else None

    def eval(self, x: np.ndarray, order: int) -> np.ndarray:
        """v and its derivatives 0..order, shape (order+1,) + x.shape."""
        if self.period is not None:
            # one numpy call when x[0] = 0 (a closed path's table): this sits on the control loop's hot path
            x = np.mod(x, self.period) if self.x0 == 0.0 else self.x0 + np.mod(x - self.x0, self.period)
        return self.pp.eval(x, order)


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
        _set(self, "domain", one_of("domain", self.domain, ("s", "t")))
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
        _set(self, "domain", one_of("domain", self.domain, ("s", "t")))
        x, v = _knots_speeds(self.points, self.speeds, self.domain)
        if x.shape[0] < 6:
            raise ConfigError(f"SplineSpeed needs >= 6 points for a quintic spline, got {x.shape[0]}")
        if self.periodic and v[0] != v[-1]:
            raise ConfigError(f"periodic=True needs speeds[0] == speeds[-1], got {v[0]!r} and {v[-1]!r}")
        _set(self, "points", x)
        _set(self, "speeds", v)
        _set(self, "_spline", _QuinticSpline(x, v, self.periodic))
        _set(self, "support", None if self.periodic else (float(x[0]), float(x[-1])))
        fine = np.linspace(x[0], x[-1], 20 * x.shape[0] + 1)
        vmin = self._derivs(fine, 0)[0].min()
        if self.domain == "s" and not vmin > 0:
            raise ConfigError(f"the quintic spline through speeds dips to {float(vmin):.6g} m/s; it must stay > 0")

    def _derivs(self, x, order):
        return self._spline.eval(x, order)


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
        _set(self, "domain", one_of("domain", self.domain, ("s", "t")))
        _set(self, "mean", finite("mean", self.mean, unit="m/s"))
        _set(self, "amplitude", finite("amplitude", self.amplitude, unit="m/s"))
        _set(self, "period", positive("period", self.period))
        _set(self, "phase", finite("phase", self.phase, unit="rad"))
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
        instance_of("path", self.path, Path)
        _set(self, "v_max", positive("v_max", self.v_max, unit="m/s"))
        _set(self, "a_lat_max", positive("a_lat_max", self.a_lat_max, unit="m/s^2"))
        _set(self, "smoothing_length", positive("smoothing_length", self.smoothing_length, unit="m"))
        _set(self, "spacing", positive("spacing", self.spacing, unit="m"))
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
        _set(self, "_spline", _QuinticSpline(s, v, closed))
        _set(self, "support", None if closed else (0.0, L))

    def _derivs(self, x, order):
        return self._spline.eval(x, order)
