"""Symbolic CasADi models of single-track vehicles and their parameter sets.

Entry points
------------
motorcycle(params=None, tire="piecewise")
    The Ch.2 motorcycle (`singletrack.models.ch2_motorcycle`).
whipple_benchmark(params=None)
    The Meijaard et al. (2007) linearized benchmark bicycle (`singletrack.models.whipple`).
load_params(name)
    Parameter sets of the dissertation's tables (`singletrack.models.params`).
Model, ModelInfo, rk4
    The model abstraction, its typed description and the one RK4 step (`singletrack.models.core`).
ActuatorLimits
    Box limits on controls by name, shared by plant, baselines and NMPC (`singletrack.models.limits`).
"""

from singletrack.models.ch2_motorcycle import MotorcycleOptions, motorcycle, motorcycle_state
from singletrack.models.core import IntegratorOptions, Mirror, Model, ModelInfo, rk4
from singletrack.models.limits import ActuatorLimits
from singletrack.models.params import load_params
from singletrack.models.whipple import whipple_benchmark

__all__ = [
    "Model",
    "ModelInfo",
    "rk4",
    "ActuatorLimits",
    "Mirror",
    "IntegratorOptions",
    "MotorcycleOptions",
    "motorcycle",
    "motorcycle_state",
    "whipple_benchmark",
    "load_params",
]
