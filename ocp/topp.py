"""Time-optimal path parameterization (TOPP) with exact friction ellipses.

Problem
-------
Given a `~singletrack.ocp.paths.Path` (arc length ``s``, m), a grid
``0 = s_0 < ... < s_N = L`` and constraints from
`singletrack.ocp.topp_constraints`, find the fastest speed profile.  With
``b = s_dot^2`` and ``a = s_ddot`` (Verscheure et al. 2009; Lipp & Boyd 2014)
the discretized problem is (the same for all three methods)::

    minimize   sum_i 2 D_i / (sqrt(b_i) + sqrt(b_{i+1}))        (lap time)
    subject to b_{i+1} = b_i + 2 D_i a_i,   D_i = s_{i+1} - s_i   (a const. per stage)
               (a_i, b_i) in C_i,   i = 0..N-1;   b_N in the b-caps of C_N
               boundary: b_0 = v0^2, b_N = v1^2, or b_0 = b_N (periodic)

where ``C_i`` is the intersection of the constraint sets at ``s_i``.

Methods
-------
``reachability`` (ours)
    toppra's scheme (Pham & Pham 2018): a backward pass computes the upper end
    of the controllable sets ``K_i`` and a greedy forward pass takes the
    largest admissible ``a_i`` that keeps ``b_{i+1}`` in ``K_{i+1}``.  Each
    stage is solved in closed form on the (a, b) plane with the *exact*
    ellipse: the largest ``b`` from which braking along the line
    ``b + 2 D a = hi`` stays inside the half ellipse
    ``a >= a0 - c b - A sqrt(1 - (r b)^2)`` is the larger root of
    ``(k^2 + D'^2 r^2) b^2 - 2 k H b + H^2 - D'^2 = 0``
    (``k = 1 - 2 D c``, ``H = hi - 2 D a0``, ``D' = 2 D A``), or ``1/r`` when
    ``H >= k / r``.  Linear rows are one division; the maximum-velocity curve
    (largest ``b`` with ``a_min(b) <= a_max(b)``) is computed vectorized for
    all stages at once.  The passes are O(N) Python loops over precomputed
    floats.  The greedy forward pass maximizes ``b`` pointwise; that minimizes
    the discretized lap time whenever the one-step map ``b -> b + 2 D a_max(b)``
    is nondecreasing.  At the apex of the exact ellipse it is not
    (``a_max'(b) -> -inf`` at the tip ``b = 1/r``): the greedy profile sits on
    the maximum-velocity curve with ``a = 0`` for one stage, where the convex
    program dips slightly below it to accelerate earlier.  The gap is a
    discretization effect that vanishes fast with the grid: measured on the
    (2.66) "8", mu = 1, rest to rest, 2.0e-3 at N = 100, 1.3e-6 at N = 1000,
    2.1e-8 at N = 4000 (relative lap time; toppra has the same property).
``socp`` (reference)
    The convex program above through cvxpy + Clarabel with exact second-order
    cones (``w >= +-(a_x - a0)``, ``||(w / A, r b)|| <= 1`` per half ellipse;
    ``c <= sqrt(b)``, ``d >= 1 / (c_i + c_{i+1})``).  The power limit is not
    convex and is refused.
``toppra`` (peer baseline)
    toppra 0.6 (``TOPPRA`` with the seidel solver) fed the same constraints as
    polygons: every ellipse becomes its circumscribed (optimistic) or
    inscribed (conservative) K-gon.  Periodic boundaries and power limits are
    refused.

Result
------
All methods return a `TOPPProfile`, a frozen
`~singletrack.ocp.paths.SpeedProfile` in ``s`` (so it plugs into
`~singletrack.ocp.paths.PathTrajectory`): ``v(s) = sqrt(b_i + 2 a_i (s - s_i))``
between grid points.  A failed or infeasible solve returns a profile with a
failure status; it does not raise.  ``infeasible_index`` is the first grid
point where feasibility is lost: for a start speed that cannot be braked in
time, the first point where the maximum-braking profile from it leaves the
feasible set (or ``N`` if it arrives above the end speed); for an end speed that
cannot be reached by accelerating, ``N``; for a stage infeasible even at rest,
that stage.  The ``socp`` and ``toppra`` methods only learn that their solver
failed; their ``infeasible_index`` comes from the reachability analysis of the
same discretized problem.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from singletrack.errors import ConfigError
from singletrack.ocp.paths import Path, SpeedProfile
from singletrack.ocp.topp_constraints import GridGeometry, polygonize

__all__ = ["TOPPStatus", "TOPPMethod", "TOPPProblem", "TOPPProfile", "PolygonOptions", "solve_topp",
           "uniform_grid"]

#: relative tolerance on constraint rows for reporting a constraint as active
ACTIVE_TOL = 1e-6


class TOPPStatus(enum.Enum):
    """Outcome of a TOPP solve."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    SOLVER_ERROR = "solver_error"


