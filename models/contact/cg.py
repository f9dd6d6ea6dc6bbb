"""Projected conjugate gradients for the box-friction tangential problem.

:func:`pk_cg_box` solves the convex QP (Kalker's minimum complementary
energy, box friction set)::

    min_f 1/2 f^T C f - s^T (sum_g f)     s.t. |f_i| <= g_i                (shift s given)
    min_f 1/2 f^T C f                       s.t. |f_i| <= g_i, sum_g f = Q   (totals Q given)

by the conjugate gradient method of Polonsky and Keer (Wear 231, 1999),
adapted to two-sided bounds: CG on the free set (cells strictly inside their
bounds, plus bound cells whose gradient points inward), with the residual
projected onto ``sum f = const`` of each group; each step is followed by the
exact Euclidean projection onto ``{|f_i| <= g_i, sum_g f = Q_g}`` (a monotone
piecewise-linear 1-D root found by sorting breakpoints), so slip cells sit
*exactly* on their bound and the stick/slip classification is exact; the CG
recursion restarts whenever the free set changes.  Convergence is declared on
the KKT conditions themselves: stick cells ``|u_i - s| <= tol |s|_max``, slip
cells with ``(s - u_i) f_i >= 0`` (slip along the friction force).

The compliance is any SPD operator given as a matrix-vector product, e.g. the
FFT operator :class:`~singletrack.models.contact.halfspace.GridCompliance`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from singletrack.errors import ConfigError, ModelError
from singletrack.models.contact.backends import DEFAULT_TOL
from singletrack.status import SolveStatus

__all__ = ["pk_cg_box", "PKResult"]


_TINY = 1e-300
"""Floor of the force and displacement scales (avoids 0/0 for an unloaded problem)."""

PROJECTION_RTOL = 1e-13
"""A projection that moved no force by more than this times max g_i only spread a
rounding residual: the recursive update ``u -= tau C t`` is kept (one compliance
product per step) and u is recomputed exactly before the KKT test can accept."""


@dataclass(frozen=True)
class PKResult:
    """Result of :func:`pk_cg_box`.

    Attributes
    ----------
    f : ndarray, shape (M,)
        Forces, N.
    shift : ndarray, shape (n_groups,)
        Rigid shift of each group, m (the multiplier of ``sum_g f = Q_g``, or the given one).
    u : ndarray, shape (M,)
        Displacements C f, m.
    stick : ndarray of bool, shape (M,)
        Strictly inside the bound (slip cells sit exactly on it).
    iterations : int
    status : SolveStatus
        OPTIMAL (KKT conditions hold to ``tol``), MAX_ITERATIONS, or SOLVER_ERROR
        (CG breakdown: ``t'Ct <= 0`` on the free set, a compliance not positive definite).
    kkt_residual : float
        max over cells of the KKT violation divided by max |s|, |u| (dimensionless).
    message : str
    solve_time_s : float
        Wall time, s.
    """

    f: np.ndarray
    shift: np.ndarray
    u: np.ndarray
    stick: np.ndarray
    iterations: int
    status: SolveStatus
    kkt_residual: float
    message: str = ""
    solve_time_s: float = float("nan")

    @property
    def success(self) -> bool:
        """``status.success``."""
        return self.status.success

    @property
    def converged(self) -> bool:
        """True when the KKT conditions hold to the tolerance (status OPTIMAL)."""
        return self.status is SolveStatus.OPTIMAL


def _project_sum(z, lo, hi, target):
    """argmin ||f - z|| s.t. lo <= f <= hi, sum f = target (exact; sum(lo) <= target <= sum(hi)).

    f = clip(z + lam, lo, hi) with phi(lam) = sum f nondecreasing and piecewise linear
    in lam; its breakpoints are lo - z and hi - z.
    """
    if len(z) == 0:
        return z
    bp = np.concatenate([lo - z, hi - z])
    slope_change = np.concatenate([np.ones(len(z)), -np.ones(len(z))])  # a cell frees, then saturates
    order = np.argsort(bp, kind="mergesort")
    bp, dslope = bp[order], slope_change[order]
    # phi at the breakpoints: start at lam -> -inf (sum lo), slope = #free cells
    slope = np.concatenate([[0.0], np.cumsum(dslope)[:-1]])
    phi = lo.sum() + np.concatenate([[0.0], np.cumsum(np.diff(bp) * slope[1:])])
    k = int(np.searchsorted(phi, target, side="left"))
    if k == 0:
        lam = bp[0]
    elif k >= len(bp):
        lam = bp[-1]
    else:
        s = slope[k]
        lam = bp[k - 1] + (target - phi[k - 1]) / s if s > 0 else bp[k]
    f = np.clip(z + lam, lo, hi)
    # remove rounding: put the residual on the free cells
    free = (f > lo) & (f < hi)
    if free.any():
        f[free] += (target - f.sum()) / free.sum()
        f = np.clip(f, lo, hi)
    return f


def pk_cg_box(matvec, g, groups=None, Q=None, shift=None, tol: float = DEFAULT_TOL, max_iter: int = 2000,
              f0=None) -> PKResult:
    """Projected CG (Polonsky-Keer type) for the box-friction tangential QP.

    Parameters
    ----------
    matvec : callable
        ``u = matvec(f)``: the compliance (SPD), f and u of shape (M,), m/N.
    g : array, shape (M,)
        Bounds ``|f_i| <= g_i`` (mu f_z), N, >= 0.
    groups : array of int, shape (M,), optional
        Group of each unknown (0 .. n_groups-1), e.g. 0 for x and 1 for y forces;
        each group has its own total/shift. Default: one group.
    Q : array, shape (n_groups,), optional
        Prescribed totals, N (with ``|Q_g| < sum_g g``). Exactly one of Q and shift.
    shift : array, shape (n_groups,), optional
        Prescribed rigid shifts, m.
    tol : float
        KKT tolerance relative to the displacement scale.
    max_iter : int
        Iteration guard.
    f0 : array, shape (M,), optional
        Warm start (projected onto the feasible set).

    Returns
    -------
    PKResult
    """
    t0 = time.perf_counter()
    g = np.asarray(g, dtype=float).reshape(-1)
    m = len(g)
    grp = np.zeros(m, int) if groups is None else np.asarray(groups, int).reshape(-1)
    if grp.shape != (m,):
        raise ModelError(f"groups has shape {grp.shape}; expected ({m},)")
    ng = int(grp.max()) + 1 if m else 1
    if (Q is None) == (shift is None):
        raise ConfigError("give exactly one of Q (totals, N) and shift (m)")
    total = Q is not None
    val = np.asarray(Q if total else shift, dtype=float).reshape(-1)
    if val.shape != (ng,):
        raise ModelError(f"Q/shift has shape {val.shape}; expected ({ng},)")
    members = [np.nonzero(grp == k)[0] for k in range(ng)]
    if total:
        for k, ix in enumerate(members):
            if abs(val[k]) >= g[ix].sum():
                raise ModelError(f"group {k}: |Q| = {abs(val[k])!r} >= sum g = {g[ix].sum()!r} (full slip)")
    lo, hi = -g, g

    def project(z, mask):
        """Project z on the feasible set, moving only the cells in ``mask``."""
        if np.all(z >= lo) and np.all(z <= hi):
            return z  # inside the box; the zero-sum CG step kept every total
        out = z.copy()
        for k, ix in enumerate(members):
            sel = ix[mask[ix]]
            if total:
                fixed = ix[~mask[ix]]
                out[sel] = _project_sum(z[sel], lo[sel], hi[sel], val[k] - out[fixed].sum())
            else:
                out[sel] = np.clip(z[sel], lo[sel], hi[sel])
        return out

    if f0 is None:
        f = np.zeros(m)
        if total:
            for k, ix in enumerate(members):
                f[ix] = val[k] * g[ix] / g[ix].sum()  # feasible: |f_i| < g_i
    else:
        f = project(np.asarray(f0, float).reshape(-1), np.ones(m, bool))
    u = matvec(f)
    fresh = True
    gmax = max(g.max(), _TINY)
    t = np.zeros(m)
    G_old = 1.0
    F_old = None
    s = val.copy() if not total else np.zeros(ng)
    kkt = np.inf
    it = 0
    for it in range(1, max_iter + 1):
        inner = (f > lo) & (f < hi)
        if total:
            for k, ix in enumerate(members):
                sel = ix[inner[ix]]
                s[k] = u[sel].mean() if len(sel) else s[k]
        r = u - s[grp]  # gradient of the Lagrangian
        up, dn = f >= hi, f <= lo
        enter = (up & (r > 0)) | (dn & (r < 0))
        scale = max(np.abs(s).max(), np.abs(u).max(), _TINY)
        kkt = max(np.abs(r[inner]).max() if inner.any() else 0.0,
                  np.abs(r[enter]).max() if enter.any() else 0.0) / scale
        if kkt <= tol:
            if fresh:
                return PKResult(f, s.copy(), u, inner, it, SolveStatus.OPTIMAL, float(kkt),
                                f"KKT conditions hold to {tol:g}", time.perf_counter() - t0)
            u = matvec(f)  # remove the drift of the recursive update, then re-test
            fresh = True
            continue
        F = inner | enter
        rF = np.where(F, r, 0.0)
        if total:
            for ix in members:
                sel = ix[F[ix]]
                if len(sel):
                    rF[sel] -= rF[sel].mean()
        G_new = float(rF @ rF)
        same = F_old is not None and np.array_equal(F, F_old)
        beta = G_new / G_old if (same and G_old > 0) else 0.0
        t = rF + beta * t
        t[~F] = 0.0
        q = matvec(t)
        tq = float(t @ q)
        if not (tq > 0):
            return PKResult(f, s.copy(), u, (f > lo) & (f < hi), it, SolveStatus.SOLVER_ERROR, float(kkt),
                            f"CG breakdown: t'Ct = {tq!r} <= 0 (compliance not positive definite)",
                            time.perf_counter() - t0)
        tau = float(rF @ t) / tq
        z = f - tau * t
        f_new = project(z, F)
        # one matvec per step when the projection did not move anything (it only
        # spreads a rounding residual then); u is recomputed exactly before the
        # KKT test can accept
        if np.abs(f_new - z).max() <= PROJECTION_RTOL * gmax:
            u = u - tau * q
            fresh = False
        else:
            u = matvec(f_new)
            fresh = True
        f = f_new
        G_old = G_new
        F_old = F
    return PKResult(f, s.copy(), u, (f > lo) & (f < hi), it, SolveStatus.MAX_ITERATIONS, float(kkt),
                    f"max_iter = {max_iter} reached (KKT residual {kkt:.3g} > {tol:g})", time.perf_counter() - t0)
