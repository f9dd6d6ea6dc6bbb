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

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from types import SimpleNamespace
from typing import Literal

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError
from singletrack.models import tires
from singletrack._validate import positive
from singletrack.models.core import Mirror, Model, ModelInfo
from singletrack.models.limits import ActuatorLimits
from singletrack.models.lagrange import (
    NonholonomicSystem,
    bloch_equations,
    generalized_forces,
    linear_form,
)
from singletrack.models.params import CoupledTireParams, MotorcycleParams, load_params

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

STATE_NAMES = ("X", "Y", "psi", "phi_b", "dphi_b", "v_rx", "v_ry", "sigma")
STATE_UNITS = ("m", "m", "rad", "rad", "rad/s", "m/s", "m/s", "1")
STATE_DESCRIPTIONS = (
    "rear contact C2, X in N",
    "rear contact C2, Y in N",
    "yaw angle",
    "roll angle of the rear frame",
    "roll rate",
    "longitudinal velocity of C2 in the wheelbase frame",
    "lateral velocity of C2 in the wheelbase frame",
    "kinematic steering variable tan(phi_g) = l/R (2.1)",
)
CONTROL_NAMES = ("omega_sigma", "lambda_fs", "lambda_rs")
CONTROL_UNITS = ("1/s", "1", "1")
CONTROL_DESCRIPTIONS = (
    "virtual steering velocity d(sigma)/dt (2.16)",
    "front longitudinal slip ratio (2.22), > 0 braking",
    "rear longitudinal slip ratio (2.22), > 0 braking, < 0 traction",
)
# Mirror about the X-Z plane: lateral quantities flip sign.
STATE_MIRROR = (1.0, -1.0, -1.0, -1.0, -1.0, 1.0, -1.0, -1.0)
CONTROL_MIRROR = (-1.0, 1.0, 1.0)

# Physical parameters that enter the symbolic model (the p vector), in order.
_BODY_PARAMS = ("m", "l_b", "l", "l_t", "h_b", "xi", "R_t", "g", "I_xx", "I_yy", "I_zz", "I_xz", "J_s", "C_d")
_PIECEWISE_TIRE_PARAMS = (
    "k_lambda", "lambda_sm", "lambda_max", "alpha_x",
    "k_gamma", "lambda_gm", "gamma_ratio_max", "alpha_y", "k_phi", "F_z_nominal",
)
_COUPLED_TIRE_PARAMS = ("k_0x", "k_0y", "a_1", "a_2", "a_3", "lambda_sm0", "lambda_max", "alpha_x",
                        "lambda_gm0", "x_max", "alpha_y")

TireKind = Literal["piecewise", "smooth", "coupled", "coupled_smooth", "none"]
_TIRE_KINDS = ("piecewise", "smooth", "coupled", "coupled_smooth", "none")


@dataclass(frozen=True)
class MotorcycleOptions:
    """Options of the Ch.2 motorcycle model.

    Attributes
    ----------
    tire : {"piecewise", "smooth", "coupled", "coupled_smooth", "none"}
        Exact piecewise-linear law (2.28)-(2.30) (the plant), its smooth
        variant (for gradient-based solvers), the coupled law (2.61)-(2.62),
        its smooth variant, or no tire forces at all ("none": the bare
        constrained mechanics, used for the energy check).
    sharpness : float
        Softplus sharpness of the smooth laws, 1/(slip ratio).  The smooth law
        is within ``tires.smooth_error_bound`` of the exact one: 31.6 N at the
        default for Table 2.1's longitudinal law at nominal load (0.8% of its
        4150 N peak); keep ``sharpness * x_m >~ 100``.
    v_eps : float
        Low-speed regularization of slip denominators, m/s (> 0).
    load_transfer : bool
        Normal loads from (2.31) (True) or static loads (False).
    """

    tire: TireKind = "piecewise"
    sharpness: float = 1000.0
    v_eps: float = 0.5
    load_transfer: bool = True

    def __post_init__(self) -> None:
        if self.tire not in _TIRE_KINDS:
            raise ConfigError(f"MotorcycleOptions.tire = {self.tire!r}; accepted: {', '.join(map(repr, _TIRE_KINDS))}")
        if not (self.sharpness > 0 and math.isfinite(self.sharpness)):
            raise ConfigError(f"MotorcycleOptions.sharpness = {self.sharpness!r}; accepted: finite > 0")
        if not (self.v_eps > 0 and math.isfinite(self.v_eps)):
            raise ConfigError(f"MotorcycleOptions.v_eps = {self.v_eps!r} m/s; accepted: finite > 0")

    @property
    def coupled(self) -> bool:
        return self.tire.startswith("coupled")

    @property
    def smooth(self) -> bool:
        return self.tire in ("smooth", "coupled_smooth")


