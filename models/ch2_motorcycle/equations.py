"""Derivation of the Ch.2 equations of motion from the constrained Lagrangian (2.9)-(2.14)."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from singletrack.models.ch2_motorcycle.options import (
    BODY_PARAMS,
)
from singletrack.models.lagrange import (
    NonholonomicSystem,
    bloch_equations,
    generalized_forces,
    linear_form,
)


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


def param_symbols(names) -> dict:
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
    P = param_symbols(BODY_PARAMS)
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
