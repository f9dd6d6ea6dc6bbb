"""`solve_topp`: run one of the three methods and report active constraints and residuals.

The profile it returns carries, beside ``a`` and ``b``, which constraint
binds at which grid point (`TOPPProfile.active`) and each constraint's
largest relative violation (`TOPPProfile.residual`), both measured by
`singletrack.ocp.topp.constraints.StageData.residual` whatever the method.
"""

from __future__ import annotations

import time

import numpy as np

from singletrack._validate import instance_of, one_of
from singletrack.ocp.topp.problem import ACTIVE_TOL, PolygonOptions, TOPPMethod, TOPPProblem, TOPPProfile
from singletrack.ocp.topp.reachability import solve_reachability
from singletrack.ocp.topp.socp import solve_socp
from singletrack.ocp.topp.toppra_adapter import solve_toppra
from singletrack.status import SolveStatus

__all__ = ["solve_topp"]


def _active_and_residual(problem: TOPPProblem, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Active set ``(M, N+1)`` (relative slack below `ACTIVE_TOL`) and largest residual ``(M,)`` per constraint."""
    n = problem.n
    act, res = [], []
    for st in problem.stages:
        r = st.residual(a, b, n_stages=n)
        act.append(r > -ACTIVE_TOL)
        res.append(float(np.max(r)))
    return np.array(act, dtype=bool).reshape(len(problem.stages), n + 1), np.array(res)


def solve_topp(problem: TOPPProblem, method: str | TOPPMethod = "reachability", *,
               polygon: PolygonOptions | None = None, socp_solver: str = "CLARABEL") -> TOPPProfile:
    """Solve a TOPP problem; never raises on infeasibility (see the package docstring).

    Parameters
    ----------
    problem : TOPPProblem
    method : {"reachability", "socp", "toppra"}
    polygon : PolygonOptions, optional
        Ellipse replacement of the ``toppra`` method (default 16-gon, circumscribed).
    socp_solver : str
        cvxpy solver name of the ``socp`` method.

    Returns
    -------
    TOPPProfile
    """
    m = TOPPMethod(one_of("method", method.value if isinstance(method, TOPPMethod) else method,
                          [x.value for x in TOPPMethod]))
    instance_of("problem", problem, TOPPProblem)
    t0 = time.perf_counter()
    if m is TOPPMethod.REACHABILITY:
        b, a, status, idx, msg = solve_reachability(problem)
    elif m is TOPPMethod.SOCP:
        b, a, status, idx, msg = solve_socp(problem, socp_solver)
    else:
        b, a, status, idx, msg = solve_toppra(problem, polygon if polygon is not None else PolygonOptions())
    wall = time.perf_counter() - t0
    if status is SolveStatus.INFEASIBLE and idx is None:
        # locate the first infeasible grid point with the reachability analysis (same discretization)
        idx = solve_reachability(problem).infeasible_index
    active, residual = _active_and_residual(problem, a, b)
    return TOPPProfile(problem.s, b, a, problem.kappa, status, m.value, wall,
                       tuple(c.name for c in problem.constraints), active, residual, idx, msg)
