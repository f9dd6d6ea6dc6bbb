"""Tangential stick-slip contact as a convex program (Kalker), its LCP form, and
the Boussinesq-Cerruti half-space compliance.

Two problem shapes are solved here.

1. **Compliance form** (:func:`solve_tangential`), Kalker's minimum
   complementary energy for cells with tangential forces ``f_i`` (N), normal
   loads ``fz_i`` and a compliance ``C`` (m/N) mapping forces to surface
   displacements ``u = C f``::

       min_f  1/2 f^T C f - shift^T sum_i f_i     s.t.  |f_i| <= mu fz_i      (shift given)
       min_f  1/2 f^T C f                          s.t.  |f_i| <= mu fz_i,
                                                         sum_i f_i = Q        (total force given)

   In the second form the multiplier of ``sum f = Q`` is the rigid shift.
   KKT: in stick cells ``u_i = shift``; in slip cells ``|f_i| = mu fz_i`` and
   ``shift - u_i`` is parallel to ``f_i``.  These are the stick/slip conditions.

2. **Network form** (:func:`solve_network`), the primal of the beam-spring model
   of Sec. 4.3 (stiffness ``K`` singular, no ground compliance)::

       min_w  1/2 w^T K w - g^T w + sum_i mu fz_i ||w_i||_*

   with ``w`` the tip slip of each beam, ``g`` the applied loads, ``||.||_*`` the
   support function of the friction set (disc: Euclidean norm; polygon: max over
   its vertices).  The friction force is ``f = K w - g`` and equilibrium (4.9)
   ``f + g - K w = 0`` holds identically, so ``sum f = -sum g`` to rounding.

Friction sets: ``"box"`` (|f_x|, |f_y| <= mu fz, the square that circumscribes
the disc), ``"pyramid"`` (regular polygon with ``n_facets`` sides inscribed in
the disc) and ``"disc"`` (exact, a second-order cone, via cvxpy + Clarabel).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import Enum
from typing import Literal

import numpy as np
import scipy.sparse as sp

from singletrack.errors import ConfigError, ModelError

__all__ = [
    "ContactStatus",
    "TangentialSolution",
    "NetworkSolution",
    "solve_tangential",
    "solve_network",
    "halfspace_compliance",
    "friction_polygon",
]

Cone = Literal["box", "pyramid", "disc"]


class ContactStatus(Enum):
    """Outcome of a contact solve."""

    OPTIMAL = "optimal"
    FULL_SLIP = "full slip"  # load >= mu * Fz: every cell slides, f = mu fz along the load
    MAX_ITER = "max_iter"
    SOLVER_FAILED = "solver_failed"


@dataclass(frozen=True)
class TangentialSolution:
    """Result of :func:`solve_tangential`.

    Attributes
    ----------
    f : ndarray, shape (N, 2)
        Tangential cell forces, N.
    stick : ndarray of bool, shape (N,)
        True where ``|f_i| < mu fz_i`` (within ``tol``).
    shift : ndarray, shape (2,)
        Rigid shift, m (given, or the multiplier of ``sum f = Q``).
    u : ndarray, shape (N, 2)
        Elastic surface displacement ``C f``, m.
    status : ContactStatus
    iterations : int
    solve_time : float
        Wall time, s.
    method : str
    """

    f: np.ndarray
    stick: np.ndarray
    shift: np.ndarray
    u: np.ndarray
    status: ContactStatus
    iterations: int
    solve_time: float
    method: str


@dataclass(frozen=True)
class NetworkSolution:
    """Result of :func:`solve_network`.

    Attributes
    ----------
    w : ndarray, shape (N, 2)
        Tip slip displacement of each beam, m.
    f : ndarray, shape (N, 2)
        Friction force on each beam, N (``K w - g``).
    stick : ndarray of bool, shape (N,)
    status : ContactStatus
    iterations : int
    solve_time : float
    method : str
    """

    w: np.ndarray
    f: np.ndarray
    stick: np.ndarray
    status: ContactStatus
    iterations: int
    solve_time: float
    method: str


def friction_polygon(cone: str, n_facets: int = 8) -> np.ndarray:
    """Vertices ``v_k`` (shape (m, 2)) of the unit friction polygon.

    ``"box"``: (+-1, +-1); ``"pyramid"``: ``n_facets`` points on the unit circle.
    The support function of the set is ``max_k v_k . w``.
    """
    if cone == "box":
        return np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    if cone == "pyramid":
        if int(n_facets) < 3:
            raise ConfigError(f"n_facets={n_facets!r}: a friction pyramid needs >= 3 facets")
        a = 2.0 * np.pi * np.arange(int(n_facets)) / int(n_facets)
        return np.column_stack([np.cos(a), np.sin(a)])
    raise ConfigError(f"cone={cone!r}: polygonal cones are 'box' or 'pyramid'")


def _check_common(fz, mu, n):
    fz = np.asarray(fz, dtype=float).reshape(-1)
    if fz.shape != (n,):
        raise ModelError(f"fz has shape {fz.shape}; expected ({n},) to match the matrix")
    if not np.all(np.isfinite(fz)) or np.any(fz < 0):
        raise ModelError("fz must be finite and >= 0 (normal forces, N)")
    if not np.isfinite(mu) or mu <= 0:
        raise ConfigError(f"mu={mu!r}: friction coefficient must be > 0")
    return fz


def _full_slip_forces(g_lim: np.ndarray, direction: np.ndarray) -> np.ndarray:
    d = np.asarray(direction, dtype=float)
    nrm = np.linalg.norm(d)
    d = d / nrm if nrm > 0 else np.array([1.0, 0.0])
    return g_lim[:, None] * d[None, :]


# --------------------------------------------------------------------------- compliance form
def solve_tangential(
    C,
    fz,
    mu: float,
    Q=None,
    shift=None,
    method: Literal["qp", "socp", "lcp", "pgs"] = "qp",
    cone: Cone = "box",
    solver: str = "osqp",
    n_facets: int = 8,
    tol: float = 1e-10,
    max_iter: int = 20000,
    scalar: bool | None = None,
) -> TangentialSolution:
    """Solve Kalker's tangential problem for a compliance matrix.

    Parameters
    ----------
    C : array, shape (N, N) or (2N, 2N)
        Compliance, m/N. (N, N): the same scalar compliance acts on x and y,
        uncoupled (the nu != 0 Cerruti coupling neglected). (2N, 2N): ordering
        ``[x_1..x_N, y_1..y_N]``.
    fz : array, shape (N,)
        Normal cell forces, N.
    mu : float
        Friction coefficient.
    Q : array, shape (2,), optional
        Prescribed total tangential force, N.  Exactly one of Q and shift.
    shift : array, shape (2,), optional
        Prescribed rigid shift, m.
    method : {"qp", "socp", "lcp"}
        "qp": qpsolvers (``solver``, OSQP default) with ``cone`` "box"/"pyramid";
        "socp": exact disc by cvxpy + Clarabel; "lcp": the LCP by an active-set
        pivoting method (Kalker's stick-set iteration); "pgs": the LCP by projected
        Gauss-Seidel (outer Newton step on the shift when Q is prescribed).
        "lcp"/"pgs" treat x and y separately (box friction set).
    scalar : bool, optional
        With an (N, N) C and ``scalar=True`` only the x problem is solved
        (y forces zero); default: True iff Q/shift have zero y component.

    Returns
    -------
    TangentialSolution
        Never raises on a failed solve; the status says what happened.
    """
    t0 = time.perf_counter()
    C = np.asarray(C, dtype=float)
    if C.ndim != 2 or C.shape[0] != C.shape[1]:
        raise ModelError(f"C has shape {C.shape}; expected square (N, N) or (2N, 2N)")
    if (Q is None) == (shift is None):
        raise ConfigError("give exactly one of Q (total force, N) and shift (rigid shift, m)")
    if method not in ("qp", "socp", "lcp", "pgs"):
        raise ConfigError(f"method={method!r}: accepted 'qp', 'socp', 'lcp', 'pgs'")
    if cone not in ("box", "pyramid", "disc"):
        raise ConfigError(f"cone={cone!r}: accepted 'box', 'pyramid', 'disc'")
    vec = np.asarray(Q if Q is not None else shift, dtype=float).reshape(-1)
    if vec.shape != (2,):
        raise ModelError(f"Q/shift has shape {vec.shape}; expected (2,)")
    n_c = C.shape[0]
    coupled = False
    if scalar is None:
        scalar = vec[1] == 0.0 and n_c == len(np.asarray(fz).reshape(-1))
    if len(np.asarray(fz).reshape(-1)) * 2 == n_c:
        coupled, scalar = True, False
    n = n_c // 2 if coupled else n_c
    fz = _check_common(fz, mu, n)
    glim = mu * fz
    if method == "socp":
        cone = "disc"
    if method == "qp" and cone == "disc":
        raise ConfigError("cone='disc' needs method='socp' (a QP solver takes polygonal cones only)")

    # Full slip: the load is at or beyond what friction can carry (disc or polygon).
    if Q is not None:
        verts = None if cone == "disc" or scalar else friction_polygon(cone, n_facets)
        if scalar:
            cap = abs(vec[0]) >= glim.sum() * (1 - 1e-14)
        elif verts is None:
            cap = np.linalg.norm(vec) >= glim.sum() * (1 - 1e-14)
        else:
            A = _polygon_facets(verts)
            cap = np.max(A @ vec) >= glim.sum() * (1 - 1e-14)
        if cap:
            d = vec if not scalar else np.array([vec[0], 0.0])
            if cone != "disc" and not scalar:
                # along the sliding direction, scaled back into the polygon
                fdir = _full_slip_forces(glim, d)
                s = np.max(_polygon_facets(friction_polygon(cone, n_facets)) @ (d / np.linalg.norm(d)))
                fdir = fdir / max(s, 1.0)
            else:
                fdir = _full_slip_forces(glim, d)
            Cf = _apply_C(C, fdir, coupled, scalar)
            return TangentialSolution(fdir, np.zeros(n, bool), np.full(2, np.nan), Cf,
                                      ContactStatus.FULL_SLIP, 0, time.perf_counter() - t0, method)

    if scalar:
        res = _solve_scalar(C if not coupled else C[:n, :n], glim, vec[0], Q is not None,
                            method, solver, tol, max_iter)
        fx, lam, it, ok = res
        f = np.column_stack([fx, np.zeros(n)])
        shift_v = np.array([lam, 0.0 if Q is not None else vec[1]])
    else:
        f, shift_v, it, ok = _solve_vector(C, coupled, glim, vec, Q is not None, method, cone,
                                           solver, n_facets, tol, max_iter)
    u = _apply_C(C, f, coupled, scalar)
    if f is None or not np.all(np.isfinite(f)):
        f = np.full((n, 2), np.nan)
        return TangentialSolution(f, np.zeros(n, bool), np.full(2, np.nan), np.full((n, 2), np.nan),
                                  ContactStatus.SOLVER_FAILED, it, time.perf_counter() - t0, method)
    mag = np.linalg.norm(f, axis=1) if cone == "disc" or scalar else np.max(
        np.abs(f), axis=1) if cone == "box" else np.max(
        _polygon_facets(friction_polygon(cone, n_facets)) @ f.T, axis=0)
    # interior-point solvers approach the bound only to ~sqrt(tol): classify with 1e-5
    stick = mag < glim * (1 - (1e-5 if method == "socp" else 1e-8)) - 1e-15
    status = ContactStatus.OPTIMAL if ok else ContactStatus.MAX_ITER
    return TangentialSolution(f, stick, shift_v, u, status, it, time.perf_counter() - t0, method)


def _polygon_facets(verts: np.ndarray) -> np.ndarray:
    """Facet normals a_k (rows) with {f: a_k f <= 1} the polygon of unit vertices ``verts``."""
    m = len(verts)
    A = []
    for k in range(m):
        p, q = verts[k], verts[(k + 1) % m]
        nvec = np.array([q[1] - p[1], p[0] - q[0]])
        nvec = nvec / (nvec @ p)  # a . p = 1 on the facet
        A.append(nvec)
    return np.array(A)


def _apply_C(C, f, coupled, scalar):
    if coupled:
        uu = C @ np.concatenate([f[:, 0], f[:, 1]])
        n = len(f)
        return np.column_stack([uu[:n], uu[n:]])
    return np.column_stack([C @ f[:, 0], C @ f[:, 1]])


def _qp(P, q, G, h, A, b, lb, ub, solver, tol):
    import qpsolvers

    kw = {}
    if solver == "osqp":
        kw = dict(eps_abs=tol, eps_rel=tol, max_iter=200000, polishing=True, verbose=False)
    elif solver == "clarabel":
        kw = dict(tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol, verbose=False)
    elif solver == "highs":
        kw = dict(dual_feasibility_tolerance=tol, primal_feasibility_tolerance=tol)
    if solver not in qpsolvers.available_solvers:
        raise ConfigError(f"solver={solver!r}: installed QP solvers are {qpsolvers.available_solvers}")
    prob = qpsolvers.Problem(P, q, G, h, A, b, lb, ub)
    sol = qpsolvers.solve_problem(prob, solver=solver, **kw)
    return sol


def _active_set_scalar(C, glim, val, total, max_iter=200):
    """Active-set (pivoting) solution of the scalar LCP, Kalker's stick-set iteration.

    Slip cells carry ``f_i = g_i sgn_i``; stick cells solve ``C_SS f_S = s - C_SL f_L``
    with ``sum f = Q`` (or s given).  Cells move stick -> slip when ``|f_i| > g_i`` and
    slip -> stick when the slip ``s - u_i`` opposes ``sgn_i``.  Finite for the LCP of
    a P-matrix (the compliance is SPD); ``max_iter`` guards cycling.
    """
    n = len(glim)
    S = np.ones(n, bool)
    sgn = np.zeros(n)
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


def _solve_scalar(C, glim, val, total, method, solver, tol, max_iter):
    n = len(glim)
    if method == "lcp":
        return _active_set_scalar(C, glim, val, total)
    if method == "pgs":
        return _pgs_scalar(C, glim, val, total, tol, max_iter)
    if method == "socp":
        return _socp(C, False, glim, np.array([val, 0.0]), total, tol, scalar=True)
    P = sp.csc_matrix(C) if not isinstance(C, np.ndarray) else C
    q = np.zeros(n) if total else -val * np.ones(n)
    A = np.ones((1, n)) if total else None
    b = np.array([val]) if total else None
    sol = _qp(P, q, None, None, A, b, -glim, glim, solver, tol)
    if sol.x is None:
        return None, np.nan, 0, False
    lam = -float(sol.y[0]) if total else val
    if total:
        # the multiplier sign convention of qpsolvers (L = obj + y^T (A x - b)) -> shift = -y
        fx = sol.x
        lam = _shift_from_stick(C @ fx, fx, glim, -float(sol.y[0]))
        return fx, lam, int(sol.extras.get("info").iter) if solver == "osqp" else 0, True
    return sol.x, lam, 0, True


def _shift_from_stick(u, f, glim, fallback):
    """Mean of u over clear stick cells (KKT: u_i = shift there), else the multiplier."""
    stick = np.abs(f) < glim * (1 - 1e-4)
    return float(np.mean(u[stick])) if np.any(stick) else fallback


def _pgs_scalar(C, glim, val, total, tol, max_iter):
    """Projected Gauss-Seidel on the LCP of the scalar problem.

    For a fixed shift s: (C f)_i - s + nu_i sign(f_i) = 0, |f_i| <= g_i, a box-LCP,
    solved by f_i <- clip(f_i - ((C f)_i - s)/C_ii, -g_i, g_i).  With a total force
    Q the shift is updated by Newton: dQ/ds = 1^T C_SS^{-1} 1 on the stick set S
    (Sigma f(s) is piecewise linear and nondecreasing in s).
    """
    n = len(glim)
    d = np.diag(C).copy()
    f = np.zeros(n)
    u = np.zeros(n)
    s = val if not total else 0.0
    it_total = 0
    for outer in range(60 if total else 1):
        for it in range(max_iter):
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
            if delta <= tol * max(1.0, glim.max()):
                break
        if not total:
            return f, s, it_total, delta <= tol * max(1.0, glim.max())
        r = val - f.sum()
        if abs(r) <= 1e-12 * max(1.0, abs(val)):
            return f, s, it_total, True
        S = np.abs(f) < glim * (1 - 1e-12)
        if not np.any(S):
            return f, s, it_total, False
        slope = np.linalg.solve(C[np.ix_(S, S)], np.ones(S.sum())).sum()
        s += r / slope
    return f, s, it_total, False


def _socp(C, coupled, glim, vec, total, tol, scalar=False):
    import cvxpy as cp

    n = len(glim)
    if scalar:
        fx = cp.Variable(n)
        L = _psd_factor(C)
        obj = 0.5 * cp.sum_squares(L.T @ fx)
        cons = [cp.abs(fx) <= glim]
        if total:
            cons.append(cp.sum(fx) == vec[0])
        else:
            obj = obj - vec[0] * cp.sum(fx)
        prob = cp.Problem(cp.Minimize(obj), cons)
        try:
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol)
        except Exception:  # noqa: BLE001 - any solver failure is a status, not an exception
            return None, np.nan, 0, False
        if fx.value is None:
            return None, np.nan, 0, False
        f = np.asarray(fx.value)
        lam = _shift_from_stick(C @ f, f, glim, float(-cons[-1].dual_value) if total else vec[0])
        return f, (lam if total else vec[0]), int(prob.solver_stats.num_iters or 0), prob.status == "optimal"
    F = cp.Variable((n, 2))
    Cfull = C if coupled else np.kron(np.eye(2), C)
    L = _psd_factor(Cfull)
    fv = cp.hstack([F[:, 0], F[:, 1]])
    obj = 0.5 * cp.sum_squares(L.T @ fv)
    cons = [cp.norm(F, 2, axis=1) <= glim]
    if total:
        cons.append(cp.sum(F, axis=0) == vec)
    else:
        obj = obj - vec @ cp.sum(F, axis=0)
    prob = cp.Problem(cp.Minimize(obj), cons)
    try:
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol)
    except Exception:  # noqa: BLE001
        return None, np.full(2, np.nan), 0, False
    if F.value is None:
        return None, np.full(2, np.nan), 0, False
    f = np.asarray(F.value)
    shift_v = -np.asarray(cons[-1].dual_value).reshape(2) if total else vec
    return f, shift_v, int(prob.solver_stats.num_iters or 0), prob.status == "optimal"


def _psd_factor(C):
    """L with L L^T = sym(C) (eigen factor; C is SPD for a compliance)."""
    Cs = 0.5 * (C + C.T)
    w, V = np.linalg.eigh(Cs)
    if w.min() < -1e-10 * w.max():
        raise ModelError(f"compliance is not positive semidefinite (min eigenvalue {w.min():.3e})")
    return V * np.sqrt(np.clip(w, 0, None))


def _solve_vector(C, coupled, glim, vec, total, method, cone, solver, n_facets, tol, max_iter):
    n = len(glim)
    if method == "socp":
        return _socp(C, coupled, glim, vec, total, tol)
    if method in ("lcp", "pgs"):
        if coupled:
            raise ConfigError("method='lcp' takes an (N, N) compliance (uncoupled x/y)")
        if cone == "disc" or cone == "pyramid":
            raise ConfigError("method='lcp' with an (N, N) C and 2-D load: use cone='box' (x and y decouple)")
        fx, sx, itx, okx = _solve_scalar(C, glim, vec[0], total, method, solver, tol, max_iter)
        fy, sy, ity, oky = _solve_scalar(C, glim, vec[1], total, method, solver, tol, max_iter)
        return np.column_stack([fx, fy]), np.array([sx, sy]), itx + ity, okx and oky
    Cfull = C if coupled else np.kron(np.eye(2), C)
    verts = friction_polygon(cone, n_facets)
    Af = _polygon_facets(verts)  # (m, 2)
    rows = []
    for k in range(len(Af)):
        rows.append(sp.hstack([sp.diags(np.full(n, Af[k, 0])), sp.diags(np.full(n, Af[k, 1]))]))
    G = sp.vstack(rows).tocsc()
    h = np.tile(glim, len(Af))
    q = np.zeros(2 * n) if total else -np.concatenate([np.full(n, vec[0]), np.full(n, vec[1])])
    A = np.vstack([np.concatenate([np.ones(n), np.zeros(n)]), np.concatenate([np.zeros(n), np.ones(n)])])
    sol = _qp(sp.csc_matrix(Cfull), q, G, h, A if total else None, vec if total else None,
              None, None, solver, tol)
    if sol.x is None:
        return None, np.full(2, np.nan), 0, False
    f = np.column_stack([sol.x[:n], sol.x[n:]])
    shift_v = -np.asarray(sol.y).reshape(2) if total else vec
    return f, shift_v, 0, True


# --------------------------------------------------------------------------- network form
def solve_network(
    K,
    g,
    fz,
    mu: float,
    method: Literal["qp", "socp"] = "qp",
    cone: Cone = "box",
    solver: str = "osqp",
    n_facets: int = 8,
    tol: float = 1e-10,
    slip_tol: float | None = None,
) -> NetworkSolution:
    """Solve the primal network problem ``min 1/2 w'Kw - g'w + sum mu fz_i ||w_i||_*``.

    Parameters
    ----------
    K : sparse or dense, shape (2N, 2N)
        Network stiffness, N/m, ordering ``[x_1..x_N, y_1..y_N]``. PSD.
    g : array, shape (N, 2)
        Applied loads on the beam tips, N (in (4.9): f_b + s f_dP).
    fz : array, shape (N,)
        Normal force of each beam, N.
    mu : float
    method : {"qp", "socp"}
        "qp": epigraph QP of the polygonal cone (``"box"`` or ``"pyramid"``) in
        qpsolvers; "socp": the exact disc in cvxpy + Clarabel.
    slip_tol : float, optional
        A beam is stuck when ``||w_i|| <= slip_tol`` (m); default 1e-4 x the
        largest slip, or 1e-12 m.

    Returns
    -------
    NetworkSolution
        Status FULL_SLIP when ``||sum g|| >= sum mu fz`` (no equilibrium; f is then
        ``mu fz`` opposite the net load), never an exception for a failed solve.
    """
    t0 = time.perf_counter()
    g = np.asarray(g, dtype=float)
    if g.ndim != 2 or g.shape[1] != 2:
        raise ModelError(f"g has shape {g.shape}; expected (N, 2)")
    n = len(g)
    K = sp.csc_matrix(K)
    if K.shape != (2 * n, 2 * n):
        raise ModelError(f"K has shape {K.shape}; expected ({2 * n}, {2 * n})")
    fz = _check_common(fz, mu, n)
    glim = mu * fz
    if method not in ("qp", "socp"):
        raise ConfigError(f"method={method!r}: accepted 'qp', 'socp'")
    if method == "socp":
        cone = "disc"
    if method == "qp" and cone not in ("box", "pyramid"):
        raise ConfigError(f"cone={cone!r} with method='qp': accepted 'box', 'pyramid'")
    G_tot = g.sum(axis=0)
    singular = abs(K.diagonal()).min() == 0.0 or _has_translation_nullspace(K, n)
    if singular and np.linalg.norm(G_tot) >= glim.sum() * (1 - 1e-14):
        f = _full_slip_forces(glim, -G_tot)
        return NetworkSolution(np.full((n, 2), np.inf), f, np.zeros(n, bool), ContactStatus.FULL_SLIP,
                               0, time.perf_counter() - t0, method)
    gv = np.concatenate([g[:, 0], g[:, 1]])
    it = 0
    if method == "socp":
        import cvxpy as cp

        W = cp.Variable((n, 2))
        wv = cp.hstack([W[:, 0], W[:, 1]])
        obj = 0.5 * cp.quad_form(wv, cp.psd_wrap(K)) - gv @ wv + glim @ cp.norm(W, 2, axis=1)
        prob = cp.Problem(cp.Minimize(obj))
        try:
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol)
        except Exception:  # noqa: BLE001
            return _net_fail(n, t0, method)
        if W.value is None or prob.status not in ("optimal", "optimal_inaccurate"):
            return _net_fail(n, t0, method)
        w = np.asarray(W.value)
        it = int(prob.solver_stats.num_iters or 0)
        ok = prob.status == "optimal"
    else:
        verts = friction_polygon(cone, n_facets)
        m = len(verts)
        # variables z = [w (2N), t (N)]; t_i >= v_k . w_i ; cost sum glim_i t_i
        P = sp.block_diag([K, sp.csc_matrix((n, n))]).tocsc()
        q = np.concatenate([-gv, glim])
        rows = []
        for k in range(m):
            rows.append(sp.hstack([sp.diags(np.full(n, verts[k, 0])), sp.diags(np.full(n, verts[k, 1])),
                                   -sp.eye(n)]))
        Gm = sp.vstack(rows).tocsc()
        hm = np.zeros(m * n)
        try:
            sol = _qp(P, q, Gm, hm, None, None, None, None, solver, tol)
        except ConfigError:
            raise
        except Exception:  # noqa: BLE001
            return _net_fail(n, t0, method)
        if sol.x is None or not np.all(np.isfinite(sol.x)):
            return _net_fail(n, t0, method)
        w = np.column_stack([sol.x[:n], sol.x[n:2 * n]])
        ok = True
        if solver == "osqp" and sol.extras.get("info") is not None:
            it = int(sol.extras["info"].iter)
    wv = np.concatenate([w[:, 0], w[:, 1]])
    fv = K @ wv - gv
    f = np.column_stack([fv[:n], fv[n:]])
    wn = np.linalg.norm(w, axis=1)
    st = slip_tol if slip_tol is not None else max(1e-12, 1e-4 * wn.max())
    stick = wn <= st
    return NetworkSolution(w, f, stick, ContactStatus.OPTIMAL if ok else ContactStatus.MAX_ITER, it,
                           time.perf_counter() - t0, method)


def _net_fail(n, t0, method):
    nan = np.full((n, 2), np.nan)
    return NetworkSolution(nan, nan, np.zeros(n, bool), ContactStatus.SOLVER_FAILED, 0,
                           time.perf_counter() - t0, method)


def _has_translation_nullspace(K, n):
    ex = np.concatenate([np.ones(n), np.zeros(n)])
    ey = np.concatenate([np.zeros(n), np.ones(n)])
    scale = abs(K).sum() + 1e-300
    return np.abs(K @ ex).sum() < 1e-12 * scale and np.abs(K @ ey).sum() < 1e-12 * scale


def _edge_factor(K):
    """B with B^T B = K for cvxpy (sparse Cholesky-free: dense eigen factor of K)."""
    Kd = K.toarray()
    w, V = np.linalg.eigh(0.5 * (Kd + Kd.T))
    return (V * np.sqrt(np.clip(w, 0, None))).T


# --------------------------------------------------------------------------- half-space
def halfspace_compliance(centers, half_widths, G: float, nu: float) -> np.ndarray:
    """Tangential influence coefficients of uniformly loaded rectangles on a half-space.

    ``C[i, j]`` is the x-displacement at the centre of cell i (m) per unit x-force
    (N) spread uniformly over rectangle j: Cerruti's point-force solution (Johnson,
    Contact Mechanics, eq. 3.86a at z = 0)::

        u_x = (1 + nu)/(2 pi E) Q [ 2(1 - nu)/r + 2 nu x^2 / r^3 ]
            = Q/(4 pi G) [ 2(1 - nu)/r + 2 nu x^2/r^3 ]

    integrated in closed form over the rectangle (Love 1929 type expressions).

    Parameters
    ----------
    centers : array, shape (N, 2)
        Cell centres, m.
    half_widths : array, shape (2,) or (N, 2)
        Half side lengths (a, b) of each rectangle, m.
    G : float
        Shear modulus, Pa.
    nu : float
        Poisson's ratio, in [0, 0.5].

    Returns
    -------
    ndarray, shape (N, N)
        Compliance for the x problem (the y problem is the same with x and y swapped;
        for square cells on a symmetric grid it is the transpose-symmetric analogue).
    """
    c = np.asarray(centers, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2:
        raise ModelError(f"centers has shape {c.shape}; expected (N, 2)")
    hw = np.broadcast_to(np.asarray(half_widths, dtype=float), c.shape)
    if np.any(hw <= 0):
        raise ModelError("half_widths must be > 0")
    if not (G > 0):
        raise ConfigError(f"G={G!r}: shear modulus must be > 0")
    if not (0.0 <= nu <= 0.5):
        raise ConfigError(f"nu={nu!r}: Poisson's ratio must be in [0, 0.5]")
    dx = c[:, None, 0] - c[None, :, 0]
    dy = c[:, None, 1] - c[None, :, 1]
    a = hw[None, :, 0]
    b = hw[None, :, 1]

    def I1(x, y):  # F with d2F/dxdy = 1/r:  x ln(y + r) + y ln(x + r)
        r = np.sqrt(x * x + y * y)
        return _xlog(x, y, r) + _xlog(y, x, r)

    def I2(x, y):  # F with d2F/dxdy = x^2/r^3:  y ln(x + r)  (since d/dy, d/dx of it = x^2/r^3)
        r = np.sqrt(x * x + y * y)
        return _xlog(y, x, r)

    def rect(F):
        return (F(dx + a, dy + b) - F(dx - a, dy + b) - F(dx + a, dy - b) + F(dx - a, dy - b))

    area = 4.0 * a * b
    J1 = rect(I1) / area
    J2 = rect(I2) / area
    return (2.0 * (1.0 - nu) * J1 + 2.0 * nu * J2) / (4.0 * np.pi * G)


def _xlog(x, y, r):
    """x * ln(y + r), with the limit 0 at x = 0 and a stable form for y < 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        # ln(y + r) = asinh(y/|x|) + ln|x| ; use asinh for stability when y << 0
        ax = np.abs(x)
        val = np.where(ax > 0, x * (np.arcsinh(y / np.where(ax > 0, ax, 1.0)) + np.log(np.where(ax > 0, ax, 1.0))), 0.0)
    return val
