"""The network form of stick-slip contact: the primal of the beam-spring model (Sec. 4.3).

With ``w`` the tip slip of each beam (m, shape (N, 2)), ``K`` the network stiffness
(N/m, singular: no ground compliance), ``g`` the applied loads (N) and the cell
limits ``mu fz_i`` (N)::

    min_w  1/2 w^T K w - g^T w + sum_i mu fz_i ||w_i||_*

``||.||_*`` is the support function of the friction set (disc: the Euclidean norm;
polygon: the max over its vertices).  The friction force is ``f = K w - g`` and
equilibrium (4.9) ``f + g - K w = 0`` holds identically, so ``sum f = -sum g`` to
rounding.  KKT: a stuck beam has ``w_i = 0`` and ``f_i`` in its set; a slipping
beam has ``f_i`` on the boundary, opposite ``w_i`` (maximum dissipation).

Solve paths (:data:`NETWORK_METHODS`, and for the disc :data:`NETWORK_SOCP_SOLVERS`):
``method="qp"`` is the epigraph QP of the box or pyramid in qpsolvers;
``method="socp"`` the exact disc, by the semismooth Newton method
(:func:`~singletrack.models.contact.ssn.ssn_network`, default, KKT-certified), by
Clarabel called directly on the sparse epigraph form, or by cvxpy + Clarabel; the
interior-point answers are then polished
(:func:`~singletrack.models.contact.polish.polish_network_disc`).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp

from singletrack._optional import require
from singletrack._validate import instance_of, integer, one_of, positive
from singletrack.errors import ConfigError, ModelError
from singletrack.models.contact.backends import DEFAULT_TOL, Backend, BackendRegistry, merge_options, solve_qp
from singletrack.models.contact.friction_sets import (
    CONES,
    FULL_SLIP_RTOL,
    POLYGONAL_CONES,
    Cone,
    cellwise_rows,
    friction_limits,
    friction_polygon,
    full_slip_forces,
)
from singletrack.models.contact.polish import polish_network_disc
from singletrack.models.contact.report import ContactReport
from singletrack.models.contact.ssn import ssn_network
from singletrack.status import SolveStatus

__all__ = ["NetworkOptions", "NetworkSolution", "solve_network", "NETWORK_METHODS", "NETWORK_SOCP_SOLVERS",
           "SLIP_RTOL", "SLIP_ATOL", "IP_TOL_POLISHED", "NULLSPACE_RTOL"]

_TINY = 1e-300
"""Floor of a scale (an unloaded network)."""

SLIP_RTOL = 1e-4
"""Default stick test of an unpolished solution: ``||w_i|| <= SLIP_RTOL max_j ||w_j||``.
Interior-point and ADMM solutions leave stuck beams with a small residual slip, far
below that of the slipping beams."""

SLIP_ATOL = 1e-12
"""Floor of the default stick test, m (all beams stuck: every slip is rounding)."""

IP_TOL_POLISHED = 1e-6
"""Clarabel's tolerance when the Newton polish follows: the interior point only has
to find the stick/slip sets, the polish makes them exact, so ``max(tol, 1e-6)``."""

NULLSPACE_RTOL = 1e-12
"""K has the rigid translations in its null space (no ground spring, so the load
must be carried by friction: full slip is possible) when ``|K e_x|_1`` and
``|K e_y|_1`` are below ``NULLSPACE_RTOL |K|_1``: rounding of the assembly."""


@dataclass(frozen=True)
class NetworkOptions:
    """Options of :func:`solve_network`.

    Attributes
    ----------
    method : {"qp", "socp"}
        "qp": epigraph QP of the polygonal set (``"box"`` or ``"pyramid"``) in
        qpsolvers; "socp": the exact disc (see ``solver``).
    cone : {"box", "pyramid", "disc"}
        Friction set of ``method="qp"`` (``"socp"`` always uses the disc).
    solver : str
        "qp": the qpsolvers backend (OSQP default). "socp": ``"ssn"`` (default; the
        default value "osqp" means the same) is the semismooth Newton method of
        :func:`~singletrack.models.contact.ssn.ssn_network`, exact and
        KKT-certified, falling back to Clarabel if it does not converge;
        ``"clarabel"``: Clarabel called directly on the sparse epigraph form, then
        polished; ``"cvxpy"``: cvxpy + Clarabel.
    n_facets : int
        Sides of the pyramid, >= 3.
    tol : float
        Solver tolerance (OSQP eps, Clarabel gaps; `~singletrack.models.contact.backends.DEFAULT_TOL`).
    slip_tol : float, optional
        A beam is stuck when ``||w_i|| <= slip_tol`` (m); default `SLIP_RTOL` x the
        largest slip, or `SLIP_ATOL`.  Not used by a certified solution.
    polish : bool
        ``method="socp"`` only: refine the interior-point solution by Newton's
        method on its stick/slip set and certify it by the KKT conditions
        (stick: ``w_i = 0``, ``|f_i| <= mu fz_i``; slip: ``f_i = -mu fz_i w_i/|w_i|``).
        When certified, ``stick`` is exact and ``kkt_residual`` is the largest
        violation relative to max mu fz_i; otherwise the interior-point
        classification (``slip_tol``) is kept and ``kkt_residual`` is NaN.
    """

    method: Literal["qp", "socp"] = "qp"
    cone: Cone = "box"
    solver: str = "osqp"
    n_facets: int = 8
    tol: float = DEFAULT_TOL
    slip_tol: float | None = None
    polish: bool = True

    def __post_init__(self):
        NETWORK_METHODS.check(self.method)
        one_of("NetworkOptions.cone", self.cone, CONES)
        instance_of("NetworkOptions.solver", self.solver, str)
        if self.method == "qp" and self.cone not in POLYGONAL_CONES:
            raise ConfigError(f"NetworkOptions.cone = {self.cone!r} with method = 'qp'; accepted: 'box', 'pyramid'")
        if self.method == "socp":
            NETWORK_SOCP_SOLVERS.check(self.solver)
        object.__setattr__(self, "n_facets", integer("NetworkOptions.n_facets", self.n_facets, minimum=3))
        object.__setattr__(self, "tol", positive("NetworkOptions.tol", self.tol))
        if self.slip_tol is not None:
            object.__setattr__(self, "slip_tol", positive("NetworkOptions.slip_tol", self.slip_tol, unit="m"))
        instance_of("NetworkOptions.polish", self.polish, (bool, np.bool_), "True or False")


@dataclass(frozen=True)
class NetworkSolution(ContactReport):
    """Result of :func:`solve_network`.

    Attributes
    ----------
    w : ndarray, shape (N, 2)
        Tip slip displacement of each beam, m (inf in full slip).
    f : ndarray, shape (N, 2)
        Friction force on each beam, N (``K w - g``).
    stick : ndarray of bool, shape (N,)
    status, iterations, solve_time_s, method, message, success
        See `~singletrack.models.contact.report.ContactReport`; FULL_SLIP when
        ``||sum g|| >= sum mu fz`` (no equilibrium, f is ``mu fz`` opposite the net load).
    kkt_residual : float
        KKT violation of the certified disc solution relative to max mu fz_i
        (dimensionless); NaN when the solution was not certified.
    """

    w: np.ndarray
    f: np.ndarray
    stick: np.ndarray


@dataclass(frozen=True)
class _Problem:
    K: sp.csc_matrix  # (2N, 2N), N/m
    gv: np.ndarray  # (2N,), N, ordering [x.., y..]
    glim: np.ndarray  # (N,), N

    @property
    def n(self) -> int:
        return len(self.glim)


@dataclass(frozen=True)
class _Path:
    """What a network path returns: slips (None on failure), iterations, whether optimal,
    the exact stick set and KKT residual when certified, and a message."""

    w: np.ndarray | None
    iterations: int
    ok: bool
    message: str
    stick: np.ndarray | None = None
    kkt_residual: float = float("nan")


def solve_network(K, g, fz, mu: float, *, options: NetworkOptions | None = None, **overrides) -> NetworkSolution:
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
        Friction coefficient.
    options : NetworkOptions, optional
        Method, friction set, tolerances (default ``NetworkOptions()``).
    **overrides
        Fields of `NetworkOptions` that replace those of ``options``
        (``method="socp", solver="clarabel"``); an unknown keyword raises ConfigError.

    Returns
    -------
    NetworkSolution
        Status FULL_SLIP when ``||sum g|| >= sum mu fz`` (no equilibrium; f is then
        ``mu fz`` opposite the net load), never an exception for a failed solve.
    """
    t0 = time.perf_counter()
    o = merge_options(NetworkOptions, options, overrides, "solve_network")
    backend = NETWORK_METHODS.get(o.method)
    g = np.asarray(g, dtype=float)
    if g.ndim != 2 or g.shape[1] != 2:
        raise ModelError(f"g has shape {g.shape}; expected (N, 2)")
    n = len(g)
    K = sp.csc_matrix(K)
    if K.shape != (2 * n, 2 * n):
        raise ModelError(f"K has shape {K.shape}; expected ({2 * n}, {2 * n})")
    glim = friction_limits(fz, mu, n)
    G_tot = g.sum(axis=0)
    singular = abs(K.diagonal()).min() == 0.0 or _has_translation_nullspace(K, n)
    if singular and np.linalg.norm(G_tot) >= glim.sum() * (1 - FULL_SLIP_RTOL):
        return NetworkSolution(np.full((n, 2), np.inf), full_slip_forces(glim, -G_tot), np.zeros(n, bool),
                               status=SolveStatus.FULL_SLIP, iterations=0, solve_time_s=time.perf_counter() - t0,
                               method=o.method, message=f"full slip: |sum g| = {np.linalg.norm(G_tot):.6g} N "
                                                        f">= sum mu fz = {glim.sum():.6g} N")
    p = _Problem(K, np.concatenate([g[:, 0], g[:, 1]]), glim)
    res = backend.solve(p, o)
    if res.w is None:
        nan = np.full((n, 2), np.nan)
        return NetworkSolution(nan, nan, np.zeros(n, bool), status=SolveStatus.SOLVER_ERROR, iterations=0,
                               solve_time_s=time.perf_counter() - t0, method=o.method, message=res.message)
    w = res.w
    wv = np.concatenate([w[:, 0], w[:, 1]])
    fv = K @ wv - p.gv
    return NetworkSolution(w, np.column_stack([fv[:n], fv[n:]]), res.stick,
                           status=SolveStatus.OPTIMAL if res.ok else SolveStatus.MAX_ITERATIONS,
                           iterations=res.iterations, solve_time_s=time.perf_counter() - t0, method=o.method,
                           kkt_residual=res.kkt_residual, message=res.message)


