"""Stationary rider-bicycle (Ch.6, Sec. 6.2.1): (6.3)-(6.4), derived from its Lagrangian.

States ``x = [phi_b, dphi_b, phi_h, dphi_h]`` (bicycle roll, rider-trunk roll; rad, rad/s);
controls ``u`` (the steering input of (6.4), N m: ``u = M g l_t l_b cos(xi)^2 tan(phi) / l``)
and ``tau_h`` (the human turning torque, N m), a *disturbance input*: it is a control slot
so that simulations and observers can drive it, but a balance controller never sets it.

The equations are derived here from ``T = M h_b^2 dphi_b^2/2 + m_h h_b h_h cos(phi_b - phi_h)
dphi_b dphi_h + m_h h_h^2 dphi_h^2/2`` and ``U = M g h_b cos(phi_b) + m_h g h_h cos(phi_h)``
(the bicycle at ``h_b``, the trunk a point mass ``h_h`` above the seat), which reproduce
M_11, C_s, G_s of (6.3).  Solving (6.3) for the accelerations gives f_2, b_1, b_2, b_1w, b_2w
of (6.4) as printed, and f_1 *without* the extra factor ``h_h`` the print has on its
velocity terms (dimensionally wrong; errata). `printed_f1` keeps the printed form for
comparison.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from singletrack.models.core import Mirror, Model, ModelInfo
from singletrack.models.params import RiderBicycleParams, load_params

__all__ = ["rider_bicycle", "steering_angle_from_input", "printed_f1"]

_PNAMES = ("m", "m_h", "h_b", "h_h", "l", "l_t", "l_b", "xi", "g")
_PUNITS = ("kg", "kg", "m", "m", "m", "m", "m", "rad", "m/s^2")


def _terms(x, p):
    """f1, f2, b1, b2, b1w, b2w of (6.4), solved from M_11 q'' + C_s q' + G_s = [u, tau_h] (6.3).

    ``x`` (4,), ``p`` (9,) casadi SX. M_11, C_s, G_s come from the Lagrangian of the module docstring.
    """
    m, m_h, h_b, h_h, l, l_t, l_b, xi, g = (p[i] for i in range(9))
    M = m + m_h
    x1, x2, x3, x4 = x[0], x[1], x[2], x[3]
    c13, s13 = ca.cos(x1 - x3), ca.sin(x1 - x3)
    M11 = ca.vertcat(ca.horzcat(M * h_b**2, m_h * h_b * h_h * c13), ca.horzcat(m_h * h_b * h_h * c13, m_h * h_h**2))
    Cq = ca.vertcat(m_h * h_b * h_h * s13 * x4**2, -m_h * h_b * h_h * s13 * x2**2)       # C_s(q, dq) dq
    G = ca.vertcat(-M * g * h_b * ca.sin(x1), -m_h * g * h_h * ca.sin(x3))
    det = M11[0, 0] * M11[1, 1] - M11[0, 1] ** 2
    Minv = ca.vertcat(ca.horzcat(M11[1, 1], -M11[0, 1]), ca.horzcat(-M11[0, 1], M11[0, 0])) / det
    free = Minv @ (-Cq - G)
    return free[0], free[1], Minv[0, 0], Minv[1, 0], Minv[0, 1], Minv[1, 1]


def printed_f1(x, params: RiderBicycleParams | None = None):
    """f_1 of (6.4) exactly as printed (velocity terms times an extra h_h), 1/s^2. For comparison only."""
    q = params or load_params("rider_bicycle")
    M = q.m + q.m_h
    x1, x2, x3, x4 = x
    s13, c13 = math.sin(x1 - x3), math.cos(x1 - x3)
    Mx = q.m + q.m_h * s13**2
    return ((M * math.sin(x1) - q.m_h * math.sin(x3) * c13) * q.g * q.h_h
            - (q.h_b * x2**2 * c13 + q.h_h**2 * x4**2) * q.m_h * q.h_h * s13) / (Mx * q.h_b * q.h_h)


def steering_angle_from_input(u, params: RiderBicycleParams | None = None):
    """Steering angle phi (rad) of the input ``u = M g l_t l_b cos(xi)^2 tan(phi)/l`` (N m)."""
    q = params or load_params("rider_bicycle")
    k = (q.m + q.m_h) * q.g * q.l_t * q.l_b * math.cos(q.xi) ** 2 / q.l
    return ca.atan(u / k) if isinstance(u, (ca.SX, ca.MX)) else np.arctan(np.asarray(u, dtype=float) / k)


def rider_bicycle(params: RiderBicycleParams | None = None) -> Model:
    """Stationary rider-bicycle (6.4) with the rider torque ``tau_h`` as a disturbance input.

    Returns
    -------
    Model
        States ``phi_b, dphi_b, phi_h, dphi_h``; controls ``u`` (N m), ``tau_h`` (N m).
        Outputs ``f1, f2`` (1/s^2), ``b1, b2, b1w, b2w`` (1/(kg m^2)), the
        steering angle ``phi`` (rad) and the mechanical energy ``energy`` (J),
        conserved when ``u = tau_h = 0``. Mirror: every variable flips sign.
    """
    params = params or load_params("rider_bicycle")
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 2)
    p = ca.SX.sym("p", len(_PNAMES))
    f1, f2, b1, b2, b1w, b2w = _terms(x, p)
    xdot = ca.vertcat(x[1], f1 + b1 * u[0] + b1w * u[1], x[3], f2 + b2 * u[0] + b2w * u[1])
    m, m_h, h_b, h_h, l, l_t, l_b, xi, g = (p[i] for i in range(9))
    M = m + m_h
    T = (0.5 * M * h_b**2 * x[1] ** 2 + m_h * h_b * h_h * ca.cos(x[0] - x[2]) * x[1] * x[3]
         + 0.5 * m_h * h_h**2 * x[3] ** 2)
    U = M * g * h_b * ca.cos(x[0]) + m_h * g * h_h * ca.cos(x[2])
    k = M * g * l_t * l_b * ca.cos(xi) ** 2 / l
    outputs = {"f1": (f1, "1/s^2"), "f2": (f2, "1/s^2"), "b1": (b1, "1/(kg m^2)"), "b2": (b2, "1/(kg m^2)"),
               "b1w": (b1w, "1/(kg m^2)"), "b2w": (b2w, "1/(kg m^2)"), "phi": (ca.atan(u[0] / k), "rad"),
               "energy": (T + U, "J")}
    return Model.from_casadi(
        "rider_bicycle", x, u, xdot, p,
        state_names=["phi_b", "dphi_b", "phi_h", "dphi_h"], control_names=["u", "tau_h"],
        parameter_names=list(_PNAMES), p_default=[getattr(params, k) for k in _PNAMES],
        state_units=["rad", "rad/s", "rad", "rad/s"], control_units=["N m", "N m"], parameter_units=list(_PUNITS),
        outputs=outputs, mirror=Mirror((-1.0,) * 4, (-1.0, -1.0)),
        info=ModelInfo(params=params, equation="(6.3)-(6.4); tau_h is the disturbance input"),
    )
