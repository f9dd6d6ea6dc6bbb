"""Stationary bikebot with a single-gimbal gyro balancer (Ch.3, Sec. 3.3): (3.12)-(3.15), (3.20).

Forms
-----
``"torque"``  (3.12)-(3.13): states ``phi_b, dphi_b, phi_w, dphi_w`` (rad, rad/s), control
              the pivot-motor torque ``tau_m`` (N m).
``"velocity"`` (3.14)-(3.15): states ``phi_b, dphi_b, s_w`` with ``s_w = sin(phi_w)`` (x3 of the
              text), control the pivot velocity ``u_w = cos(phi_w) dphi_w`` (1/s), bounded by (3.16).
``"simplified"`` (3.20): ``dx2 = g/h_b sin x1 - I_wz omega_s/(m h_b^2) u``, same variables.

Assumed parameters (not in Table 3.1)
-------------------------------------
``I_wy = I_wx`` (flywheel inertia about the pivot axis: a disc symmetric about
its spin axis has equal diametral inertias), ``omega_s = 2 pi * 100 rad/s``
(6000 rpm, a typical CMG flywheel speed), ``s_w_max = sin(60 deg)`` and
``u_w_max = 2 rad/s`` for the limits (3.16).  These are assumptions; the text
gives none of them.

Note: (3.15) prints ``s_{2 x3}`` (``sin(2 x3)``); (3.12) gives
``sin(2 phi_w) dphi_w = 2 x3 u_w``, i.e. ``2 x3`` (errata). The roll
momentum (3.18) then obeys ``dp_x/dt = m g h_b sin x1`` (3.19) exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import casadi as ca

from singletrack._validate import in_range, one_of, positive
from singletrack.models.core import Mirror, Model, ModelInfo
from singletrack.models.params import BikebotParams, load_params

__all__ = ["GyroAssumptions", "GyroBicycleInfo", "gyro_bicycle"]


@dataclass(frozen=True)
class GyroAssumptions:
    """Gyro-balancer values Table 3.1 does not give (all assumed, see module docstring).

    Attributes
    ----------
    I_wy : float
        Flywheel inertia about the pivot axis, kg m^2 (default ``I_wx`` of Table 3.1 = 0.028).
    omega_s : float
        Flywheel spin rate, rad/s (default 6000 rpm).
    s_w_max : float
        Pivot-angle limit of (3.16) on ``sin(phi_w)``, in (0, 1).
    u_w_max : float
        Pivot-rate limit of (3.16), 1/s.
    """

    I_wy: float = 0.028
    omega_s: float = 2 * math.pi * 100.0
    s_w_max: float = math.sin(math.radians(60.0))
    u_w_max: float = 2.0

    def __post_init__(self) -> None:
        for k in ("I_wy", "omega_s", "u_w_max"):
            positive(f"GyroAssumptions.{k}", getattr(self, k))
        in_range("GyroAssumptions.s_w_max", self.s_w_max, 0.0, 1.0, closed=(False, False))  # sin(phi_w) of (3.16)


@dataclass(frozen=True)
class GyroBicycleInfo(ModelInfo):
    """`ModelInfo` of the gyro bicycle: the assumed balancer values and the model's form.

    Attributes
    ----------
    assumptions : GyroAssumptions
    form : {"torque", "velocity", "simplified"}
        (3.12)-(3.13), (3.14)-(3.15) or (3.20).
    """

    assumptions: GyroAssumptions = GyroAssumptions()
    form: str = "torque"


_PNAMES = ("m", "I_x", "I_wx", "I_wz", "I_wy", "h_b", "g", "omega_s")
_PUNITS = ("kg", "kg m^2", "kg m^2", "kg m^2", "kg m^2", "m", "m/s^2", "rad/s")


def gyro_bicycle(params: BikebotParams | None = None, form: Literal["torque", "velocity", "simplified"] = "velocity",
                 assumptions: GyroAssumptions = GyroAssumptions()) -> Model:
    """Gyro-balanced stationary bicycle, (3.12)-(3.13), (3.14)-(3.15) or (3.20).

    Returns
    -------
    Model
        See the module docstring for states and controls. Outputs: ``p_x``,
        the roll momentum (3.18) (kg m^2/s; velocity and torque forms), and
        ``I_s`` (kg m^2). Mirror: every variable flips sign.
    """
    one_of("gyro_bicycle: form", form, ("torque", "velocity", "simplified"))
    params = params or load_params("bikebot")
    p = ca.SX.sym("p", len(_PNAMES))
    m, I_x, I_wx, I_wz, I_wy, h_b, g, w_s = (p[i] for i in range(len(_PNAMES)))
    I_wxz = I_wz - I_wx
    pd = [params.m, params.I_x, params.I_wx, params.I_wz, assumptions.I_wy, params.h_b, params.g,
          assumptions.omega_s]
    if form == "torque":
        x = ca.SX.sym("x", 4)
        u = ca.SX.sym("u", 1)
        phi, dphi, pw, dpw = x[0], x[1], x[2], x[3]
        I_s = m * h_b**2 + I_x + I_wxz * ca.sin(pw) ** 2
        ddphi = (m * g * h_b * ca.sin(phi) - I_wxz * ca.sin(2 * pw) * dpw * dphi
                 - I_wz * ca.cos(pw) * dpw * w_s) / I_s                                         # (3.12)
        ddpw = (u[0] - I_wxz * dphi**2 * ca.cos(pw) * ca.sin(pw) + I_wz * dphi * w_s * ca.cos(pw)) / I_wy  # (3.13)
        xdot = ca.vertcat(dphi, ddphi, dpw, ddpw)
        s_w = ca.sin(pw)
        names, units = ["phi_b", "dphi_b", "phi_w", "dphi_w"], ["rad", "rad/s", "rad", "rad/s"]
        cnames, cunits, cb = ["tau_m"], ["N m"], None
        sb = ([-math.inf, -math.inf, -math.asin(assumptions.s_w_max), -math.inf],
              [math.inf, math.inf, math.asin(assumptions.s_w_max), math.inf])
        mirror = Mirror((-1.0,) * 4, (-1.0,))
    else:
        x = ca.SX.sym("x", 3)
        u = ca.SX.sym("u", 1)
        x1, x2, x3 = x[0], x[1], x[2]
        if form == "velocity":
            I_s = m * h_b**2 + I_x + I_wxz * x3**2
            f = m * g * h_b * ca.sin(x1) / I_s
            g1 = -(I_wxz * x2 * 2 * x3 + I_wz * w_s) / I_s     # (3.15) with 2 x3 for s_{2x3} (errata)
            dx2 = f + g1 * u[0]
        else:
            I_s = m * h_b**2 + 0 * x3
            dx2 = g / h_b * ca.sin(x1) - I_wz * w_s / (m * h_b**2) * u[0]                   # (3.20)
        xdot = ca.vertcat(x2, dx2, u[0])
        s_w = x3
        names, units = ["phi_b", "dphi_b", "s_w"], ["rad", "rad/s", "1"]
        cnames, cunits = ["u_w"], ["1/s"]
        cb = ([-assumptions.u_w_max], [assumptions.u_w_max])
        sb = ([-math.inf, -math.inf, -assumptions.s_w_max], [math.inf, math.inf, assumptions.s_w_max])
        mirror = Mirror((-1.0,) * 3, (-1.0,))
    p_x = (m * h_b**2 + I_x) * x[1] + I_wxz * x[1] * s_w**2 + I_wz * w_s * s_w                 # (3.18)
    return Model.from_casadi(
        f"gyro_bicycle_{form}", x, u, xdot, p,
        state_names=names, control_names=cnames, parameter_names=list(_PNAMES), p_default=pd,
        state_units=units, control_units=cunits, parameter_units=list(_PUNITS),
        state_bounds=sb, control_bounds=cb,
        outputs={"p_x": (p_x, "kg m^2/s"), "I_s": (I_s, "kg m^2")},
        mirror=mirror,
        info=GyroBicycleInfo(params=params, assumptions=assumptions, form=form,
                             equation={"torque": "(3.12)-(3.13)", "velocity": "(3.14)-(3.15)",
                                       "simplified": "(3.20)"}[form]),
    )
