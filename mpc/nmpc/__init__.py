"""Nonlinear MPC of the Ch.2 motorcycle: options, the shooting problem, the receding-horizon loop, controllers.

NMPCOptions, NMPCWeights, NMPCLimits, PathFollowingOptions
    Frozen options (`singletrack.mpc.nmpc.options`); the input limits are an `ActuatorLimits`.
MultipleShootingProblem
    The least-squares multiple-shooting OCP and its RTI / full-NLP solvers
    (`singletrack.mpc.nmpc.shooting`).
RecedingHorizonController
    Shift -> solve -> fallback -> clip -> info, and the initial-plan loop, written once for any
    `Model` (`singletrack.mpc.nmpc.receding`); `MotorcycleNMPC` adds the motorcycle's bounds and
    output constraints (`singletrack.mpc.nmpc.motorcycle`).
NMPCProblem, NMPC
    The general NMPC of any `Model`: least-squares terms, input rates and bounds by name
    (`singletrack.mpc.nmpc.problem`), references and parameters at runtime
    (`singletrack.mpc.nmpc.builder`).
NMPCTracking
    Trajectory tracking in time (`singletrack.mpc.nmpc.tracking`), an instance of `NMPC`.
NMPCPathFollowing, contouring_lag_errors, project_on_path
    Path following with contouring and lag errors and the path parameter as a controller state
    (`singletrack.mpc.nmpc.path`), an instance of `NMPC`.
MultiStageNMPC, ScenarioTree
    Robust multi-stage NMPC of a built nominal `NMPC` over a scenario tree of model parameters
    (`singletrack.mpc.nmpc.multistage`, `singletrack.mpc.nmpc.scenarios`), robust horizon 1.
"""

from singletrack.mpc.nmpc.builder import NMPC
from singletrack.mpc.nmpc.motorcycle import MotorcycleNMPC
from singletrack.mpc.nmpc.multistage import MultiStageNMPC
from singletrack.mpc.nmpc.options import NMPCLimits, NMPCOptions, NMPCWeights, PathFollowingOptions
from singletrack.mpc.nmpc.path import NMPCPathFollowing, contouring_lag_errors, project_on_path
from singletrack.mpc.nmpc.problem import NMPCProblem
from singletrack.mpc.nmpc.receding import RecedingHorizonController
from singletrack.mpc.nmpc.scenarios import ScenarioTree
from singletrack.mpc.nmpc.shooting import MultipleShootingProblem
from singletrack.mpc.nmpc.tracking import NMPCTracking

__all__ = ["NMPCWeights", "NMPCLimits", "NMPCOptions", "NMPCTracking", "MultipleShootingProblem",
           "RecedingHorizonController", "MotorcycleNMPC", "NMPC", "NMPCProblem",
           "PathFollowingOptions", "NMPCPathFollowing", "contouring_lag_errors", "project_on_path",
           "MultiStageNMPC", "ScenarioTree"]