@dataclass(frozen=True)
class MotorcycleInfo(ModelInfo):
    """`ModelInfo` of the Ch.2 motorcycle; ``model.info.find(MotorcycleInfo)`` tells a motorcycle apart.

    Attributes
    ----------
    params : MotorcycleParams
        Table 2.1 values the model was built with.
    tire_params : CoupledTireParams
        §2.6.1 constants of the coupled tire laws.
    options : MotorcycleOptions
        Tire law and regularizations.
    implicit : casadi.Function
        ``(x, u, acc, p) -> (residual, forces, loads, M, b, J_F)``: the implicit
        form of the equations of motion with the load transfer (2.31), see `motorcycle`.
    """

    tire_params: object = None
    options: MotorcycleOptions = MotorcycleOptions()
    implicit: object = None


def motorcycle_info(model: Model, who: str) -> MotorcycleInfo:
    """The `MotorcycleInfo` of ``model`` (or of the motorcycle it was derived from).

    Raises
    ------
    ConfigError
        When ``model`` is not built by `motorcycle` (nor derived from one); ``who`` names the caller.
    """
    info = model.info.find(MotorcycleInfo) if isinstance(model, Model) else None
    if info is None:
        raise ConfigError(f"{who}: model {getattr(model, 'name', model)!r} is not a motorcycle() model; "
                          "accepted: singletrack.models.motorcycle(...) or a model derived from it")
    return info


def motorcycle_actuator_limits(omega_sigma_max: float = 1.0, lambda_front_max: float = 0.1,
                               lambda_rear_max: float = 0.1) -> ActuatorLimits:
    """Actuator limits of the Ch.2 motorcycle's controls, shared by the plant, EIC, NMPC and compare.

    Parameters
    ----------
    omega_sigma_max : float
        ``|omega_sigma| = |d sigma / dt|`` limit, 1/s.
    lambda_front_max : float
        Front slip-ratio limit, 1: front brakes only, ``0 <= lambda_fs <= lambda_front_max``
        (Remark 2.3).
    lambda_rear_max : float
        Rear slip-ratio limit, 1: ``|lambda_rs| <= lambda_rear_max`` (drive and brake).
        The defaults 0.1 sit at the peaks ``lambda_sm`` of Table 2.1: beyond them the
        tire law falls and the slip is unstable.

    Returns
    -------
    ActuatorLimits
        Keyed by ``omega_sigma``, ``lambda_fs``, ``lambda_rs``.
    """
    w = positive("omega_sigma_max", omega_sigma_max, unit="1/s")
    lf = positive("lambda_front_max", lambda_front_max)
    lr = positive("lambda_rear_max", lambda_rear_max)
    return ActuatorLimits({"omega_sigma": (-w, w), "lambda_fs": (0.0, lf), "lambda_rs": (-lr, lr)})


@dataclass(frozen=True)
class MotorcycleEquations:
    """The derived equations of motion in residual form, divided by the mass m.

    ``E(q, qdot, acc, F) = M acc + b + J_F F`` with ``acc = (ddphi_b, dv_rx,
    dv_ry)``, rows (roll, longitudinal, lateral) as (2.17)-(2.19), and ``F =
    (F_fx, F_fy, F_rx, F_ry)`` the SAE tire forces on the vehicle.

    Attributes
    ----------
    state, control, acc, forces : casadi.SX
        Symbols, shapes (8,1), (3,1), (3,1), (4,1).
    params : dict of str -> casadi.SX
        Parameter symbols by name.
    residual : casadi.SX, shape (3, 1)
    mass_matrix : casadi.SX, shape (3, 3)
    force_matrix : casadi.SX, shape (3, 4)
    bias : casadi.SX, shape (3, 1)
    energy : casadi.SX, scalar
        ``T + V`` (2.9) with the inertia terms, J.
    a_Bx : casadi.SX, scalar
        Longitudinal acceleration of the CoM B in the wheelbase frame (App. B), linear in ``acc``.
    """

    state: ca.SX
    control: ca.SX
    acc: ca.SX
    forces: ca.SX
    params: dict
    residual: ca.SX
    mass_matrix: ca.SX
    force_matrix: ca.SX
    bias: ca.SX
    energy: ca.SX
    a_Bx: ca.SX


