"""Semismooth Newton method for the disc network problem (exact stick/slip sets).

The network form of :func:`~singletrack.models.contact.network.solve_network`
with the exact disc, ``min 1/2 w'Kw - g'w + sum glim_i |w_i|`` (w the tip slips,
m; K the stiffness, N/m; glim_i = mu fz_i, N), has the optimality condition of a
fixed point of the shrinkage map.  Newton's method on that nonsmooth equation
changes the whole stick set at each step (Kalker's active-set idea with all
changes at once) and ends with the KKT conditions certified to rounding.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["SSN_MAX_ITER", "SSN_KKT_RTOL", "SSN_ARMIJO", "SSN_MIN_STEP", "ssn_network"]

_TINY = 1e-300
"""Floor of the force scale (an unloaded network)."""

SSN_MAX_ITER = 80
"""Newton steps.  Each step may move any number of beams between the sets, so a
converging run needs far fewer; the cap catches a cycle (the caller then falls back
to the interior-point method)."""

SSN_KKT_RTOL = 1e-12
"""Acceptance: every slip residual ``|f_i + glim_i n_i|`` and every stick excess
``|f_i| - glim_i`` at most ``SSN_KKT_RTOL max glim_i`` (N): rounding level, so the
returned stick set is exact."""

SSN_ARMIJO = 1e-4
"""Sufficient decrease of ``||R||`` in the backtracking line search (Armijo constant)."""

SSN_MIN_STEP = 1e-4
"""Smallest line-search step; the step is then taken anyway (the next Newton step
recomputes the sets)."""


def ssn_network(K, gv, glim, max_iter: int = SSN_MAX_ITER):
    """Semismooth Newton method for the disc network problem (exact stick/slip sets).

    Parameters
    ----------
    K : sparse, shape (2N, 2N)
        Stiffness, N/m, ordering [x.., y..].
    gv : ndarray, shape (2N,)
        Applied loads, N, same ordering.
    glim : ndarray, shape (N,)
        Limits ``mu fz_i``, N.
    max_iter : int
        Newton steps.

    Notes
    -----
    The optimality condition of ``min 1/2 w'Kw - g'w + sum glim_i |w_i|`` is the
    fixed point ``w_i = shrink(v_i, c_i glim_i)`` with ``v = w - c (K w - g)``,
    ``shrink(v, t) = max(0, 1 - t/|v|) v`` and any c_i > 0 (here 1/K_ii).  Beams
    with ``|v_i| <= c_i glim_i`` are stuck (w_i = 0), the others slip with
    ``f_i = K w - g = -glim_i v_i/|v_i|``.  Newton's method on this nonsmooth
    equation updates the stick set at every step (Kalker's active-set idea with
    all changes at once).  Eliminating the stick beams (dw_S = -w_S) and
    multiplying the slip rows by ``(I - b_i c_i P_i)^-1`` (P_i = I - n_i n_i^T,
    b_i = glim_i/|v_i|) leaves the symmetric positive definite system::

        (K_LL + diag(b_i/(1 - b_i c_i) P_i)) dw_L = -(I - b c P)^-1 (f + glim n)_L - K_LS dw_S

    (at the solution ``b/(1 - b c) = glim/|w|``, the Hessian of the objective on
    the slip set).  A backtracking line search on ||R|| globalises it.  Returns
    ``(w (N, 2), iterations, kkt)`` once the KKT conditions hold to `SSN_KKT_RTOL`
    relative, else None (the caller falls back to the interior-point method).
    """
    import scipy.sparse.linalg as spla

    try:
        import qdldl  # LDL' of quasi-definite matrices (a cvxpy/OSQP dependency)
    except ImportError:  # pragma: no cover - optional
        qdldl = None
    n = len(glim)
    K = sp.csr_matrix(K)
    d = K.diagonal()
    kb = np.maximum(d[:n], d[n:])
    if np.any(kb <= 0):
        return None
    c = 1.0 / kb
    cc = np.concatenate([c, c])
    scale = max(glim.max(), _TINY)

    def state(w):
        f = K @ w - gv
        v = w - cc * f
        vx, vy = v[:n], v[n:]
        nv = np.hypot(vx, vy)
        act = nv > c * glim
        nvs = np.where(act, nv, 1.0)
        Rx = np.where(act, f[:n] + glim * vx / nvs, w[:n])
        Ry = np.where(act, f[n:] + glim * vy / nvs, w[n:])
        return f, vx, vy, nv, act, Rx, Ry

    w = np.zeros(2 * n)
    f, vx, vy, nv, act, Rx, Ry = state(w)
    for it in range(max_iter + 1):
        slip_res = np.abs(np.concatenate([Rx[act], Ry[act]])).max() / scale if act.any() else 0.0
        if slip_res <= SSN_KKT_RTOL and not np.any(w[:n][~act]) and not np.any(w[n:][~act]):
            W = np.column_stack([w[:n], w[n:]])
            fS = np.hypot(f[:n], f[n:])[~act] - glim[~act]
            stuck_ok = fS.max() / scale if len(fS) else 0.0
            if np.all(np.linalg.norm(W[act], axis=1) > 0) and stuck_ok <= SSN_KKT_RTOL:
                return W, it, float(max(slip_res, stuck_ok, 0.0))
            return None
        if it == max_iter:
            return None
        L, S = np.nonzero(act)[0], np.nonzero(~act)[0]
        m = len(L)
        idxL, idxS = np.concatenate([L, L + n]), np.concatenate([S, S + n])
        dwS = -w[idxS]
        b = glim[L] / nv[L]
        nx, ny = vx[L] / nv[L], vy[L] / nv[L]
        ex, ey = Rx[L], Ry[L]  # f + glim n on the slip set
        pe = -ny * ex + nx * ey  # its tangential component
        k = b * c[L] / (1.0 - b * c[L])
        rhs = -np.concatenate([ex - k * pe * ny, ey + k * pe * nx])
        if len(S):
            rhs -= K[idxL][:, idxS] @ dwS
        q = b / (1.0 - b * c[L])
        ar = np.arange(m)
        D = sp.csc_matrix((np.concatenate([q * (1 - nx * nx), q * (1 - ny * ny), -q * nx * ny, -q * nx * ny]),
                           (np.concatenate([ar, ar + m, ar, ar + m]), np.concatenate([ar, ar + m, ar + m, ar]))),
                          shape=(2 * m, 2 * m))
        J = (K[idxL][:, idxL] + D).tocsc()
        try:
            dwL = qdldl.Solver(J).solve(rhs) if qdldl is not None else spla.spsolve(J, rhs)
        except Exception:  # noqa: BLE001 - singular (e.g. no stick beam): let the caller fall back
            return None
        if not np.all(np.isfinite(dwL)):
            return None
        dw = np.zeros(2 * n)
        dw[idxL] = dwL
        dw[idxS] = dwS
        r0 = np.sqrt((Rx ** 2 + Ry ** 2).sum())
        alpha = 1.0
        while True:
            st = state(w + alpha * dw)
            if np.sqrt((st[5] ** 2 + st[6] ** 2).sum()) < (1 - SSN_ARMIJO * alpha) * r0 or alpha < SSN_MIN_STEP:
                break
            alpha *= 0.5
        w = w + alpha * dw
        f, vx, vy, nv, act, Rx, Ry = st
    return None
