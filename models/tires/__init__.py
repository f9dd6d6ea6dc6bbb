"""Empirical tire force laws of Ch. 2: the piecewise-linear law and its coupled form.

The dissertation approximates every tire-road friction characteristic by one
piecewise-linear law F(x) of a slip variable x (Fig. 2.4, eq. 2.28): linear with
stiffness ``k`` up to the peak at ``x_m``, then a straight line down to
``alpha * F_m`` at ``x_max``.  Sec. 2.6.1 couples the longitudinal and lateral
laws by letting the stiffness and the peak slip of each depend on the other
slip (eqs. 2.61-2.62).

Every function here accepts python floats, numpy arrays (vectorized,
broadcasting) and CasADi ``SX``/``MX``/``DM`` values, and returns the same kind:
the formula is written once against a small namespace of primitives (``where``,
``fmax``, ``log1p``, ...) chosen from the type of the inputs.  CasADi results
are expressions the vehicle models embed directly.

Sign convention: these are the laws F(x) of the text, positive for positive
slip and odd in the slip.  The vehicle models apply the SAE signs of each
contact force themselves; nothing here knows about vehicles.

Choices made where the text is silent
-------------------------------------
* Beyond ``x_max`` the law holds the full-sliding value ``alpha * F_m``.  The
  text defines F(x) only on ``0 <= x <= x_max``.
* Negative slip: F(-x) = -F(x) (the ``sgn`` device of eqs. 2.29-2.30).
* The printed ``a_1`` of (2.28) on ``x_m < x <= x_max`` is wrong; see
  :func:`piecewise_coefficients` for the corrected value and its derivation.
* Coupled model: the text shows positive slips only; we use ``|lambda|`` in
  (2.61)-(2.62) so F_x is odd in lambda_s and even in lambda_gamma, and F_y odd
  in lambda_gamma and even in lambda_s.  The stiffness factors are guarded at
  zero, and ``lambda_gm`` is clipped below ``x_max``; see
  :func:`coupled_parameters`.
"""

from singletrack.models.tires.coupled import LAMBDA_GM_CLIP, CoupledParameters, coupled_forces, coupled_parameters
from singletrack.models.tires.piecewise import (
    PiecewiseLinearLaw,
    camber_equivalent_slip,
    piecewise_coefficients,
    piecewise_linear_force,
    smooth_error_bound,
    smooth_piecewise_linear_force,
)

__all__ = [
    "LAMBDA_GM_CLIP",
    "CoupledParameters",
    "PiecewiseLinearLaw",
    "camber_equivalent_slip",
    "coupled_forces",
    "coupled_parameters",
    "piecewise_coefficients",
    "piecewise_linear_force",
    "smooth_error_bound",
    "smooth_piecewise_linear_force",
]