def _param_symbols(names) -> dict:
    return {n: ca.SX.sym(n) for n in names}


def derive_equations(params: dict | None = None, *, eliminate_psi: bool = True) -> MotorcycleEquations:
    """Derive the roll, longitudinal and lateral equations from (2.9)-(2.14).

    Parameters
    ----------
    params : dict of str -> casadi.SX or float, optional
        Values or symbols for ``m, l_b, l, l_t, h_b, xi, g, I_xx, I_yy, I_zz,
        I_xz, J_s, C_d``; fresh symbols when omitted.
    eliminate_psi : bool
        The residual is invariant under yaw (the Lagrangian is); True sets
        ``psi = 0`` in it to shorten the expression graph, False keeps it
        (the tests use that to check the invariance).

    Returns
    -------
    MotorcycleEquations
    """
    P = _param_symbols(_BODY_PARAMS)
    if params is not None:
        P.update({k: v for k, v in params.items() if k in P})
    m, l_b, l, l_t, h, xi = P["m"], P["l_b"], P["l"], P["l_t"], P["h_b"], P["xi"]
    g, Ixx, Iyy, Izz, Ixz, Js, Cd = P["g"], P["I_xx"], P["I_yy"], P["I_zz"], P["I_xz"], P["J_s"], P["C_d"]

    # Generalized coordinates: base r = (X, Y, phi_b, sigma), fiber s = psi.
    X, Y, phi, sigma = (ca.SX.sym(n) for n in ("X", "Y", "phi_b", "sigma"))
    Xd, Yd, phid, sigmad = (ca.SX.sym(n) for n in ("Xd", "Yd", "phid", "sigmad"))
    Xdd, Ydd, phidd, sigmadd = (ca.SX.sym(n) for n in ("Xdd", "Ydd", "phidd", "sigmadd"))
    psi, psid = ca.SX.sym("psi"), ca.SX.sym("psid")
    r, rd, rdd = ca.vertcat(X, Y, phi, sigma), ca.vertcat(Xd, Yd, phid, sigmad), ca.vertcat(Xdd, Ydd, phidd, sigmadd)
    cps, sps, cph, sph = ca.cos(psi), ca.sin(psi), ca.cos(phi), ca.sin(phi)

    # Velocity of C2 in the wheelbase frame (x along C2C1), from the inertial rates.
    vx = cps * Xd + sps * Yd
    vy = -sps * Xd + cps * Yd
    # CoM velocity (text after 2.9) and rear-frame angular velocity in body axes (3-1-2 Euler).
    vB = ca.vertcat(vx - h * psid * sph, vy + l_b * psid + h * phid * cph, h * phid * sph)
    omega_body = ca.vertcat(phid, psid * sph, psid * cph)
    inertia = ca.blockcat([[Ixx, 0, -Ixz], [0, Iyy, 0], [-Ixz, 0, Izz]])
    phis_dot = sigmad * cph / ca.cos(xi)  # (2.3)
    kinetic = 0.5 * m * ca.dot(vB, vB) + 0.5 * ca.mtimes([omega_body.T, inertia, omega_body]) + 0.5 * Js * phis_dot**2
    delta_hB = l_b * l_t * sigma * ca.cos(xi) / l * sph  # (2.6)
    potential = m * g * (h * cph - delta_hB)  # (2.9)
    lagrangian = kinetic - potential

    # Connection (2.5): psi_dot = sigma v_rx / l  <=>  sdot + A rdot = 0.
    A = ca.horzcat(-sigma / l * cps, -sigma / l * sps, 0, 0)
    system = NonholonomicSystem(r, rd, rdd, psi, psid, A, lagrangian)

    # Applied forces through virtual power at the contact points (SAE, forces on the vehicle).
    F_fx, F_fy, F_rx, F_ry = (ca.SX.sym(n) for n in ("F_fx", "F_fy", "F_rx", "F_ry"))
    forces = ca.vertcat(F_fx, F_fy, F_rx, F_ry)
    root = ca.sqrt(1 + sigma**2)
    vC1 = ca.vertcat(vx, vy + l * psid)  # front contact C1 = C2 + l i, horizontal velocity
    i_f = ca.vertcat(1, sigma) / root  # front wheel heading on the ground, tan(phi_g) = sigma
    j_f = ca.vertcat(-sigma, 1) / root
    drag_force = ca.SX.sym("F_drag")  # along -i at B, magnitude C_d v_rx |v_rx| substituted below
    power = (F_fx * ca.dot(vC1, i_f) + F_fy * ca.dot(vC1, j_f) + F_rx * vx + F_ry * vy
             - drag_force * vB[0])
    tau = generalized_forces(system.constrain(power), rd)
    E = bloch_equations(system, tau)

    # Keep the (X, Y, phi_b) rows; sigma is driven kinematically (2.16) and its row gives the steering torque.
    if ca.depends_on(E[:3], sigmadd):
        raise RuntimeError("derived base equations depend on the steering acceleration")
    E_lon = cps * E[0] + sps * E[1]
    E_lat = -sps * E[0] + cps * E[1]
    E_roll = E[2]

    # Change to the state variables: body velocities and their rates.
    phi_b, dphi_b, v_rx, v_ry, sig = phi, phid, ca.SX.sym("v_rx"), ca.SX.sym("v_ry"), sigma
    ddphi, dv_rx, dv_ry = ca.SX.sym("ddphi_b"), ca.SX.sym("dv_rx"), ca.SX.sym("dv_ry")
    omega_sigma = ca.SX.sym("omega_sigma")
    psid_c = sig * v_rx / l
    subs_from = ca.vertcat(Xd, Yd, Xdd, Ydd, phidd, sigmad, drag_force)
    subs_to = ca.vertcat(
        cps * v_rx - sps * v_ry,
        sps * v_rx + cps * v_ry,
        cps * dv_rx - sps * dv_ry - psid_c * (sps * v_rx + cps * v_ry),
        sps * dv_rx + cps * dv_ry + psid_c * (cps * v_rx - sps * v_ry),
        ddphi,
        omega_sigma,
        Cd * v_rx * ca.fabs(v_rx),
    )
    residual = ca.substitute(ca.vertcat(E_roll, E_lon, E_lat), subs_from, subs_to) / m

    state = ca.vertcat(X, Y, psi, phi_b, dphi_b, v_rx, v_ry, sig)
    acc = ca.vertcat(ddphi, dv_rx, dv_ry)
    # psi drops out analytically (rotation invariance); evaluate it at 0 to shorten the expression graph.
    if eliminate_psi:
        residual = ca.substitute(residual, psi, 0)
    mass_matrix, rest = linear_form(residual, acc)
    force_matrix, bias = linear_form(rest, forces)

    energy_expr = ca.substitute(kinetic + potential, ca.vertcat(Xd, Yd, psid, sigmad),
                                ca.vertcat(cps * v_rx - sps * v_ry, sps * v_rx + cps * v_ry, psid_c, omega_sigma))
    energy_expr = ca.substitute(energy_expr, psi, 0)

    # CoM acceleration along i: d/dt(v_B . i) - psi_dot (v_B . j), rates along the state (App. B).
    vB_state = ca.substitute(ca.substitute(vB, ca.vertcat(Xd, Yd, psid), ca.vertcat(v_rx, v_ry, psid_c)), psi, 0)
    q_state = ca.vertcat(phi_b, dphi_b, v_rx, v_ry, sig)
    q_rate = ca.vertcat(dphi_b, ddphi, dv_rx, dv_ry, omega_sigma)
    a_Bx = ca.jtimes(vB_state[0], q_state, q_rate) - psid_c * vB_state[1]

    control_placeholder = ca.vertcat(omega_sigma, ca.SX.sym("lambda_fs"), ca.SX.sym("lambda_rs"))
    return MotorcycleEquations(
        state=state,
        control=control_placeholder,
        acc=acc,
        forces=forces,
        params=P,
        residual=residual,
        mass_matrix=mass_matrix,
        force_matrix=force_matrix,
        bias=bias,
        energy=energy_expr,
        a_Bx=a_Bx,
    )


