"""One status vocabulary for every solve in singletrack.

Every result object (`singletrack.ocp.OCPResult`, the TOPP profile, the contact
solutions, a DOA region, and the termination of a closed-loop simulation)
carries the same four common fields:

``status`` : SolveStatus
    How the solve ended.
``success`` : bool
    ``status.success``: the result may be used as a solution.
``message`` : str
    The solver's own words, or why it stopped.
``solve_time_s`` : float
    Wall time of the solve, s.

`SolveStatus` holds the shared words first; the few domain words that a
result needs beyond them follow, each saying which result uses it.
"""

from __future__ import annotations

import enum
from typing import Protocol, runtime_checkable

__all__ = ["SolveStatus", "SolveReport"]


class SolveStatus(enum.Enum):
    """Outcome of a solve.

    Shared words
    ------------
    SOLVED
        A (local) solution to the requested tolerance: an NLP's KKT point, a
        simulation that ran to its final time.
    ACCEPTABLE
        A solution to a looser, acceptable tolerance (Ipopt's acceptable level).
    INFEASIBLE
        The problem has no feasible point (detected, or the returned point
        violates the constraints after restoration).
    MAX_ITERATIONS
        An iteration, CPU-time or wall-time limit stopped the solver.
    SOLVER_ERROR
        The solver failed for another reason; ``message`` says which.

    Domain words
    ------------
    OPTIMAL
        A convex problem solved to its global optimum (TOPP reachability /
        SOCP, the contact QP).
    FULL_SLIP
        Contact: the load reaches ``mu * F_z``, every cell slides and the
        closed-form solution ``f = mu f_z`` along the load is returned.
    STOPPED
        Simulation: a ``stop_when`` condition ended the run (a fall, a
        budget); ``message`` holds the condition's reason.
    NOT_FINITE
        Simulation: a state, control or disturbance became NaN/inf.
    """

    SOLVED = "solved"
    ACCEPTABLE = "acceptable"
    INFEASIBLE = "infeasible"
    MAX_ITERATIONS = "max_iterations"
    SOLVER_ERROR = "solver_error"
    OPTIMAL = "optimal"
    FULL_SLIP = "full_slip"
    STOPPED = "stopped"
    NOT_FINITE = "not_finite"

    @property
    def success(self) -> bool:
        """True for `SOLVED`, `ACCEPTABLE`, `OPTIMAL` and `FULL_SLIP`."""
        return self in _SUCCESS


_SUCCESS = frozenset({SolveStatus.SOLVED, SolveStatus.ACCEPTABLE, SolveStatus.OPTIMAL, SolveStatus.FULL_SLIP})


@runtime_checkable
class SolveReport(Protocol):
    """The fields that every result of a solve carries (see the module docstring)."""

    status: SolveStatus
    message: str
    solve_time_s: float

    @property
    def success(self) -> bool: ...
