"""Ch.5 rotations, gyroscope kinematics (5.1)-(5.4) and accelerometer models (5.5)-(5.8) with their inverses."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from singletrack.models.lagrange import linear_form
from singletrack.models.rider_ch5.params import PARAM_NAMES, _p


def Rx(a):
    """Rotation about x by ``a`` (3, 3); works on SX and floats."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def Ry(a):
    """Rotation about y by ``a`` (3, 3)."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))


def Rz(a):
    """Rotation about z by ``a`` (3, 3)."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def _e(i):
    v = [0, 0, 0]
    v[i] = 1
    return ca.DM(v)


# ----------------------------------------------------------------------------- gyroscopes
def gyro_bicycle(phi_b, dphi_b, dpsi, p):
    """Bicycle IMU gyro reading (5.1), rad/s, shape (3, 1).

    ``omega_b = R_y(alpha)^T R_x(phi_b)^T [0, 0, psidot] + R_y(alpha)^T [phidot_b, 0, 0]``.
    """
    q = _p(p)
    return Ry(q["alpha"]).T @ (Rx(phi_b).T @ (dpsi * _e(2)) + dphi_b * _e(0))


def _rider_gyro_parts(q_h):
    """``omega_h = J(q_h) qdot_h + k(q_h) psidot`` of (5.2): returns J (3, 3), k (3, 1)."""
    phi_h, theta, phi = q_h[0], q_h[1], q_h[2]
    A = Rx(phi).T @ Ry(theta).T
    J = ca.horzcat(A @ _e(0), Rx(phi).T @ _e(1), _e(0))
    k = A @ Rx(phi_h).T @ _e(2)
    return J, k


def gyro_rider(q_h, dq_h, dpsi):
    """Rider IMU gyro reading (5.2), rad/s, shape (3, 1); ``q_h = [phi_h, theta, phi]``."""
    J, k = _rider_gyro_parts(q_h)
    return J @ dq_h + k * dpsi


def qb_dot(phi_b, omega_b, p):
    """``[phidot_b, psidot] = e(q_b; omega_b)`` (5.3), by inverting (5.1), shape (2, 1).

    The 2nd gyro axis ``omega_by = sin(phi_b) psidot`` is redundant and unused, as in (5.3).
    """
    q = _p(p)
    w = Ry(q["alpha"]) @ omega_b  # = [phidot_b, s phi_b psidot, c phi_b psidot]
    return ca.vertcat(w[0], w[2] / ca.cos(phi_b))


def qh_dot(q_h, omega_h, dpsi):
    """``qdot_h = f(q; omega_h, omega_b)`` (5.4), by solving (5.2) for ``qdot_h``, shape (3, 1).

    ``dpsi`` is the yaw rate of (5.3) (second row of :func:`qb_dot`). Singular at
    ``sin(theta) = 0`` (the X-Y-X gimbal lock), as (5.4).
    """
    J, k = _rider_gyro_parts(q_h)
    theta, phi = q_h[1], q_h[2]
    st, ct, sp, cp = ca.sin(theta), ca.cos(theta), ca.sin(phi), ca.cos(phi)
    # Closed-form inverse of J (det J = -sin(theta)); checked against solve() in the tests.
    Jinv = ca.vertcat(ca.horzcat(0, sp / st, cp / st), ca.horzcat(0, cp, -sp),
                      ca.horzcat(1, -ct * sp / st, -ct * cp / st))
    return Jinv @ (omega_h - k * dpsi)


