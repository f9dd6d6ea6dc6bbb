"""The five solve paths of the tangential (compliance-form) contact problem.

Each path takes a validated :class:`TangentialProblem` and the
:class:`~singletrack.models.contact.tangential.TangentialOptions` and returns a
:class:`PathResult`; :data:`TANGENTIAL_METHODS` maps the ``method`` names to them:

``"qp"``
    qpsolvers (``options.solver``, OSQP by default) on the box or pyramid set.
``"socp"``
    The exact disc by cvxpy + Clarabel, then the Newton polish of
    :func:`~singletrack.models.contact.polish.polish_disc`.
``"lcp"``
    The LCP by Kalker's active-set (stick-set) iteration, box set.
``"pgs"``
    The LCP by projected Gauss-Seidel, box set.
``"cg"``
    Projected conjugate gradients (:func:`~singletrack.models.contact.cg.pk_cg_box`),
    box set, or the disc with the box solution seeding the Newton polish; one
    compliance product per iteration (FFT with a GridCompliance).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from singletrack._optional import require
from singletrack.errors import ConfigError, ModelError
from singletrack.models.contact.backends import Backend, BackendRegistry, solve_qp
from singletrack.models.contact.cg import pk_cg_box
from singletrack.models.contact.friction_sets import cellwise_rows, friction_polygon, gauge, polygon_facets
from singletrack.models.contact.halfspace import GridCompliance
from singletrack.models.contact.lcp import active_set_scalar, pgs_scalar
from singletrack.models.contact.polish import polish_disc
from singletrack.status import SolveStatus

if TYPE_CHECKING:
    from singletrack.models.contact.tangential import TangentialOptions

__all__ = ["STICK_RTOL", "STICK_RTOL_IP", "STICK_ATOL", "POLISH_SEED_RTOL", "SHIFT_STICK_RTOL", "PSD_RTOL",
           "TangentialProblem", "PathResult", "TANGENTIAL_METHODS", "apply_compliance"]

STICK_RTOL = 1e-8
"""Stick classification of the QP and LCP paths: ``gauge(f_i) < (1 - STICK_RTOL) mu fz_i``.
Active-set solvers (OSQP with polishing, the pivoting LCP, PGS) put slip cells on
their bound to rounding or to the solver tolerance (1e-10), so 1e-8 separates the
slip cells from stick cells that carry almost the limit."""

STICK_RTOL_IP = 1e-5
"""Stick classification of an interior-point solution (``method="socp"`` without a
certified polish): interior points approach a bound only to about sqrt(tol)
relative, so slip cells sit ~1e-5 inside their disc."""

STICK_ATOL = 1e-15
"""Absolute part of the stick test, N: a cell with zero normal load (limit 0)
carries no force and is not counted as stick."""

POLISH_SEED_RTOL = 1e-3
"""Stick set that seeds the disc polish: ``|f_i| < (1 - POLISH_SEED_RTOL) mu fz_i``.
Generous on purpose, since the interior point stays ~1e-4 inside the bounds; the set
corrections of the polish move the marginal cells."""

SHIFT_STICK_RTOL = 1e-4
"""Cells clearly in stick, ``|f_i| < (1 - SHIFT_STICK_RTOL) mu fz_i``, whose mean
displacement gives the shift (KKT: ``u_i = shift`` there), more accurate than the
solver's multiplier of ``sum f = Q``."""

PSD_RTOL = 1e-10
"""A compliance is rejected as not positive semidefinite when its smallest eigenvalue
is below ``-PSD_RTOL`` times the largest: rounding of a dense symmetric eigensolver."""


@dataclass(frozen=True)
class TangentialProblem:
    """A validated tangential problem (built by ``solve_tangential``).

    Attributes
    ----------
    C : ndarray, shape (N, N) or (2N, 2N), or GridCompliance
        Compliance, m/N (a GridCompliance only for ``method="cg"``).
    glim : ndarray, shape (N,)
        Cell limits ``mu fz_i``, N.
    vec : ndarray, shape (2,)
        Total force Q (N) when ``total``, else the rigid shift (m).
    total : bool
        The total force is prescribed (its multiplier is the shift).
    coupled : bool
        C is (2N, 2N), ordering [x_1..x_N, y_1..y_N].
    scalar : bool
        Only the x problem is solved (y forces zero).
    cone : {"box", "pyramid", "disc"}
        The friction set in effect (``"disc"`` for ``method="socp"``).
    """

    C: object
    glim: np.ndarray
    vec: np.ndarray
    total: bool
    coupled: bool
    scalar: bool
    cone: str

    @property
    def n(self) -> int:
        """Number of cells N."""
        return len(self.glim)