def _regularized_speed(v, v_eps):
    """sqrt(v^2 + v_eps^2): |v| for |v| >> v_eps, relative error v_eps^2/(2 v^2); never zero."""
    return ca.sqrt(v**2 + v_eps**2)


def _tire_forces(P, opts: MotorcycleOptions, state, control, F_fz, F_rz):
    """Slip kinematics (2.22)-(2.27) and the tire laws; returns forces and slips (SAE)."""
    _, _, _, phi_b, _, v_rx, v_ry, sigma = (state[i] for i in range(8))
    omega_sigma, lambda_fs, lambda_rs = control[0], control[1], control[2]
    xi, R_t = P["xi"], P["R_t"]
    c_xi, s_xi, c_phi = ca.cos(xi), ca.sin(xi), ca.cos(phi_b)
    root = ca.sqrt(1 + sigma**2)

    # Rear side slip (2.22), regularized.
    lambda_rg = -v_ry / _regularized_speed(v_rx, opts.v_eps)
    # Front: contact velocity (2.24) in the wheelbase frame, resolved in the wheel's ground axes.
    phis_dot = omega_sigma * c_phi / c_xi  # (2.3)
    v_fx = v_rx
    v_fy = v_ry + sigma * v_rx - R_t * phis_dot * s_xi * c_phi  # (2.24), l psi_dot = sigma v_rx
    v_fxw = (v_fx + sigma * v_fy) / root
    v_fyw = (-sigma * v_fx + v_fy) / root
    lambda_fg = -v_fyw / _regularized_speed(v_fxw, opts.v_eps)
    phi_s = ca.atan(sigma * c_phi / c_xi)  # (2.2)
    camber_f = phi_b + phi_s * s_xi  # (2.7)

    if opts.coupled:
        # Coupled law (2.61)-(2.62): stiffnesses and peaks depend on the other slip.
        cp = SimpleNamespace(**{n: P[n] for n in _COUPLED_TIRE_PARAMS})
        camber_ratio = P["k_phi"] / P["k_gamma"]

        def law_parameters(lam_s, lam_g, camber):
            k_x, lam_sm, k_y, lam_gm = tires.coupled_parameters(
                lam_s, lam_g, cp, sharpness=opts.sharpness if opts.smooth else None)
            lam_eq = tires.camber_equivalent_slip(lam_g, camber, camber_ratio, 1.0)
            return (k_x, lam_sm, cp.lambda_max, cp.alpha_x), (k_y, lam_gm, cp.x_max, cp.alpha_y), lam_eq
    else:
        # Piecewise-linear law (2.28)-(2.30) with Table 2.1's stiffnesses.
        x_m_gamma = ca.tan(P["lambda_gm"])

        def law_parameters(lam_s, lam_g, camber):
            lam_eq = tires.camber_equivalent_slip(lam_g, camber, P["k_phi"], P["k_gamma"])
            return ((P["k_lambda"], P["lambda_sm"], P["lambda_max"], P["alpha_x"]),
                    (P["k_gamma"], x_m_gamma, P["gamma_ratio_max"], P["alpha_y"]), lam_eq)

    def force(x, k, x_m, x_max, alpha):
        if opts.smooth:
            return tires.smooth_piecewise_linear_force(x, k, x_m, x_max, alpha, opts.sharpness)
        return tires.piecewise_linear_force(x, k, x_m, x_max, alpha)

    def law(lam_s, lam_g, camber, F_z):
        """SAE forces on the vehicle; stiffnesses are per nominal load and scale with F_z ([1])."""
        law_x, law_y, lam_eq = law_parameters(lam_s, lam_g, camber)
        if opts.tire == "none":
            return 0 * F_z, 0 * F_z, lam_eq
        scale = F_z / P["F_z_nominal"]
        return -scale * force(lam_s, *law_x), scale * force(lam_eq, *law_y), lam_eq

    F_fx, F_fy, lam_feq = law(lambda_fs, lambda_fg, camber_f, F_fz)
    F_rx, F_ry, lam_req = law(lambda_rs, lambda_rg, phi_b, F_rz)
    slips = dict(lambda_fgamma=lambda_fg, lambda_rgamma=lambda_rg, lambda_feq=lam_feq, lambda_req=lam_req,
                 phi_s=phi_s, camber_f=camber_f, v_fxw=v_fxw)
    return ca.vertcat(F_fx, F_fy, F_rx, F_ry), slips


