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
the disc) and ``"disc"`` (exact, a second-order cone).

Solvers.  Network form, disc: a semismooth Newton method (default; exact sets,
KKT-certified), or Clarabel (direct sparse call, or via cvxpy) followed by a
Newton polish that makes the stick/slip sets exact.  Compliance form: OSQP and
other qpsolvers backends (box/pyramid), the LCP by active set or projected
Gauss-Seidel, projected conjugate gradients (``method="cg"``, Polonsky-Keer
type, with the FFT operator :class:`~singletrack.models.contact.cg.GridCompliance`
on regular grids), and the disc by cvxpy + Clarabel or by ``cg`` seeding, both
with the Newton polish.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import Enum
from typing import Literal

import numpy as np
import scipy.sparse as sp

from singletrack.errors import ConfigError, ModelError
from singletrack.models.contact.cg import GridCompliance, cerruti_rectangle, pk_cg_box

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
    kkt_residual : float
        For "cg": the KKT violation relative to the displacement scale (dimensionless);
        NaN where not computed.
    """

    f: np.ndarray
    stick: np.ndarray
    shift: np.ndarray
    u: np.ndarray
    status: ContactStatus
    iterations: int
    solve_time: float
    method: str
    kkt_residual: float = float("nan")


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
    kkt_residual : float
        KKT violation of the polished disc solution relative to max mu fz_i
        (dimensionless); NaN when the solution was not certified.
    """

    w: np.ndarray
    f: np.ndarray
    stick: np.ndarray
    status: ContactStatus
    iterations: int
    solve_time: float
    method: str
    kkt_residual: float = float("nan")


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
    method: Literal["qp", "socp", "lcp", "pgs", "cg"] = "qp",
    cone: Cone = "box",
    solver: str = "osqp",
    n_facets: int = 8,
    tol: float = 1e-10,
    max_iter: int = 20000,
    scalar: bool | None = None,
    polish: bool = True,
) -> TangentialSolution:
    """Solve Kalker's tangential problem for a compliance matrix.

    Parameters
    ----------
    C : array, shape (N, N) or (2N, 2N), or GridCompliance
        Compliance, m/N. (N, N): the same scalar compliance acts on x and y,
        uncoupled (the nu != 0 Cerruti coupling neglected). (2N, 2N): ordering
        ``[x_1..x_N, y_1..y_N]``. A :class:`~singletrack.models.contact.cg.GridCompliance`
        (FFT operator, scalar) is used as is by ``method="cg"`` and formed densely otherwise.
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
        Gauss-Seidel (outer Newton step on the shift when Q is prescribed);
        "cg": projected conjugate gradients (Polonsky-Keer type,
        :func:`~singletrack.models.contact.cg.pk_cg_box`), exact slip bounds, one
        compliance product per iteration (FFT with a GridCompliance).
        "lcp"/"pgs" use the box friction set (x and y separate unless C is (2N, 2N));
        "cg" the box, or with ``cone="disc"`` the exact disc (the box solution seeds
        the Newton polish described under ``polish``; dense O(N^3) per Newton step).
    scalar : bool, optional
        With an (N, N) C and ``scalar=True`` only the x problem is solved
        (y forces zero); default: True iff Q/shift have zero y component.

    polish : bool
        ``method="socp"``: make the stick/slip sets exact from the interior-point
        start (active-set LCP for the scalar problem, Newton on the stick/slip
        equations with set corrections for the disc); ``kkt_residual`` then reports
        the certified KKT violation.  Without it (or if it fails) cells are stick
        when ``|f_i| < (1 - 1e-5) mu fz_i``.

    Returns
    -------
    TangentialSolution
        Never raises on a failed solve; the status says what happened.
    """
    t0 = time.perf_counter()
    if isinstance(C, GridCompliance):
        if method != "cg":
            C = C.toarray()
    else:
        C = np.asarray(C, dtype=float)
    if len(C.shape) != 2 or C.shape[0] != C.shape[1]:
        raise ModelError(f"C has shape {C.shape}; expected square (N, N) or (2N, 2N)")
    if (Q is None) == (shift is None):
        raise ConfigError("give exactly one of Q (total force, N) and shift (rigid shift, m)")
    if method not in ("qp", "socp", "lcp", "pgs", "cg"):
        raise ConfigError(f"method={method!r}: accepted 'qp', 'socp', 'lcp', 'pgs', 'cg'")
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

    if method == "cg":
        return _solve_cg(C, coupled, scalar, glim, vec, Q is not None, cone, tol, max_iter, t0)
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
    kkt = float("nan")
    if method == "socp" and polish:
        # seed the sets generously (the interior point stays ~1e-4 inside the bounds);
        # the set corrections of the polish move the marginal cells
        seed = mag < glim * (1 - 1e-3)
        pol = _polish_disc(C, coupled, scalar, glim, vec, Q is not None, f, seed)
        if pol is not None:
            f, stick, shift_v, kkt = pol
            u = _apply_C(C, f, coupled, scalar)
    status = ContactStatus.OPTIMAL if ok else ContactStatus.MAX_ITER
    return TangentialSolution(f, stick, shift_v, u, status, it, time.perf_counter() - t0, method, kkt)


