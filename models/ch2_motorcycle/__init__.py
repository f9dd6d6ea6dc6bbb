"""The Ch.2 motorcycle with the lateral nonholonomic constraint relaxed, derived in CasADi.

The equations of motion are *derived* here from the Lagrangian (2.9)-(2.10)
with the yaw connection (2.5) by the constrained Lagrangian method (2.13)-(2.14)
of `singletrack.models.lagrange`; they are not transcribed from (2.17)-(2.21).
`docs/errata.md` records every term where the derived equations and the
printed ones differ; ``tests/test_motorcycle_derivation.py`` checks the
record.

Frames and signs (SAE, as the dissertation states): ``x`` forward, ``y`` to
the right, ``z`` down; positive roll ``phi_b`` leans right, positive yaw ``psi``
turns right, positive ``sigma = tan(phi_g) = l/R`` steers right.  Tire forces
are forces *on the vehicle*: ``F_fx``/``F_fy`` in the front wheel's ground
axes (heading ``phi_g``), ``F_rx``/``F_ry`` in the rear frame's axes.  A
positive (braking) slip ratio gives a rearward force, a positive side-slip
ratio ``lambda_gamma = -v_cy/v_cx`` a force to the right.

Model (what we add to the text, each documented in docs/errata.md):

* the rear frame is a rigid body with roll/pitch/yaw inertia ``I_xx, I_yy,
  I_zz, I_xz`` about B.  The point-mass frame of (2.9) has a singular mass
  matrix at ``phi_b = 0`` once ``v_ry`` is free (row 1 = h_b * row 3 of (2.21));
* the steering inertia ``J_s`` of (2.9) is kept: with (2.3) it adds
  ``J_s omega_sigma^2 c_phi s_phi / c_xi^2`` to the roll equation;
* tire forces enter through virtual power at the contact points;
* low-speed regularization ``v -> sqrt(v^2 + v_eps^2)`` in every slip
  denominator (the model is then finite at ``v_rx = 0``);
* normal loads from (2.31) with the CoM height ``h_b cos(phi_b)`` and the
  longitudinal CoM acceleration derived in the rotating frame (App. B); the
  loop loads -> tire stiffness -> accelerations -> loads is linear in the
  accelerations and is solved exactly.

State ``X, Y, psi, phi_b, dphi_b, v_rx, v_ry, sigma``; controls (2.34)
``omega_sigma, lambda_fs, lambda_rs``.
"""

from singletrack.models.ch2_motorcycle.equations import MotorcycleEquations, derive_equations
from singletrack.models.ch2_motorcycle.model import motorcycle, split_braking_traction
from singletrack.models.ch2_motorcycle.options import (
    CONTROL_NAMES,
    STATE_NAMES,
    MotorcycleInfo,
    MotorcycleOptions,
    motorcycle_actuator_limits,
    motorcycle_info,
)
from singletrack.models.ch2_motorcycle.steady_turn import SteadyTurn, motorcycle_state, steady_turn

__all__ = [
    "MotorcycleOptions",
    "MotorcycleInfo",
    "motorcycle_info",
    "motorcycle_actuator_limits",
    "MotorcycleEquations",
    "STATE_NAMES",
    "CONTROL_NAMES",
    "derive_equations",
    "motorcycle",
    "split_braking_traction",
    "SteadyTurn",
    "steady_turn",
    "motorcycle_state",
]