def motorcycle(
    params: MotorcycleParams | None = None,
    tire: TireKind = "piecewise",
    *,
    tire_params: CoupledTireParams | None = None,
    options: MotorcycleOptions | None = None,
) -> Model:
    """The Ch.2 motorcycle (2.16), (2.34) as a `Model`.

    Parameters
    ----------
    params : MotorcycleParams, optional
        Table 2.1 values (`singletrack.models.params.load_params("motorcycle")` by default).
    tire : {"piecewise", "smooth", "coupled", "coupled_smooth", "none"}
        Tire law; shorthand for ``options.tire``.
    tire_params : CoupledTireParams, optional
        §2.6.1 constants for the coupled laws (loaded by default).
    options : MotorcycleOptions, optional
        Full options; its ``tire`` wins over the ``tire`` argument when given.

    Returns
    -------
    Model
        States ``X, Y, psi, phi_b, dphi_b, v_rx, v_ry, sigma``; controls
        ``omega_sigma, lambda_fs, lambda_rs``; parameters by name; outputs
        ``phi_s`` (2.2), slips, tire forces, normal loads, ``M_s`` (2.12),
        accelerations and energy.  ``model.info.implicit`` (a `MotorcycleInfo`) is the
        implicit form ``(x, u, acc, p) -> (residual, forces, loads, M, b,
        J_F)`` with ``acc = (ddphi_b, dv_rx, dv_ry)``: ``residual = 0`` at the
        model's accelerations, the tire forces are SAE forces on the vehicle
        at the loads those accelerations imply (2.31).
    """
    opts = options if options is not None else MotorcycleOptions(tire=tire)
    params = params if params is not None else load_params("motorcycle")
    if not isinstance(params, MotorcycleParams):
        raise ConfigError(f"motorcycle: params must be MotorcycleParams, got {type(params).__name__}")
    names = list(_BODY_PARAMS) + list(_PIECEWISE_TIRE_PARAMS)
    values = {n: float(getattr(params, n)) for n in names}
    if opts.coupled:
        tire_params = tire_params if tire_params is not None else load_params("coupled_tire")
        for n in _COUPLED_TIRE_PARAMS:
            if n not in names:
                names.append(n)
            values[n] = float(getattr(tire_params, n))
    P = _param_symbols(names)
    eqs = derive_equations(P)
    state, acc = eqs.state, eqs.acc
    control = ca.SX.sym("u", 3)
    control_subs = lambda e: ca.substitute(e, eqs.control[0], control[0])  # noqa: E731

    _, _, psi, phi_b, dphi_b, v_rx, v_ry, sigma = (state[i] for i in range(8))
    m, l, l_b = P["m"], P["l"], P["l_b"]
    a_Bx = control_subs(eqs.a_Bx)
    if opts.load_transfer:
        height = P["h_b"] * ca.cos(phi_b)
        F_fz = l_b / l * m * P["g"] - height / l * m * a_Bx  # (2.31)
        F_rz = (l - l_b) / l * m * P["g"] + height / l * m * a_Bx
    else:
        F_fz = l_b / l * m * P["g"] + 0 * a_Bx
        F_rz = (l - l_b) / l * m * P["g"] + 0 * a_Bx
    forces, slips = _tire_forces(P, opts, state, control, F_fz, F_rz)

    # Forces are linear in the accelerations through the loads: solve the loop exactly.
    M = control_subs(eqs.mass_matrix)
    Jf = control_subs(eqs.force_matrix)
    b = control_subs(eqs.bias)
    G, F0 = linear_form(forces, acc)
    acc_sol = ca.solve(M + ca.mtimes(Jf, G), -(b + ca.mtimes(Jf, F0)))
    ddphi, dv_rx, dv_ry = acc_sol[0], acc_sol[1], acc_sol[2]
    # Implicit form E(x, u, acc) = M acc + b + J_F F(x, u, acc) = 0 (rows roll, longitudinal, lateral; / m),
    # with the tire forces and loads it uses: for controllers that invert the model and for implicit OCPs.
    p_syms = ca.vertcat(*[P[n] for n in names])
    implicit = ca.Function(
        "motorcycle_implicit", [state, control, acc, p_syms],
        [ca.mtimes(M, acc) + b + ca.mtimes(Jf, forces), forces, ca.vertcat(F_fz, F_rz), M, b, Jf],
        ["x", "u", "acc", "p"], ["residual", "forces", "loads", "M", "b", "J_F"],
    )

    psi_dot = sigma * v_rx / l
    xdot = ca.vertcat(
        ca.cos(psi) * v_rx - ca.sin(psi) * v_ry,
        ca.sin(psi) * v_rx + ca.cos(psi) * v_ry,
        psi_dot,
        dphi_b,
        ddphi,
        dv_rx,
        dv_ry,
        control[0],
    )
    solved = lambda e: ca.substitute(e, acc, acc_sol)  # noqa: E731
    F_num = solved(forces)
    F_fz_num, F_rz_num = solved(F_fz), solved(F_rz)
    R_t, l_t = P["R_t"], P["l_t"]
    camber_f = slips["camber_f"]
    M_s = l_t / ca.sqrt(1 + (l_t / R_t) ** 2) * (F_num[1] * ca.cos(camber_f) - F_fz_num * ca.sin(camber_f))  # (2.12)
    v_ref = _regularized_speed(v_rx, opts.v_eps)
    outputs = {
        "phi_s": (slips["phi_s"], "rad"),
        "psi_dot": (psi_dot, "rad/s"),
        "lambda_fgamma": (slips["lambda_fgamma"], "1"),
        "lambda_rgamma": (slips["lambda_rgamma"], "1"),
        "gamma_f": (ca.atan(slips["lambda_fgamma"]), "rad"),
        "gamma_r": (ca.atan(slips["lambda_rgamma"]), "rad"),
        "lambda_feq": (slips["lambda_feq"], "1"),
        "lambda_req": (slips["lambda_req"], "1"),
        "F_fx": (F_num[0], "N"),
        "F_fy": (F_num[1], "N"),
        "F_rx": (F_num[2], "N"),
        "F_ry": (F_num[3], "N"),
        "F_fz": (F_fz_num, "N"),
        "F_rz": (F_rz_num, "N"),
        "M_s": (M_s, "N*m"),
        "dv_rx": (dv_rx, "m/s^2"),
        "dv_ry": (dv_ry, "m/s^2"),
        "a_Bx": (solved(a_Bx), "m/s^2"),
        "a_lat": (dv_ry + psi_dot * v_rx, "m/s^2"),
        "omega_f": ((1 - control[1]) * slips["v_fxw"] / R_t, "rad/s"),
        "omega_r": ((1 - control[2]) * v_ref / R_t, "rad/s"),
        "energy": (control_subs(eqs.energy), "J"),
    }
    outputs = {k: (ca.substitute(v, eqs.control[0], control[0]), unit) for k, (v, unit) in outputs.items()}

    units = {f.name: params.unit(f.name) for f in fields(params)} if hasattr(params, "unit") else {}
    if opts.coupled and tire_params is not None and hasattr(tire_params, "unit"):
        units.update({n: tire_params.unit(n) for n in _COUPLED_TIRE_PARAMS})
    p_vec = ca.vertcat(*[P[n] for n in names])
    bounds_lo = [-math.inf, -math.inf, -math.inf, -math.pi / 2, -math.inf, -math.inf, -math.inf, -math.inf]
    bounds_hi = [math.inf, math.inf, math.inf, math.pi / 2, math.inf, math.inf, math.inf, math.inf]
    model = Model.from_casadi(
        f"motorcycle_{opts.tire}",
        state,
        control,
        xdot,
        p_vec,
        state_names=STATE_NAMES,
        control_names=CONTROL_NAMES,
        parameter_names=names,
        p_default=[values[n] for n in names],
        state_units=STATE_UNITS,
        control_units=CONTROL_UNITS,
        parameter_units=[units.get(n, "") for n in names],
        state_bounds=(bounds_lo, bounds_hi),
        control_bounds=([-math.inf, -1.0, -1.0], [math.inf, 1.0, 1.0]),
        outputs=outputs,
        mirror=Mirror(STATE_MIRROR, CONTROL_MIRROR),
        info=MotorcycleInfo(params=params, equation="(2.17)-(2.31)", tire_params=tire_params, options=opts,
                            implicit=implicit),
    )
    return model