@dataclass(frozen=True)
class PathResult:
    """What a solve path returns; ``solve_tangential`` adds ``u``, the time and the method.

    Attributes
    ----------
    f : ndarray, shape (N, 2), or None
        Forces, N; None when the path found none.
    stick : ndarray of bool, shape (N,), or None
    shift : ndarray, shape (2,)
        Rigid shift, m.
    iterations : int
    status : SolveStatus
    message : str
    kkt_residual : float
        Certified KKT violation (dimensionless), NaN where not computed.
    u : ndarray, shape (N, 2), optional
        Displacements, m, when the path formed them with another operator than ``C``.
    """

    f: np.ndarray | None
    stick: np.ndarray | None
    shift: np.ndarray
    iterations: int
    status: SolveStatus
    message: str = ""
    kkt_residual: float = float("nan")
    u: np.ndarray | None = None


def apply_compliance(C, f: np.ndarray, coupled: bool) -> np.ndarray:
    """Displacements ``u = C f``, shape (N, 2), m, for forces f of shape (N, 2) (N)."""
    if coupled:
        uu = C @ np.concatenate([f[:, 0], f[:, 1]])
        n = len(f)
        return np.column_stack([uu[:n], uu[n:]])
    return np.column_stack([C @ f[:, 0], C @ f[:, 1]])


def _matvec_of(C):
    if isinstance(C, GridCompliance):
        return C.matvec
    return lambda v: C @ v


def _failed(p: TangentialProblem, iterations: int, message: str,
            status: SolveStatus = SolveStatus.SOLVER_ERROR) -> PathResult:
    return PathResult(None, None, np.full(2, np.nan), iterations, status, message)


def _finish(p: TangentialProblem, o: TangentialOptions, f, shift, iterations: int, ok: bool,
            rtol: float, name: str) -> tuple[PathResult, np.ndarray | None]:
    """Classify the cells of a solved path; also returns the set gauge of each cell (N)."""
    if f is None or not np.all(np.isfinite(f)):
        return _failed(p, iterations, f"{name}: no finite solution"), None
    mag = gauge(f, "disc" if p.scalar else p.cone, o.n_facets)
    stick = mag < p.glim * (1 - rtol) - STICK_ATOL
    status = SolveStatus.OPTIMAL if ok else SolveStatus.MAX_ITERATIONS
    message = f"{name}: optimal" if ok else f"{name}: stopped before the tolerance (iteration limit or inaccurate)"
    return PathResult(f, stick, np.asarray(shift, float), iterations, status, message), mag


def _shift_from_stick(u, f, glim, fallback):
    """Mean of u over clear stick cells (KKT: u_i = shift there), else the multiplier."""
    stick = np.abs(f) < glim * (1 - SHIFT_STICK_RTOL)
    return float(np.mean(u[stick])) if np.any(stick) else fallback


def _psd_factor(C):
    """L with L L^T = sym(C) (eigen factor; C is SPD for a compliance)."""
    Cs = 0.5 * (C + C.T)
    w, V = np.linalg.eigh(Cs)
    if w.min() < -PSD_RTOL * w.max():
        raise ModelError(f"compliance is not positive semidefinite (min eigenvalue {w.min():.3e})")
    return V * np.sqrt(np.clip(w, 0, None))


# --------------------------------------------------------------------------- qp
def _qp_scalar(C, glim, val, total, solver, tol):
    n = len(glim)
    P = sp.csc_matrix(C) if not isinstance(C, np.ndarray) else C
    q = np.zeros(n) if total else -val * np.ones(n)
    A = np.ones((1, n)) if total else None
    b = np.array([val]) if total else None
    sol = solve_qp(P, q, None, None, A, b, -glim, glim, solver, tol)
    if sol.x is None:
        return None, np.nan, 0, False
    if total:
        # the multiplier sign convention of qpsolvers (L = obj + y^T (A x - b)) -> shift = -y
        fx = sol.x
        lam = _shift_from_stick(C @ fx, fx, glim, -float(sol.y[0]))
        return fx, lam, int(sol.extras.get("info").iter) if solver == "osqp" else 0, True
    return sol.x, val, 0, True


