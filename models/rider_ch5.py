"""Rider-bicycle pose sensing (Ch.5): IMU kinematics, trunk dynamics, seat force/torque sensors.

Frames and conventions (SAE, z down, as Sec. 5.3)
-------------------------------------------------
``N`` is the ground frame, ``R`` the yaw frame (``R = N rotated by R_z(psi)``, origin at
the rear contact C2), ``B`` the bicycle frame ``R_x(phi_b)`` from ``R``, ``I_b`` the bicycle
IMU frame ``R_x(phi_b) R_y(alpha)`` and ``I_h`` the rider IMU frame ``R_x(phi_h) R_y(theta)
R_x(phi)`` (X-Y-X Euler angles from ``R``). The trunk axis is the ``x``-axis of ``I_h``:
``rho_H = h_h R_x(phi_h) R_y(theta) e_x`` (App. F), so an upright trunk has ``theta = 90
deg``. Gravity is ``g_N = [0, 0, g]``. Accelerometers read the *specific force*
``R^T (a - g_N)`` (a sensor at rest reads ``-g`` along its down axis); see the errata for
the sign the text uses in (5.5)-(5.6).

Contents
--------
* gyroscope kinematics (5.1)-(5.2) and their inverses (5.3)-(5.4) (derived, and the printed
  (5.4) for comparison);
* accelerometer models (5.5)-(5.6) derived from the exact point kinematics (including the
  lateral acceleration ``v_b psidot`` of C2 that (5.5) drops), and their inverses, the
  analogues of (5.7)-(5.8), with the text's approximation ``phi_b'' = 0``;
* the trunk dynamics (5.9) derived from the Lagrangian of App. F with
  :func:`singletrack.models.lagrange.bloch_equations`, and (F.1) as printed;
* the seat force/torque transformation (5.10), the centre of pressure, the torque estimates
  (5.11)-(5.12) and the roll estimate (5.13), with exact inverses used to synthesize sensor data;
* :func:`ekf_model`: the EKF state equation (5.16) and outputs (5.18) with the level-shoulder
  virtual measurement (5.17), as a :class:`singletrack.models.core.Model`.

Parameters
----------
Table 5.1 (``load_params("rider_sensing")``) lacks the trunk mass and length; they are
taken from Table 6.1 (``m_h = 65 kg``, ``h_h = 0.47 m``), the same rider-bicycle model of
the same dissertation. (For the Ch.5 subjects, 70 +- 7 kg, Winter's head-arms-trunk
fraction 0.678 would give 47 kg; the torques scale with ``m_h`` and the EKF uses the same
value as the synthetic truth, so the choice changes magnitudes, not the estimator.) The
remaining values the text does not give are in :class:`Ch5Assumptions`, each with its reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError, ModelError
from singletrack.models.core import Model, ModelInfo
from singletrack.models.lagrange import NonholonomicSystem, bloch_equations, linear_form
from singletrack.models.params import RiderBicycleParams, RiderSensingParams, load_params

__all__ = [
    "Ch5Assumptions",
    "Ch5Params",
    "ch5_params",
    "PARAM_NAMES",
    "Rx",
    "Ry",
    "Rz",
    "gyro_bicycle",
    "gyro_rider",
    "qb_dot",
    "qh_dot",
    "printed_qh_dot",
    "KinematicSymbols",
    "kinematic_symbols",
    "accel_bicycle",
    "accel_rider",
    "printed_accel_bicycle",
    "bicycle_accel_inverse",
    "rider_accel_inverse",
    "trunk_dynamics",
    "printed_trunk_dynamics",
    "trunk_coefficients",
    "printed_output_jacobian",
    "level_shoulder",
    "seat_wrench_from_sensor",
    "sensor_from_seat_wrench",
    "center_of_pressure",
    "load_cells_from_cop",
    "torque_estimates",
    "roll_from_seat_force",
    "seat_moments_from_torques",
    "ekf_model",
    "EKF_STATES",
    "EKF_INPUTS",
    "EKF_OUTPUTS",
]


# ----------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class Ch5Assumptions:
    """Ch.5 quantities the dissertation does not give, with the reason for each value.

    Attributes
    ----------
    h : float
        Rider IMU (level T6) to seat distance of (5.8), m. 0.40 m: the seat-to-T6 distance
        of a 1.76 m rider (seated hip-to-shoulder height ~0.55 m, T6 about 3/4 up).
    d_x, d_z : float
        Horizontal / vertical distance from the handlebar to the seat in (5.12), m. 0.55 m
        and 0.10 m: a mountain bike with a 0.26 m seat set-back (l_s) and a ~0.8 m
        seat-to-bar reach measured from C2.
    x_V, y_V : float
        Upright-trunk CoP in the seat frame, m ("obtained for each subject"): 0.05 m behind
        the load-cell midpoint offset, 0 laterally (a symmetric rider).
    tau_b : float
        Time constant of the gyro bias model (5.15), s; the text does not list it. 50 s: the
        order of the bias correlation time of consumer MEMS gyros (Allan-variance minimum
        at 10-100 s).
    sigma_b : float
        Stationary standard deviation of the bias (5.15), rad/s. 0.2 deg/s: in-run bias
        drift of consumer MEMS gyros after turn-on offset removal.
    """

    h: float = 0.40
    d_x: float = 0.55
    d_z: float = 0.10
    x_V: float = 0.05
    y_V: float = 0.0
    tau_b: float = 50.0
    sigma_b: float = math.radians(0.2)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ConfigError(f"Ch5Assumptions.{f.name} = {v!r}; accepted: a finite number")
        for name in ("h", "d_x", "tau_b", "sigma_b"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"Ch5Assumptions.{name} = {getattr(self, name)!r}; accepted: > 0")


#: Order of the CasADi parameter vector ``p`` of every symbolic function here.
PARAM_NAMES: tuple[str, ...] = (
    "alpha", "gamma", "g", "l_s", "h_s", "l_b", "h_b", "p_x", "p_z", "L_1", "L_x", "L_y", "L_m",
    "m_h", "h_h", "h", "d_x", "d_z", "x_V", "y_V", "tau_b", "sigma_b",
)


@dataclass(frozen=True)
class Ch5Params:
    """Everything Ch.5 needs: Table 5.1, the trunk of Table 6.1, and the assumptions.

    Attributes
    ----------
    sensing : RiderSensingParams
        Table 5.1 (SI).
    m_h, h_h : float
        Trunk point mass (kg) and its distance to the seat (m), Table 6.1.
    assumptions : Ch5Assumptions
    """

    sensing: RiderSensingParams
    m_h: float
    h_h: float
    assumptions: Ch5Assumptions = field(default_factory=Ch5Assumptions)

    def __post_init__(self) -> None:
        for name in ("m_h", "h_h"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"Ch5Params.{name} = {v!r}; accepted: a finite number > 0")

    def vector(self) -> np.ndarray:
        """Parameter vector in :data:`PARAM_NAMES` order, SI units, shape (22,)."""
        s, a = self.sensing, self.assumptions
        vals = {**s.as_dict(), "m_h": self.m_h, "h_h": self.h_h, **{f.name: getattr(a, f.name) for f in fields(a)}}
        return np.array([float(vals[k]) for k in PARAM_NAMES])

    def __getattr__(self, name: str):
        # Flat read access (p.alpha, p.h, ...) over the three sources.
        if name in ("sensing", "assumptions"):
            raise AttributeError(name)
        for src in (self.sensing, self.assumptions):
            if hasattr(src, name):
                return getattr(src, name)
        raise AttributeError(f"Ch5Params has no parameter {name!r}")


def ch5_params(sensing: RiderSensingParams | None = None, rider: RiderBicycleParams | None = None,
               assumptions: Ch5Assumptions | None = None) -> Ch5Params:
    """Default Ch.5 parameters: Table 5.1 + ``m_h, h_h`` of Table 6.1 + :class:`Ch5Assumptions`."""
    sensing = sensing or load_params("rider_sensing")
    rider = rider or load_params("rider_bicycle")
    return Ch5Params(sensing, rider.m_h, rider.h_h, assumptions or Ch5Assumptions())


def _p(p):
    """Unpack a parameter vector (SX or array) into a dict by name."""
    return {k: p[i] for i, k in enumerate(PARAM_NAMES)}


# ----------------------------------------------------------------------------- rotations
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


# ----------------------------------------------------------------------------- dynamics (5.9)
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
    ddph, ddth, ddpb, ddps = s.ddq[0], s.ddq[1], s.ddq[3], s.ddq[4]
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
    H21 = ((mh * ls * hh * C_(th) * C_(ph) + mh * hh**2 * C_(ph)) * ddps - 2 * mh * hh**2 * S_(th) ** 2 * S_(ph) * dph * dps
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


# ----------------------------------------------------------------------------- seat sensors (numpy)
def _np_Ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _skew(r):
    """Skew matrices of r (N, 3) -> (N, 3, 3): ``S(r) f = r x f``."""
    z = np.zeros(r.shape[0])
    return np.stack([np.stack([z, -r[:, 2], r[:, 1]], -1), np.stack([r[:, 2], z, -r[:, 0]], -1),
                     np.stack([-r[:, 1], r[:, 0], z], -1)], 1)


def _r_c(x_C, y_C, params: Ch5Params):
    g, L1 = params.gamma, params.L_1
    x_C, y_C = np.broadcast_arrays(np.asarray(x_C, float), np.asarray(y_C, float))
    return np.stack([-x_C + L1 * np.sin(g), -y_C, L1 * np.cos(g) * np.ones_like(x_C)], -1)


def seat_wrench_from_sensor(F_s, T_s, x_C, y_C, params: Ch5Params):
    """Hip-seat force and torque ``R_h, M_h`` in ``S_t`` from the JR3 readings (5.10).

    Parameters
    ----------
    F_s, T_s : array_like, shape (N, 3)
        JR3 forces (N) and torques (N m) in the sensor frame ``S_r``.
    x_C, y_C : array_like, shape (N,)
        CoP in ``S_t``, m.
    params : Ch5Params

    Returns
    -------
    R_h, M_h : numpy.ndarray, shape (N, 3)
        ``R_h = R_y(gamma) F_s``, ``M_h = S(r_c) R_y(gamma) F_s + R_y(gamma) T_s``.
    """
    F_s, T_s = np.atleast_2d(F_s), np.atleast_2d(T_s)
    R = _np_Ry(params.gamma)
    Rh = F_s @ R.T
    Mh = np.einsum("nij,nj->ni", _skew(_r_c(np.atleast_1d(x_C), np.atleast_1d(y_C), params)), Rh) + T_s @ R.T
    return Rh, Mh


def sensor_from_seat_wrench(R_h, M_h, x_C, y_C, params: Ch5Params):
    """Inverse of (5.10): JR3 readings ``F_s, T_s`` (N, 3) from ``R_h, M_h`` (N, 3) in ``S_t``."""
    R_h, M_h = np.atleast_2d(R_h), np.atleast_2d(M_h)
    R = _np_Ry(params.gamma)
    F_s = R_h @ R
    T_s = (M_h - np.einsum("nij,nj->ni", _skew(_r_c(np.atleast_1d(x_C), np.atleast_1d(y_C), params)), R_h)) @ R
    return F_s, T_s


def center_of_pressure(P, params: Ch5Params):
    """CoP ``(x_C, y_C)`` in ``S_t`` from the three load cells (Sec. 5.5), m.

    ``x_C = P_1/(P_1+P_2+P_3) L_x - L_m``, ``y_C = (P_2-P_3)/(2 (P_1+P_2+P_3)) L_y``.

    Parameters
    ----------
    P : array_like, shape (N, 3)
        Load-cell forces, N; their sum must be positive (the rider sits).
    """
    P = np.atleast_2d(np.asarray(P, float))
    tot = P.sum(axis=1)
    if np.any(tot <= 0):
        raise ModelError(f"center_of_pressure: load-cell sum <= 0 at {int(np.sum(tot <= 0))} samples; "
                         "accepted: a seated rider (positive total)")
    return P[:, 0] / tot * params.L_x - params.L_m, (P[:, 1] - P[:, 2]) / (2 * tot) * params.L_y


def load_cells_from_cop(x_C, y_C, total, params: Ch5Params):
    """Inverse of :func:`center_of_pressure`: ``P`` (N, 3) with the given CoP and total (N)."""
    x_C, y_C, total = (np.atleast_1d(np.asarray(a, float)) for a in (x_C, y_C, total))
    P1 = (x_C + params.L_m) / params.L_x * total
    d23 = 2 * y_C * total / params.L_y
    s23 = total - P1
    return np.stack([P1, 0.5 * (s23 + d23), 0.5 * (s23 - d23)], -1)


def torque_estimates(R_h, M_h, x_C, y_C, F_hx, F_hz, params: Ch5Params):
    """Torque measurements of (5.11)-(5.12), N m, each shape (N,).

    Returns
    -------
    tau_phi_h : numpy.ndarray
        (5.11) ``-M_x - R_z (y_C - y_V)``.
    tau_theta_c : numpy.ndarray
        The numerator of (5.12), ``-M_y + F_hx d_z + F_hz d_x - R_z (x_C - x_V)``, which equals
        ``tau_theta cos(phi_b - phi_h)``. The EKF uses it with ``cos(phi_b - phi_h)`` moved into
        the output map, so that the measurement does not depend on the state.
    """
    a = params.assumptions
    R_h, M_h = np.atleast_2d(R_h), np.atleast_2d(M_h)
    t1 = -M_h[:, 0] - R_h[:, 2] * (np.asarray(y_C) - a.y_V)
    t2 = -M_h[:, 1] + np.asarray(F_hx) * a.d_z + np.asarray(F_hz) * a.d_x - R_h[:, 2] * (np.asarray(x_C) - a.x_V)
    return t1, t2


def seat_moments_from_torques(tau_phi_h, tau_theta_c, R_z, x_C, y_C, F_hx, F_hz, params: Ch5Params):
    """Inverse of :func:`torque_estimates`: ``M_x, M_y`` (N,) giving those torques."""
    a = params.assumptions
    M_x = -np.asarray(tau_phi_h) - np.asarray(R_z) * (np.asarray(y_C) - a.y_V)
    M_y = (-np.asarray(tau_theta_c) + np.asarray(F_hx) * a.d_z + np.asarray(F_hz) * a.d_x
           - np.asarray(R_z) * (np.asarray(x_C) - a.x_V))
    return M_x, M_y


def roll_from_seat_force(R_h):
    """Bicycle roll estimate (5.13), ``atan(R_y / R_z)``, rad, shape (N,)."""
    R_h = np.atleast_2d(R_h)
    return np.arctan2(R_h[:, 1], R_h[:, 2])


# ----------------------------------------------------------------------------- EKF model
EKF_STATES = ("phi_h", "theta", "phi", "phi_b", "b_x", "b_y", "b_z")
EKF_INPUTS = ("w_hx", "w_hy", "w_hz", "w_bx", "w_by", "w_bz", "a_hx", "a_hy", "a_hz", "a_bx", "a_by", "a_bz", "v_b")
EKF_OUTPUTS = ("tau_phi_h", "tau_theta_c", "phi_b", "s_c")


def ekf_model(params: Ch5Params | None = None, bias_model: bool = True) -> Model:
    """The EKF system (5.16) with outputs (5.18), as a continuous-time `Model`.

    States (5.16): ``phi_h, theta, phi, phi_b`` (rad) and, with ``bias_model``, the rider-gyro
    random-walk bias ``b_x, b_y, b_z`` (rad/s) of (5.15). Inputs: the offset-corrected gyros
    ``omega_h - c_h``, ``omega_b - c_b`` (rad/s), the accelerometers ``a_h, a_b`` (m/s^2) and the
    encoder speed ``v_b`` (m/s). Rates: ``f(q; omega_h - b, omega_b)`` (5.4), ``e_1`` (5.3) and
    ``-b_i / tau_i`` (5.15).

    Outputs (5.18): ``tau_phi_h`` and ``tau_theta_c = tau_theta cos(phi_b - phi_h)`` from (5.9),
    with the rates from (5.3)-(5.4), ``psi'', vdot_b`` from :func:`bicycle_accel_inverse` and
    ``phi_h'', theta''`` from :func:`rider_accel_inverse` (all with ``phi_b'' = 0``); ``phi_b``
    (5.13); the level-shoulder constraint ``s_c`` (5.17), a virtual measurement of 0.
    """
    params = params or ch5_params()
    nb = 3 if bias_model else 0
    x = ca.SX.sym("x", 4 + nb)
    u = ca.SX.sym("u", len(EKF_INPUTS))
    s = kinematic_symbols()
    p = s.p
    q_h = x[0:3]
    phi_b = x[3]
    b = x[4:7] if bias_model else ca.SX.zeros(3)
    w_h, w_b, a_h, a_b, v = u[0:3], u[3:6], u[6:9], u[9:12], u[12]
    dqb = qb_dot(phi_b, w_b, p)
    dqh = qh_dot(q_h, w_h - b, dqb[1])
    tau_b = _p(p)["tau_b"]
    xdot = ca.vertcat(dqh, dqb[0], -b / tau_b) if bias_model else ca.vertcat(dqh, dqb[0])
    # Accelerations from the accelerometers (phi_b'' = 0).
    sub_q = ca.vertcat(q_h, phi_b, 0)
    sub_dq = ca.vertcat(dqh, dqb)
    base = lambda e: ca.substitute(e, ca.vertcat(s.q, s.dq, s.v), ca.vertcat(sub_q, sub_dq, v))  # noqa: E731
    dv_ddpsi = base(bicycle_accel_inverse(s, a_b))
    dd_h = ca.substitute(base(rider_accel_inverse(s, a_h)), ca.vertcat(s.dv, s.ddq[4], s.ddq[3]),
                         ca.vertcat(dv_ddpsi, 0))
    tau = trunk_dynamics(s)
    tau = ca.substitute(base(tau), ca.vertcat(s.ddq, s.dv),
                        ca.vertcat(dd_h, 0, 0, dv_ddpsi[1], dv_ddpsi[0]))
    outputs = {
        "tau_phi_h": (tau[0], "N m"),
        "tau_theta_c": (tau[1] * ca.cos(phi_b - q_h[0]), "N m"),
        "phi_b": (phi_b, "rad"),
        "s_c": (level_shoulder(q_h), "1"),
        "dv_b": (dv_ddpsi[0], "m/s^2"),
        "ddpsi": (dv_ddpsi[1], "rad/s^2"),
        "ddphi_h": (dd_h[0], "rad/s^2"),
        "ddtheta": (dd_h[1], "rad/s^2"),
        "dpsi": (dqb[1], "rad/s"),
    }
    names = list(EKF_STATES[: 4 + nb])
    units = ["rad"] * 4 + ["rad/s"] * nb
    return Model.from_casadi(
        "rider_ekf" + ("_bias" if bias_model else ""), x, u, xdot, p,
        state_names=names, control_names=list(EKF_INPUTS), parameter_names=list(PARAM_NAMES),
        p_default=params.vector(), state_units=units,
        control_units=["rad/s"] * 6 + ["m/s^2"] * 6 + ["m/s"],
        parameter_units=None, outputs=outputs,
        info=ModelInfo(params=params, equation="(5.16), (5.18)" + (" with gyro biases" if bias_model else "")),
    )