class TOPPMethod(enum.Enum):
    REACHABILITY = "reachability"
    SOCP = "socp"
    TOPPRA = "toppra"


@dataclass(frozen=True)
class PolygonOptions:
    """How the `toppra` adapter replaces ellipses: ``sides`` (even, >= 4) and ``kind``."""

    sides: int = 16
    kind: Literal["circumscribed", "inscribed"] = "circumscribed"

    def __post_init__(self):
        if isinstance(self.sides, bool) or not isinstance(self.sides, int) or self.sides < 4 or self.sides % 2:
            raise ConfigError(f"PolygonOptions.sides = {self.sides!r}; accepted: even int >= 4")
        if self.kind not in ("circumscribed", "inscribed"):
            raise ConfigError(f"PolygonOptions.kind = {self.kind!r}; accepted: 'circumscribed', 'inscribed'")


def uniform_grid(path: Path, n: int) -> np.ndarray:
    """``n + 1`` equally spaced arc lengths on ``[0, path.length]`` (m)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ConfigError(f"grid n = {n!r}; accepted: int >= 2 (number of stages)")
    return np.linspace(0.0, path.length, int(n) + 1)


def _speed(value, name):
    if value is None:
        return None
    v = float(value)
    if not (math.isfinite(v) and v >= 0):
        raise ConfigError(f"{name} = {value!r} m/s; accepted: finite >= 0 or None")
    return v


@dataclass(frozen=True, eq=False)
class TOPPProblem:
    """A TOPP instance.

    Parameters
    ----------
    path : Path
    grid : int or array_like, shape (N+1,)
        Number of stages N (uniform grid) or strictly increasing arc lengths
        from 0 to ``path.length``, m.
    constraints : sequence
        Objects with ``name`` and ``stage_data(GridGeometry) -> StageData``.
    start_speed, end_speed : float
        Boundary speeds, m/s (default rest to rest); ignored if ``periodic``.
    periodic : bool
        Flying lap on a closed path: ``v(0) = v(L)`` free.
    """

    path: Path
    grid: object
    constraints: tuple
    start_speed: float = 0.0
    end_speed: float = 0.0
    periodic: bool = False
    s: np.ndarray = field(init=False, repr=False)
    kappa: np.ndarray = field(init=False, repr=False)
    stages: tuple = field(init=False, repr=False)

    def __post_init__(self):
        if not isinstance(self.path, Path):
            raise ConfigError(f"path must be a singletrack.ocp.paths.Path, got {type(self.path).__name__}")
        if isinstance(self.grid, (int, np.integer)) and not isinstance(self.grid, bool):
            s = uniform_grid(self.path, int(self.grid))
        else:
            s = np.asarray(self.grid, dtype=float)
            L = self.path.length
            if s.ndim != 1 or s.shape[0] < 3 or not np.isfinite(s).all() or not (np.diff(s) > 0).all():
                raise ConfigError("grid must be an int >= 2 or a strictly increasing 1-D array of >= 3 arc lengths")
            if abs(s[0]) > 1e-9 * L or abs(s[-1] - L) > 1e-9 * L:
                raise ConfigError(f"grid must span [0, {L!r}] m, got [{s[0]!r}, {s[-1]!r}]")
        s = s.copy()
        s.setflags(write=False)
        cons = tuple(self.constraints)
        if not cons:
            raise ConfigError("constraints must not be empty (the profile would be unbounded)")
        names = [getattr(c, "name", None) for c in cons]
        if len(set(names)) != len(names):
            raise ConfigError(f"constraint names must be unique, got {names}")
        if self.periodic and not self.path.closed:
            raise ConfigError("periodic=True needs a closed path")
        object.__setattr__(self, "constraints", cons)
        object.__setattr__(self, "start_speed", _speed(self.start_speed, "start_speed"))
        object.__setattr__(self, "end_speed", _speed(self.end_speed, "end_speed"))
        kappa = np.asarray(self.path.curvature(s), dtype=float)
        kappa.setflags(write=False)
        object.__setattr__(self, "s", s)
        object.__setattr__(self, "kappa", kappa)
        geo = GridGeometry(s, kappa)
        object.__setattr__(self, "stages", tuple(c.stage_data(geo) for c in cons))

    @property
    def n(self) -> int:
        """Number of stages N."""
        return self.s.shape[0] - 1

    def replace_constraints(self, constraints) -> TOPPProblem:
        return TOPPProblem(self.path, self.s, tuple(constraints), self.start_speed, self.end_speed, self.periodic)


@dataclass(frozen=True, eq=False)
class TOPPProfile(SpeedProfile):
    """Result of `solve_topp`: a speed profile in arc length plus solve data.

    Attributes
    ----------
    s, b, a, v, t : numpy.ndarray, shape (N+1,)
        Arc length (m), ``b = v^2`` (m^2/s^2), ``a = s_ddot`` (m/s^2; ``a[i]``
        acts on stage i, ``a[N] = a[N-1]``), speed (m/s), time (s).
    kappa : numpy.ndarray, shape (N+1,)
        Curvature (1/m); ``a_lat = kappa b``.
    lap_time : float
        ``t[N]``, s (inf if the profile stops inside the path; nan if failed).
    status : TOPPStatus
    infeasible_index : int or None
        First grid point where feasibility is lost (module docstring).
    solve_time : float
        Wall time of the method call, s (problem data excluded).
    method : str
    constraint_names : tuple of str
    active : numpy.ndarray of bool, shape (M, N+1)
        ``active[j, i]``: constraint j binds at grid point i (relative slack
        below `ACTIVE_TOL`).
    residual : numpy.ndarray, shape (M,)
        Largest relative violation of each constraint over the grid (<= 0:
        satisfied; see `StageData.residual`).
    message : str
    """

    s: np.ndarray
    b: np.ndarray
    a: np.ndarray
    kappa: np.ndarray
    status: TOPPStatus
    method: str
    solve_time: float
    constraint_names: tuple
    active: np.ndarray
    residual: np.ndarray
    infeasible_index: int | None = None
    message: str = ""
    v: np.ndarray = field(init=False, repr=False)
    t: np.ndarray = field(init=False, repr=False)
    lap_time: float = field(init=False)
    domain: str = field(init=False, default="s")
    continuity: int = field(init=False, default=0)
    support: tuple = field(init=False)

    def __post_init__(self):
        b = np.maximum(np.asarray(self.b, dtype=float), 0.0)
        v = np.sqrt(b)
        ds = np.diff(self.s)
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = 2.0 * ds / (v[:-1] + v[1:])
        t = np.concatenate([[0.0], np.cumsum(dt)])
        for name, val in (("b", b), ("v", v), ("t", t)):
            val.setflags(write=False)
            object.__setattr__(self, name, val)
        object.__setattr__(self, "lap_time", float(t[-1]))
        object.__setattr__(self, "support", (float(self.s[0]), float(self.s[-1])))

    @property
    def breakpoints(self) -> np.ndarray:
        """Interior grid points, where ``dv/ds`` jumps (quadrature panels of `PathTrajectory` split there)."""
        return self.s[1:-1].copy()

    @property
    def ok(self) -> bool:
        return self.status is TOPPStatus.OPTIMAL

    @property
    def a_lat(self) -> np.ndarray:
        """Lateral acceleration ``kappa v^2``, m/s^2 (positive: to the right, SAE)."""
        return self.kappa * self.b

    def _derivs(self, x, order):
        j = np.clip(np.searchsorted(self.s, x, side="right") - 1, 0, self.s.shape[0] - 2)
        a = self.a[j]
        bb = np.maximum(self.b[j] + 2.0 * a * (x - self.s[j]), 0.0)
        v = np.sqrt(bb)
        out = np.zeros((order + 1,) + x.shape)
        out[0] = v
        with np.errstate(divide="ignore", invalid="ignore"):
            if order >= 1:
                out[1] = a / v
            if order >= 2:
                out[2] = -a * a / v**3
            if order >= 3:
                out[3] = 3.0 * a**3 / v**5
        return out


# --------------------------------------------------------------------------- compiled data


@dataclass(frozen=True)
class _Compiled:
    """All primitive rows of a problem stacked (rows x grid) plus their owners."""

    lin_up: np.ndarray
    lin_lo: np.ndarray
    ell_up: np.ndarray
    ell_lo: np.ndarray
    power: np.ndarray
    cap: np.ndarray

    @classmethod
    def of(cls, stages) -> _Compiled:
        cat = lambda key: np.concatenate([getattr(st, key) for st in stages], axis=0)  # noqa: E731
        cap = np.min(np.stack([st.b_cap for st in stages] + [np.full_like(stages[0].b_cap, np.inf)]), axis=0)
        for st in stages:
            for _, _, _, r in st.ell_upper:
                cap = np.minimum(cap, np.where(r > 0, 1.0 / np.where(r > 0, r, 1.0), np.inf))
            for _, _, _, r in st.ell_lower:
                cap = np.minimum(cap, np.where(r > 0, 1.0 / np.where(r > 0, r, 1.0), np.inf))
        return cls(cat("lin_upper"), cat("lin_lower"), cat("ell_upper"), cat("ell_lower"), cat("power"), cap)

    def amax(self, b: np.ndarray, sl=slice(None)) -> np.ndarray:
        out = np.full(b.shape, np.inf)
        for u0, u1 in self.lin_up[:, :, sl]:
            out = np.minimum(out, u0 + u1 * b)
        for a0, c, A, r in self.ell_up[:, :, sl]:
            rb = r * b
            out = np.minimum(out, a0 - c * b + A * np.sqrt(np.clip(1.0 - rb * rb, 0.0, None)))
        for p, c in self.power[:, :, sl]:
            with np.errstate(divide="ignore"):
                out = np.minimum(out, np.where(b > 0, p / np.sqrt(np.maximum(b, 1e-300)), np.inf) - c * b)
        return out

    def amin(self, b: np.ndarray, sl=slice(None)) -> np.ndarray:
        out = np.full(b.shape, -np.inf)
        for l0, l1 in self.lin_lo[:, :, sl]:
            out = np.maximum(out, l0 + l1 * b)
        for a0, c, A, r in self.ell_lo[:, :, sl]:
            rb = r * b
            out = np.maximum(out, a0 - c * b - A * np.sqrt(np.clip(1.0 - rb * rb, 0.0, None)))
        return out

    def mvc(self) -> tuple[np.ndarray, np.ndarray]:
        """Maximum-velocity curve: largest b in [0, cap] with amin(b) <= amax(b), and stages feasible at rest.

        Vectorized bisection over all grid points (assumes the feasible b of a stage is an
        interval containing 0, true for convex stage sets and the power limit).
        """
        cap = self.cap
        zero = np.zeros_like(cap)
        ok0 = self.amin(zero) <= self.amax(zero) + 1e-12
        big = np.where(np.isfinite(cap), cap, 1e12)
        top_ok = self.amin(big) <= self.amax(big) + 1e-12 * (1.0 + np.abs(self.amax(big)))
        lo, hi = zero.copy(), big.copy()
        todo = ok0 & ~top_ok
        if todo.any():
            lo_t, hi_t = lo[todo], hi[todo]
            sl = np.flatnonzero(todo)
            for _ in range(80):
                mid = 0.5 * (lo_t + hi_t)
                good = self.amin(mid, sl) <= self.amax(mid, sl)
                lo_t = np.where(good, mid, lo_t)
                hi_t = np.where(good, hi_t, mid)
            lo[todo] = lo_t
        out = np.where(top_ok, big, lo)
        out = np.where(ok0, out, 0.0)
        return out, ok0


# --------------------------------------------------------------------------- reachability


def _backward(comp: _Compiled, s: np.ndarray, mvc: np.ndarray, hi_end: float) -> np.ndarray:
    """Upper ends ``hi_i`` of the controllable sets, shape (N+1,), m^2/s^2."""
    n = s.shape[0] - 1
    d = np.diff(s)
    # linear lower rows: root = q hi + p
    lin = []
    for l0, l1 in comp.lin_lo:
        k = 1.0 + 2.0 * d * l1[:-1]
        # k <= 0 (a steep side on a coarse grid): braking along the line b + 2 ds a = hi never leaves
        # the half plane from above, so the row does not restrict b from above (l0 <= 0 for the rows we build)
        pos = k > 0
        kk = np.where(pos, k, 1.0)
        q = np.where(pos, 1.0 / kk, 0.0)
        p = np.where(pos, -2.0 * d * l0[:-1] / kk, np.inf)
        lin.append((q.tolist(), p.tolist()))
    ell = []
    for a0, c, A, r in comp.ell_lo:
        k = 1.0 - 2.0 * d * c[:-1]
        if not (k > 0).all():
            raise ConfigError("grid too coarse for the drag term of an ellipse (1 - 2 ds c <= 0); refine the grid")
        D = 2.0 * d * A[:-1]
        rr = r[:-1]
        Q = k * k + D * D * rr * rr
        with np.errstate(divide="ignore"):
            kr = np.where(rr > 0, k / np.where(rr > 0, rr, 1.0), np.inf)
        ell.append(((2.0 * d * a0[:-1]).tolist(), k.tolist(), D.tolist(), rr.tolist(), (rr * rr).tolist(),
                    Q.tolist(), (1.0 / Q).tolist(), kr.tolist()))
    mv = mvc.tolist()
    hi = [0.0] * (n + 1)
    h = min(hi_end, mv[n])
    hi[n] = h
    sqrt = math.sqrt
    inf = math.inf
    for i in range(n - 1, -1, -1):
        best = mv[i]
        for q, p in lin:
            x = q[i] * h + p[i]
            if x < best:
                best = x
        for da0, k, D, r, r2, Q, iQ, kr in ell:
            H = h - da0[i]
            if H >= kr[i]:
                continue  # braking from the ellipse's top lands below hi: no restriction beyond the cap
            ri = r[i]
            if ri == 0.0:
                x = (H + D[i]) / k[i]
            else:
                ki, Di = k[i], D[i]
                disc = Q[i] - r2[i] * H * H
                x = (ki * H + Di * sqrt(disc if disc > 0.0 else 0.0)) * iQ[i] if H > -Di else -inf
            if x < best:
                best = x
        if best < 0.0:
            best = -1.0  # not controllable at all
        hi[i] = best
        h = best if best > 0.0 else 0.0
    return np.array(hi)


def _forward(comp: _Compiled, s: np.ndarray, hi: np.ndarray, b0: float) -> tuple[np.ndarray, np.ndarray]:
    """Greedy pass from ``b0``: largest admissible ``a_i`` keeping ``b_{i+1} <= hi_{i+1}``."""
    n = s.shape[0] - 1
    d2 = (2.0 * np.diff(s)).tolist()
    up_lin = [(u0.tolist(), u1.tolist()) for u0, u1 in comp.lin_up]
    up_ell = [(a0.tolist(), c.tolist(), A.tolist(), r.tolist()) for a0, c, A, r in comp.ell_up]
    up_pow = [(p.tolist(), c.tolist()) for p, c in comp.power]
    hl = hi.tolist()
    b = [0.0] * (n + 1)
    a = [0.0] * (n + 1)
    b[0] = x = b0
    sqrt = math.sqrt
    for i in range(n):
        di = d2[i]
        am = (hl[i + 1] - x) / di
        for u0, u1 in up_lin:
            y = u0[i] + u1[i] * x
            if y < am:
                am = y
        for a0, c, A, r in up_ell:
            rb = r[i] * x
            t = 1.0 - rb * rb
            y = a0[i] - c[i] * x + A[i] * sqrt(t if t > 0.0 else 0.0)
            if y < am:
                am = y
        if x > 0.0:
            for p, c in up_pow:
                y = p[i] / sqrt(x) - c[i] * x
                if y < am:
                    am = y
        a[i] = am
        x = x + di * am
        if x < 0.0:
            x = 0.0
        b[i + 1] = x
    a[n] = a[n - 1]
    return np.array(b), np.array(a)


def _brake_from(comp: _Compiled, s: np.ndarray, mvc: np.ndarray, b0: float, b_end: float | None):
    """Maximum braking from ``b0``: the first grid point where it leaves the feasible set (or N)."""
    n = s.shape[0] - 1
    d2 = 2.0 * np.diff(s)
    b = np.zeros(n + 1)
    a = np.zeros(n + 1)
    b[0] = b0
    for i in range(n):
        if b[i] > mvc[i] * (1.0 + 1e-9) + 1e-12:
            return i, b, a
        amin = float(comp.amin(np.array([b[i]]), slice(i, i + 1))[0])
        amax = float(comp.amax(np.array([b[i]]), slice(i, i + 1))[0])
        if not np.isfinite(amin):
            amin = amax  # nothing limits braking from below: cannot say more
        a[i] = amin
        b[i + 1] = max(b[i] + d2[i] * amin, 0.0)
    return n, b, a  # arrived inside the MVC: the end speed is what it overshoots


def _reachability(problem: TOPPProblem):
    comp = _Compiled.of(problem.stages)
    s = problem.s
    n = problem.n
    mvc, ok0 = comp.mvc()
    if not ok0.all():
        i = int(np.flatnonzero(~ok0)[0])
        return np.zeros(n + 1), np.zeros(n + 1), TOPPStatus.INFEASIBLE, i, f"stage {i} is infeasible even at rest"
    if problem.periodic:
        beta = float(mvc[n])
        b = a = None
        for _ in range(20):
            hi = _backward(comp, s, mvc, beta)
            b0 = min(beta, float(hi[0]))
            b, a = _forward(comp, s, hi, b0)
            if abs(b[n] - b0) <= 1e-12 * max(1.0, b0):
                return b, a, TOPPStatus.OPTIMAL, None, "periodic fixed point reached"
            beta = float(b[n])
        return b, a, TOPPStatus.SOLVER_ERROR, None, "periodic iteration did not converge in 20 sweeps"
    b_start = problem.start_speed**2
    b_end = problem.end_speed**2
    hi = _backward(comp, s, mvc, b_end)
    if b_end > mvc[n] * (1.0 + 1e-12) + 1e-12:
        return np.zeros(n + 1), np.zeros(n + 1), TOPPStatus.INFEASIBLE, n, "end speed above the maximum-velocity curve"
    if b_start > hi[0] * (1.0 + 1e-9) + 1e-12:
        idx, b, a = _brake_from(comp, s, mvc, b_start, b_end)
        return b, a, TOPPStatus.INFEASIBLE, idx, (f"start speed {problem.start_speed:g} m/s is not controllable: "
                                                  f"largest controllable {math.sqrt(max(hi[0], 0)):.6g} m/s")
    b, a = _forward(comp, s, hi, b_start)
    if b[n] < b_end * (1.0 - 1e-9) - 1e-12:
        return b, a, TOPPStatus.INFEASIBLE, n, (f"end speed {problem.end_speed:g} m/s cannot be reached: at most "
                                                f"{math.sqrt(b[n]):.6g} m/s")
    b[n] = b_end if abs(b[n] - b_end) <= 1e-9 * max(1.0, b_end) else b[n]
    return b, a, TOPPStatus.OPTIMAL, None, ""


# --------------------------------------------------------------------------- socp


#: caps on b above this (m^2/s^2, i.e. 1000 km/s) are dropped from the conic program (scaling)
_B_HUGE = 1e12
#: tight tolerances: the SOCP is the reference optimum
_SOLVER_OPTIONS = {"CLARABEL": {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "max_iter": 500}}


def _socp(problem: TOPPProblem, solver: str = "CLARABEL"):
    import cvxpy as cp

    comp = _Compiled.of(problem.stages)
    if comp.power.shape[0]:
        raise ConfigError("method 'socp': the power limit is not convex in (a, b); use 'reachability'")
    n = problem.n
    d = np.diff(problem.s)
    b = cp.Variable(n + 1)
    a = cp.Variable(n)
    sq = cp.Variable(n + 1)
    cons = [b >= 0, b[1:] - b[:-1] == 2.0 * cp.multiply(d, a), sq >= 0, sq <= cp.sqrt(b)]
    bs = b[:-1]
    for u0, u1 in comp.lin_up:
        cons.append(a <= u0[:-1] + cp.multiply(u1[:-1], bs))
    for l0, l1 in comp.lin_lo:
        cons.append(a >= l0[:-1] + cp.multiply(l1[:-1], bs))
    for rows, sign in ((comp.ell_up, 1.0), (comp.ell_lo, -1.0)):
        for a0, c, A, r in rows:
            # coefficients at roundoff level (kappa ~ 1e-17 at an inflection) wreck the conic solver's scaling
            r = np.where(r < 1.0 / _B_HUGE, 0.0, r)
            w = cp.Variable(n, nonneg=True)
            cons.append(w >= sign * (a + cp.multiply(c[:-1], bs) - a0[:-1]))
            cons.append(cp.SOC(np.ones(n), cp.vstack([cp.multiply(1.0 / A[:-1], w), cp.multiply(r[:-1], bs)]),
                               axis=0))
    fin = comp.cap < _B_HUGE
    if fin.any():
        cons.append(b[np.flatnonzero(fin)] <= comp.cap[fin])
    if problem.periodic:
        cons.append(b[0] == b[n])
    else:
        cons += [b[0] == problem.start_speed**2, b[n] == problem.end_speed**2]
    obj = cp.Minimize(cp.sum(cp.multiply(2.0 * d, cp.inv_pos(sq[:-1] + sq[1:]))))
    prob = cp.Problem(obj, cons)
    try:
        prob.solve(solver=solver, **_SOLVER_OPTIONS.get(solver, {}))
    except cp.error.SolverError as exc:
        return np.zeros(n + 1), np.zeros(n + 1), TOPPStatus.SOLVER_ERROR, None, f"{solver}: {exc}"
    if prob.status in ("optimal", "optimal_inaccurate"):
        bv = np.maximum(np.asarray(b.value), 0.0)
        if not problem.periodic:  # equality constraints, restored exactly (interior solvers stop ~1e-8 off)
            bv[0], bv[-1] = problem.start_speed**2, problem.end_speed**2
        av = np.append(np.asarray(a.value), a.value[-1])
        return bv, av, TOPPStatus.OPTIMAL, None, f"{solver}: {prob.status}"
    if prob.status in ("infeasible", "infeasible_inaccurate"):
        return np.zeros(n + 1), np.zeros(n + 1), TOPPStatus.INFEASIBLE, None, f"{solver}: {prob.status}"
    return np.zeros(n + 1), np.zeros(n + 1), TOPPStatus.SOLVER_ERROR, None, f"{solver}: {prob.status}"


# --------------------------------------------------------------------------- toppra


def _toppra(problem: TOPPProblem, polygon: PolygonOptions):
    import toppra
    from toppra.constraint import DiscretizationType, LinearConstraint

    if problem.periodic:
        raise ConfigError("method 'toppra': periodic boundaries are not supported by toppra; use 'reachability'")
    poly = problem.replace_constraints([polygonize(c, polygon.sides, polygon.kind) for c in problem.constraints])
    comp = _Compiled.of(poly.stages)
    if comp.power.shape[0] or comp.ell_up.shape[0] or comp.ell_lo.shape[0]:
        raise ConfigError("method 'toppra': only linear constraints, polygons, ellipses and caps are supported")
    n = problem.n
    nu, nl = comp.lin_up.shape[0], comp.lin_lo.shape[0]
    m = nu + nl
    # a_i u + b_i x + c_i = v;  F v <= g with F = I, g = 0 (identical): rows a - u1 b - u0 <= 0, -a + l1 b + l0 <= 0
    A_ = np.concatenate([np.ones((nu, n + 1)), -np.ones((nl, n + 1))]).T
    B_ = np.concatenate([-comp.lin_up[:, 1], comp.lin_lo[:, 1]]).T
    C_ = np.concatenate([-comp.lin_up[:, 0], comp.lin_lo[:, 0]]).T
    cap = np.where(np.isfinite(comp.cap), comp.cap, 1e8)
    xbound = np.stack([np.zeros(n + 1), cap], axis=1)

    class _Rows(LinearConstraint):
        def __init__(self):
            super().__init__()
            self.identical = True
            self.discretization_type = DiscretizationType.Collocation

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            return A_, B_, C_, np.eye(m), np.zeros(m), None, xbound

    class _Path(toppra.interpolator.AbstractGeometricPath):
        def __init__(self, length):
            self._interval = np.array([0.0, length])

        def __call__(self, s, order=0):
            return np.zeros((np.size(s), 1))

        @property
        def dof(self):
            return 1

        @property
        def path_interval(self):
            return self._interval

        @property
        def waypoints(self):
            return None

    grid = problem.s.copy()
    grid[-1] = problem.path.length
    algo = toppra.algorithm.TOPPRA([_Rows()], _Path(float(grid[-1])), gridpoints=grid, solver_wrapper="seidel")
    sdd, sd, _ = algo.compute_parameterization(problem.start_speed, problem.end_speed)
    if sd is None or np.isnan(sd).any():
        return np.zeros(n + 1), np.zeros(n + 1), TOPPStatus.INFEASIBLE, None, "toppra: not controllable"
    b = np.asarray(sd, dtype=float) ** 2
    a = np.append(np.asarray(sdd, dtype=float), sdd[-1])
    return b, a, TOPPStatus.OPTIMAL, None, "toppra 0.6 seidel"


# --------------------------------------------------------------------------- driver


def _active_and_residual(problem: TOPPProblem, a: np.ndarray, b: np.ndarray):
    n = problem.n
    act, res = [], []
    for st in problem.stages:
        r = st.residual(a, b, n_stages=n)
        act.append(r > -ACTIVE_TOL)
        res.append(float(np.max(r)))
    return np.array(act, dtype=bool).reshape(len(problem.stages), n + 1), np.array(res)


def solve_topp(problem: TOPPProblem, method: str | TOPPMethod = "reachability", *,
               polygon: PolygonOptions | None = None, socp_solver: str = "CLARABEL") -> TOPPProfile:
    """Solve a TOPP problem; never raises on infeasibility (see the module docstring).

    Parameters
    ----------
    problem : TOPPProblem
    method : {"reachability", "socp", "toppra"}
    polygon : PolygonOptions, optional
        Ellipse replacement of the ``toppra`` method (default 16-gon, circumscribed).
    socp_solver : str
        cvxpy solver name of the ``socp`` method.

    Returns
    -------
    TOPPProfile
    """
    try:
        m = TOPPMethod(method.value if isinstance(method, TOPPMethod) else method)
    except ValueError:
        raise ConfigError(f"method = {method!r}; accepted: {[x.value for x in TOPPMethod]}") from None
    if not isinstance(problem, TOPPProblem):
        raise ConfigError(f"problem must be a TOPPProblem, got {type(problem).__name__}")
    t0 = time.perf_counter()
    if m is TOPPMethod.REACHABILITY:
        b, a, status, idx, msg = _reachability(problem)
    elif m is TOPPMethod.SOCP:
        b, a, status, idx, msg = _socp(problem, socp_solver)
    else:
        b, a, status, idx, msg = _toppra(problem, polygon if polygon is not None else PolygonOptions())
    wall = time.perf_counter() - t0
    if status is TOPPStatus.INFEASIBLE and idx is None:
        # locate the first infeasible grid point with the reachability analysis (same discretization)
        idx = _reachability(problem)[3]
    active, residual = _active_and_residual(problem, a, b)
    return TOPPProfile(problem.s, b, a, problem.kappa, status, m.value, wall,
                       tuple(c.name for c in problem.constraints), active, residual, idx, msg)
