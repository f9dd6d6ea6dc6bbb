"""The trunk dynamics (5.9) derived from the Lagrangian of App. F, (F.1) as printed, and the level shoulder (5.17)."""

from __future__ import annotations

import casadi as ca

from singletrack.errors import ModelError
from singletrack.models.lagrange import NonholonomicSystem, bloch_equations
from singletrack.models.rider_ch5.kinematics import KinematicSymbols, Rx, Ry, Rz, _e
from singletrack.models.rider_ch5.params import _p


def trunk_dynamics(s: KinematicSymbols):
    """Driving torques ``tau_h = [tau_phi_h, tau_theta]`` (5.9), derived, N m, shape (2, 1).

    Lagrangian of App. F, ``L = m/2 |v_B|^2 + m_h/2 |v_H|^2 - V``, with the bicycle and the trunk
    as point masses at ``B`` and ``H = S + h_h R_x(phi_h) R_y(theta) e_x``, written in the ground
    frame with the rear contact ``(X, Y)`` as fiber coordinates of the rolling constraint
    ``Xdot = cos(psi) sigmadot, Ydot = sin(psi) sigmadot`` (``sigmadot = v_b``). The constrained
    Lagrange equations (:func:`~singletrack.models.lagrange.bloch_equations`) of the base
    coordinates ``phi_h, theta`` are the two rows of (5.9); the bicycle mass ``m`` does not
    enter them. The spin ``phi`` does not enter either (point-mass trunk).
    """
    q = _p(s.p)
    phi_h, theta, phi_b = s.q[0], s.q[1], s.q[3]
    XY = ca.SX.sym("XY", 2)
    dXY = ca.SX.sym("dXY", 2)
    rdot = ca.SX.sym("rdot", 5)
    rddot = ca.SX.sym("rddot", 5)
    r_sym = ca.SX.sym("r", 5)
    A = ca.vertcat(ca.horzcat(0, 0, 0, 0, -ca.cos(r_sym[3])), ca.horzcat(0, 0, 0, 0, -ca.sin(r_sym[3])))
    S_R = Rx(r_sym[2]) @ ca.vertcat(q["l_s"], 0, -q["h_s"])
    H_N = ca.vertcat(XY, 0) + Rz(r_sym[3]) @ (S_R + q["h_h"] * Rx(r_sym[0]) @ Ry(r_sym[1]) @ _e(0))
    coords = ca.vertcat(r_sym, XY)
    vel = ca.vertcat(rdot, dXY)
    vH = ca.jtimes(H_N, coords, vel)
    L = 0.5 * q["m_h"] * ca.dot(vH, vH) + q["m_h"] * q["g"] * H_N[2]  # V = -m g z (z down)
    sysm = NonholonomicSystem(r_sym, rdot, rddot, XY, dXY, A, L)
    E = bloch_equations(sysm, ca.SX.zeros(5, 1))[0:2]
    # Map onto the module's symbols: rdot = [dphi_h, dtheta, dphi_b, dpsi, v], rddot likewise.
    # Yaw, arc length and (X, Y) drop out (invariance of L under ground translations and
    # rotations); they are evaluated at 0 to shorten the expression graph.
    E = ca.substitute(E, ca.vertcat(r_sym, rdot, rddot, XY),
                      ca.vertcat(phi_h, theta, phi_b, 0, 0,
                                 s.dq[0], s.dq[1], s.dq[3], s.dq[4], s.v,
                                 s.ddq[0], s.ddq[1], s.ddq[3], s.ddq[4], s.dv, 0, 0))
    if ca.depends_on(E, ca.vertcat(s.q[2], s.dq[2], s.ddq[2])):
        raise ModelError("trunk_dynamics: the spin phi entered the point-mass trunk equations")
    return ca.simplify(E)


