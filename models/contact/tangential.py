"""Tangential stick-slip contact in compliance form: Kalker's minimum complementary energy.

Cells with tangential forces ``f_i`` (N), normal loads ``fz_i`` (N) and a
compliance ``C`` (m/N) mapping forces to surface displacements ``u = C f``::

    min_f  1/2 f^T C f - shift^T sum_i f_i     s.t.  f_i in mu fz_i F      (shift given)
    min_f  1/2 f^T C f                          s.t.  f_i in mu fz_i F,
                                                      sum_i f_i = Q        (total force given)

with ``F`` the unit friction set (box, pyramid or disc, see
:mod:`~singletrack.models.contact.friction_sets`).  In the second form the
multiplier of ``sum f = Q`` is the rigid shift.  KKT: in stick cells
``u_i = shift``; in slip cells ``f_i`` is on the boundary of its set and
``shift - u_i`` is along ``f_i``.  These are the stick/slip conditions.

:func:`solve_tangential` validates the problem, returns the closed-form full-slip
state when the load reaches what friction can carry, and otherwise runs the solve
path that ``TangentialOptions.method`` names in
:data:`~singletrack.models.contact.tangential_paths.TANGENTIAL_METHODS`
(qp, socp, lcp, pgs, cg).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from singletrack._validate import instance_of, integer, one_of, positive
from singletrack.errors import ConfigError, ModelError
from singletrack.models.contact.backends import DEFAULT_TOL, merge_options
from singletrack.models.contact.friction_sets import (
    CONES,
    FULL_SLIP_RTOL,
    Cone,
    friction_limits,
    full_slip_forces,
    gauge,
)
from singletrack.models.contact.halfspace import GridCompliance
from singletrack.models.contact.report import ContactReport
from singletrack.models.contact.tangential_paths import (
    TANGENTIAL_METHODS,
    PathResult,
    TangentialProblem,
    apply_compliance,
)
from singletrack.status import SolveStatus

__all__ = ["TangentialOptions", "TangentialSolution", "solve_tangential", "DEFAULT_TOL", "DEFAULT_MAX_ITER"]

DEFAULT_MAX_ITER = 20000
"""Default iteration guard: PGS sweeps per shift and CG iterations (OSQP has its own
cap, `~singletrack.models.contact.backends.OSQP_MAX_ITER`)."""


@dataclass(frozen=True)
class TangentialOptions:
    """Options of :func:`solve_tangential`.

    Attributes
    ----------
    method : {"qp", "socp", "lcp", "pgs", "cg"}
        The solve path (see :mod:`~singletrack.models.contact.tangential_paths`).
        "qp": qpsolvers (``solver``) with ``cone`` "box"/"pyramid"; "socp": the
        exact disc by cvxpy + Clarabel; "lcp": the LCP by active-set pivoting
        (Kalker's stick-set iteration); "pgs": the LCP by projected Gauss-Seidel
        (outer Newton step on the shift when Q is prescribed); "cg": projected
        conjugate gradients (Polonsky-Keer type), exact slip bounds, one compliance
        product per iteration (FFT with a GridCompliance).  "lcp"/"pgs" use the box
        set (x and y separate unless C is (2N, 2N)); "cg" the box, or with
        ``cone="disc"`` the exact disc (the box solution seeds the Newton polish;
        dense O(N^3) per Newton step).
    cone : {"box", "pyramid", "disc"}
        Friction set; ``method="socp"`` always uses the disc, ``method="qp"``
        takes the polygonal sets only.
    solver : str
        qpsolvers backend of ``method="qp"``.
    n_facets : int
        Sides of the pyramid, >= 3.
    tol : float
        Solver tolerance (`DEFAULT_TOL`).
    max_iter : int
        Iteration guard of "pgs" and "cg" (`DEFAULT_MAX_ITER`).
    scalar : bool, optional
        With an (N, N) C and ``scalar=True`` only the x problem is solved (y forces
        zero); default: True iff Q/shift have zero y component.  Ignored for a
        (2N, 2N) C.
    polish : bool
        ``method="socp"``: make the stick/slip sets exact from the interior-point
        start (active-set LCP for the scalar problem, Newton on the stick/slip
        equations with set corrections for the disc); ``kkt_residual`` then reports
        the certified KKT violation.  Without it (or if it fails) cells are stick
        when ``|f_i| < (1 - STICK_RTOL_IP) mu fz_i``.
    """

    method: Literal["qp", "socp", "lcp", "pgs", "cg"] = "qp"
    cone: Cone = "box"
    solver: str = "osqp"
    n_facets: int = 8
    tol: float = DEFAULT_TOL
    max_iter: int = DEFAULT_MAX_ITER
    scalar: bool | None = None
    polish: bool = True

    def __post_init__(self):
        TANGENTIAL_METHODS.check(self.method)
        one_of("TangentialOptions.cone", self.cone, CONES)
        instance_of("TangentialOptions.solver", self.solver, str)
        object.__setattr__(self, "n_facets", integer("TangentialOptions.n_facets", self.n_facets, minimum=3))
        object.__setattr__(self, "tol", positive("TangentialOptions.tol", self.tol))
        object.__setattr__(self, "max_iter", integer("TangentialOptions.max_iter", self.max_iter, minimum=1))
        if self.scalar is not None:
            instance_of("TangentialOptions.scalar", self.scalar, (bool, np.bool_), "None, True or False")
        instance_of("TangentialOptions.polish", self.polish, (bool, np.bool_), "True or False")
        if self.method == "qp" and self.cone == "disc":
            raise ConfigError("TangentialOptions.cone = 'disc' with method = 'qp'; accepted: 'box', 'pyramid' "
                              "(a QP solver takes polygonal sets; the disc needs method='socp' or 'cg')")


@dataclass(frozen=True)
class TangentialSolution(ContactReport):
    """Result of :func:`solve_tangential`.

    Attributes
    ----------
    f : ndarray, shape (N, 2)
        Tangential cell forces, N.
    stick : ndarray of bool, shape (N,)
        True where the cell is strictly inside its friction set (see the paths'
        classification tolerances).
    shift : ndarray, shape (2,)
        Rigid shift, m (given, or the multiplier of ``sum f = Q``); NaN in full slip.
    u : ndarray, shape (N, 2)
        Elastic surface displacement ``C f``, m.
    status, iterations, solve_time_s, method, message, success
        See `~singletrack.models.contact.report.ContactReport`; FULL_SLIP when
        ``Q`` is at or beyond what friction carries (``f = mu fz`` along the load).
    kkt_residual : float
        For "cg" and a polished "socp": the KKT violation relative to the
        displacement scale (dimensionless); NaN where not computed.
    """

    f: np.ndarray
    stick: np.ndarray
    shift: np.ndarray
    u: np.ndarray


def solve_tangential(C, fz, mu: float, Q=None, shift=None, *, options: TangentialOptions | None = None,
                     **overrides) -> TangentialSolution:
    """Solve Kalker's tangential problem for a compliance matrix.

    Parameters
    ----------
    C : array, shape (N, N) or (2N, 2N), or GridCompliance
        Compliance, m/N. (N, N): the same scalar compliance acts on x and y,
        uncoupled (the nu != 0 Cerruti coupling neglected). (2N, 2N): ordering
        ``[x_1..x_N, y_1..y_N]``. A :class:`~singletrack.models.contact.halfspace.GridCompliance`
        (FFT operator, scalar) is used as is by ``method="cg"`` and formed densely otherwise.
    fz : array, shape (N,)
        Normal cell forces, N.
    mu : float
        Friction coefficient.
    Q : array, shape (2,), optional
        Prescribed total tangential force, N.  Exactly one of Q and shift.
    shift : array, shape (2,), optional
        Prescribed rigid shift, m.
    options : TangentialOptions, optional
        Method, friction set, tolerances (default ``TangentialOptions()``).
    **overrides
        Fields of `TangentialOptions` that replace those of ``options``
        (``method="cg", cone="disc"``); an unknown keyword raises ConfigError.

    Returns
    -------
    TangentialSolution
        Never raises on a failed solve; the status says what happened.
    """
    t0 = time.perf_counter()
    o = merge_options(TangentialOptions, options, overrides, "solve_tangential")
    backend = TANGENTIAL_METHODS.get(o.method)
    if isinstance(C, GridCompliance):
        if o.method != "cg":
            C = C.toarray()
    else:
        C = np.asarray(C, dtype=float)
    if len(C.shape) != 2 or C.shape[0] != C.shape[1]:
        raise ModelError(f"C has shape {C.shape}; expected square (N, N) or (2N, 2N)")
    if (Q is None) == (shift is None):
        raise ConfigError(f"Q = {Q!r}, shift = {shift!r}; accepted: exactly one of Q (total force, N) "
                          f"and shift (rigid shift, m)")
    vec = np.asarray(Q if Q is not None else shift, dtype=float).reshape(-1)
    if vec.shape != (2,):
        raise ModelError(f"Q/shift has shape {vec.shape}; expected (2,)")
    n_c, n_fz = C.shape[0], len(np.asarray(fz).reshape(-1))
    scalar = o.scalar
    if scalar is None:
        scalar = vec[1] == 0.0 and n_c == n_fz
    coupled = n_fz * 2 == n_c
    if coupled:
        scalar = False
    n = n_c // 2 if coupled else n_c
    p = TangentialProblem(C=C, glim=friction_limits(fz, mu, n), vec=vec, total=Q is not None, coupled=coupled,
                          scalar=bool(scalar), cone="disc" if o.method == "socp" else o.cone)
    full = _full_slip(p, o)
    res = full if full is not None else backend.solve(p, o)
    return _solution(p, res, o.method, t0)


def _full_slip(p: TangentialProblem, o: TangentialOptions) -> PathResult | None:
    """The full-slip state when the total force reaches what friction carries, else None."""
    if not p.total:
        return None
    load = abs(p.vec[0]) if p.scalar else gauge(p.vec, p.cone, o.n_facets)
    cap = p.glim.sum()
    if not (load >= cap * (1 - FULL_SLIP_RTOL)):
        return None
    d = np.array([p.vec[0], 0.0]) if p.scalar else p.vec
    f = full_slip_forces(p.glim, d)
    if p.cone != "disc" and not p.scalar:
        # along the sliding direction, scaled back into the polygon
        f = f / max(gauge(d / np.linalg.norm(d), p.cone, o.n_facets), 1.0)
    return PathResult(f, np.zeros(p.n, bool), np.full(2, np.nan), 0, SolveStatus.FULL_SLIP,
                      f"full slip: load {load:.6g} N >= sum mu fz = {cap:.6g} N")


def _solution(p: TangentialProblem, res: PathResult, method: str, t0: float) -> TangentialSolution:
    common = dict(iterations=res.iterations, method=method, message=res.message)
    if res.f is None or not np.all(np.isfinite(res.f)):
        nan = np.full((p.n, 2), np.nan)
        status = res.status if not res.status.success else SolveStatus.SOLVER_ERROR
        return TangentialSolution(nan, np.zeros(p.n, bool), np.full(2, np.nan), nan.copy(), status=status,
                                  solve_time_s=time.perf_counter() - t0, **common)
    u = res.u if res.u is not None else apply_compliance(p.C, res.f, p.coupled)
    return TangentialSolution(res.f, res.stick, res.shift, u, status=res.status, kkt_residual=res.kkt_residual,
                              solve_time_s=time.perf_counter() - t0, **common)
