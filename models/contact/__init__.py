"""Tire-road contact (Ch.4): normal pressure, beam-spring stick-slip as a QP/LCP, PSECR sensor model."""

from singletrack.models.contact.beam_spring import (
    Algorithm1Options,
    Algorithm1Result,
    BeamNetwork,
    NetworkKKT,
    algorithm1,
    beam_network,
    network_kkt,
    network_loads,
    solve_beam_spring,
)
from singletrack.models.contact.cg import GridCompliance, grid_compliance, pk_cg_box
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
from singletrack.models.contact.stick_slip import (
    ContactStatus,
    NetworkSolution,
    TangentialSolution,
    halfspace_compliance,
    solve_network,
    solve_tangential,
)

__all__ = [
    "Algorithm1Options", "Algorithm1Result", "BeamNetwork", "algorithm1", "beam_network", "network_loads",
    "solve_beam_spring", "DEFAULT_PATCH", "FourierMichell", "PatchCoefficients", "fourier_michell",
    "normal_pressure", "patch_geometry", "patch_radii", "ContactStatus", "NetworkSolution",
    "TangentialSolution", "halfspace_compliance", "solve_network", "solve_tangential",
    "NetworkKKT", "network_kkt", "GridCompliance", "grid_compliance", "pk_cg_box", "tilted_pressure",
]