def printed_trunk_dynamics(s: KinematicSymbols):
    """(5.9) with M, G of App. F and C of (F.1), exactly as printed, N m, shape (2, 1)."""
    q = _p(s.p)
    mh, hh, hs, ls, g = q["m_h"], q["h_h"], q["h_s"], q["l_s"], q["g"]
    ph, th, pb = s.q[0], s.q[1], s.q[3]
    dph, dth, dpb, dps = s.dq[0], s.dq[1], s.dq[3], s.dq[4]
    ddpb, ddps = s.ddq[3], s.ddq[4]  # the trunk's own accelerations are not read below
    v, dv = s.v, s.dv
    sh, ch, st, ct, sb, cb = ca.sin(ph), ca.cos(ph), ca.sin(th), ca.cos(th), ca.sin(pb), ca.cos(pb)
    cbh, sbh = ca.cos(pb - ph), ca.sin(pb - ph)
    C1 = (mh * hh * (ls * ch * st + hh * ch * st * ct) * ddps + mh * hs * hh * cbh * st * ddpb
          + mh * hh**2 * ca.sin(2 * th) * dth * dph - mh * hs * hh * sbh * st * dpb**2
          - 2 * mh * hh**2 * ch * st**2 * dth * dps - mh * hh * (hh * sh * ch * st**2 + hs * sb * ch * st) * dps**2
          + mh * hh * ch * st * v * dps)
    C2 = ((mh * hs * hh * sb * st + mh * ls * hh * ct * sh + mh * hh**2 * sh) * ddps - mh * hs * hh * sbh * ct * ddpb
          - mh * hh * st * dv + 2 * mh * hs * hh * cb * st * dpb * dps + 2 * mh * hh**2 * st**2 * ch * dph * dps
          - mh * hs * hh * cbh * ct * dpb**2
          - mh * hh * (hh * sh**2 * st * ct + hs * sb * sh * ct - ls * st) * dps**2 + mh * hh * sh * ct * v * dps
          - mh * hh**2 * st * ct * dph**2 + mh * hh**2 * st * ct * dps**2)
    M = ca.vertcat(ca.horzcat(mh * hh**2 * st**2, 0, 0), ca.horzcat(0, mh * hh**2, 0))
    G = ca.vertcat(-mh * g * hh * sh * st, mh * g * hh * ch * ct)
    return M @ s.ddq[0:3] + ca.vertcat(C1, C2) + G


def printed_output_jacobian(s: KinematicSymbols) -> dict[str, ca.SX]:
    """Entries H11, H12, H14, H21, H22, H24 of (5.20) exactly as printed, N m/rad.

    The print differentiates (5.9) with the rates and accelerations held fixed (and
    ``phi_b'' = 0``); compare with ``jacobian(trunk_dynamics, q)`` at fixed rates. For errata only.
    """
    q = _p(s.p)
    mh, hh, hs, ls, g = q["m_h"], q["h_h"], q["h_s"], q["l_s"], q["g"]
    ph, th, pb = s.q[0], s.q[1], s.q[3]
    dph, dth, dpb, dps = s.dq[0], s.dq[1], s.dq[3], s.dq[4]
    ddph, ddps = s.ddq[0], s.ddq[4]
    v, dv = s.v, s.dv
    S_, C_ = ca.sin, ca.cos
    H11 = (-mh * hh * (ls * S_(ph) * S_(th) + hh * S_(ph) * S_(th) * C_(th)) * ddps
           + mh * hs * hh * C_(pb - ph) * S_(th) * dpb**2 + 2 * mh * hh**2 * S_(ph) * S_(th) ** 2 * dth * dps
           + mh * hh * (-hh * C_(2 * ph) * S_(th) ** 2 + hs * S_(pb) * S_(ph) * S_(th)) * dps**2
           - mh * hh * S_(ph) * S_(th) * v * dps - mh * g * hh * C_(ph) * S_(th))
    H12 = (2 * mh * hh**2 * S_(th) * C_(th) * ddph + mh * hh * (ls * C_(ph) * C_(th) + hh * C_(ph) * C_(2 * th)) * ddps
           + 2 * mh * hh**2 * C_(2 * th) * dth * dph - mh * hs * hh * S_(pb - ph) * C_(th) * dpb**2
           - 2 * mh * hh**2 * C_(ph) * S_(2 * th) * dth * dps
           - mh * hh * (hh * S_(ph) * C_(ph) * S_(2 * th) + hs * S_(pb) * C_(ph) * C_(th)) * dps**2
           + mh * hh * C_(ph) * C_(th) * v * dps - mh * g * hh * S_(ph) * C_(th))
    H21 = ((mh * ls * hh * C_(th) * C_(ph) + mh * hh**2 * C_(ph)) * ddps
           - 2 * mh * hh**2 * S_(th) ** 2 * S_(ph) * dph * dps
           - mh * hs * hh * S_(pb - ph) * C_(th) * dpb**2
           - mh * hh * (hh * S_(2 * ph) * S_(th) * C_(th) + hs * S_(pb) * C_(ph) * C_(th)) * dps**2
           + mh * hh * C_(ph) * C_(th) * v * dps - mh * g * hh * S_(ph) * C_(th))
    H22 = ((mh * hs * hh * S_(pb) * C_(th) - mh * ls * hh * S_(th) * S_(ph)) * ddps - mh * hh * C_(th) * dv
           + 2 * mh * hs * hh * C_(pb) * C_(th) * dpb * dps + 2 * mh * hh**2 * S_(2 * th) * C_(ph) * dph * dps
           + mh * hs * hh * C_(pb - ph) * S_(th) * dpb**2
           - mh * hh * (hh * S_(ph) ** 2 * C_(2 * th) - hs * S_(pb) * S_(ph) * S_(th) - ls * C_(th)) * dps**2
           - mh * hh * S_(ph) * S_(th) * v * dps - mh * hh**2 * C_(2 * th) * dph**2 + mh * hh**2 * C_(2 * th) * dps**2
           - mh * g * hh * C_(ph) * S_(th))
    H24 = (mh * hs * hh * C_(pb) * S_(th) * ddps - 2 * mh * hs * hh * S_(pb) * S_(th) * dpb * dps
           + mh * hs * hh * S_(pb - ph) * C_(th) * dpb**2 - mh * hh * hh * S_(pb) * S_(ph) * C_(th) * dps**2)
    H14 = -2 * mh * hs * hh * S_(pb - ph) * S_(th) * dpb
    return {"H11": H11, "H12": H12, "H14": H14, "H21": H21, "H22": H22, "H24": H24}


