"""Time-parameterized references ``(X_d(t), Y_d(t))`` with time derivatives up to 4th order.

What the dissertation's EIC tracking controller consumes: eq. (2.50) uses
``X_d^{(3)}`` and the dynamic inversion of App. C needs ``C^4`` (Sec. 2.5.2
and its footnote 5).  `LissajousTrajectory` is the analytic family of eqs.
(2.66)-(2.67); `PathTrajectory` traverses a `Path` with a `SpeedProfile`,
``X_d(t) = p(s(t))``, and is one class smoother in time than its speed.
"""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from singletrack._validate import finite, instance_of, integer, positive
from singletrack.errors import ConfigError
from singletrack.ocp.paths.calculus import (
    _GL16_W01,
    _GL16_X01,
    _TWO_PI,
    ANALYTIC,
    MAX_ORDER,
    _as_1d,
    _chain_s,
    _compose,
    _in_range,
    _point,
    _set,
    _to_real,
)
from singletrack.ocp.paths.curves import ParametricPath, Path
from singletrack.ocp.paths.speed import SpeedProfile

__all__ = ["Trajectory", "LissajousTrajectory", "PathTrajectory"]

# Degree-7 interpolation of s(t) on each time panel, at Chebyshev nodes of [-1, 1].
_CHEB_DEG = 7
_CHEB_X = np.cos(np.pi * (np.arange(_CHEB_DEG + 1) + 0.5) / (_CHEB_DEG + 1))[::-1]
_CHEB_VINV = np.linalg.inv(np.vander(_CHEB_X, _CHEB_DEG + 1, increasing=True))
_CHEB_POW = np.arange(_CHEB_DEG + 1)
for _a in (_CHEB_X, _CHEB_VINV, _CHEB_POW):
    _a.setflags(write=False)
del _a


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
        order = integer("order", order, minimum=0, maximum=MAX_ORDER)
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
            _set(self, name, finite(name, getattr(self, name)))
        for name in ("w_x", "w_y"):
            _set(self, name, positive(name, getattr(self, name)))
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
        instance_of("path", self.path, Path)
        instance_of("speed", self.speed, SpeedProfile)
        _set(self, "panel_length", positive("panel_length", self.panel_length))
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
                F = tk[j] + self._panel_time(knots[j], s - knots[j]) - tc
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
                    raise ConfigError("closed path: the speed must match across the seam, "
                                      f"v(0) = {float(a[0, 0]):.12g} m/s but v(length) = {float(a[0, 1]):.12g} m/s")
                return k - 1
        return ANALYTIC

    @property
    def length(self) -> float:
        """Arc length of the path, m."""
        return self.path.length

    @property
    def _continuity_detail(self) -> str:
        """Which part sets the C^k class, for the message of `require_continuity`."""
        return (f" of a {type(self.path).__name__} (C^{self.path.continuity}) at {type(self.speed).__name__} "
                f"(speed C^{self.speed.continuity})")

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
        order = integer("order", order, minimum=0, maximum=MAX_ORDER)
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
        out = self._tk[j] + self._panel_time(self._sk[j], a - self._sk[j])
        return float(out[0]) if scalar else out

    def _panel_time(self, s0: np.ndarray, ds: np.ndarray) -> np.ndarray:
        """Time to go from ``s0`` to ``s0 + ds`` (m, within one panel), ``int ds / v(s)`` in s; shape (N,)."""
        nd = s0[:, None] + ds[:, None] * _GL16_X01
        return ds * ((1.0 / self.speed._derivs(nd, 0)[0]) @ _GL16_W01)

    def _evaluate(self, t, order):
        d = self._progress(t, order)
        return _compose(self.path._eval(self.path._wrap(d[0])[0], order), d, order)