def _has_translation_nullspace(K, n):
    ex = np.concatenate([np.ones(n), np.zeros(n)])
    ey = np.concatenate([np.zeros(n), np.ones(n)])
    scale = abs(K).sum() + _TINY
    return np.abs(K @ ex).sum() < NULLSPACE_RTOL * scale and np.abs(K @ ey).sum() < NULLSPACE_RTOL * scale


def _classified(p: _Problem, o: NetworkOptions, w, iterations: int, ok: bool, message: str) -> _Path:
    """Stick set by ``slip_tol``; for the disc, the Newton polish makes it exact when it can."""
    wn = np.linalg.norm(w, axis=1)
    st = o.slip_tol if o.slip_tol is not None else max(SLIP_ATOL, SLIP_RTOL * wn.max())
    stick = wn <= st
    if o.method == "socp" and o.polish:
        pw, pstick, pkkt = polish_network_disc(p.K, p.gv, p.glim, w, stick)
        if pw is not None:
            return _Path(pw, iterations, ok, message + f"; polished, KKT residual {pkkt:.2g}", pstick, pkkt)
        message += "; polish not certified (interior-point sets kept)"
    return _Path(w, iterations, ok, message, stick)


# --------------------------------------------------------------------------- qp
def _qp_network(p: _Problem, o: NetworkOptions) -> _Path:
    """Epigraph QP in z = [w (2N), t (N)]: t_i >= v_k . w_i for every vertex, cost sum glim_i t_i."""
    n = p.n
    verts = friction_polygon(o.cone, o.n_facets)
    P = sp.block_diag([p.K, sp.csc_matrix((n, n))]).tocsc()
    q = np.concatenate([-p.gv, p.glim])
    Gm = sp.hstack([cellwise_rows(verts, n), sp.vstack([-sp.eye(n)] * len(verts))]).tocsc()
    try:
        sol = solve_qp(P, q, Gm, np.zeros(len(verts) * n), None, None, None, None, o.solver, o.tol)
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 - a failed solve is a status, not an exception
        return _Path(None, 0, False, f"qp ({o.solver}) raised {type(exc).__name__}: {exc}")
    if sol.x is None or not np.all(np.isfinite(sol.x)):
        return _Path(None, 0, False, f"qp ({o.solver}): no finite solution")
    it = 0
    if o.solver == "osqp" and sol.extras.get("info") is not None:
        it = int(sol.extras["info"].iter)
    w = np.column_stack([sol.x[:n], sol.x[n:2 * n]])
    return _classified(p, o, w, it, True, f"qp ({o.solver}): solved")