def printed_qh_dot(q_h, phi_b, omega_h, omega_b, p):
    """(5.4) exactly as printed, shape (3, 1). For comparison with :func:`qh_dot` only."""
    q = _p(p)
    phi_h, theta, phi = q_h[0], q_h[1], q_h[2]
    sa, cA = ca.sin(q["alpha"]), ca.cos(q["alpha"])
    st, ct, sp, cp = ca.sin(theta), ca.cos(theta), ca.sin(phi), ca.cos(phi)
    sh, ch, cb = ca.sin(phi_h), ca.cos(phi_h), ca.cos(phi_b)
    A1 = ca.vertcat(ca.horzcat(0, sp / st, cp / st), ca.horzcat(0, cp, -sp),
                    ca.horzcat(1, -ct / st * sp, -ct / st * cp))
    A2 = ca.vertcat(ca.horzcat(sa * ct * ch / (cb * st), 0, -cA * ct * ch / (cb * st)),
                    ca.horzcat(sa * sh / cb, 0, -cA * sh / cb),
                    ca.horzcat(-sa * ch / (cb * st), 0, cA * ch / (cb * st)))
    return A1 @ omega_h + A2 @ omega_b


# ----------------------------------------------------------------------------- kinematics
@dataclass(frozen=True)
class KinematicSymbols:
    """Pure symbols of the rider-bicycle configuration, rates and accelerations.

    ``q = [phi_h, theta, phi, phi_b, psi]`` (5 coordinates of Sec. 5.3), ``dq``, ``ddq`` (5, 1);
    ``v, dv`` the bicycle speed and its rate at C2 (m/s, m/s^2); ``p`` the parameters (22, 1).
    """

    q: ca.SX
    dq: ca.SX
    ddq: ca.SX
    v: ca.SX
    dv: ca.SX
    p: ca.SX


def kinematic_symbols() -> KinematicSymbols:
    """Fresh symbols for the kinematic and dynamic expressions of this module."""
    return KinematicSymbols(ca.SX.sym("q", 5), ca.SX.sym("dq", 5), ca.SX.sym("ddq", 5),
                            ca.SX.sym("v"), ca.SX.sym("dv"), ca.SX.sym("p", len(PARAM_NAMES)))


def _point_acceleration_R(r_R, s: KinematicSymbols):
    """Acceleration in ``R`` components of a point at ``r_R(q)`` (in ``R``, relative to C2).

    ``a = [dv, v psidot, 0] + d^2 r/dt^2 + 2 w x dr/dt + dw/dt x r + w x (w x r)``
    with ``w = [0, 0, psidot]`` (rotation of ``R``), the derivatives taken in ``R``.
    C2 moves along the ``R`` x-axis at speed ``v`` (rolling without side slip).
    """
    q, dq, ddq = s.q, s.dq, s.ddq
    dr = ca.jtimes(r_R, q, dq)
    ddr = ca.jtimes(dr, q, dq) + ca.jtimes(dr, dq, ddq)
    w = ca.vertcat(0, 0, dq[4])
    dw = ca.vertcat(0, 0, ddq[4])
    a_c2 = ca.vertcat(s.dv, s.v * dq[4], 0)
    return a_c2 + ddr + 2 * ca.cross(w, dr) + ca.cross(dw, r_R) + ca.cross(w, ca.cross(w, r_R))


def _g_R(p):
    return ca.vertcat(0, 0, _p(p)["g"])


def bicycle_imu_position(s: KinematicSymbols):
    """Bicycle IMU position in ``R`` relative to C2, ``R_x(phi_b) r_bI``, ``r_bI = [p_x, 0, -p_z]``."""
    q = _p(s.p)
    return Rx(s.q[3]) @ ca.vertcat(q["p_x"], 0, -q["p_z"])


def seat_position(s: KinematicSymbols):
    """Seat point S in ``R`` relative to C2, ``R_x(phi_b) r_s``, ``r_s = [l_s, 0, -h_s]``."""
    q = _p(s.p)
    return Rx(s.q[3]) @ ca.vertcat(q["l_s"], 0, -q["h_s"])


def trunk_axis(q_h):
    """Unit trunk axis in ``R``: ``R_x(phi_h) R_y(theta) e_x`` (App. F ``rho_H / h_h``)."""
    return Rx(q_h[0]) @ Ry(q_h[1]) @ _e(0)