def split_braking_traction(
    force_total: float,
    front_capacity: float,
) -> tuple[float, float]:
    """Distribute a total longitudinal force between the wheels (Remark 2.3).

    Traction (``force_total > 0``, forward) comes from the rear only.  Braking
    (``force_total < 0``) is taken by the front first, up to its capacity (the
    force at the peak slip ``lambda_sm``); the rest is braked at the rear.

    Parameters
    ----------
    force_total : float
        Required longitudinal force on the vehicle, N (SAE: forward positive).
    front_capacity : float
        Largest braking force the front tire can give (>= 0), N.

    Returns
    -------
    (front, rear) : tuple of float
        SAE forces on the vehicle, N; ``front <= 0``.
    """
    if not math.isfinite(force_total):
        raise ConfigError(f"split_braking_traction: force_total = {force_total!r}; accepted: finite")
    if not (front_capacity >= 0 and math.isfinite(front_capacity)):
        raise ConfigError(f"split_braking_traction: front_capacity = {front_capacity!r}; accepted: finite >= 0")
    if force_total >= 0:
        return 0.0, float(force_total)
    front = -min(-force_total, front_capacity)
    return float(front), float(force_total - front)


def motorcycle_state(**values: float) -> np.ndarray:
    """A state vector by name (missing entries zero), shape (8,)."""
    x = np.zeros(len(STATE_NAMES))
    for k, v in values.items():
        if k not in STATE_NAMES:
            raise ConfigError(f"motorcycle_state: unknown state '{k}'; accepted: {list(STATE_NAMES)}")
        x[STATE_NAMES.index(k)] = float(v)
    return x