# --------------------------------------------------------------------------- socp (disc)
def _socp_network(p: _Problem, o: NetworkOptions) -> _Path:
    return NETWORK_SOCP_SOLVERS.get(o.solver).solve(p, o)


def _ssn_solver(p: _Problem, o: NetworkOptions) -> _Path:
    r = ssn_network(p.K, p.gv, p.glim)
    if r is not None:
        w, it, kkt = r
        return _Path(w, it, True, "semismooth Newton: KKT certified", np.linalg.norm(w, axis=1) == 0.0, kkt)
    missing = NETWORK_SOCP_SOLVERS.backends["clarabel"].missing()
    if missing:
        return _Path(None, 0, False, f"semismooth Newton did not converge; the Clarabel fallback needs "
                                     f"{', '.join(missing)} (pip install 'singletrack[convex]')")
    res = _clarabel_solver(p, o)
    return dataclasses.replace(res, message="semismooth Newton did not converge; " + res.message)


def _clarabel_solver(p: _Problem, o: NetworkOptions) -> _Path:
    res = _clarabel_network(p.K, p.gv, p.glim, max(o.tol, IP_TOL_POLISHED) if o.polish else o.tol)
    if res is None:
        return _Path(None, 0, False, "Clarabel: no solution")
    w, it, ok = res
    return _classified(p, o, w, it, ok, "Clarabel: " + ("solved" if ok else "almost solved"))


