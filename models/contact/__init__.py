"""Tire-road contact (Ch.4): normal pressure, half-space compliance, stick-slip as a QP/SOCP/LCP,
the beam-spring network and its Algorithm 1, PSECR sensor model.

Modules
-------
pressure
    Contact patch radii (4.1) and the normal pressure P_n of (4.6)-(4.8).
halfspace
    Boussinesq-Cerruti compliance: dense, and the FFT operator on regular grids.
friction_sets
    The box, pyramid and disc friction sets.
tangential
    ``solve_tangential``: Kalker's problem in compliance form (options, solution).
tangential_paths, lcp, cg, polish
    Its solve paths: qpsolvers, cvxpy, the LCP, projected CG, the Newton polish.
network, ssn
    ``solve_network``: the beam-spring problem in network form; semismooth Newton.
backends
    The name -> solver registry of the solve paths, the qpsolvers call.
beam_spring
    The network model of Sec. 4.3 (geometry, stiffness, loads, KKT check).
algorithm1
    Algorithm 1 of Sec. 4.3.3, the reference iterative method.
psecr
    The PSECR sensor model of Sec. 4.4.
"""

from singletrack.models.contact.algorithm1 import Algorithm1Options, Algorithm1Result, algorithm1
from singletrack.models.contact.beam_spring import (
    BeamNetwork,
    NetworkKKT,
    beam_network,
    network_kkt,
    network_loads,
    solve_beam_spring,
)
from singletrack.models.contact.cg import pk_cg_box
from singletrack.models.contact.friction_sets import friction_polygon
from singletrack.models.contact.halfspace import GridCompliance, grid_compliance, halfspace_compliance
from singletrack.models.contact.network import NetworkOptions, NetworkSolution, solve_network
from singletrack.models.contact.pressure import (
    DEFAULT_PATCH,
    FourierMichell,
    PatchCoefficients,
    fourier_michell,
    normal_pressure,
    patch_geometry,
    patch_radii,
    tilted_pressure,
)
from singletrack.models.contact.tangential import TangentialOptions, TangentialSolution, solve_tangential

__all__ = [
    "Algorithm1Options", "Algorithm1Result", "BeamNetwork", "algorithm1", "beam_network", "network_loads",
    "solve_beam_spring", "DEFAULT_PATCH", "FourierMichell", "PatchCoefficients", "fourier_michell",
    "normal_pressure", "patch_geometry", "patch_radii", "NetworkOptions", "NetworkSolution",
    "TangentialOptions", "TangentialSolution", "halfspace_compliance", "solve_network", "solve_tangential",
    "NetworkKKT", "network_kkt", "GridCompliance", "grid_compliance", "pk_cg_box", "tilted_pressure",
    "friction_polygon",
]