@dataclass(frozen=True)
class SteadyTurn:
    """A steady turn of the Ch.2 motorcycle: constant ``v_rx``, ``sigma``, roll and side slip.

    Attributes
    ----------
    v_rx : float
        Longitudinal speed, m/s.
    sigma : float
        Kinematic steering variable (turn curvature times wheelbase), 1.
    phi_b : float
        Roll angle, rad.
    v_ry : float
        Lateral (sliding) velocity of C2, m/s.
    lambda_rs : float
        Rear slip ratio that holds the speed against drag, 1 (< 0: traction).
    state, control : numpy.ndarray, shapes (8,), (3,)
        The equilibrium in model order (X = Y = psi = 0).
    residual : float
        max |(ddphi_b, dv_rx, dv_ry)| at the solution.
    """

    v_rx: float
    sigma: float
    phi_b: float
    v_ry: float
    lambda_rs: float
    state: np.ndarray
    control: np.ndarray
    residual: float


def steady_turn(model: Model, v_rx: float, sigma: float, p=None, *, lambda_fs: float = 0.0,
                tol: float = 1e-12) -> SteadyTurn:
    """Solve for the steady turn at speed ``v_rx`` and steering ``sigma`` (Newton, exact Jacobian).

    Unknowns ``(phi_b, v_ry, lambda_rs)`` make ``ddphi_b = dv_rx = dv_ry = 0``
    with ``omega_sigma = 0``.  The roll root is the equilibrium of (2.54) with
    ``u^ext = 0`` (plus the rigid-frame term recorded in docs/errata.md, E6).

    Parameters
    ----------
    model : Model
        A model from `motorcycle`.
    v_rx : float
        Speed, m/s (> 0).
    sigma : float
        Steering variable; ``l / sigma`` is the turn radius of C2, m.
    p : array_like, optional
        Parameter vector (defaults to the model's).
    lambda_fs : float
        Front slip held fixed (0: free rolling).
    tol : float
        Residual tolerance, m/s^2 and rad/s^2.

    Returns
    -------
    SteadyTurn

    Raises
    ------
    SolverError
        If Newton's method does not reach ``tol``.
    """
    from singletrack.errors import SolverError

    if not (v_rx > 0 and math.isfinite(v_rx)):
        raise ConfigError(f"steady_turn: v_rx = {v_rx!r} m/s; accepted: finite > 0")
    if not math.isfinite(sigma):
        raise ConfigError(f"steady_turn: sigma = {sigma!r}; accepted: finite")
    ix = {n: i for i, n in enumerate(model.state_names)}
    pv = model.p_default if p is None else np.asarray(p, dtype=float)
    z = ca.SX.sym("z", 3)
    x = ca.SX.zeros(8)
    x[ix["phi_b"]], x[ix["v_ry"]], x[ix["v_rx"]], x[ix["sigma"]] = z[0], z[1], v_rx, sigma
    u = ca.vertcat(0.0, lambda_fs, z[2])
    f = model.f(x, u, pv)
    g = ca.Function("g", [z], [ca.vertcat(f[ix["dphi_b"]], f[ix["v_rx"]], f[ix["v_ry"]])])
    l, grav = float(pv[model.p.index("l")]), float(pv[model.p.index("g")])
    zk = np.array([math.atan(sigma * v_rx**2 / (l * grav)), 0.0, -0.005])
    jac = g.jacobian()
    res = np.inf
    for _ in range(60):
        r = np.array(g(zk)).ravel()
        res = float(np.abs(r).max())
        if res < tol:
            break
        J = np.array(jac(zk, r))
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        # Damped Newton: keep the roll step below 0.2 rad so the iterate stays in the valid lean range.
        zk = zk + step * min(1.0, 0.2 / max(abs(step[0]), 1e-300))
    if not res < tol:
        raise SolverError(f"steady_turn(v_rx={v_rx}, sigma={sigma}): Newton stopped at residual {res:.3g} > {tol:g}")
    state = motorcycle_state(phi_b=zk[0], v_ry=zk[1], v_rx=v_rx, sigma=sigma)
    return SteadyTurn(float(v_rx), float(sigma), float(zk[0]), float(zk[1]), float(zk[2]), state,
                      np.array([0.0, lambda_fs, zk[2]]), res)
