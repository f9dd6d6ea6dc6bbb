"""The Ch.5 EKF state equation (5.16) and outputs (5.18) as a `singletrack.models.core.Model`."""

from __future__ import annotations

import casadi as ca

from singletrack.models.core import Model, ModelInfo
from singletrack.models.rider_ch5.kinematics import (
    bicycle_accel_inverse,
    kinematic_symbols,
    qb_dot,
    qh_dot,
    rider_accel_inverse,
)
from singletrack.models.rider_ch5.params import PARAM_NAMES, Ch5Params, _p, ch5_params
from singletrack.models.rider_ch5.trunk import level_shoulder, trunk_dynamics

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
