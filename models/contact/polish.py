"""Newton polish of interior-point disc solutions: exact stick/slip sets, KKT-certified.

An interior-point method (Clarabel) stops about sqrt(tol) inside the friction
discs, so its stick/slip classification is approximate.  Both polishes below
start from its sets, solve the stick/slip equations exactly by Newton's method
with the sets fixed, then correct the sets (cells that exceed their limit start
slipping; slipping cells whose slip turns against the force, or collapses,
re-stick) until the KKT conditions hold.  Each returns the certified KKT
violation, or gives up (None) and the caller keeps the interior-point answer.

- :func:`polish_disc`: the compliance form of
  :func:`~singletrack.models.contact.tangential.solve_tangential`
  (unknowns: stick forces, slip angles, the shift);
- :func:`polish_network_disc`: the network form of
  :func:`~singletrack.models.contact.network.solve_network` (unknowns: the slip
  of the slipping beams).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from singletrack.models.contact.lcp import active_set_scalar

__all__ = ["POLISH_RTOL", "POLISH_MAX_OUTER", "POLISH_MAX_NEWTON", "NET_NEWTON_RTOL", "NET_KKT_RTOL",
           "NET_POLISH_MAX_OUTER", "NET_POLISH_MAX_NEWTON", "polish_disc", "polish_network_disc"]

_TINY = 1e-300
"""Floor of a displacement or force scale (avoids 0/0 for an unloaded problem)."""

POLISH_RTOL = 1e-12
"""Compliance-form polish: Newton stops when every stick/slip residual is below
``POLISH_RTOL`` times the displacement scale ``max(|u|, |s|)``; the set corrections
use the same margin (a stick cell slips when ``|f_i| > (1 + POLISH_RTOL) g_i``, a
slip cell re-sticks when its slip opposes the force by more than it).  1e-12 is a
few hundred ulps of the scale: rounding, not a modelling tolerance."""

POLISH_MAX_OUTER = 40
"""Set corrections of :func:`polish_disc` (each moves at least one cell)."""

POLISH_MAX_NEWTON = 30
"""Newton steps per stick/slip set of :func:`polish_disc` (quadratic convergence
from the interior-point start needs 3-6)."""

NET_NEWTON_RTOL = 1e-12
"""Network polish: Newton on a fixed slip set stops at ``max |R_i| <= NET_NEWTON_RTOL
max mu fz_i`` (R the slip-set optimality residual, N): rounding level."""

NET_KKT_RTOL = 1e-10
"""Network polish: the state is certified when the slip residual and every stick
beam's excess ``|f_i| - mu fz_i`` are below ``NET_KKT_RTOL max mu fz_i``.  Looser than
`NET_NEWTON_RTOL` because the set test follows a Newton run that may end on its
line search rather than at rounding level; still far below any physical margin."""

NET_POLISH_MAX_OUTER = 12
"""Set corrections of :func:`polish_network_disc`."""

NET_POLISH_MAX_NEWTON = 40
"""Newton steps per slip set of :func:`polish_network_disc` (damped, so a few more
than the compliance form)."""

ARMIJO = 1e-4
"""Sufficient decrease of the residual in the backtracking line search:
``|R(w + a dw)| < (1 - ARMIJO a) |R(w)|`` (the usual Armijo constant)."""

MIN_STEP = 1e-6
"""Smallest line-search step of the network polish; below it Newton has stalled and
the set is corrected instead."""

COLLAPSE_RTOL = 1e-9
"""A slipping beam whose slip falls below ``COLLAPSE_RTOL`` times the largest initial
slip (m) has stopped: it re-sticks (its Jacobian term glim/|w| would blow up)."""

RELEASE_QUANTILE = 0.02
"""When Newton stalls with no set violation, the slipping beams with the smallest 2 %
of slips re-stick: the stall comes from a near-zero slip (a singular row)."""

REENTRY_SLIP = 1e-6
"""A stick beam that starts slipping is seeded with a slip of ``REENTRY_SLIP`` times the
largest slip, along ``-f_i``: small enough not to disturb the others, nonzero so that
its direction (the Jacobian term) is defined."""


def polish_disc(C, coupled, scalar, glim, vec, total, f0, stick0, max_outer: int = POLISH_MAX_OUTER,
                max_newton: int = POLISH_MAX_NEWTON):
    """Exact stick/slip sets for the disc problem, from an interior-point start.

    Scalar problem: the active-set LCP method warm-started on the SOCP's sets.
    Vector problem: Newton's method on the stick/slip equations with the sets fixed,
    unknowns ``f_S`` (stick forces), ``theta_L`` (slip force angles,
    ``f_i = g_i (cos, sin) theta_i``) and the shift s::

        u_i - s = 0                      (i stick)
        (s - u_i) x d_i = 0              (i slip: slip parallel to the friction force)
        sum f = Q                        (total force given)

    then the sets are corrected (stick cells with |f_i| > g_i start slipping; slip
    cells whose slip opposes the force, ``(s - u_i) . d_i < 0``, re-stick) until the
    KKT conditions hold.

    Parameters
    ----------
    C : ndarray, shape (N, N) or (2N, 2N)
        Dense compliance, m/N (``coupled``: the (2N, 2N) form, ordering [x.., y..]).
    coupled, scalar : bool
        The problem shape (see :func:`~singletrack.models.contact.tangential.solve_tangential`).
    glim : ndarray, shape (N,)
        Limits ``mu fz_i``, N.
    vec : ndarray, shape (2,)
        Total force Q (N, ``total``) or the shift (m).
    total : bool
    f0 : ndarray, shape (N, 2)
        Interior-point forces, N.
    stick0 : ndarray of bool, shape (N,)
        Initial stick set.
    max_outer, max_newton : int
        Set corrections, and Newton steps per set.

    Returns
    -------
    (f (N, 2), stick (N,), shift (2,), kkt) or None
        None when not certified; ``kkt`` is the largest violation relative to the
        displacement scale (dimensionless).
    """
    n = len(glim)
    if scalar:
        Cs = C[:n, :n] if coupled else C
        sgn0 = np.where(stick0, 0.0, np.sign(f0[:, 0]))
        fx, sh, _, ok = active_set_scalar(Cs, glim, vec[0], total, S0=stick0, sgn0=sgn0)
        if not ok:
            return None
        u = Cs @ fx
        st = np.abs(fx) < glim
        scale = max(np.abs(u).max(), abs(sh), _TINY)
        kkt = float(np.abs(u[st] - sh).max() / scale) if st.any() else 0.0
        return (np.column_stack([fx, np.zeros(n)]), st,
                np.array([sh, 0.0 if total else vec[1]]), kkt)
    Cf = C if coupled else np.kron(np.eye(2), C)
    S = np.asarray(stick0, bool).copy()
    f = np.asarray(f0, float).copy()
    s = np.asarray(vec, float).copy() if not total else None
    if total:
        u0 = Cf @ np.concatenate([f[:, 0], f[:, 1]])
        s = np.array([u0[:n][S].mean(), u0[n:][S].mean()]) if S.any() else np.zeros(2)
    for _ in range(max_outer):
        si, li = np.nonzero(S)[0], np.nonzero(~S)[0]
        theta = np.arctan2(f[li, 1], f[li, 0])
        f[li] = glim[li, None] * np.column_stack([np.cos(theta), np.sin(theta)])
        ns, nl = len(si), len(li)
        ok = False
        for _k in range(max_newton):
            fv = np.concatenate([f[:, 0], f[:, 1]])
            uv = Cf @ fv
            ux, uy = uv[:n], uv[n:]
            d = np.column_stack([np.cos(theta), np.sin(theta)])
            tt = np.column_stack([-d[:, 1], d[:, 0]])
            vx, vy = s[0] - ux[li], s[1] - uy[li]
            R = np.concatenate([ux[si] - s[0], uy[si] - s[1], vx * d[:, 1] - vy * d[:, 0],
                                [fv[:n].sum() - vec[0], fv[n:].sum() - vec[1]] if total else []])
            scale = max(np.abs(uv).max(), np.abs(s).max(), _TINY)
            if np.abs(R).max() <= POLISH_RTOL * scale:
                ok = True
                break
            # d u / d x: columns of Cf for f_S, combinations for theta_L
            cols = [Cf[:, si], Cf[:, n + si], Cf[:, li] * (glim[li] * tt[:, 0]) + Cf[:, n + li] * (glim[li] * tt[:, 1])]
            Ju = np.hstack(cols)  # (2N, 2 ns + nl)
            nv = 2 * ns + nl + (2 if total else 0)
            J = np.zeros((len(R), nv))
            J[:ns, :2 * ns + nl] = Ju[si]
            J[ns:2 * ns, :2 * ns + nl] = Ju[n + si]
            J[2 * ns:2 * ns + nl, :2 * ns + nl] = -(d[:, 1, None] * Ju[li] - d[:, 0, None] * Ju[n + li])
            J[2 * ns + np.arange(nl), 2 * ns + np.arange(nl)] += vx * d[:, 0] + vy * d[:, 1]
            if total:
                J[:ns, -2] = -1.0
                J[ns:2 * ns, -1] = -1.0
                J[2 * ns:2 * ns + nl, -2] = d[:, 1]
                J[2 * ns:2 * ns + nl, -1] = -d[:, 0]
                J[-2, :ns] = 1.0
                J[-1, ns:2 * ns] = 1.0
                J[-2, 2 * ns:2 * ns + nl] = glim[li] * tt[:, 0]
                J[-1, 2 * ns:2 * ns + nl] = glim[li] * tt[:, 1]
            try:
                dx = np.linalg.solve(J, -R)
            except np.linalg.LinAlgError:
                return None
            f[si, 0] += dx[:ns]
            f[si, 1] += dx[ns:2 * ns]
            theta = theta + dx[2 * ns:2 * ns + nl]
            f[li] = glim[li, None] * np.column_stack([np.cos(theta), np.sin(theta)])
            if total:
                s = s + dx[-2:]
        fn = np.linalg.norm(f, axis=1)
        enter = S & (fn > glim * (1 + POLISH_RTOL))
        nu_l = vx * d[:, 0] + vy * d[:, 1]  # slip along the force: >= 0
        back = np.zeros(n, bool)
        back[li] = nu_l < -POLISH_RTOL * scale
        if not ok and not enter.any() and not back.any():
            # Newton stalled: a slip cell with vanishing slip (a singular row); re-stick the smallest
            if nl == 0:
                return None
            back[li[np.argmin(np.abs(nu_l))]] = True
        if ok and not enter.any() and not back.any():
            kkt = max(np.abs(R).max() / scale, max((fn[S] - glim[S]).max(), 0.0) / glim.max() if S.any() else 0.0)
            return f, S.copy(), s.copy(), float(kkt)
        S = (S & ~enter) | back
    return None


def polish_network_disc(K, gv, glim, w0, stick0, max_outer: int = NET_POLISH_MAX_OUTER,
                        max_newton: int = NET_POLISH_MAX_NEWTON):
    """Newton refinement of the disc network solution on a fixed stick set, with set updates.

    On the slip set L the optimality condition is
    ``R_i(w) = (K w - g)_i + glim_i w_i/|w_i| = 0``, with Jacobian
    ``K_LL + diag(glim_i/|w_i| (I - n_i n_i^T))``, n_i = w_i/|w_i|; stick beams keep
    w_i = 0.  After convergence the stick beams are checked for ``|f_i| <= glim_i``
    (violators join L, starting to slip along -f_i) and slip beams whose slip
    collapses to zero rejoin S.

    Parameters
    ----------
    K : sparse, shape (2N, 2N)
        Network stiffness, N/m, ordering [x.., y..].
    gv : ndarray, shape (2N,)
        Applied loads, N, same ordering.
    glim : ndarray, shape (N,)
        Limits ``mu fz_i``, N.
    w0 : ndarray, shape (N, 2)
        Interior-point tip slips, m.
    stick0 : ndarray of bool, shape (N,)
        Initial stick set.
    max_outer, max_newton : int
        Set corrections, and Newton steps per set.

    Returns
    -------
    (w (N, 2), stick (N,), kkt)
        When the KKT conditions hold to `NET_KKT_RTOL` relative to max mu fz_i;
        else ``(None, None, nan)``.
    """
    import scipy.sparse.linalg as spla

    n = len(glim)
    K = sp.csr_matrix(K)
    scale = glim.max()
    S = stick0.copy()
    w = w0.copy()
    w[S] = 0.0
    wmax = max(np.linalg.norm(w0, axis=1).max(), _TINY)

    def residual(wc, L):
        fv = K @ np.concatenate([wc[:, 0], wc[:, 1]]) - gv
        f = np.column_stack([fv[:n], fv[n:]])
        nr = np.linalg.norm(wc[L], axis=1)
        R = f[L] + glim[L, None] * wc[L] / np.where(nr > 0, nr, np.inf)[:, None]
        return f, R, nr

    for _ in range(max_outer):
        L = ~S
        li = np.nonzero(L)[0]
        m = len(li)
        if m == 0:
            f, _, _ = residual(w, L)
            viol = np.linalg.norm(f, axis=1) - glim
            if viol.max() <= NET_KKT_RTOL * scale:
                return w, S.copy(), float(max(viol.max(), 0.0) / scale)
            S = S & ~(viol > NET_KKT_RTOL * scale)
            continue
        idx = np.concatenate([li, li + n])
        KLL = K[idx][:, idx].tocsc()
        f, R, nr = residual(w, L)
        res = np.abs(R).max() / scale
        for _k in range(max_newton):
            if res <= NET_NEWTON_RTOL:
                break
            nv = w[L] / nr[:, None]
            cf = glim[L] / nr
            ar = np.arange(m)
            D = sp.csc_matrix((np.concatenate([cf * (1 - nv[:, 0] ** 2), cf * (1 - nv[:, 1] ** 2),
                                               -cf * nv[:, 0] * nv[:, 1], -cf * nv[:, 0] * nv[:, 1]]),
                               (np.concatenate([ar, ar + m, ar, ar + m]), np.concatenate([ar, ar + m, ar + m, ar]))),
                              shape=(2 * m, 2 * m))
            try:
                dw = spla.spsolve((KLL + D).tocsc(), -np.concatenate([R[:, 0], R[:, 1]]))
            except Exception:  # noqa: BLE001
                return None, None, float("nan")
            dw = np.column_stack([dw[:m], dw[m:]])
            alpha, accepted = 1.0, False
            while alpha > MIN_STEP:
                wt = w.copy()
                wt[L] = w[L] + alpha * dw
                ft, Rt, nrt = residual(wt, L)
                rt = np.abs(Rt).max() / scale
                if np.all(nrt > 0) and rt < (1 - ARMIJO * alpha) * res:
                    w, f, R, nr, res, accepted = wt, ft, Rt, nrt, rt, True
                    break
                alpha *= 0.5
            if not accepted:
                break
        fS = np.linalg.norm(f[S], axis=1) - glim[S] if S.any() else np.zeros(0)
        viol = np.zeros(n)
        viol[S] = fS
        enter = viol > NET_KKT_RTOL * scale
        collapse = np.zeros(n, bool)
        collapse[li] = nr <= COLLAPSE_RTOL * wmax
        if res <= NET_KKT_RTOL and not enter.any() and not collapse.any():
            kkt = max(res, max(fS.max(), 0.0) / scale if len(fS) else 0.0)
            return w, S.copy(), float(kkt)
        if not enter.any() and not collapse.any():
            # Newton stalled: release the beams with the smallest slip
            collapse[li[nr <= np.quantile(nr, RELEASE_QUANTILE)]] = True
        for i in np.nonzero(enter)[0]:
            w[i] = -REENTRY_SLIP * wmax * f[i] / np.linalg.norm(f[i])
        S = (S & ~enter) | collapse
        w[S] = 0.0
    return None, None, float("nan")