def _polish_disc(C, coupled, scalar, glim, vec, total, f0, stick0, max_outer: int = 40, max_newton: int = 30):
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
    KKT conditions hold.  Returns (f, stick, shift, kkt) or None if not certified;
    ``kkt`` is the largest violation relative to the displacement scale.
    """
    n = len(glim)
    if scalar:
        Cs = C[:n, :n] if coupled else C
        sgn0 = np.where(stick0, 0.0, np.sign(f0[:, 0]))
        fx, sh, _, ok = _active_set_scalar(Cs, glim, vec[0], total, S0=stick0, sgn0=sgn0)
        if not ok:
            return None
        u = Cs @ fx
        st = np.abs(fx) < glim
        scale = max(np.abs(u).max(), abs(sh), 1e-300)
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
            scale = max(np.abs(uv).max(), np.abs(s).max(), 1e-300)
            if np.abs(R).max() <= 1e-12 * scale:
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
        enter = S & (fn > glim * (1 + 1e-12))
        nu_l = vx * d[:, 0] + vy * d[:, 1]  # slip along the force: >= 0
        back = np.zeros(n, bool)
        back[li] = nu_l < -1e-12 * scale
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


def _solve_cg(C, coupled, scalar, glim, vec, total, cone, tol, max_iter, t0):
    """``method="cg"``: :func:`pk_cg_box` on the scalar, uncoupled or coupled box problem;
    ``cone="disc"``: the box solution seeds the exact disc polish (:func:`_polish_disc`)."""
    if cone not in ("box", "disc"):
        raise ConfigError(f"method='cg' solves the box or disc friction set; cone={cone!r} is not available")
    if cone == "disc" and not scalar:
        box = _solve_cg(C, coupled, scalar, glim, vec, total, "box", tol, max_iter, t0)
        Cd = C.toarray() if isinstance(C, GridCompliance) else C
        pol = _polish_disc(Cd, coupled, scalar, glim, vec, total, box.f, box.stick)
        if pol is None:
            n = len(glim)
            return TangentialSolution(np.full((n, 2), np.nan), np.zeros(n, bool), np.full(2, np.nan),
                                      np.full((n, 2), np.nan), ContactStatus.MAX_ITER, box.iterations,
                                      time.perf_counter() - t0, "cg")
        f, stick, sh, kkt = pol
        return TangentialSolution(f, stick, sh, _apply_C(Cd, f, coupled, scalar), ContactStatus.OPTIMAL,
                                  box.iterations, time.perf_counter() - t0, "cg", kkt)
    n = len(glim)
    if coupled:
        def mv(v):
            return C @ v
        groups = np.repeat([0, 1], n)
        gg = np.concatenate([glim, glim])
        pieces = [(np.arange(2 * n), mv, groups, gg, vec)]
    elif scalar:
        pieces = [(np.arange(n), _matvec_of(C), None, glim, vec[:1])]
    else:
        mv = _matvec_of(C)
        pieces = [(np.arange(n), mv, None, glim, vec[:1]), (np.arange(n, 2 * n), mv, None, glim, vec[1:])]
    fv = np.zeros(2 * n)
    sh = np.zeros(2)
    it, ok, kkt = 0, True, 0.0
    k0 = 0
    for ix, mv, groups, gg, val in pieces:
        if not total and scalar is False and not coupled and val[0] == 0.0:
            k0 += 1  # zero shift in this direction: f = 0 exactly
            continue
        r = pk_cg_box(mv, gg, groups=groups, Q=val if total else None, shift=None if total else val,
                      tol=tol, max_iter=max_iter)
        fv[ix] = r.f
        sh[k0:k0 + len(r.shift)] = r.shift
        k0 += len(r.shift)
        it += r.iterations
        ok = ok and r.converged
        kkt = max(kkt, r.kkt_residual)
    if scalar:
        sh[1] = 0.0 if total else vec[1]
    f = np.column_stack([fv[:n], fv[n:]])
    u = _apply_C(C, f, coupled, scalar)
    # slip cells sit exactly on the bound after the projection: classify exactly
    stick = np.max(np.abs(f), axis=1) < glim
    status = ContactStatus.OPTIMAL if ok else ContactStatus.MAX_ITER
    return TangentialSolution(f, stick, sh, u, status, it, time.perf_counter() - t0, "cg", float(kkt))


def _matvec_of(C):
    if isinstance(C, GridCompliance):
        return C.matvec
    return lambda v: C @ v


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


def _active_set_scalar(C, glim, val, total, max_iter=200, S0=None, sgn0=None):
    """Active-set (pivoting) solution of the scalar LCP, Kalker's stick-set iteration.

    Slip cells carry ``f_i = g_i sgn_i``; stick cells solve ``C_SS f_S = s - C_SL f_L``
    with ``sum f = Q`` (or s given).  Cells move stick -> slip when ``|f_i| > g_i`` and
    slip -> stick when the slip ``s - u_i`` opposes ``sgn_i``.  Finite for the LCP of
    a P-matrix (the compliance is SPD); ``max_iter`` guards cycling.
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
    polish: bool = True,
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
        qpsolvers; "socp": the exact disc (see ``solver``).
    solver : str
        "qp": the qpsolvers backend (OSQP default). "socp": ``"ssn"`` (default; the
        default value "osqp" means the same) is the semismooth Newton method of
        :func:`_ssn_network`, exact and KKT-certified, falling back to Clarabel if
        it does not converge; ``"clarabel"``: Clarabel called directly on the
        sparse epigraph form, then polished; ``"cvxpy"``: cvxpy + Clarabel.
    slip_tol : float, optional
        A beam is stuck when ``||w_i|| <= slip_tol`` (m); default 1e-4 x the
        largest slip, or 1e-12 m.
    polish : bool
        ``method="socp"`` only: refine the interior-point solution by Newton's
        method on its stick/slip set and certify it by the KKT conditions
        (stick: ``w_i = 0``, ``|f_i| <= mu fz_i``; slip: ``f_i = -mu fz_i w_i/|w_i|``).
        When certified, ``stick`` is exact and ``kkt_residual`` is the largest
        violation relative to max mu fz_i; otherwise the interior-point
        classification (``slip_tol``) is kept and ``kkt_residual`` is NaN.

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
    kkt = float("nan")
    if method == "socp" and solver not in ("osqp", "ssn", "clarabel", "cvxpy"):
        raise ConfigError(f"solver={solver!r} with method='socp': accepted 'ssn' (default), 'clarabel', 'cvxpy'")
    ssn = None
    if method == "socp" and solver in ("osqp", "ssn"):
        ssn = _ssn_network(K, gv, glim)
    if ssn is not None:
        w, it, kkt = ssn
        ok = True
        wv = np.concatenate([w[:, 0], w[:, 1]])
        fv = K @ wv - gv
        return NetworkSolution(w, np.column_stack([fv[:n], fv[n:]]), np.linalg.norm(w, axis=1) == 0.0,
                               ContactStatus.OPTIMAL, it, time.perf_counter() - t0, "socp", kkt)
    if method == "socp" and solver != "cvxpy":
        # with the Newton polish the interior point only has to find the sets
        res = _clarabel_network(K, gv, glim, max(tol, 1e-6) if polish else tol)
        if res is None:
            return _net_fail(n, t0, method)
        w, it, ok = res
    elif method == "socp":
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
    wn = np.linalg.norm(w, axis=1)
    st = slip_tol if slip_tol is not None else max(1e-12, 1e-4 * wn.max())
    stick = wn <= st
    if method == "socp" and polish:
        pw, pstick, pkkt = _polish_network_disc(K, gv, glim, w, stick)
        if pw is not None:
            w, stick, kkt = pw, pstick, pkkt
    wv = np.concatenate([w[:, 0], w[:, 1]])
    fv = K @ wv - gv
    f = np.column_stack([fv[:n], fv[n:]])
    return NetworkSolution(w, f, stick, ContactStatus.OPTIMAL if ok else ContactStatus.MAX_ITER, it,
                           time.perf_counter() - t0, method, kkt)