def accel_bicycle(s: KinematicSymbols):
    """Bicycle accelerometer reading (5.5), specific force in ``I_b``, m/s^2, shape (3, 1).

    Exact: includes the lateral acceleration ``v psidot`` of C2, which (5.5) omits by taking
    ``a_C2 = [vdot_b, 0, g]``, and reads ``R^T (a - g_N)`` (see module docstring).
    """
    q = _p(s.p)
    a = _point_acceleration_R(bicycle_imu_position(s), s)
    return (Rx(s.q[3]) @ Ry(q["alpha"])).T @ (a - _g_R(s.p))


def accel_rider(s: KinematicSymbols):
    """Rider accelerometer reading, specific force in ``I_h``, m/s^2, shape (3, 1).

    The IMU sits on the trunk axis at distance ``h`` from the seat, ``r_hI = [h, 0, 0]`` in ``I_h``
    (Sec. 5.3.2). Exact kinematics: no approximation of the trunk angular velocity.
    """
    q = _p(s.p)
    r = seat_position(s) + q["h"] * trunk_axis(s.q)
    a = _point_acceleration_R(r, s)
    R_Ih = Rx(s.q[0]) @ Ry(s.q[1]) @ Rx(s.q[2])
    return R_Ih.T @ (a - _g_R(s.p))


def printed_accel_bicycle(phi_b, dphi_b, ddphi_b, dpsi, ddpsi, dv, p):
    """(5.6) exactly as printed, m/s^2, shape (3, 1). For comparison only."""
    q = _p(p)
    sa, cA = ca.sin(q["alpha"]), ca.cos(q["alpha"])
    sb, cb = ca.sin(phi_b), ca.cos(phi_b)
    px, pz, g = q["p_x"], q["p_z"], q["g"]
    ax = (cA * dv + (cA * cb * pz - sa * cb * px) * dpsi * dphi_b + (sa * sb**2 * pz - cA * px) * dpsi**2
          + sa * pz * dphi_b**2 + (cA * sb * pz + sa * sb * px) * ddpsi - sa * cb * g)
    ay = cb * sb * pz * dpsi**2 + cb * px * ddpsi - pz * ddphi_b + sb * px * dpsi * dphi_b + sb * g
    az = (sa * dv + (sa * cb * pz + cA * cb * px) * dpsi * dphi_b - (cA * sb**2 * pz + sa * px) * dpsi**2
          - sa * pz * dphi_b**2 + (sa * sb * pz - cA * sb * px) * ddpsi + cA * cb * g)
    return ca.vertcat(ax, ay, az)


def bicycle_accel_inverse(s: KinematicSymbols, a_b):
    """``[vdot_b, psi'']`` from the bicycle accelerometer with ``phi_b'' = 0``, shape (2, 1).

    The derived analogue of (5.7): the ``x`` and ``y`` rows of :func:`accel_bicycle` are affine
    in ``(vdot_b, psi'')``; with the text's approximation ``phi_b'' = 0`` they are solved
    exactly (the text uses ``a_by`` alone and takes ``vdot_b`` from elsewhere).
    Depends on ``phi_b, phidot_b, psidot, v`` and ``a_b`` (3, 1).
    """
    a = ca.substitute(accel_bicycle(s), s.ddq[3], 0)
    unk = ca.vertcat(s.dv, s.ddq[4])
    J, b = linear_form(a[0:2], unk)
    return ca.solve(J, a_b[0:2] - b)


def rider_accel_inverse(s: KinematicSymbols, a_h):
    """``[phi_h'', theta'']`` from the rider accelerometer, shape (2, 1): the derived (5.8).

    The ``y`` and ``z`` rows of :func:`accel_rider` (perpendicular to the trunk axis) are affine
    in ``(phi_h'', theta'')``; they are solved with ``phi_b'' = 0`` (as the text) and with
    ``psi'', vdot_b`` left as symbols in ``s`` (substitute :func:`bicycle_accel_inverse`).
    """
    a = ca.substitute(accel_rider(s), s.ddq[3], 0)
    unk = ca.vertcat(s.ddq[0], s.ddq[1])
    J, b = linear_form(a[1:3], unk)
    return ca.solve(J, a_h[1:3] - b)