def _qp_path(p: TangentialProblem, o: TangentialOptions) -> PathResult:
    n, vec = p.n, p.vec
    if p.scalar:
        fx, lam, it, ok = _qp_scalar(p.C, p.glim, vec[0], p.total, o.solver, o.tol)
        f = None if fx is None else np.column_stack([fx, np.zeros(n)])
        return _finish(p, o, f, [lam, 0.0 if p.total else vec[1]], it, ok, STICK_RTOL, f"qp ({o.solver})")[0]
    Cfull = p.C if p.coupled else np.kron(np.eye(2), p.C)
    Af = polygon_facets(friction_polygon(p.cone, o.n_facets))
    G = cellwise_rows(Af, n)
    h = np.tile(p.glim, len(Af))
    q = np.zeros(2 * n) if p.total else -np.concatenate([np.full(n, vec[0]), np.full(n, vec[1])])
    A = np.vstack([np.concatenate([np.ones(n), np.zeros(n)]), np.concatenate([np.zeros(n), np.ones(n)])])
    sol = solve_qp(sp.csc_matrix(Cfull), q, G, h, A if p.total else None, vec if p.total else None,
                   None, None, o.solver, o.tol)
    if sol.x is None:
        return _failed(p, 0, f"qp ({o.solver}): no solution")
    f = np.column_stack([sol.x[:n], sol.x[n:]])
    shift = -np.asarray(sol.y).reshape(2) if p.total else vec
    return _finish(p, o, f, shift, 0, True, STICK_RTOL, f"qp ({o.solver})")[0]


# --------------------------------------------------------------------------- socp
def _socp(C, coupled, glim, vec, total, tol, scalar=False):
    """cvxpy + Clarabel on the disc problem; returns (f, shift, iterations, optimal)."""
    cp = require("cvxpy", "the tangential contact method 'socp'")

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


def _socp_path(p: TangentialProblem, o: TangentialOptions) -> PathResult:
    vec = p.vec
    if p.scalar:
        fx, lam, it, ok = _socp(p.C, False, p.glim, np.array([vec[0], 0.0]), p.total, o.tol, scalar=True)
        f = None if fx is None else np.column_stack([fx, np.zeros(p.n)])
        shift = [lam, 0.0 if p.total else vec[1]]
    else:
        f, shift, it, ok = _socp(p.C, p.coupled, p.glim, vec, p.total, o.tol)
    res, mag = _finish(p, o, f, shift, it, ok, STICK_RTOL_IP, "socp (cvxpy + Clarabel)")
    if res.f is None or not o.polish:
        return res
    seed = mag < p.glim * (1 - POLISH_SEED_RTOL)
    pol = polish_disc(p.C, p.coupled, p.scalar, p.glim, vec, p.total, res.f, seed)
    if pol is None:
        return dataclasses.replace(res, message=res.message + "; polish not certified (interior-point sets kept)")
    f, stick, shift, kkt = pol
    return dataclasses.replace(res, f=f, stick=stick, shift=shift, kkt_residual=kkt,
                               message=res.message + f"; polished, KKT residual {kkt:.2g}")


# --------------------------------------------------------------------------- lcp, pgs
def _lcp_like(p: TangentialProblem, o: TangentialOptions, name: str, scalar_solve) -> PathResult:
    """The box LCP, x and y separately; ``scalar_solve(C, glim, val, total)`` solves one direction."""
    vec = p.vec
    if p.scalar:
        fx, lam, it, ok = scalar_solve(p.C, p.glim, vec[0], p.total)
        f = np.column_stack([fx, np.zeros(p.n)])
        return _finish(p, o, f, [lam, 0.0 if p.total else vec[1]], it, ok, STICK_RTOL, name)[0]
    if p.coupled:
        raise ConfigError(f"method={name!r} takes an (N, N) compliance (uncoupled x/y)")
    if p.cone == "disc" or p.cone == "pyramid":
        raise ConfigError(f"method={name!r} with an (N, N) C and 2-D load: use cone='box' (x and y decouple)")
    fx, sx, itx, okx = scalar_solve(p.C, p.glim, vec[0], p.total)
    fy, sy, ity, oky = scalar_solve(p.C, p.glim, vec[1], p.total)
    return _finish(p, o, np.column_stack([fx, fy]), np.array([sx, sy]), itx + ity, okx and oky, STICK_RTOL, name)[0]