def _ssn_network(K, gv, glim, max_iter: int = 80):
    """Semismooth Newton method for the disc network problem (exact stick/slip sets).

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
    ``(w (N, 2), iterations, kkt)`` once the KKT conditions hold to 1e-12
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
    scale = max(glim.max(), 1e-300)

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
        if slip_res <= 1e-12 and not np.any(w[:n][~act]) and not np.any(w[n:][~act]):
            W = np.column_stack([w[:n], w[n:]])
            fS = np.hypot(f[:n], f[n:])[~act] - glim[~act]
            stuck_ok = fS.max() / scale if len(fS) else 0.0
            if np.all(np.linalg.norm(W[act], axis=1) > 0) and stuck_ok <= 1e-12:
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
            if np.sqrt((st[5] ** 2 + st[6] ** 2).sum()) < (1 - 1e-4 * alpha) * r0 or alpha < 1e-4:
                break
            alpha *= 0.5
        w = w + alpha * dw
        f, vx, vy, nv, act, Rx, Ry = st
    return None


def _clarabel_network(K, gv, glim, tol):
    """Clarabel on ``min 1/2 w'Kw - g'w + glim't  s.t. ||w_i|| <= t_i`` (sparse, no modelling layer).

    Returns (w (N, 2), iterations, optimal) or None on failure.
    """
    import clarabel

    n = len(glim)
    # scale to O(1): w = sw * w_hat with sw = max glim / max diag K, cost / (max glim * sw)
    gs = max(glim.max(), 1e-300)
    kd = max(abs(K.diagonal()).max(), 1e-300)
    sw = gs / kd
    P = sp.block_diag([sp.triu(K) / kd, sp.csc_matrix((n, n))], format="csc")
    q = np.concatenate([-gv / gs, glim / gs])
    idx = np.arange(n)
    # cone i: s = (t_i, w_xi, w_yi) = b - A z with b = 0, in SOC(3)
    rows = np.concatenate([3 * idx, 3 * idx + 1, 3 * idx + 2])
    cols = np.concatenate([2 * n + idx, idx, n + idx])
    A = sp.csc_matrix((-np.ones(3 * n), (rows, cols)), shape=(3 * n, 3 * n))
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = tol
    try:
        sol = clarabel.DefaultSolver(P, q, A, np.zeros(3 * n), [clarabel.SecondOrderConeT(3)] * n, st).solve()
    except Exception:  # noqa: BLE001 - a failed solve is a status, not an exception
        return None
    z = np.asarray(sol.x, dtype=float)
    name = str(sol.status)
    if z.shape != (3 * n,) or not np.all(np.isfinite(z)) or "Solved" not in name:
        return None
    return np.column_stack([z[:n], z[n:2 * n]]) * sw, int(sol.iterations), name == "Solved"


def _polish_network_disc(K, gv, glim, w0, stick0, max_outer: int = 12, max_newton: int = 40):
    """Newton refinement of the disc network solution on a fixed stick set, with set updates.

    On the slip set L the optimality condition is
    ``R_i(w) = (K w - g)_i + glim_i w_i/|w_i| = 0``, with Jacobian
    ``K_LL + diag(glim_i/|w_i| (I - n_i n_i^T))``, n_i = w_i/|w_i|; stick beams keep
    w_i = 0.  After convergence the stick beams are checked for ``|f_i| <= glim_i``
    (violators join L, starting to slip along -f_i) and slip beams whose slip
    collapses to zero rejoin S.  Returns (w, stick, kkt) when the KKT conditions
    hold to 1e-10 relative, else (None, None, nan).
    """
    import scipy.sparse.linalg as spla

    n = len(glim)
    K = sp.csr_matrix(K)
    scale = glim.max()
    S = stick0.copy()
    w = w0.copy()
    w[S] = 0.0
    wmax = max(np.linalg.norm(w0, axis=1).max(), 1e-300)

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
            if viol.max() <= 1e-10 * scale:
                return w, S.copy(), float(max(viol.max(), 0.0) / scale)
            S = S & ~(viol > 1e-10 * scale)
            continue
        idx = np.concatenate([li, li + n])
        KLL = K[idx][:, idx].tocsc()
        f, R, nr = residual(w, L)
        res = np.abs(R).max() / scale
        for _k in range(max_newton):
            if res <= 1e-12:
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
            while alpha > 1e-6:
                wt = w.copy()
                wt[L] = w[L] + alpha * dw
                ft, Rt, nrt = residual(wt, L)
                rt = np.abs(Rt).max() / scale
                if np.all(nrt > 0) and rt < (1 - 1e-4 * alpha) * res:
                    w, f, R, nr, res, accepted = wt, ft, Rt, nrt, rt, True
                    break
                alpha *= 0.5
            if not accepted:
                break
        fS = np.linalg.norm(f[S], axis=1) - glim[S] if S.any() else np.zeros(0)
        viol = np.zeros(n)
        viol[S] = fS
        enter = viol > 1e-10 * scale
        collapse = np.zeros(n, bool)
        collapse[li] = nr <= 1e-9 * wmax
        if res <= 1e-10 and not enter.any() and not collapse.any():
            kkt = max(res, max(fS.max(), 0.0) / scale if len(fS) else 0.0)
            return w, S.copy(), float(kkt)
        if not enter.any() and not collapse.any():
            # Newton stalled: release the beams with the smallest slip
            collapse[li[nr <= np.quantile(nr, 0.02)]] = True
        for i in np.nonzero(enter)[0]:
            w[i] = -1e-6 * wmax * f[i] / np.linalg.norm(f[i])
        S = (S & ~enter) | collapse
        w[S] = 0.0
    return None, None, float("nan")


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
    return cerruti_rectangle(dx, dy, hw[None, :, 0], hw[None, :, 1], G, nu)
