"""singletrack: optimal control and trajectory optimization for single-track vehicles.

Models of Zhang (Rutgers, 2014) expressed symbolically in CasADi, with the
dissertation's controllers as baselines beside NMPC and direct-collocation OCPs.
"""

from singletrack.errors import ConfigError, ModelError, SingletrackError, SolverError

__all__ = ["SingletrackError", "ModelError", "ConfigError", "SolverError"]
__version__ = "0.1.0"
