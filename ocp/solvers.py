"""The NLP solvers an `singletrack.ocp.ocp.OCP` can use, and FATROP's option check and return flags.

``SOLVERS`` lists the CasADi nlpsol plugins the builder supports;
`solver_available` says whether this CasADi build has one.  FATROP needs
two things the other plugins do not: its option names depend on the FATROP
version CasADi links (`fatrop_option_error` tries them before the OCP's
solver is built), and CasADi reports its outcome as a bare return flag
(`FATROP_RETURN_FLAGS` maps it to a name and a `SolveStatus`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import casadi as ca

from singletrack.status import SolveStatus

__all__ = ["SOLVERS", "SolverName", "solver_available", "fatrop_option_error", "FATROP_RETURN_FLAGS"]

SolverName = Literal["ipopt", "fatrop", "sqpmethod"]
SOLVERS = ("ipopt", "fatrop", "sqpmethod")
#: FATROP's return flags (fatrop::IpSolverReturnFlag, CasADi stats["fatrop"]["return_flag"]) -> (name, status)
FATROP_RETURN_FLAGS = {
    0: ("Success", SolveStatus.SOLVED), 1: ("MaxIterExceeded", SolveStatus.MAX_ITERATIONS),
    2: ("StopAtTinyStep", SolveStatus.SOLVER_ERROR), 3: ("StopAtAcceptablePoint", SolveStatus.ACCEPTABLE),
    4: ("LocalInfeasibility", SolveStatus.INFEASIBLE), 5: ("FeasiblePointFound", SolveStatus.SOLVER_ERROR),
    6: ("DivergingIterates", SolveStatus.SOLVER_ERROR), 7: ("ErrorInStepComputation", SolveStatus.SOLVER_ERROR),
    8: ("InvalidOption", SolveStatus.SOLVER_ERROR), 9: ("InternalError", SolveStatus.SOLVER_ERROR),
}


def fatrop_option_error(options: Mapping) -> str | None:
    """Why FATROP rejects ``options`` (None if it takes them).

    The set of FATROP options depends on the FATROP version CasADi links
    (CasADi 3.8 ships the 1.x rewrite, which dropped e.g. ``kappa_d`` and
    ``warm_start_init_point`` and added ``tiny_step_tol``); CasADi only
    checks the names when the solver runs, so they are tried on a 2-variable
    NLP (milliseconds) before the OCP's solver is built.
    """
    x = ca.MX.sym("x", 2)
    probe = ca.nlpsol("fatrop_option_probe", "fatrop", {"x": x, "f": ca.sumsqr(x), "g": x[0] + x[1]},
                      {"fatrop": {**dict(options), "print_level": 0, "max_iter": 1}, "print_time": False})
    try:
        probe(x0=[1.0, 1.0], lbg=-1.0, ubg=1.0)
    except RuntimeError as exc:
        lines = [ln for ln in str(exc).strip().splitlines() if ln.strip()]
        return lines[-1] if lines else repr(exc)
    return None


def solver_available(solver: str, qpsol: str | None = None) -> bool:
    """True when this CasADi build has the nlpsol plugin ``solver`` (and the conic ``qpsol``)."""
    ok = solver in SOLVERS and ca.has_nlpsol(solver)
    if ok and qpsol is not None:
        ok = ca.has_conic(qpsol)
    return ok