def _lcp_path(p: TangentialProblem, o: TangentialOptions) -> PathResult:
    return _lcp_like(p, o, "lcp", active_set_scalar)


def _pgs_path(p: TangentialProblem, o: TangentialOptions) -> PathResult:
    return _lcp_like(p, o, "pgs", lambda C, glim, val, total: pgs_scalar(C, glim, val, total, o.tol, o.max_iter))


# --------------------------------------------------------------------------- cg
def _cg_path(p: TangentialProblem, o: TangentialOptions) -> PathResult:
    """:func:`pk_cg_box` on the scalar, uncoupled or coupled box problem;
    ``cone="disc"``: the box solution seeds the exact disc polish (:func:`polish_disc`)."""
    if p.cone not in ("box", "disc"):
        raise ConfigError(f"method='cg' solves the box or disc friction set; cone={p.cone!r} is not available")
    C, n, vec, glim = p.C, p.n, p.vec, p.glim
    if p.cone == "disc" and not p.scalar:
        box = _cg_path(dataclasses.replace(p, cone="box"), o)
        Cd = C.toarray() if isinstance(C, GridCompliance) else C
        pol = polish_disc(Cd, p.coupled, p.scalar, glim, vec, p.total, box.f, box.stick)
        if pol is None:
            return _failed(p, box.iterations, "cg: disc polish from the box solution not certified",
                           SolveStatus.MAX_ITERATIONS)
        f, stick, sh, kkt = pol
        return PathResult(f, stick, sh, box.iterations, SolveStatus.OPTIMAL,
                          f"cg (box) + disc polish, KKT residual {kkt:.2g}", kkt,
                          u=apply_compliance(Cd, f, p.coupled))
    if p.coupled:
        def mv(v):
            return C @ v
        pieces = [(np.arange(2 * n), mv, np.repeat([0, 1], n), np.concatenate([glim, glim]), vec)]
    elif p.scalar:
        pieces = [(np.arange(n), _matvec_of(C), None, glim, vec[:1])]
    else:
        mv = _matvec_of(C)
        pieces = [(np.arange(n), mv, None, glim, vec[:1]), (np.arange(n, 2 * n), mv, None, glim, vec[1:])]
    fv = np.zeros(2 * n)
    sh = np.zeros(2)
    it, kkt, status, message = 0, 0.0, SolveStatus.OPTIMAL, "cg: KKT conditions hold"
    k0 = 0
    for ix, mv, groups, gg, val in pieces:
        if not p.total and not p.scalar and not p.coupled and val[0] == 0.0:
            k0 += 1  # zero shift in this direction: f = 0 exactly
            continue
        r = pk_cg_box(mv, gg, groups=groups, Q=val if p.total else None, shift=None if p.total else val,
                      tol=o.tol, max_iter=o.max_iter)
        fv[ix] = r.f
        sh[k0:k0 + len(r.shift)] = r.shift
        k0 += len(r.shift)
        it += r.iterations
        if not r.converged and status is SolveStatus.OPTIMAL:
            status, message = r.status, f"cg: {r.message}"
        kkt = max(kkt, r.kkt_residual)
    if p.scalar:
        sh[1] = 0.0 if p.total else vec[1]
    f = np.column_stack([fv[:n], fv[n:]])
    # slip cells sit exactly on the bound after the projection: classify exactly
    stick = np.max(np.abs(f), axis=1) < glim
    return PathResult(f, stick, sh, it, status, message, float(kkt))


TANGENTIAL_METHODS = BackendRegistry("TangentialOptions.method", {
    "qp": Backend("qp", _qp_path, ("qpsolvers",), "",
                  "qpsolvers (OSQP default) on the box or pyramid set"),
    "socp": Backend("socp", _socp_path, ("cvxpy", "clarabel"), "convex",
                    "exact disc, cvxpy + Clarabel, Newton polish of the stick/slip sets"),
    "lcp": Backend("lcp", _lcp_path, (), "", "box LCP by Kalker's active-set iteration"),
    "pgs": Backend("pgs", _pgs_path, (), "", "box LCP by projected Gauss-Seidel"),
    "cg": Backend("cg", _cg_path, (), "", "projected conjugate gradients (Polonsky-Keer), box or disc + polish"),
})
"""``method`` name -> solve path of :func:`~singletrack.models.contact.tangential.solve_tangential`."""
