"""The closed-loop simulator: a plant `Model`, a `Controller`, sample-and-hold, noise, limits.

simulate
    Run the closed loop (`singletrack.mpc.simulation.loop`); returns an
    `xarray.Dataset` whose layout `singletrack.mpc.simulation.recording` describes.
MeasurementNoise, Disturbance
    What the loop adds to the sensor and the plant (`singletrack.mpc.simulation.noise`).
Termination, SimulationWarning, roll_limit
    Why a run ends, and the usual ``stop_when`` (`singletrack.mpc.simulation.termination`).

Modules
-------
loop
    `simulate` and `ClosedLoop`, the controller call and the plant step.
spec
    `RunSpec`: the validated arguments (grid, vectors, `ActuatorLimits`).
noise
    `MeasurementNoise`, `NoiseDraws`, `Disturbance`.
plant
    The plant's numeric functions, built once (step map, scalar outputs, buffer evaluation).
recording
    `Trace` (the arrays the loop fills) and `build_dataset`.
termination
    `Termination` and its `SolveStatus`, `Outcome`, `roll_limit`, the finiteness checks.
"""

from singletrack.mpc.simulation.loop import simulate
from singletrack.mpc.simulation.noise import Disturbance, MeasurementNoise
from singletrack.mpc.simulation.termination import SimulationWarning, Termination, roll_limit

__all__ = [
    "simulate",
    "roll_limit",
    "MeasurementNoise",
    "Disturbance",
    "SimulationWarning",
    "Termination",
]
