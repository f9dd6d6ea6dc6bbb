"""Optimal control: paths, direct transcription, the OCP builder and its result, maneuvers, TOPP.

OCP, InitialGuess
    The direct-transcription builder (`singletrack.ocp.ocp`).
solver_available
    The NLP solvers it can use (`singletrack.ocp.solvers`).
OCPResult
    Its result (`singletrack.ocp.result`); its ``status`` is a `singletrack.status.SolveStatus`.
TranscriptionOptions
    Radau collocation, Hermite-Simpson, multiple shooting (`singletrack.ocp.transcription`).
TOPPProblem, solve_topp
    Time-optimal path parameterization (`singletrack.ocp.topp`).
run_maneuver, ManeuverOptions, MANEUVERS
    The minimum-time maneuver OCPs of the Ch.2 motorcycle (`singletrack.ocp.maneuvers`).
"""

from singletrack.ocp.maneuvers import MANEUVERS, ManeuverOptions, run_maneuver
from singletrack.ocp.ocp import OCP, InitialGuess
from singletrack.ocp.result import OCPResult
from singletrack.ocp.solvers import solver_available
from singletrack.ocp.topp import TOPPProblem, solve_topp
from singletrack.ocp.transcription import TranscriptionOptions

__all__ = ["OCP", "InitialGuess", "solver_available", "OCPResult", "TranscriptionOptions",
           "TOPPProblem", "solve_topp", "run_maneuver", "ManeuverOptions", "MANEUVERS"]
