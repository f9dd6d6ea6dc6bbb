"""Report of a maneuver OCP: ``solution.nc``, figures and ``result.json`` (``singletrack maneuver``: `solve_maneuver`).

``result.json`` keys: ``maneuver, status, message, solver, transcription,
mesh_intervals, final_time_s, lap_time_s, cost, iterations, solve_time_s,
wall_time_s, baseline_time_s, verify_max_position_error_m,
verify_max_roll_error_deg, max_verify_deviation, verify_open_loop_position_error_m,
max_constraint_violation, mesh_history, total_solve_time_s, baseline``.

``baseline_time_s`` is the lap time of a feedback controller on the same
curve, run here when ``baseline=True``; ``baseline_controller`` names it.
On (2.66) it is the velocity field of Sec. 2.6.2 (the "augmented" variant of
`singletrack.analysis.scenarios.run_scenario`, which completes laps where the
printed one falls).  On (2.67) the velocity field falls
(``bench/results/ch2_scenarios.json``), so the baseline is the path-following
NMPC (`singletrack.mpc.nmpc.NMPCPathFollowing`, `nmpc_lap`): the
feedback controller that completes the lap.

``guess="nmpc"`` (``--guess nmpc``) starts the OCP from that NMPC lap (`trajectory_guess`):
the plant's states and applied controls at the control instants, the path
parameter ``tau`` the projection of the rear contact on the curve (the
OCP's ``e_t = 0``) and ``nu = dtau/dt``.

The guess is mapped onto the spatial OCP by `singletrack.ocp.maneuvers.spatial_guess`
(curvilinear coordinates at the projected ``tau``).  The NMPC lap starts
at the reference speed on its steady turn (`scenario_initial_state`) and is
not a flying lap; it need not meet the OCP's constraints either (the NMPC
has no contact limits).  Measured numbers: docs/reproduction.md (OCP layer).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from singletrack._validate import in_range, one_of
from singletrack.analysis.io import save_dataset, save_json
from singletrack.analysis.plots import plot_timeseries, save_figure
from singletrack.errors import ConfigError
from singletrack.models.core import Model
from singletrack.ocp.maneuvers import ManeuverOptions, maneuver_curve, run_maneuver
from singletrack.ocp.ocp import InitialGuess
from singletrack.ocp.result import OCPResult

__all__ = ["result_summary", "write_report", "solve_maneuver", "baseline_lap", "FeedbackLap", "nmpc_lap",
           "trajectory_guess", "resimulated_path", "GUESSES"]

#: initial guesses of ``singletrack maneuver --guess``: the two of `ManeuverOptions.guess` and the NMPC lap
GUESSES = ("kinematic", "topp", "nmpc")

#: maneuver -> scenario of `singletrack.analysis.scenarios` whose reference is the maneuver's curve
_SCENARIO = {"agile-eight-laptime": "agile-eight", "eight-laptime": "eight-path"}
#: control period (s) and plant step (s) of the NMPC closed loop (as bench/nmpc_path.py and analysis/compare/)
_NMPC_PERIOD, _NMPC_DT = 0.02, 0.005

#: maneuver -> (scenario of `singletrack.analysis.scenarios`, run_scenario overrides) of the velocity-field baseline
_BASELINE = {
    "agile-eight-laptime": ("agile-eight", {"v0": 0.0, "variant": "augmented"}),
    "eight-laptime": ("eight-path", {"v0": 0.0, "variant": "augmented", "t_final": 82.0}),
}
#: maneuvers on which the velocity field falls: their baseline is the path-following NMPC (`nmpc_lap`)
_NMPC_BASELINE = ("agile-eight-laptime",)


def baseline_lap(name: str, lap: FeedbackLap | None = None) -> dict:
    """Feedback baseline on the maneuver's curve: ``{"controller", "lap_time_s", "termination", ...}``.

    The velocity field (Sec. 2.6.2) where it completes the lap; on (2.67),
    where it falls, the path-following NMPC (``lap``, or `nmpc_lap` run here,
    ~30-60 s) with the velocity field's fall recorded in ``velocity_field``.
    ``lap_time_s`` is None where there is no baseline.
    """
    if name not in _BASELINE:
        return {"controller": None, "lap_time_s": None, "termination": "no feedback baseline for this maneuver"}
    from singletrack.analysis.scenarios import run_scenario

    scen, kw = _BASELINE[name]
    m = run_scenario(scen, "velocity-field", **kw).metrics
    vf = {"controller": "velocity-field (Sec. 2.6.2, augmented variant)", "scenario": scen, **kw,
          "lap_time_s": m.get("lap_time_s"), "termination": m.get("termination"),
          "termination_detail": m.get("termination_detail"), "max_position_error_m": m.get("max_position_error_m")}
    if name not in _NMPC_BASELINE:
        return vf
    lap = lap if lap is not None else nmpc_lap(name)
    return {**lap.summary(), "scenario": scen, "velocity_field": vf}


@dataclass(frozen=True)
class FeedbackLap:
    """A closed-loop lap of a feedback controller on a maneuver's curve (`nmpc_lap`).

    Attributes
    ----------
    dataset : xarray.Dataset
        `singletrack.mpc.simulation.simulate` output (plant states on ``time``,
        ``info_tau`` etc. on ``control_time``).
    lap_time_s : float or None
        Time for the controller's path parameter to advance one period
        (`singletrack.analysis.metrics`), s; None when it fell first.
    termination : str
        ``"laps done"``, ``"fall"`` or the simulator's termination.
    controller : str
        Which controller (and prediction model / plant) produced the lap.
    noise : bool
        The §2.6.3 measurement noise was on (seed ``seed``).
    seed : int
    wall_time_s : float
    physics : dict
        Over the lap's control instants (path parameter within one period), on
        the plant: ``min_F_fz_over_mg``, ``min_F_rz_over_mg`` (normal loads
        over the weight; (2.31) needs >= 0), ``min_load_loop_margin`` (``D`` of
        `load_loop_margin_function`; the maneuver OCP keeps ``D >= 0.25``), and
        ``time_F_z_negative_s``, ``time_D_below_0.25_s`` (s).
    """

    dataset: object
    lap_time_s: float | None
    termination: str
    controller: str
    noise: bool
    seed: int
    wall_time_s: float
    physics: dict

    def summary(self) -> dict:
        """JSON-ready description (no dataset)."""
        return {"controller": self.controller, "lap_time_s": self.lap_time_s, "termination": self.termination,
                "noise": f"Sec. 2.6.3 (seed {self.seed:d})" if self.noise else "none",
                "wall_time_s": self.wall_time_s, "physics": self.physics}


def _lap_physics(ds, plant: Model, period: float) -> dict:
    """Normal loads and load-loop margin of the plant along the first lap (`FeedbackLap.physics`)."""
    from singletrack.ocp.maneuvers import load_loop_margin_function

    tc = np.asarray(ds["control_time"].values, float)
    tau = np.asarray(ds["info_tau"].values, float)
    k = tau <= tau[0] + period
    if not np.any(k):
        return {}
    X = np.column_stack([ds[n].sel(time=tc).values for n in plant.state_names])[k]
    U = np.column_stack([ds[n].sel(time=tc).values for n in plant.control_names])[k]
    D = load_loop_margin_function(plant).map(int(k.sum()))
    d = np.asarray(D(X.T, U.T, plant.p_default)).ravel()
    P = dict(zip(plant.parameter_names, np.asarray(plant.p_default, float)))
    mg = P["m"] * P["g"]
    ffz, frz = ds["F_fz"].sel(time=tc).values[k] / mg, ds["F_rz"].sel(time=tc).values[k] / mg
    dt = float(tc[1] - tc[0]) if tc.size > 1 else 0.0
    return {"min_F_fz_over_mg": float(ffz.min()), "min_F_rz_over_mg": float(frz.min()),
            "min_load_loop_margin": float(d.min()), "time_F_z_negative_s": float(((ffz < 0) | (frz < 0)).sum() * dt),
            "time_D_below_0.25_s": float((d < 0.25).sum() * dt)}


def nmpc_lap(name: str = "agile-eight-laptime", *, noise: bool = True, seed: int = 0, laps: float = 1.0,
             options=None) -> FeedbackLap:
    """One closed-loop lap of the path-following NMPC on the maneuver's curve.

    Set-up of ``bench/nmpc_path.py`` and `singletrack.analysis.compare`:
    controller `NMPCPathFollowing` on ``motorcycle(tire="coupled_smooth")``
    (default options), plant ``motorcycle(tire="coupled")`` (the coupled
    tires (2.61)-(2.62)), start on the curve at ``tau = 0`` at the
    reference's speed on its steady turn (`scenario_initial_state`,
    ``v0 = None``), 50 Hz sample-and-hold, plant step 5 ms (RK4, 2
    substeps), a fall at ``|phi_b| > 60 deg``.  The run stops once the
    controller's path parameter is 0.25 (of the curve's time parameter)
    past ``laps`` periods, so that the projection of the rear contact (which
    lags the controller's parameter by its lag error) also completes the lap.

    Parameters
    ----------
    name : str
        ``"agile-eight-laptime"`` ((2.67), scenario ``agile-eight``) or
        ``"eight-laptime"`` ((2.66), ``eight-path``).
    noise : bool
        The §2.6.3 measurement noise (`MeasurementNoise.dissertation`), as in
        bench/nmpc_path.py (whose lap on (2.67) is 9.78 s with seed 0).
    seed : int
    laps : float
        Laps to run (> 0).
    options : NMPCOptions, optional
        Of the controller (default ``NMPCOptions()``: note its
        ``load_constraints=False``, so the default NMPC does not keep
        ``F_fz, F_rz >= 0``, which the maneuver OCP does).

    Returns
    -------
    FeedbackLap
    """
    from singletrack.analysis.metrics import scenario_metrics
    from singletrack.analysis.scenarios import SCENARIOS, scenario_initial_state, scenario_reference
    from singletrack.models import IntegratorOptions, motorcycle
    from singletrack.mpc.nmpc import NMPCPathFollowing
    from singletrack.mpc.simulation import MeasurementNoise, roll_limit, simulate

    if name not in _SCENARIO:
        raise ConfigError(f"nmpc_lap: maneuver {name!r} has no closed curve; accepted: {', '.join(_SCENARIO)}")
    if not (laps > 0 and math.isfinite(laps)):
        raise ConfigError(f"nmpc_lap: laps = {laps!r}; accepted: finite > 0")
    scen = _SCENARIO[name]
    spec = replace(SCENARIOS[scen], v0=None)
    ref = scenario_reference(scen)
    plant = motorcycle(tire="coupled")
    ctrl = NMPCPathFollowing(motorcycle(tire="coupled_smooth"), ref, options)
    x0 = scenario_initial_state(plant, ref, spec)
    fall = roll_limit(plant, 60.0)
    target = laps * ref.period + 0.25

    def stop(t, x):
        r = fall(t, x)
        if r is None and getattr(ctrl, "s", -np.inf) >= target:
            return f"done: {laps:g} laps"
        return r

    t0 = time.perf_counter()
    ds = simulate(plant, ctrl, x0, laps * ref.period * 1.6 + 1.0, _NMPC_DT, control_period=_NMPC_PERIOD,
                  noise=MeasurementNoise.dissertation(plant) if noise else None, seed=seed,
                  integrator=IntegratorOptions("rk4", substeps=2), stop_when=stop)
    wall = time.perf_counter() - t0
    detail = str(ds.attrs.get("termination_detail", ""))
    term = "fall" if detail.startswith("fall") else ("laps done" if detail.startswith("done")
                                                     else str(ds.attrs["termination"]))
    desc = "default options" if options is None else repr(options)
    return FeedbackLap(ds, scenario_metrics(ds, ref.period)["lap_time_s"], term,
                       f"NMPCPathFollowing (prediction motorcycle coupled_smooth, plant coupled, {desc})",
                       bool(noise), int(seed), wall, _lap_physics(ds, plant, float(ref.period)))


def _projected_tau(ref, X: np.ndarray, Y: np.ndarray, s0: float) -> np.ndarray:
    """Path parameter of the foot point of each (X, Y) on ``ref``, tracked sequentially from ``s0``."""
    from singletrack.mpc.nmpc import project_on_path

    out, s = np.empty(X.size), float(s0)
    for k, (x, y) in enumerate(zip(X, Y)):
        s = project_on_path(ref, float(x), float(y), s - 0.2, s + 0.5, samples=60)
        out[k] = s
    return out


def trajectory_guess(ds, model: Model, ref, lap_start: float = 0.0) -> InitialGuess:
    """`InitialGuess` of a lap OCP (`augmented_model`) from a simulated trajectory.

    Samples at the control instants ``ds.control_time`` (50 Hz for
    `nmpc_lap`): each base state of ``model`` (by name) from the plant
    states ``ds[name].sel(time=t)``, each base control from the control as
    applied on ``[t, t + period)`` (sample and hold).  The augmented state
    ``tau`` is the path parameter of the rear contact's foot point on the
    curve ``ref`` (the OCP's ``e_t = 0``; not the controller's own path
    state, which leads or lags it by the lag error), shifted so that the lap
    runs ``tau = 0 .. ref.period`` (the OCP's ``tau(0) = 0``,
    ``tau(T) = period``); ``nu = dtau/dt`` (central differences).  The lap is
    cut where ``tau`` passes ``lap_start`` and ``lap_start + period``; the
    states at the two cuts are interpolated linearly, the controls held.

    Parameters
    ----------
    ds : xarray.Dataset
        With coordinates ``time`` and ``control_time`` (s) and variables
        named as ``model``'s base states and controls.
    model : Model
        The augmented model: states ``base + ["tau"]``, controls ``base + ["nu"]``.
    ref : path with ``evaluate(s, order)`` and ``period``
        The curve ((2.66) or (2.67) trajectory of `singletrack.ocp.paths`).
    lap_start : float
        Path parameter at which the lap starts (its time units).

    Returns
    -------
    InitialGuess
        ``t`` (M,) from 0, ``x`` (M, n_x), ``u`` (M, n_u), ``t_final`` the lap's duration, s.

    Raises
    ------
    ConfigError
        If the trajectory does not cover the lap or lacks a variable of ``model``.
    """
    xs, us = list(model.state_names), list(model.control_names)
    if xs[-1] != "tau" or us[-1] != "nu":
        raise ConfigError(f"trajectory_guess: model {model.name!r} is not an augmented lap model (tau, nu)")
    missing = [n for n in xs[:-1] + us[:-1] if n not in ds]
    if missing:
        raise ConfigError(f"trajectory_guess: the trajectory has no variables {missing}")
    tc = np.asarray(ds["control_time"].values, float)
    Xs = np.column_stack([ds[n].sel(time=tc).values for n in xs[:-1]])
    Us = np.column_stack([ds[n].sel(time=tc).values for n in us[:-1]])
    period = float(ref.period)
    ix = xs.index
    tau = _projected_tau(ref, Xs[:, ix("X")], Xs[:, ix("Y")], lap_start)
    a, b = float(lap_start), float(lap_start) + period
    if not (tau[0] <= a + 1e-9 and tau[-1] >= b):
        raise ConfigError(f"trajectory_guess: the trajectory covers tau in [{tau[0]:.4g}, {tau[-1]:.4g}]; "
                          f"the lap needs [{a:.4g}, {b:.4g}]")
    # tau is monotone along a lap of a path follower (sequential projection); cut times by interpolation
    t_a = float(np.interp(a, tau, tc)) if tau[0] < a else float(tc[0])
    t_b = float(np.interp(b, tau, tc))
    inner = (tc > t_a + 1e-6) & (tc < t_b - 1e-6)  # no near-duplicate times (1 us) next to the cuts
    t = np.concatenate([[t_a], tc[inner], [t_b]])
    x = np.column_stack([np.interp(t, tc, Xs[:, i]) for i in range(Xs.shape[1])] + [np.interp(t, tc, tau) - a])
    x[0, -1], x[-1, -1] = 0.0, period
    hold = np.clip(np.searchsorted(tc, t, side="right") - 1, 0, tc.size - 1)
    u = np.column_stack([Us[hold], np.gradient(x[:, -1], t)])
    return InitialGuess(t - t_a, x, u, t_b - t_a)


def result_summary(name: str, res: OCPResult, model: Model, baseline: dict | None = None, *,
                   tire_set: str = "table-2-1") -> dict:
    """The ``result.json`` dictionary of a solved (or failed) maneuver (``baseline``: `baseline_lap`;
    ``tire_set``: the tire gains the OCP used, `singletrack.models.tires.sets`).

    The re-simulation is the one `OCP.solve` made to set ``res.verified``
    (``res.verification``), so the figures and the verdict come from one
    integration; a result without one (a failed solve) is re-simulated here."""
    v = res.verification if res.verification is not None else res.verify(model)
    pos = max(v.max_state_deviation_by_name.get("X", math.nan), v.max_state_deviation_by_name.get("Y", math.nan))
    pos_ol = max(v.open_loop_max_deviation_by_name.get("X", math.nan),
                 v.open_loop_max_deviation_by_name.get("Y", math.nan))
    roll = math.degrees(v.max_state_deviation_by_name.get("phi_b", math.nan))
    return {
        "maneuver": name, "status": res.status.value, "message": res.message, "solver": res.solver,
        "status_text": res.status_text, "verified": res.verified, "verify_reasons": list(res.verify_reasons),
        "chattering_controls": [n for n, c in res.chattering.items() if c.get("chatters")],
        "integrator_warnings": list(res.warnings),
        "transcription": res.transcription, "mesh_intervals": res.N,
        "final_time_s": res.t_final, "lap_time_s": res.t_final if "laptime" in name else None,
        "tire_set": tire_set,
        "cost": res.cost, "iterations": res.iterations, "solve_time_s": res.solve_time_s,
        "wall_time_s": res.stats.get("wall_time_s", res.solve_time_s),
        "baseline_time_s": (baseline or {}).get("lap_time_s"),
        "baseline_controller": (baseline or {}).get("controller"), "baseline": baseline,
        "mesh_history": res.stats.get("mesh_history"), "total_solve_time_s": res.stats.get("total_solve_time_s"),
        "verify_max_position_error_m": pos, "verify_max_roll_error_deg": roll,
        "max_verify_deviation": v.max_state_deviation, "verify_open_loop_position_error_m": pos_ol,
        "max_constraint_violation": v.max_constraint_violation, "max_path_violation": v.max_path_violation,
        "entry_speed_m_s": float(res.state("v_rx")[0]) if name == "lane-change" else None,
    }


def write_report(name: str, res: OCPResult, model: Model, out, options: ManeuverOptions | None = None,
                 baseline: bool = False, lap: FeedbackLap | None = None, guess: str | None = None) -> dict:
    """Write ``solution.nc``, ``path.png``, ``states.png``, ``tires.png`` and ``result.json`` into ``out``.

    With ``baseline`` the feedback baseline is simulated on the same curve
    (`baseline_lap`, ~20-60 s; ``lap``: an NMPC lap already run, reused).
    ``guess`` names the initial guess in ``result.json``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ds = res.to_dataset(model)
    save_dataset(ds, out / "solution.nc")
    base = baseline_lap(name, lap) if baseline else None
    summary = result_summary(name, res, model, base, tire_set=getattr(options, "tire_set", "table-2-1"))
    summary["guess"] = guess
    bt = summary["baseline_time_s"]
    if bt is not None:
        btxt = f"baseline {bt:.2f} s ({str(summary['baseline_controller']).split(' ')[0]})"
    else:
        btxt = "baseline: " + str((base or {}).get("termination_detail") or "not run")
    if options is not None:
        summary["options"] = {k: getattr(options, k) for k in options.__dataclass_fields__}
    try:
        corridor = options.corridor if options is not None else ManeuverOptions.corridor
        _plot_path(res, model, name, corridor, out / "path.png",
                   f"{name}: T = {res.t_final:.3f} s ({res.status.value})\n{btxt}", options)
        plot_timeseries(ds, ["v_rx", "phi_b", "sigma", "omega_sigma"], out / "states.png", title=name)
        tire_vars = [k for k in ("lambda_fs", "lambda_rs", "lambda_fgamma", "lambda_rgamma", "F_fy", "F_ry",
                                 "F_fz", "F_rz") if k in ds]
        plot_timeseries(ds, tire_vars, out / "tires.png", title=f"{name}: slips and tire forces")
        _plot_friction(res, model, out / "friction.png", f"{name}: friction use\n{btxt}")
    except Exception as exc:  # a figure must not lose the solution already written
        summary["figure_error"] = repr(exc)
    save_json(summary, out / "result.json")
    return summary


def _edges_xy(name: str, corridor: float, options: ManeuverOptions | None = None) -> list[np.ndarray]:
    """Boundaries of the admissible region of the rear contact: the corridor edges, or the cone edges, (M, 2) each."""
    if name == "lane-change":
        from singletrack.ocp.maneuvers import LaneChange

        lc = LaneChange()
        X = np.linspace(0.0, lc.length, 600)
        lo, hi = lc.edges(X)
        return [np.column_stack([X, lo]), np.column_stack([X, hi])]
    curve = maneuver_curve(name, options)
    s = np.linspace(0.0, curve.length, 1200)
    pos = np.asarray(curve.position(s)).reshape(-1, 2)
    psi = np.asarray(curve.heading(s))
    n = np.column_stack([-np.sin(psi), np.cos(psi)])
    return [pos + corridor * n, pos - corridor * n]


def resimulated_path(res: OCPResult, model: Model, per_interval: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Times (M,) and states (M, n_x) of each interval re-integrated from its node with its control (CVODES).

    The same integration as `OCPResult.verify`, kept at ``per_interval``
    points per interval: the motion the optimal controls produce between
    the mesh nodes (what the path figure draws).
    """
    from singletrack.models.core import IntegratorOptions

    ts, xs = [res.t[:1]], [res.x[:1]]
    for k in range(res.N):
        h = float(res.t[k + 1] - res.t[k])
        if not h > 0:
            continue
        grid = np.linspace(0.0, h, per_interval + 1)
        integ = model.integrator(grid, IntegratorOptions(method="cvodes", reltol=1e-8, abstol=1e-8))
        try:
            xk = np.array(integ(x0=res.x[k], p=np.concatenate([res.u[k], res.p]))["xf"]).T
        except RuntimeError:
            xk = np.full((per_interval, model.nx), np.nan)
        ts.append(res.t[k] + grid[1:])
        xs.append(xk)
    return np.concatenate(ts), np.vstack(xs)


def _plot_path(res: OCPResult, model: Model, name: str, corridor: float, path: Path, title: str,
               options: ManeuverOptions | None = None) -> None:
    """Plan view: admissible region, the re-simulated motion coloured by speed, the mesh nodes."""
    _, xs = resimulated_path(res, model)
    ix = model.x.index
    X, Y, v = xs[:, ix("X")], xs[:, ix("Y")], xs[:, ix("v_rx")]
    lane = name == "lane-change"
    fig = Figure(figsize=(9, 3.6) if lane else (6.4, 7.2), layout="tight")
    ax = fig.subplots()
    for j, e in enumerate(_edges_xy(name, corridor, options)):
        label = ("cones" if lane else f"corridor +-{corridor:g} m") if j == 0 else None
        ax.plot(e[:, 0], e[:, 1], color="0.45", lw=0.9, label=label)
    if not lane:
        c = maneuver_curve(name, options)
        ref = np.asarray(c.position(np.linspace(0.0, c.length, 800))).reshape(-1, 2)
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=0.7, label="reference curve")
    pts = np.column_stack([X, Y])
    lines = LineCollection(np.stack([pts[:-1], pts[1:]], axis=1), cmap="viridis", linewidths=2.0)
    lines.set_array(0.5 * (v[:-1] + v[1:]))
    ax.add_collection(lines)
    fig.colorbar(lines, ax=ax, label="v_rx [m/s]", shrink=0.8)
    ax.plot(res.state("X"), res.state("Y"), "o", ms=2.5, color="tab:red", label=f"mesh nodes (N = {res.N})")
    ax.plot(res.state("X")[0], res.state("Y")[0], "s", ms=6, color="tab:orange", label="start")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_aspect("auto" if lane else "equal")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="best", framealpha=0.7)
    ax.grid(alpha=0.3)
    save_figure(fig, path, dpi=110)


def _plot_friction(res: OCPResult, model: Model, path: Path, title: str) -> None:
    """Each contact's use of its friction ellipse at the mesh nodes (1 = the limit).

    Solid: the constrained quantity of `singletrack.ocp.contact_limits`,
    ``sqrt((F_x / mu_x)^2 + ((F_y + R) / mu_y)^2) / F_z^dyn`` (slip-law force
    plus the yaw reaction of (2.5), dynamic load).  Dotted: the slip-law
    force alone over the (2.31) load.
    """
    from singletrack.ocp.contact_limits import contact_forces_function, tire_peaks

    base = _base_motorcycle(model)
    mu_x, mu_y = tire_peaks(base)
    contact = contact_forces_function(base)
    xb, ub = res.x[:-1, :base.nx], res.u[:, :base.nu]
    c = {k: np.array(v).ravel() for k, v in contact.map(res.N)(x=xb.T, u=ub.T, p=res.p).items()}
    o = {k: np.asarray(v) for k, v in model.outputs(res.x[:-1], res.u, res.p).items()}
    t = res.t[:-1]
    fig = Figure(figsize=(7.5, 4.0), layout="tight")
    ax = fig.subplots()
    for w, R, color in (("f", c["R_f"], "tab:blue"), ("r", c["R_r"], "tab:orange")):
        fz_dyn = np.maximum(c[f"F_{w}z_dyn"], 1e-9)
        total = np.hypot(o[f"F_{w}x"] / mu_x, (o[f"F_{w}y"] + R) / mu_y) / fz_dyn
        slip = np.hypot(o[f"F_{w}x"] / mu_x, o[f"F_{w}y"] / mu_y) / np.maximum(o[f"F_{w}z"], 1e-9)
        label = {"f": "front", "r": "rear"}[w]
        ax.step(t, total, where="post", color=color, label=f"{label}: tire + yaw reaction, dynamic load")
        ax.step(t, slip, where="post", color=color, ls=":", lw=0.9, label=f"{label}: slip law, (2.31) load")
    ax.axhline(1.0, color="k", ls="--", lw=0.8, label="friction ellipse")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("friction use [1]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.18))
    save_figure(fig, path, dpi=110)


def _base_motorcycle(model: Model) -> Model:
    """The 8-state motorcycle behind a maneuver model (the laps' augmented model adds tau and nu)."""
    if model.nx == 8:
        return model
    from singletrack.models.ch2_motorcycle import motorcycle, motorcycle_info

    info = motorcycle_info(model, "maneuver report")
    return motorcycle(info.params, tire_params=info.tire_params, options=info.options)


def _nmpc_options(slip_max: float | None):
    """`NMPCOptions` with both slip-ratio limits at ``slip_max`` (None: the defaults)."""
    if slip_max is None:
        return None
    from singletrack.mpc.nmpc import NMPCLimits, NMPCOptions

    in_range("nmpc_slip_max", slip_max, 0.0, 1.0, closed=(False, False))
    return NMPCOptions(limits=replace(NMPCLimits(), lambda_front_max=slip_max, lambda_rear_max=slip_max))


def solve_maneuver(name: str, options: ManeuverOptions | None = None, *, guess: str | None = None,
                   out: str | os.PathLike | None = None, baseline: bool = False, guess_noise: bool = True,
                   nmpc_slip_max: float | None = None,
                   log: Callable[[str], None] | None = None,
                   progress: Callable | None = None) -> tuple[OCPResult, dict]:
    """Solve maneuver ``name`` and, with ``out``, write its report (`write_report`).

    Parameters
    ----------
    name : str
        One of `MANEUVERS`.
    options : ManeuverOptions, optional
        Of the OCP (default ``ManeuverOptions()``).
    guess : {"kinematic", "topp", "nmpc"}, optional
        Initial guess (`GUESSES`; default ``options.guess``).  ``"nmpc"`` (lap maneuvers
        only) runs the path-following NMPC around the curve first (`nmpc_lap`, ~30-60 s)
        and starts from its lap (`trajectory_guess`); the lap is also the baseline.
    out : path, optional
        Output folder of ``solution.nc``, the figures and ``result.json``; None writes nothing.
    baseline : bool
        With ``out``: also simulate the feedback baseline (`baseline_lap`).
    guess_noise : bool
        The §2.6.3 measurement noise in the NMPC lap of ``guess="nmpc"`` (seed 0).
    nmpc_slip_max : float, optional
        Both slip-ratio limits of that NMPC, in (0, 1) (default `NMPCLimits`: 0.1).
    log : callable(str), optional
        Receives a line when the NMPC lap is done.
    progress : callable(N, IpoptIteration), optional
        Receives each Ipopt iteration (`singletrack.ocp.maneuvers.run_maneuver`).

    Returns
    -------
    result : OCPResult
    summary : dict
        The ``result.json`` dictionary (`result_summary`, plus ``guess`` and ``options`` with ``out``).

    Raises
    ------
    ConfigError
        Bad options, or ``guess="nmpc"`` on a maneuver without a closed curve.
    """
    from singletrack.ocp.maneuvers import maneuver_model

    t0 = time.perf_counter()
    options = options if options is not None else ManeuverOptions()
    guess = one_of("guess", guess if guess is not None else options.guess, GUESSES)
    if options.tire_set != "table-2-1" and (guess == "nmpc" or baseline):
        raise ConfigError(f"tire_set = {options.tire_set!r} with {'guess = nmpc' if guess == 'nmpc' else 'baseline'}: "
                          "the feedback laps run Table 2.1's tires; accepted: tire_set 'table-2-1' or neither")
    if guess != "nmpc":
        options = replace(options, guess=guess)
    lap, init = None, None
    if guess == "nmpc":
        from singletrack.analysis.scenarios import scenario_reference

        if name not in _SCENARIO:
            raise ConfigError(f"guess = 'nmpc' for maneuver {name!r}, which has no closed curve; "
                              f"accepted: the maneuvers {', '.join(_SCENARIO)}")
        lap = nmpc_lap(name, noise=guess_noise, options=_nmpc_options(nmpc_slip_max))
        if log is not None:
            log(f"NMPC lap: {lap.termination}, lap time {lap.lap_time_s} s ({lap.wall_time_s:.1f} s wall)")
        init = trajectory_guess(lap.dataset, maneuver_model(name, options), scenario_reference(_SCENARIO[name]))
    res = run_maneuver(name, initial_guess=init, progress=progress,
                       **{f.name: getattr(options, f.name) for f in fields(options)})
    model = maneuver_model(name, options)
    # wall time of the guess, every mesh's solve and the verifications (not of the report's files)
    res = replace(res, stats={**res.stats, "wall_time_s": time.perf_counter() - t0})
    if out is not None:
        summary = write_report(name, res, model, out, options, baseline=baseline or lap is not None, lap=lap,
                               guess=guess)
    else:
        summary = result_summary(name, res, model,
                                 {**lap.summary(), "scenario": _SCENARIO[name]} if lap is not None else None,
                                 tire_set=options.tire_set)
    return res, summary
