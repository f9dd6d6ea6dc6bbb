"""Closed-loop domain of attraction of the moving Ch.2 motorcycle: one perturbed run per case.

A case starts from the upright straight-line state at speed ``V`` with a roll and roll-rate
perturbation ``(phi_0, dphi_0)`` and runs the controller (NMPC or EIC, tracking the straight line
``X = V t, Y = 0``) on the exact piecewise-tire plant (`singletrack.mpc.simulation.simulate`, the
shared actuator limits of `motorcycle_actuator_limits`, no noise).

Success (the rule of issue 20): within ``t_final = 5 s`` the roll is back within ``tol = 2 deg``
and stays there -- the run completed (no fall past 60 deg, no non-finite state, no exception),
``|phi_b(t)| <= tol`` from some time ``t_in <= t_final - hold`` to the end (``hold = 0.5 s``, so
a roll crossing zero on its way out is not a success), and no wheel lifted (both normal loads
(2.31) stayed >= 0: past a negative load the model is not physical, `normal_load_stats`).

`doa_case` (``params dict, seed -> record dict``) is self-contained and pure in its parameters:
the campaign engine (`singletrack.analysis.campaign.engine.run_campaign`) pickles it by
reference; the plant and controller are cached per worker process (`_setup`).
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np

from singletrack._validate import in_range, one_of, positive
from singletrack.errors import ConfigError

__all__ = ["CONTROLLERS", "V_MAX", "speed_range", "check_speed", "StraightLine", "doa_case", "SUCCESS_RULE",
           "DEFAULTS"]

CONTROLLERS = ("nmpc", "eic")
#: Upper end of the model's validity, m/s: straight running of the Ch.2 model was measured steady up to
#: 84.5 m/s (issue 18, `singletrack.cli.limits.MAX_SPEED`, which rounds it down to 80).
V_MAX = 80.0
#: Largest relative change of a slip denominator by the regularization ``sqrt(v^2 + v_eps^2)`` that
#: we accept: 1 %, i.e. ``v >= v_eps / sqrt(1.01^2 - 1) = 7.05 v_eps`` (3.5 m/s at v_eps = 0.5 m/s).
REGULARIZATION_ERROR = 0.01
#: Defaults of a case (s, deg, s, s, 1).
DEFAULTS = {"t_final": 5.0, "tol_deg": 2.0, "hold": 0.5, "dt": 0.005, "control_period": 0.02, "substeps": 2}
SUCCESS_RULE = ("completed 5 s, |phi_b| <= 2 deg from some t_in <= 4.5 s to 5 s, and both normal loads >= 0 "
                "throughout")


def speed_range(v_eps: float | None = None) -> tuple[float, float]:
    """The valid straight-running speeds ``(v_min, V_MAX)`` in m/s (module constants).

    ``v_min = v_eps / sqrt((1 + REGULARIZATION_ERROR)^2 - 1)`` with the model's low-speed
    regularization ``v_eps`` (`MotorcycleOptions.v_eps`, 0.5 m/s by default).
    """
    if v_eps is None:
        from singletrack.models.ch2_motorcycle import MotorcycleOptions

        v_eps = MotorcycleOptions().v_eps
    return v_eps / math.sqrt((1 + REGULARIZATION_ERROR) ** 2 - 1), V_MAX


def check_speed(speed: float) -> float:
    """``speed`` (m/s) if in `speed_range`, else `ConfigError` naming the valid range and why."""
    lo, hi = speed_range()
    v = positive("speed", speed, unit="m/s")
    if not lo <= v <= hi:
        raise ConfigError(f"speed = {speed!r} m/s; accepted: {lo:.3g} <= speed <= {hi:g} m/s (below {lo:.3g} m/s "
                          f"the v_rx regularization sqrt(v^2 + v_eps^2) changes the slip denominators by more than "
                          f"{100 * REGULARIZATION_ERROR:g} %; above {hi:g} m/s straight running is not validated)")
    return v


class StraightLine:
    """The reference ``X = V t, Y = 0``: ``evaluate(t, order) -> (order + 1, *shape(t), 2)`` (C-infinity)."""

    continuity = 99

    def __init__(self, speed: float) -> None:
        self.speed = float(speed)

    def evaluate(self, t, order: int = 4):
        t = np.asarray(t, dtype=float)
        out = np.zeros((order + 1, *t.shape, 2))
        out[0, ..., 0] = self.speed * t
        if order >= 1:
            out[1, ..., 0] = self.speed
        return out


@functools.lru_cache(maxsize=4)
def _setup(controller: str, speed: float):
    """Plant, reference and controller for one (controller, speed), built once per worker process."""
    from singletrack.analysis.compare.cases import CompareOptions, prediction_tire
    from singletrack.models import motorcycle
    from singletrack.mpc import EICTracking, NMPCTracking

    plant = motorcycle(tire="piecewise")
    ref = StraightLine(speed)
    if controller == "eic":
        ctrl = EICTracking(plant, ref)
    else:
        ctrl = NMPCTracking(motorcycle(tire=prediction_tire("piecewise")), ref, CompareOptions().nmpc)
    return plant, ref, ctrl


def doa_case(params: dict, seed: int = 0) -> dict:
    """One perturbed closed-loop run (module docstring): ``params`` -> the record's metrics.

    Parameters
    ----------
    params : dict
        ``controller`` ("nmpc" | "eic"), ``speed`` (m/s), ``phi0_deg`` (deg), ``dphi0_deg_s``
        (deg/s); optional ``t_final`` (s), ``tol_deg`` (deg), ``hold`` (s), ``dt``,
        ``control_period`` (s), ``substeps`` (`DEFAULTS`).
    seed : int
        Unused (the run is deterministic: no noise); kept for the engine's signature.

    Returns
    -------
    dict
        ``success`` (bool), ``reason``, ``termination``, ``t_end_s``, ``t_in_s`` (the time from
        which ``|phi_b| <= tol``; None if never), ``max_roll_deg``, ``final_roll_deg``, ``final_roll_rate_deg_s``,
        ``min_normal_load_N``, ``wheel_lift_time_s``, ``wall_time_s`` and the inputs.
    """
    from singletrack.analysis.compare.cases import ACTUATOR_LIMITS
    from singletrack.analysis.compare.metrics import normal_load_stats
    from singletrack.models import IntegratorOptions
    from singletrack.models.ch2_motorcycle import motorcycle_state
    from singletrack.mpc.simulation import roll_limit, simulate

    o = {**DEFAULTS, **params}
    controller = one_of("doa_case: controller", o["controller"], CONTROLLERS)
    speed = check_speed(o["speed"])
    phi0 = in_range("doa_case: phi0_deg", o["phi0_deg"], -60.0, 60.0, unit="deg")
    dphi0 = in_range("doa_case: dphi0_deg_s", o["dphi0_deg_s"], -1000.0, 1000.0, unit="deg/s")
    t_final, tol, hold = float(o["t_final"]), float(o["tol_deg"]), float(o["hold"])
    plant, ref, ctrl = _setup(controller, speed)
    x0 = motorcycle_state(v_rx=speed, phi_b=math.radians(phi0), dphi_b=math.radians(dphi0))
    t0 = time.perf_counter()
    base = {"controller": controller, "speed": speed, "phi0_deg": phi0, "dphi0_deg_s": dphi0, "t_final_s": t_final,
            "tol_deg": tol}
    try:
        ds = simulate(plant, ctrl, x0, t_final, float(o["dt"]), control_period=float(o["control_period"]),
                      actuator_limits=ACTUATOR_LIMITS, integrator=IntegratorOptions("rk4", substeps=int(o["substeps"])),
                      stop_when=roll_limit(plant, 60.0))
    except Exception as exc:  # a solver crash is a failed sample, not a failed campaign
        return {**base, "success": False, "reason": f"exception: {type(exc).__name__}: {exc}"[:200],
                "termination": "exception", "t_end_s": 0.0, "t_in_s": None, "max_roll_deg": None,
                "final_roll_deg": None, "final_roll_rate_deg_s": None, "min_normal_load_N": None,
                "wheel_lift_time_s": None,
                "wall_time_s": time.perf_counter() - t0}
    t = ds["time"].values
    roll = np.degrees(ds["phi_b"].values)
    loads = normal_load_stats(ds)
    term = str(ds.attrs["termination"])
    out_of_tol = np.flatnonzero(~(np.abs(roll) <= tol))
    t_in = float(t[0]) if out_of_tol.size == 0 else (float(t[out_of_tol[-1] + 1]) if out_of_tol[-1] + 1 < t.size
                                                         else None)
    if term != "completed":
        ok, reason = False, f"{term}: {ds.attrs.get('termination_detail', '')}"[:200]
    elif loads["wheel_lift_time_s"] is not None:
        ok, reason = False, f"wheel lift at {loads['wheel_lift_time_s']:.3f} s"
    elif t_in is None or t_in > t_final - hold + 1e-9:
        ok, reason = False, f"|phi_b| = {abs(roll[-1]):.3g} deg not within {tol:g} deg for the last {hold:g} s"
    else:
        ok, reason = True, "ok"
    return {**base, "success": ok, "reason": reason, "termination": term, "t_end_s": float(t[-1]), "t_in_s": t_in,
            "max_roll_deg": float(np.nanmax(np.abs(roll))), "final_roll_deg": float(roll[-1]),
            "final_roll_rate_deg_s": float(np.degrees(ds["dphi_b"].values[-1])), **loads,
            "wall_time_s": time.perf_counter() - t0}