#: Monomials in rates/accelerations used to compare (5.9) term by term.
def _monomials(s: KinematicSymbols):
    dph, dth, dpb, dps = s.dq[0], s.dq[1], s.dq[3], s.dq[4]
    return {
        "ddphi_h": s.ddq[0], "ddtheta": s.ddq[1], "ddphi_b": s.ddq[3], "ddpsi": s.ddq[4], "dv": s.dv,
        "dphi_h^2": dph**2, "dtheta^2": dth**2, "dphi_b^2": dpb**2, "dpsi^2": dps**2,
        "dphi_h*dtheta": dph * dth, "dphi_h*dphi_b": dph * dpb, "dphi_h*dpsi": dph * dps,
        "dtheta*dphi_b": dth * dpb, "dtheta*dpsi": dth * dps, "dphi_b*dpsi": dpb * dps,
        "v*dpsi": s.v * dps, "v*dphi_h": s.v * dph, "v*dtheta": s.v * dth, "v*dphi_b": s.v * dpb, "1": 1,
    }


def trunk_coefficients(expr, s: KinematicSymbols) -> dict[str, ca.SX]:
    """Coefficients of ``expr`` (2, 1), quadratic in rates and affine in accelerations.

    Returns a dict monomial -> (2, 1) coefficient in ``q, p`` (see ``_monomials``). The
    decomposition is exact (tests rebuild ``expr`` from it).
    """
    z = ca.DM.zeros
    rates = ca.vertcat(s.dq, s.v)
    acc = ca.vertcat(s.ddq, s.dv)
    out = {}
    zero_all = lambda e: ca.substitute(ca.substitute(e, rates, z(6)), acc, z(6))  # noqa: E731
    out["1"] = zero_all(expr)
    lin_acc = ca.jacobian(expr, acc)
    for name, idx in (("ddphi_h", 0), ("ddtheta", 1), ("ddphi_b", 3), ("ddpsi", 4), ("dv", 5)):
        out[name] = zero_all(lin_acc[:, idx])
    hess_names = {(0, 0): "dphi_h^2", (1, 1): "dtheta^2", (3, 3): "dphi_b^2", (4, 4): "dpsi^2",
                  (0, 1): "dphi_h*dtheta", (0, 3): "dphi_h*dphi_b", (0, 4): "dphi_h*dpsi",
                  (1, 3): "dtheta*dphi_b", (1, 4): "dtheta*dpsi", (3, 4): "dphi_b*dpsi",
                  (5, 4): "v*dpsi", (5, 0): "v*dphi_h", (5, 1): "v*dtheta", (5, 3): "v*dphi_b"}
    for (i, j), name in hess_names.items():
        d = ca.jacobian(ca.jacobian(expr, rates[i]), rates[j])
        out[name] = zero_all(d if i != j else 0.5 * d)
    return out


# ----------------------------------------------------------------------------- level shoulder
def level_shoulder(q_h):
    """Level-shoulder constraint ``s_c = s_phi_h c_phi + c_phi_h c_theta s_phi`` (5.17).

    It is the vertical (``z``) component of the shoulder axis ``y`` of ``I_h``, up to sign:
    ``(R_x(phi_h) R_y(theta) R_x(phi) e_y)_z = s_phi_h c_phi + c_phi_h c_theta s_phi``.
    """
    return ca.sin(q_h[0]) * ca.cos(q_h[2]) + ca.cos(q_h[0]) * ca.cos(q_h[1]) * ca.sin(q_h[2])