def _cvxpy_solver(p: _Problem, o: NetworkOptions) -> _Path:
    cp = require("cvxpy", "the network contact solver 'cvxpy'")

    n, tol = p.n, o.tol
    W = cp.Variable((n, 2))
    wv = cp.hstack([W[:, 0], W[:, 1]])
    obj = 0.5 * cp.quad_form(wv, cp.psd_wrap(p.K)) - p.gv @ wv + p.glim @ cp.norm(W, 2, axis=1)
    prob = cp.Problem(cp.Minimize(obj))
    try:
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol)
    except Exception as exc:  # noqa: BLE001 - a failed solve is a status, not an exception
        return _Path(None, 0, False, f"cvxpy + Clarabel raised {type(exc).__name__}: {exc}")
    if W.value is None or prob.status not in ("optimal", "optimal_inaccurate"):
        return _Path(None, 0, False, f"cvxpy + Clarabel: {prob.status}")
    return _classified(p, o, np.asarray(W.value), int(prob.solver_stats.num_iters or 0), prob.status == "optimal",
                       f"cvxpy + Clarabel: {prob.status}")


def _clarabel_network(K, gv, glim, tol):
    """Clarabel on ``min 1/2 w'Kw - g'w + glim't  s.t. ||w_i|| <= t_i`` (sparse, no modelling layer).

    Returns (w (N, 2), iterations, optimal) or None on failure.
    """
    clarabel = require("clarabel", "the network contact solver 'clarabel'")

    n = len(glim)
    # scale to O(1): w = sw * w_hat with sw = max glim / max diag K, cost / (max glim * sw)
    gs = max(glim.max(), _TINY)
    kd = max(abs(K.diagonal()).max(), _TINY)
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


NETWORK_METHODS = BackendRegistry("NetworkOptions.method", {
    "qp": Backend("qp", _qp_network, ("qpsolvers",), "", "epigraph QP of the box or pyramid in qpsolvers"),
    "socp": Backend("socp", _socp_network, (), "", "exact disc; the solver is chosen in NETWORK_SOCP_SOLVERS"),
})
"""``method`` name -> solve path of :func:`solve_network`."""

NETWORK_SOCP_SOLVERS = BackendRegistry("NetworkOptions.solver", {
    "ssn": Backend("ssn", _ssn_solver, (), "", "semismooth Newton, KKT-certified; Clarabel fallback"),
    "clarabel": Backend("clarabel", _clarabel_solver, ("clarabel",), "convex",
                        "Clarabel on the sparse epigraph form, then the Newton polish"),
    "cvxpy": Backend("cvxpy", _cvxpy_solver, ("cvxpy", "clarabel"), "convex",
                     "cvxpy + Clarabel, then the Newton polish"),
}, aliases={"osqp": "ssn"})
"""``solver`` name -> disc solver of :func:`solve_network` (``"osqp"``, the shared default, means ``"ssn"``)."""
