"""Clothoid splines: paths defined by a piecewise curvature profile of straights and arcs.

Between consecutive primitives (`Straight`, `Arc`) the curvature moves from
one level to the next along a smoothstep polynomial
(`smoothstep_coefficients`), so the position is C^5 in arc length with the
default C^3 transitions: smooth enough for the EIC of Sec. 2.5.2 (C^4).
`ClothoidSplinePath` integrates the heading exactly and tabulates the
position per panel as a Taylor polynomial.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from singletrack._validate import finite, integer, nonnegative, positive
from singletrack.errors import ConfigError
from singletrack.ocp.paths.calculus import _TWO_PI, MAX_ORDER, _frenet, _PiecewisePoly, _point, _set
from singletrack.ocp.paths.curves import Path

__all__ = ["smoothstep_coefficients", "Straight", "Arc", "Primitive", "ClothoidSplinePath"]

# Degree of the per-panel Taylor polynomial of a clothoid spline's position.
_POS_DEG = 13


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
    n = integer("smoothness", smoothness, minimum=1, maximum=6)
    c = np.zeros(2 * n + 2)
    for k in range(n + 1):
        c[n + 1 + k] = math.comb(n + k, k) * math.comb(2 * n + 1, n - k) * (-1.0) ** k
    return c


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
        _set(self, "length", positive("Straight.length", self.length, unit="m"))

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
        _set(self, "radius", positive("Arc.radius", self.radius, unit="m"))
        a = finite("Arc.angle", self.angle, unit="rad")
        if a == 0.0:
            raise ConfigError(f"Arc.angle = {self.angle!r} rad; accepted: nonzero (positive = right turn); "
                              "use Straight for a straight")
        _set(self, "angle", a)

    @property
    def curvature(self) -> float:
        """Signed curvature ``sign(angle)/radius``, 1/m."""
        return math.copysign(1.0 / self.radius, self.angle)

    @property
    def nominal_length(self) -> float:
        """``radius |angle|``, m."""
        return self.radius * abs(self.angle)


Primitive = Straight | Arc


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
            raise ConfigError(f"primitives = {self.primitives!r}; accepted: a non-empty sequence of Straight/Arc")
        _set(self, "primitives", prims)
        n = len(prims)
        nj = n if self.closed else n - 1
        tl = self.transition_length
        if np.ndim(tl) == 0:
            lt = [nonnegative("transition_length", tl, unit="m")] * nj
        else:
            lt = [nonnegative(f"transition_length[{i}]", v, unit="m") for i, v in enumerate(tl)]
            if len(lt) != nj:
                raise ConfigError(f"transition_length needs {nj} values for a {'closed' if self.closed else 'open'} "
                                  f"layout of {n} primitives, got {len(lt)}")
            _set(self, "transition_length", tuple(lt))
        smooth = integer("smoothness", self.smoothness, minimum=1, maximum=4)
        _set(self, "start", _point(self.start, "start (m)"))
        _set(self, "start_heading", finite("start_heading", self.start_heading, unit="rad"))
        # math.inf skips the closure check
        _set(self, "closure_tol", nonnegative("closure_tol", self.closure_tol, unit="m", allow_inf=True))
        _set(self, "panel_length", positive("panel_length", self.panel_length, unit="m"))

        # curvature pieces: (width, kappa coefficients in xi = u/width, lowest power first)
        S = smoothstep_coefficients(smooth)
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
        _set(self, "continuity", 1 if jumps else smooth + 2)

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
