"""The scalar tangential problem as a linear complementarity problem (LCP).

For one force direction (cells ``f_i`` scalar, N) with compliance ``C`` (SPD,
m/N), limits ``g_i = mu fz_i`` and a rigid shift ``s`` (m), the KKT conditions of
Kalker's minimum complementary energy are the box-LCP::

    (C f)_i - s + nu_i sgn(f_i) = 0,   |f_i| <= g_i,   nu_i >= 0,   nu_i (g_i - |f_i|) = 0

with either ``s`` given or ``sum f = Q`` given (then ``s`` is its multiplier).
Stick cells have ``u_i = s``; slip cells sit on ``|f_i| = g_i`` with the slip
``s - u_i`` along ``f_i``.  Two methods:

- :func:`active_set_scalar`: Kalker's stick-set iteration (a pivoting method);
- :func:`pgs_scalar`: projected Gauss-Seidel, with a Newton step on the shift
  when the total force is prescribed.

Both return ``(f (N,), shift, iterations, converged)``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ACTIVE_SET_MAX_ITER", "PGS_MAX_OUTER", "PGS_TOTAL_RTOL", "PGS_STICK_RTOL",
           "active_set_scalar", "pgs_scalar"]

ACTIVE_SET_MAX_ITER = 200
"""Pivots of :func:`active_set_scalar`.  The method is finite for the P-matrix LCP
of an SPD compliance (a few pivots per cell that changes state); the cap guards
cycling by rounding only."""

PGS_MAX_OUTER = 60
"""Newton steps on the shift of :func:`pgs_scalar` when the total force is given.
``sum f(s)`` is piecewise linear in ``s``, so Newton ends in a few steps once the
stick set settles; 60 guards a set that keeps changing."""

PGS_TOTAL_RTOL = 1e-12
"""The shift is accepted when ``|Q - sum f| <= PGS_TOTAL_RTOL max(1, |Q|)`` (N):
the total force to rounding of the sum."""

PGS_STICK_RTOL = 1e-12
"""Stick cells of the shift Newton step: ``|f_i| < (1 - PGS_STICK_RTOL) g_i``.  PGS
clips slip cells exactly onto their bound, so any margin above rounding separates them."""


def active_set_scalar(C, glim, val, total, max_iter=ACTIVE_SET_MAX_ITER, S0=None, sgn0=None):
    """Active-set (pivoting) solution of the scalar LCP, Kalker's stick-set iteration.

    Slip cells carry ``f_i = g_i sgn_i``; stick cells solve ``C_SS f_S = s - C_SL f_L``
    with ``sum f = Q`` (or s given).  Cells move stick -> slip when ``|f_i| > g_i`` and
    slip -> stick when the slip ``s - u_i`` opposes ``sgn_i``.  Finite for the LCP of
    a P-matrix (the compliance is SPD); ``max_iter`` guards cycling.

    Parameters
    ----------
    C : ndarray, shape (N, N)
        Compliance, m/N.
    glim : ndarray, shape (N,)
        Limits ``mu fz_i``, N.
    val : float
        The total force Q (N, ``total``) or the shift s (m).
    total : bool
        True when ``val`` is the total force.
    max_iter : int
        Pivot guard.
    S0 : ndarray of bool, shape (N,), optional
        Initial stick set (default: all stick).
    sgn0 : ndarray, shape (N,), optional
        Initial slip directions (+-1) of the slip cells.

    Returns
    -------
    f : ndarray, shape (N,)
        Forces, N.
    s : float
        Shift, m.
    iterations : int
    converged : bool
    """
    n = len(glim)
    S = np.ones(n, bool) if S0 is None else np.asarray(S0, bool).copy()
    sgn = np.zeros(n) if sgn0 is None else np.asarray(sgn0, float).copy()
    s = val
    for it in range(1, max_iter + 1):
        L = ~S
        fL = glim[L] * sgn[L]
        rhs_base = -C[np.ix_(S, L)] @ fL
        nS = S.sum()
        if total:
            M = np.zeros((nS + 1, nS + 1))
            M[:nS, :nS] = C[np.ix_(S, S)]
            M[:nS, nS] = -1.0
            M[nS, :nS] = 1.0
            rhs = np.concatenate([rhs_base, [val - fL.sum()]])
            sol = np.linalg.solve(M, rhs) if nS else np.array([0.0])
            fS, s = sol[:nS], (sol[nS] if nS else s)
        else:
            fS = np.linalg.solve(C[np.ix_(S, S)], rhs_base + s) if nS else np.zeros(0)
        f = np.zeros(n)
        f[S] = fS
        f[L] = fL
        u = C @ f
        over = S & (np.abs(f) > glim)
        wrong = L & ((s - u) * sgn < 0)
        if not over.any() and not wrong.any():
            return f, s, it, True
        sgn[over] = np.sign(f[over])
        S = (S & ~over) | wrong
        if not S.any():
            return f, s, it, False
    return f, s, max_iter, False


def pgs_scalar(C, glim, val, total, tol, max_iter):
    """Projected Gauss-Seidel on the LCP of the scalar problem.

    For a fixed shift s: (C f)_i - s + nu_i sign(f_i) = 0, |f_i| <= g_i, a box-LCP,
    solved by f_i <- clip(f_i - ((C f)_i - s)/C_ii, -g_i, g_i).  With a total force
    Q the shift is updated by Newton: dQ/ds = 1^T C_SS^{-1} 1 on the stick set S
    (Sigma f(s) is piecewise linear and nondecreasing in s).

    Parameters
    ----------
    C, glim, val, total
        As in :func:`active_set_scalar`.
    tol : float
        A sweep converges when no force moves by more than ``tol max(1, max g_i)`` (N).
    max_iter : int
        Sweeps per shift.

    Returns
    -------
    f, s, iterations, converged
        As in :func:`active_set_scalar`; ``iterations`` counts sweeps.
    """
    n = len(glim)
    d = np.diag(C).copy()
    f = np.zeros(n)
    u = np.zeros(n)
    s = val if not total else 0.0
    it_total = 0
    step = tol * max(1.0, glim.max())
    for _outer in range(PGS_MAX_OUTER if total else 1):
        for _sweep in range(max_iter):
            delta = 0.0
            for i in range(n):
                fi = f[i] - (u[i] - s) / d[i]
                fi = min(max(fi, -glim[i]), glim[i])
                df = fi - f[i]
                if df != 0.0:
                    u += C[:, i] * df
                    f[i] = fi
                    delta = max(delta, abs(df))
            it_total += 1
            if delta <= step:
                break
        if not total:
            return f, s, it_total, delta <= step
        r = val - f.sum()
        if abs(r) <= PGS_TOTAL_RTOL * max(1.0, abs(val)):
            return f, s, it_total, True
        S = np.abs(f) < glim * (1 - PGS_STICK_RTOL)
        if not np.any(S):
            return f, s, it_total, False
        slope = np.linalg.solve(C[np.ix_(S, S)], np.ones(S.sum())).sum()
        s += r / slope
    return f, s, it_total, False
