"""The fields every contact solution carries (the `~singletrack.status.SolveReport` protocol)."""

from __future__ import annotations

from dataclasses import dataclass

from singletrack.status import SolveStatus

__all__ = ["ContactReport"]


@dataclass(frozen=True, kw_only=True)
class ContactReport:
    """Base of the contact solutions: how the solve ended.

    The fields are keyword-only, so a solution's own data fields (forces, slips)
    come first and stay positional.

    Attributes
    ----------
    status : SolveStatus
        OPTIMAL, FULL_SLIP (the load reaches what friction carries: every cell
        slides along it), MAX_ITERATIONS or SOLVER_ERROR.
    iterations : int
        Solver iterations (0 for a closed-form answer).
    solve_time_s : float
        Wall time, s.
    method : str
        The solve path.
    kkt_residual : float
        Certified KKT violation (dimensionless, see the solver); NaN where not computed.
    message : str
        What the solver reports.
    """

    status: SolveStatus
    iterations: int
    solve_time_s: float
    method: str
    kkt_residual: float = float("nan")
    message: str = ""

    @property
    def success(self) -> bool:
        """``status.success``: the solution may be used."""
        return self.status.success
