"""PSECR embedded sensor model of Sec. 4.4: output model (4.20)-(4.28), sigma_z (4.22)
/ App. D, and least-squares calibration (4.29)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from singletrack.errors import ConfigError, ModelError

__all__ = ["sigma_z", "gamma", "sensor_matrix", "v0", "Calibration", "calibrate", "friction_stress",
           "K_HAT_X", "K_HAT_Y", "K_SE_X", "K_SE_Y"]

# Calibrated K of Sec. 4.4.2, V/Pa (printed in V/MPa), and their standard errors.
K_HAT_X = np.array([[-3.01, 2.73], [-3.02, 4.84]]) * 1e-6
K_SE_X = np.array([[0.09, 0.18], [0.10, 0.23]]) * 1e-6
K_HAT_Y = np.array([[-3.32, 2.97], [-3.33, 5.03]]) * 1e-6
K_SE_Y = np.array([[0.13, 0.22], [0.11, 0.24]]) * 1e-6


def sigma_z(z, P_n, P_air, h):
    """Normal stress through the layer (4.22), Pa; z in [-h, h] (m), z = h at the road."""
    z = np.asarray(z, float)
    if np.any(np.abs(z) > h * (1 + 1e-12)):
        raise ConfigError(f"z = {z!r} m; accepted: in [-h, h] = [{-h}, {h}] m")
    return (P_n - P_air) * (z ** 3 / (4 * h ** 3) - 3 * z / (4 * h)) - (P_n + P_air) / 2


def gamma(h_C, h):
    """gamma_l of (4.25): tau at depth h_C over tau at z = h (Euler-Bernoulli shear)."""
    return (-np.asarray(h_C, float) ** 2 + 2 * np.asarray(h_C, float) * h + 3 * h * h) / (4 * h * h)


def sensor_matrix(K1, K2, A_s, angle, g1, g2):
    """K of (4.26), shape (2, 2), V/Pa: rows cells, columns (sigma_x, tau_Px)."""
    s = np.sin(angle)
    return np.array([[-K1 * A_s * s, K1 * A_s * g1 * s], [-K2 * A_s * s, K2 * A_s * g2 * s]])


def v0(K_l, A_s, angle, P_n, P_air, h, h_C, E, R_bend):
    """Static output (4.21) with sigma_x0 = -E h_C/(R_bend - h) and sigma_z(h_C), V.

    R_bend is R_o for cells 1, 2 (x) and R_c for cells 3, 4 (y).
    """
    s0 = -E * h_C / (R_bend - h)
    return K_l * A_s * (-sigma_z(h_C, P_n, P_air, h) * np.cos(angle) - s0 * np.sin(angle))


@dataclass(frozen=True)
class Calibration:
    """Least-squares K (4.29) and its standard errors, V/Pa, shape (2, 2)."""

    K: np.ndarray
    se: np.ndarray
    residual_std: np.ndarray


def calibrate(sigma_x, tau_Px, V_sigma, V_tau) -> Calibration:
    """K-hat = V_m sigma_m^+ of (4.29) with per-row OLS standard errors.

    Parameters
    ----------
    sigma_x : (M1,) applied sigma_x, Pa (tau = 0)
    tau_Px : (M2,) applied tau_Px, Pa (sigma = 0)
    V_sigma : (2, M1) and V_tau : (2, M2) measured V_s - V_0, V.
    """
    sx = np.asarray(sigma_x, float)
    tp = np.asarray(tau_Px, float)
    Vs = np.asarray(V_sigma, float)
    Vt = np.asarray(V_tau, float)
    if Vs.shape != (2, sx.size) or Vt.shape != (2, tp.size):
        raise ModelError(f"V_sigma {Vs.shape} / V_tau {Vt.shape} must be (2, M1) / (2, M2)")
    S = np.block([[sx[None, :], np.zeros((1, tp.size))], [np.zeros((1, sx.size)), tp[None, :]]])
    V = np.hstack([Vs, Vt])
    SSt = S @ S.T
    K = V @ S.T @ np.linalg.inv(SSt)
    R = V - K @ S
    dof = S.shape[1] - 2
    if dof <= 0:
        raise ModelError("need more than 2 calibration samples")
    s2 = (R ** 2).sum(axis=1) / dof
    se = np.sqrt(s2[:, None] * np.diag(np.linalg.inv(SSt))[None, :])
    return Calibration(K, se, np.sqrt(s2))


def friction_stress(V, K, kappa, m, stick: bool, sigma_x0: float | None = None):
    """P_fx of (4.26)-(4.28) from V = (V_s^1 - V_0^1, V_s^2 - V_0^2), Pa.

    sigma_Px = kappa |sigma_x|^m (4.27) in stick, kappa |sigma_x0|^m in slip.
    """
    sig, tau = np.linalg.solve(np.asarray(K, float), np.asarray(V, float))
    if stick:
        return tau + kappa * abs(sig) ** m
    if sigma_x0 is None:
        raise ConfigError("slip needs sigma_x0 (Pa), the sigma_x at which tau_Px saturated")
    return tau + kappa * abs(sigma_x0) ** m
