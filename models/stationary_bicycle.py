"""Stationary bikebot balanced by steering (Ch.3, Sec. 3.2): (3.1)-(3.5) and the reduction (3.8).

States ``x = [phi_b, dphi_b]`` (roll angle, rad; roll rate, rad/s); control
``phi_g`` (the projected steering angle of (3.1)-(3.5), rad, bounded by
``|phi_g| <= pi/3`` as in the DOA analysis of Sec. 3.2.3).

* `delta_h_b` is the height change of B with the steering-mechanism correction (3.4);
* `stationary_bicycle(form="exact")` is the roll dynamics (3.5) with
  ``alpha = 1 - cos(2 xi phi_g / pi)``;
* `stationary_bicycle(form="simplified")` is (3.8): ``alpha`` frozen at 0.05,
  ``phidd = f1(phi_b) + f2(phi_b) phi_g``.

The text writes ``h`` in (3.5) and (3.8); it is ``h_b`` (Table 3.1 has no
other height), see the errata.  Both forms are exactly conservative for a
frozen steering angle: ``E = dphi^2/2 - A cos(phi) + B sin(phi)`` with
``phidd = A sin(phi) + B cos(phi)``.
"""

from __future__ import annotations

import math
from typing import Literal

import casadi as ca
import numpy as np

from singletrack._validate import one_of
from singletrack.models.core import Mirror, Model, ModelInfo
from singletrack.models.params import BikebotParams, load_params

__all__ = ["stationary_bicycle", "delta_h_b", "steering_gain", "phi_b_max_static", "ALPHA_SIMPLIFIED",
           "PHI_G_MAX"]

#: alpha of (3.8) ("small angle approximation").
ALPHA_SIMPLIFIED = 0.05
#: Steering bound of the DOA analysis, |phi_g| <= pi/3 (Sec. 3.2.3), rad.
PHI_G_MAX = math.pi / 3

_PNAMES = ("m", "I_x", "h_b", "l_b", "l", "l_t", "xi", "R_t", "g")
_PUNITS = ("kg", "kg m^2", "m", "m", "m", "m", "rad", "m", "m/s^2")


def steering_gain(p: BikebotParams) -> float:
    """Bracket of (3.5)/(3.8): ``l_t cos(xi) - 12 R_t xi (1 - sqrt(3)/2) / pi^2``, m."""
    return p.l_t * math.cos(p.xi) - 12.0 * p.R_t * p.xi / math.pi**2 * (1.0 - math.sqrt(3.0) / 2.0)


def phi_b_max_static(p: BikebotParams | None = None, beta_g: float = PHI_G_MAX) -> float:
    """Static controllable roll angle (3.7), rad: ``atan(l_b l_t cos(xi) beta_g / (h_b l))``."""
    p = p or load_params("bikebot")
    return math.atan(p.l_b * p.l_t * math.cos(p.xi) / (p.h_b * p.l) * beta_g)


def delta_h_b(phi_g, phi_b, p: BikebotParams | None = None, *, corrected: bool = True):
    """Height change of the mass centre B under steering, m: (3.1) or the corrected (3.4).

    Parameters
    ----------
    phi_g, phi_b : float or array_like (broadcast) or casadi expression
        Projected steering angle and roll angle, rad.
    p : BikebotParams, optional
        Table 3.1 by default.
    corrected : bool
        True: (3.4) with the contact-point movement (3.3) divided by the
        wheelbase ``l`` as the text's derivation ("deduct an angle
        Delta y_c1 / l") and (3.5) require -- the printed (3.4) omits ``/l``
        in its second term (errata). False: the linear model (3.1).
    """
    p = p or load_params("bikebot")
    lib = ca if isinstance(phi_g, (ca.SX, ca.MX)) or isinstance(phi_b, (ca.SX, ca.MX)) else np
    s, c = lib.sin(phi_b), lib.cos(phi_b)
    lin = p.l_b * p.l_t * math.cos(p.xi) / p.l * s * phi_g
    if not corrected:
        return lin
    shift = 12.0 * p.R_t * p.l_b * p.xi / (math.pi**2 * p.l) * (1.0 - math.cos(math.pi / 6)) * s * phi_g
    drop = p.l_b * p.R_t / p.l * c * (1.0 - lib.cos(2.0 * p.xi * phi_g / math.pi))
    return lin - shift - drop


def stationary_bicycle(params: BikebotParams | None = None,
                       form: Literal["exact", "simplified"] = "exact") -> Model:
    """Roll dynamics of the stationary bikebot under steering, (3.5) or (3.8).

    Parameters
    ----------
    params : BikebotParams, optional
        Table 3.1 (``load_params("bikebot")``) by default.
    form : {"exact", "simplified"}
        ``"exact"``: (3.5) with ``alpha(phi_g) = 1 - cos(2 xi phi_g/pi)``;
        ``"simplified"``: (3.8) with ``alpha = 0.05``.

    Returns
    -------
    Model
        States ``phi_b`` (rad), ``dphi_b`` (rad/s); control ``phi_g`` (rad,
        bounds ``+-pi/3``); parameters Table 3.1 (subset). Outputs ``f1``,
        ``f2`` (1/s^2, 1/(rad s^2)) of (3.8) evaluated with the model's alpha,
        and ``delta_h_b`` (3.4), m. Mirror: every variable flips sign.
    """
    one_of("stationary_bicycle: form", form, ("exact", "simplified"))
    params = params or load_params("bikebot")
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    p = ca.SX.sym("p", len(_PNAMES))
    m, I_x, h_b, l_b, l, l_t, xi, R_t, g = (p[i] for i in range(len(_PNAMES)))
    phi, dphi, phi_g = x[0], x[1], u[0]
    alpha = 1 - ca.cos(2 * xi * phi_g / math.pi) if form == "exact" else ALPHA_SIMPLIFIED
    inertia = I_x + m * h_b**2
    # "h" of (3.5)/(3.8) read as h_b (errata).
    f1 = m * g * ca.sin(phi) / inertia * (h_b + alpha * R_t * l_b / l)
    gain = l_t * ca.cos(xi) - 12 * R_t * xi / math.pi**2 * (1 - math.sqrt(3) / 2)
    f2 = m * g * l_b * ca.cos(phi) / (inertia * l) * gain
    xdot = ca.vertcat(dphi, f1 + f2 * phi_g)
    dh = (l_b * l_t * ca.cos(xi) / l * ca.sin(phi) * phi_g
          - 12 * R_t * l_b * xi / (math.pi**2 * l) * (1 - math.cos(math.pi / 6)) * ca.sin(phi) * phi_g
          - l_b * R_t / l * ca.cos(phi) * (1 - ca.cos(2 * xi * phi_g / math.pi)))
    pd = [getattr(params, k) for k in _PNAMES]
    return Model.from_casadi(
        f"stationary_bicycle_{form}", x, u, xdot, p,
        state_names=["phi_b", "dphi_b"], control_names=["phi_g"],
        parameter_names=list(_PNAMES), p_default=pd,
        state_units=["rad", "rad/s"], control_units=["rad"], parameter_units=list(_PUNITS),
        control_bounds=([-PHI_G_MAX], [PHI_G_MAX]),
        outputs={"f1": (f1, "1/s^2"), "f2": (f2, "1/s^2"), "delta_h_b": (dh, "m")},
        mirror=Mirror((-1.0, -1.0), (-1.0,)),
        info=ModelInfo(params=params, equation="(3.5)" if form == "exact" else "(3.8)"),
    )
