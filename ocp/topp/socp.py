"""The SOCP method of TOPP (the reference): the convex program through cvxpy + Clarabel.

The discretized problem of the package docstring with exact second-order
cones (``w >= +-(a_x - a0)``, ``||(w / A, r b)|| <= 1`` per half ellipse;
``c <= sqrt(b)``, ``d >= 1 / (c_i + c_{i+1})``).  The power limit is not
convex and is refused.
"""

from __future__ import annotations

import numpy as np

from singletrack._optional import require
from singletrack.errors import ConfigError
from singletrack.ocp.topp.compiled import CompiledStages
from singletrack.ocp.topp.problem import MethodOutput, TOPPProblem
from singletrack.ocp.topp.reachability import solve_reachability
from singletrack.status import SolveStatus

__all__ = ["solve_socp"]


#: caps on b above this (m^2/s^2, i.e. 1000 km/s) are dropped from the conic program (scaling)
_B_HUGE = 1e12
#: tight tolerances: the SOCP is the reference optimum
_SOLVER_OPTIONS = {"CLARABEL": {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "max_iter": 500}}


def solve_socp(problem: TOPPProblem, solver: str = "CLARABEL") -> MethodOutput:
    """The convex program of ``problem`` through cvxpy and ``solver`` (module docstring).

    Raises `ConfigError` for a power limit; a failed solve is returned, not raised.
    """
    cp = require("cvxpy", "TOPP method='socp' (CLI: --method socp)")

    comp = CompiledStages.of(problem.stages)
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
        return _not_solved(problem, f"{solver}: {exc}")
    if prob.status in ("optimal", "optimal_inaccurate"):
        bv = np.maximum(np.asarray(b.value), 0.0)
        if not problem.periodic:  # equality constraints, restored exactly (interior solvers stop ~1e-8 off)
            bv[0], bv[-1] = problem.start_speed**2, problem.end_speed**2
        av = np.append(np.asarray(a.value), a.value[-1])
        return MethodOutput(bv, av, SolveStatus.OPTIMAL, None, f"{solver}: {prob.status}")
    if prob.status in ("infeasible", "infeasible_inaccurate"):
        return MethodOutput.failed(n, SolveStatus.INFEASIBLE, f"{solver}: {prob.status}")
    return _not_solved(problem, f"{solver}: {prob.status}")


def _not_solved(problem: TOPPProblem, message: str) -> MethodOutput:
    """A conic solve that neither converged nor certified infeasibility.

    The objective is >= 0, so "unbounded" (a dual-infeasibility certificate) or a
    solver failure is numerical; the reachability analysis of the same
    discretization decides feasibility exactly (backward/forward sets of
    intervals), so an infeasible problem is reported ``INFEASIBLE`` at the grid
    point that analysis finds, like the other two methods.
    """
    ref = solve_reachability(problem)
    if ref.status is SolveStatus.INFEASIBLE:
        return MethodOutput.failed(problem.n, SolveStatus.INFEASIBLE,
                                   f"{message}; reachability: {ref.message}", ref.infeasible_index)
    return MethodOutput.failed(problem.n, SolveStatus.SOLVER_ERROR, message)
