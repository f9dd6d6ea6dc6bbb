"""Seat force/torque sensing (5.10)-(5.13): wrench transformation, centre of pressure, torque and roll estimates."""

from __future__ import annotations

import numpy as np

from singletrack.errors import ModelError
from singletrack.models.rider_ch5.params import Ch5Params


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
