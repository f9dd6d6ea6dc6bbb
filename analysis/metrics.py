"""Scenario metrics of a closed-loop run: the stable keys of ``metrics.json``.

Keys (users and scripts read them; keep them stable):

``rms_position_error_m``, ``max_position_error_m``
    Distance from the rear contact C2 to the reference point the controller
    tracked at each control instant (``info_X_ref``, ``info_Y_ref``), m.
``lap_time_s``
    Time to complete one period of the reference (path parameter ``tau`` for
    path following, time for tracking), s; ``None`` where the run has no lap.
``max_roll_deg``, ``max_steer_deg``
    max |phi_b| and max |phi_s| (steering angle, 2.2), deg.
``max_slip_ratio_front``, ``max_slip_ratio_rear``
    max |lambda_fs|, max |lambda_rs|.
``max_slip_angle_front_deg``, ``max_slip_angle_rear_deg``
    max |gamma_f|, max |gamma_r|, deg.
``control_effort``
    Time average of ``(omega_sigma/1 s^-1)^2 + (lambda_fs/0.1)^2 + (lambda_rs/0.1)^2``
    (inputs normalized by their nominal limits), 1.
``wall_time_s``
    Wall-clock time of the simulation, s.

Two more keys (`OUTCOME_KEYS`) say how the run ended:

``outcome``
    ``"completed"`` (the run reached ``t_final`` with both wheels loaded),
    ``"fell"`` (stopped by a fall detector: a ``stop_when`` reason starting
    with ``"fall"``, `singletrack.mpc.simulation.roll_limit`), ``"wheel_lift"``
    (completed, but a normal load ``F_fz`` or ``F_rz`` went negative: the Ch.2
    model is physical only up to then, docs/errata.md) or ``"error"`` (NaN
    state or control, integrator failure, or another stop reason such as a
    wall-time budget).
``t_end_s``
    Time of the last sample, s (``t_final`` for a completed run).
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from singletrack.errors import ConfigError

__all__ = ["METRIC_KEYS", "OUTCOME_KEYS", "OUTCOMES", "run_outcome", "scenario_metrics"]

METRIC_KEYS = (
    "rms_position_error_m",
    "max_position_error_m",
    "lap_time_s",
    "max_roll_deg",
    "max_steer_deg",
    "max_slip_ratio_front",
    "max_slip_ratio_rear",
    "max_slip_angle_front_deg",
    "max_slip_angle_rear_deg",
    "control_effort",
    "wall_time_s",
)

#: the keys that describe how a run ended (a str and a float; not in METRIC_KEYS, whose values are numbers)
OUTCOME_KEYS = ("outcome", "t_end_s")
OUTCOMES = ("completed", "fell", "wheel_lift", "error")

_NORMALIZATION = {"omega_sigma": 1.0, "lambda_fs": 0.1, "lambda_rs": 0.1}


def _lap_time(ds: xr.Dataset, period: float | None) -> float | None:
    if period is None or not math.isfinite(period):
        return None
    if "info_tau" in ds:
        tau = ds["info_tau"].values
        t = ds["control_time"].values
        target = tau[0] + period
        if tau[-1] < target:
            return None
        i = int(np.argmax(tau >= target))
        # Linear interpolation between the two control instants that bracket the lap.
        return float(t[i - 1] + (target - tau[i - 1]) / (tau[i] - tau[i - 1]) * (t[i] - t[i - 1]) - t[0])
    t = ds["time"].values
    return float(period) if t[-1] - t[0] >= period - 1e-9 else None


def run_outcome(ds: xr.Dataset) -> str:
    """One of `OUTCOMES` for a `simulate` result (rules in the module docstring)."""
    term = str(ds.attrs.get("termination", ""))
    if term == "stop_when":
        return "fell" if str(ds.attrs.get("termination_detail", "")).startswith("fall") else "error"
    if term != "completed":
        return "error"
    if "F_fz" in ds and "F_rz" in ds:
        loads = np.minimum(ds["F_fz"].values, ds["F_rz"].values)
        if np.any(np.isfinite(loads) & (loads < 0.0)):
            return "wheel_lift"
    return "completed"


def scenario_metrics(ds: xr.Dataset, period: float | None = None) -> dict:
    """Metrics of a closed-loop run.

    Parameters
    ----------
    ds : xarray.Dataset
        A `singletrack.mpc.simulation.simulate` result of a motorcycle run whose
        controller reports ``X_ref`` and ``Y_ref`` in its info.
    period : float, optional
        Period of the reference: in ``tau`` for path following, in s for tracking.

    Returns
    -------
    dict
        The keys of `METRIC_KEYS` and `OUTCOME_KEYS`.
    """
    for name in ("info_X_ref", "info_Y_ref", "phi_b", "phi_s", "lambda_fs", "lambda_rs", "gamma_f", "gamma_r"):
        if name not in ds:
            raise ConfigError(f"scenario_metrics: dataset lacks '{name}'; accepted: a motorcycle closed-loop run")
    tc = ds["control_time"].values
    X = ds["X"].sel(time=tc).values
    Y = ds["Y"].sel(time=tc).values
    err = np.hypot(X - ds["info_X_ref"].values, Y - ds["info_Y_ref"].values)
    t = ds["time"].values
    effort = sum((ds[k].values / s) ** 2 for k, s in _NORMALIZATION.items())
    duration = t[-1] - t[0]
    return {
        "rms_position_error_m": float(np.sqrt(np.mean(err**2))),
        "max_position_error_m": float(err.max()),
        "lap_time_s": _lap_time(ds, period),
        "max_roll_deg": math.degrees(float(np.abs(ds["phi_b"].values).max())),
        "max_steer_deg": math.degrees(float(np.abs(ds["phi_s"].values).max())),
        "max_slip_ratio_front": float(np.abs(ds["lambda_fs"].values).max()),
        "max_slip_ratio_rear": float(np.abs(ds["lambda_rs"].values).max()),
        "max_slip_angle_front_deg": math.degrees(float(np.abs(ds["gamma_f"].values).max())),
        "max_slip_angle_rear_deg": math.degrees(float(np.abs(ds["gamma_r"].values).max())),
        "control_effort": float(np.trapezoid(effort, t) / duration) if duration > 0 else 0.0,
        "wall_time_s": float(ds.attrs.get("wall_time", float("nan"))),
        "outcome": run_outcome(ds),
        "t_end_s": float(t[-1]),
    }
