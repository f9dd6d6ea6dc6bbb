"""Metrics of one comparison run beyond `singletrack.analysis.metrics`: input rate, solver and load statistics,
and the success rule of the robustness study."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import xarray as xr

from singletrack.analysis.compare.cases import ACTUATOR_LIMITS
from singletrack.mpc import Termination

__all__ = ["WALL_BUDGET_REASON", "input_rate_rms", "solver_stats", "normal_load_stats", "run_success"]

#: Start of ``termination_detail`` (and of ``success_reason``) of a run stopped by its wall-time budget.
WALL_BUDGET_REASON = "wall-time budget exceeded"


def input_rate_rms(ds: xr.Dataset) -> float:
    """RMS rate of the applied inputs between control instants, normalized by the actuator limits, 1/s.

    ``sqrt(mean_j sum_i ((u_i(t_{j+1}) - u_i(t_j)) / (T s_i))^2)`` over the
    controller calls ``t_j`` (period ``T``), with ``s_i = ACTUATOR_LIMITS.scale(i)``
    the nominal limit of input ``i`` (1 1/s, 0.1, 0.1); 0 for fewer than two calls.
    """
    tc = ds["control_time"].values
    if tc.size < 2:
        return 0.0
    T = np.diff(tc)
    acc = np.zeros(tc.size - 1)
    for name in ACTUATOR_LIMITS.names:
        u = ds[name].sel(time=tc).values
        acc += (np.diff(u) / (T * ACTUATOR_LIMITS.scale(name))) ** 2
    return float(np.sqrt(np.mean(acc)))


def solver_stats(ds: xr.Dataset, kind: str) -> dict:
    """Controller step times and, for ``kind == "nmpc"``, solve times and fallbacks of a run, s.

    Keys ``step_time_median_s``, ``step_time_max_s`` (wall time of each
    ``controller.step``) and for NMPC ``solve_time_median_s``,
    ``solve_time_p95_s``, ``solve_time_max_s`` (the solver call alone) and
    ``fallbacks`` (count); None where the run has no such samples.
    """
    out: dict = {}
    wall = ds["controller_wall_time"].values if "controller_wall_time" in ds else np.array([])
    out["step_time_median_s"] = float(np.median(wall)) if wall.size else None
    out["step_time_max_s"] = float(wall.max()) if wall.size else None
    if kind in ("nmpc", "nmpc-multistage"):
        st = ds["info_solve_time"].values if "info_solve_time" in ds else np.array([])
        st = st[np.isfinite(st)]
        out["solve_time_median_s"] = float(np.median(st)) if st.size else None
        out["solve_time_p95_s"] = float(np.percentile(st, 95)) if st.size else None
        out["solve_time_max_s"] = float(st.max()) if st.size else None
        fb = ds["info_fallback"].values if "info_fallback" in ds else np.array([])
        out["fallbacks"] = int(np.nansum(fb.astype(float))) if fb.size else 0
    return out


def normal_load_stats(ds: xr.Dataset) -> dict:
    """``min_normal_load_N`` and ``wheel_lift_time_s`` (first time a normal load < 0; None if never).

    The Ch.2 model keeps both wheels on the ground: loads follow (2.31) and may turn negative, and
    the tire forces (proportional to the load) then reverse.  A run is only physical up to the
    first negative load (docs/errata.md, "Numerics and tools").
    """
    if "F_fz" not in ds or "F_rz" not in ds or ds["F_fz"].size == 0:
        return {"min_normal_load_N": None, "wheel_lift_time_s": None}
    loads = np.minimum(ds["F_fz"].values, ds["F_rz"].values)
    finite = np.isfinite(loads)
    lifted = np.flatnonzero(finite & (loads < 0.0))
    t = ds["F_fz"][ds["F_fz"].dims[0]].values
    return {"min_normal_load_N": float(loads[finite].min()) if finite.any() else None,
            "wheel_lift_time_s": float(t[lifted[0]]) if lifted.size else None}


def run_success(metrics: Mapping, error_limit_m: float = 5.0, fall_roll_deg: float = 60.0) -> tuple[bool, str]:
    """The success rule of the robustness study: ``(success, reason)``.

    A run succeeds when it completed (no fall: |phi_b| stayed below
    ``fall_roll_deg``; no NaN, integrator failure or exception) and its
    maximum position error is below ``error_limit_m``.  ``reason`` is ``"ok"``
    or says what failed first (fall time, error size, termination).
    """
    lift = metrics.get("wheel_lift_time_s")
    if isinstance(lift, (int, float)) and math.isfinite(lift):
        # the model has no wheel lift: once a normal load is negative the plant is nonphysical
        return False, f"wheel lift at {lift:.2f} s"
    term = str(metrics.get("termination", ""))
    if term != Termination.COMPLETED.value:
        t_end = metrics.get("t_end_s")
        when = f" at {t_end:.2f} s" if isinstance(t_end, (int, float)) and math.isfinite(t_end) else ""
        detail = str(metrics.get("termination_detail", ""))
        if term == Termination.STOP_WHEN.value and not detail.startswith(WALL_BUDGET_REASON):
            return False, f"fell{when}"
        if term == Termination.STOP_WHEN.value:
            return False, f"{WALL_BUDGET_REASON}{when}"
        detail = str(metrics.get("termination_detail", ""))[:80]
        return False, f"{term}{when}" + (f" ({detail})" if detail else "")
    roll = metrics.get("max_roll_deg")
    if roll is None or not math.isfinite(roll) or roll >= fall_roll_deg:
        return False, f"roll {roll} deg"
    err = metrics.get("max_position_error_m")
    if err is None or not math.isfinite(err) or err >= error_limit_m:
        return False, f"error {err:.2f} m" if isinstance(err, float) and math.isfinite(err) else "error undefined"
    return True, "ok"
