"""Closed loop of `singletrack.mpc.lap_tracking.LapTrackingNMPC` on the minimum-time lap: run, measure, plot.

`optimal_lap` solves (or loads from a cache file) the spatial minimum-time lap OCP;
`run_lap_tracking` runs the NMPC on the exact-tire plant with the §2.6.3 noise under the
comparison's plant settings (`singletrack.analysis.compare`: dt, control period, RK4 substeps, the
model-based state filter); `lap_metrics` measures the lap time (the first crossing of the start
line, the line through the start normal to its heading, after half a lap), the distance to the
curve against the corridor, wheel lift and fallbacks; `plot_lap_tracking` draws the ground track
with the corridor and the OCP line, and the speed against the path parameter.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from singletrack.analysis.compare.cases import CompareOptions, tire_set_motorcycle
from singletrack.analysis.compare.metrics import normal_load_stats, solver_stats
from singletrack.mpc import FilteredController, MeasurementNoise, ModelStateFilter, simulate
from singletrack.mpc.lap_tracking import LapTrackingNMPC, OCPLapReference, corridor_model, lap_tracking_problem
from singletrack.mpc.nmpc.options import NMPCOptions
from singletrack.mpc.nmpc.path import project_on_path
from singletrack.mpc.simulation.termination import roll_limit
from singletrack.ocp import paths
from singletrack.ocp.maneuvers.models import lap_motorcycle
from singletrack.ocp.maneuvers.options import ManeuverOptions

__all__ = ["optimal_lap", "run_lap_tracking", "lap_metrics", "plot_lap_tracking", "closed_loop_progress", "LapRun",
           "PATHS"]

#: The curve of each lap maneuver.
PATHS = {"agile-eight-laptime": paths.agile_eight_2_67, "eight-laptime": paths.eight_2_66}


def optimal_lap(name: str = "agile-eight-laptime", N: int = 40, cache: Path | None = None,
                load_margin: float = 0.0, **maneuver_options) -> OCPLapReference:
    """The minimum-time lap ``name`` at ``N`` intervals (no refinement) as a reference.

    ``cache``: an ``.npz`` file read if present, else written after the solve (its name should
    say the options).  ``load_margin`` (N): the lap's normal loads bounded below by it
    (`build_maneuver`'s ``load_margin``; 0, the default, is `run_maneuver`'s lap).
    ``maneuver_options``: fields of `ManeuverOptions` (e.g. a tightened ``corridor``,
    ``phi_max_deg``, ``slip_margin``).  Returns an `OCPLapReference` with the states between the
    nodes integrated on the OCP's model.
    """
    from dataclasses import replace

    from singletrack.ocp.maneuvers.laps import build_maneuver, time_domain_lap
    from singletrack.ocp.maneuvers.run import run_maneuver

    model = lap_motorcycle(ManeuverOptions())
    if cache is not None and Path(cache).exists():
        d = np.load(cache)
        return OCPLapReference(d["t"], d["x"], d["u"], list(d["state_names"]), list(d["control_names"]), model)
    if load_margin:
        opts = replace(ManeuverOptions(), N=N, **maneuver_options)
        ocp, sm, guess = build_maneuver(name, opts, load_margin=float(load_margin))
        raw = ocp.solve(opts.solver, {"max_iter": opts.max_iter}, initial_guess=guess, verify=False)
        res = time_domain_lap(raw, sm, opts, name) if opts.formulation == "spatial" else raw
    else:
        res = run_maneuver(name, N=N, refine=False, **maneuver_options)
    if not res.success:
        raise RuntimeError(f"optimal_lap: {name} at N = {N}, load margin {load_margin:g} N: {res.status.value}: "
                           f"{res.message}")
    if cache is not None:
        Path(cache).parent.mkdir(parents=True, exist_ok=True)
        np.savez(cache, t=res.t, x=res.x, u=res.u, state_names=res.state_names,
                 control_names=res.control_names, t_final=res.t_final, load_margin=float(load_margin))
    return OCPLapReference.from_result(res, model)


@dataclass
class LapRun:
    """A closed-loop run: the dataset, the reference and the measured metrics (`lap_metrics`)."""

    dataset: object
    reference: OCPLapReference
    metrics: dict


def run_lap_tracking(reference: OCPLapReference, *, noise: bool = True, plant_tire: str = "coupled",
                     filtered: bool = True, options: NMPCOptions | None = None, problem=None,
                     t_final: float | None = None, seed: int = 0, actuator_limits=None,
                     curve: str = "agile-eight-laptime", corridor: float | None = None,
                     load_margin: float | None = None, progress=None) -> LapRun:
    """Run `LapTrackingNMPC` from the lap's start state on the plant, 1.15 laps by default.

    Parameters
    ----------
    reference : OCPLapReference
    noise : bool
        The §2.6.3 measurement noise (`MeasurementNoise.dissertation`).
    plant_tire : str
        ``"coupled"`` (the exact coupled law (2.61)-(2.62), the comparison's plant) or
        ``"coupled_smooth"`` (the prediction model's).
    filtered : bool
        Put the comparison's model-based state filter in front of the NMPC.
    options : NMPCOptions, optional
        Default horizon 40, dt 0.05 s, RTI (the comparison's NMPC grid).
    actuator_limits : optional
        As `simulate`'s (default: none beyond the model's bounds).
    corridor, load_margin : float, optional
        With ``problem`` None: the soft corridor bound ``|e_n| <= corridor`` (m; the prediction
        model is then the `corridor_model`) and the soft load bounds ``F_z >= load_margin`` (N)
        of `lap_tracking_problem`.
    progress : callable(str), optional
        Receives a line at every tenth of the simulated time (`closed_loop_progress`).
    """
    co = CompareOptions()
    plant = tire_set_motorcycle(plant_tire, co)
    pred = lap_motorcycle(ManeuverOptions())
    prediction = corridor_model(pred, curve) if corridor is not None else None
    if problem is None:
        problem = lap_tracking_problem(prediction or pred, corridor=corridor, load_margin=load_margin)
    ctrl = LapTrackingNMPC(pred, reference, options or NMPCOptions(), problem=problem, prediction=prediction)
    if filtered:
        from singletrack.mpc import StateFilterOptions

        ctrl = FilteredController(ctrl, ModelStateFilter(pred, MeasurementNoise.dissertation(pred).as_dict(),
                                                         StateFilterOptions(period=co.control_period)))
    x0 = reference.states(0.0)[0, [reference.state_names.index(n) for n in plant.state_names]]
    T = 1.15 * reference.period if t_final is None else float(t_final)
    from singletrack.models import IntegratorOptions

    ds = simulate(plant, ctrl, x0, T, co.dt, control_period=co.control_period,
                  noise=MeasurementNoise.dissertation(plant) if noise else None, seed=seed,
                  actuator_limits=actuator_limits, integrator=IntegratorOptions("rk4", substeps=co.substeps),
                  stop_when=closed_loop_progress(roll_limit(plant, co.fall_roll_deg), T, progress))
    return LapRun(ds, reference, lap_metrics(ds, reference, curve))


def closed_loop_progress(stop_when, t_final: float, progress=None, parts: int = 10):
    """``stop_when`` (a `simulate` stop condition) that also sends ``progress`` a line at each
    ``t_final / parts`` of simulated time: the simulated and wall times so far."""
    if progress is None:
        return stop_when
    import time

    start, nxt = time.perf_counter(), [t_final / parts]

    def watch(t, x):
        if t >= nxt[0] - 1e-9:
            nxt[0] += t_final / parts
            progress(f"  closed loop t = {t:5.2f} / {t_final:.2f} s ({time.perf_counter() - start:.0f} s wall)")
        return stop_when(t, x)

    return watch


def _signed_distance(curve, X, Y, tau0, period):
    """Distance of each point to the curve by a projection in a window following the previous foot point."""
    out, taus, s = np.empty(X.size), np.empty(X.size), tau0
    win = 0.05 * period
    for i in range(X.size):
        s = project_on_path(curve, X[i], Y[i], s - win, s + win, samples=60)
        d = np.asarray(curve.evaluate(s, 1), dtype=float)
        tx, ty = d[1] / np.hypot(*d[1])
        out[i], taus[i] = tx * (Y[i] - d[0, 1]) - ty * (X[i] - d[0, 0]), s
    return out, taus


def lap_metrics(ds, reference: OCPLapReference, curve: str = "agile-eight-laptime", corridor: float = 1.5) -> dict:
    """Lap time (s; None if the start line was not crossed), max |distance| to the curve (m) over the lap,
    wheel lift, fallbacks, the end of the run and the OCP's lap time."""
    t = ds["time"].values if "time" in ds else ds[list(ds.dims)[0]].values
    X, Y = ds["X"].values, ds["Y"].values
    x0 = reference.states(0.0)[0]
    X0, Y0, psi0 = (x0[reference.state_names.index(n)] for n in ("X", "Y", "psi"))
    ahead = (X - X0) * np.cos(psi0) + (Y - Y0) * np.sin(psi0)  # along the start heading
    near = np.hypot(X - X0, Y - Y0) < 5.0
    lap = None
    for i in range(1, t.size):
        if t[i] > 0.5 * reference.period and near[i] and ahead[i - 1] < 0 <= ahead[i]:
            lap = float(t[i - 1] + (t[i] - t[i - 1]) * (-ahead[i - 1]) / (ahead[i] - ahead[i - 1]))
            break
    cv = PATHS[curve]()
    tau0 = float(x0[reference.state_names.index("tau")]) if "tau" in reference.state_names else 0.0
    end = t.size if lap is None else int(np.searchsorted(t, lap)) + 1
    e, taus = _signed_distance(cv, X[:end], Y[:end], tau0, float(cv.period))
    loads = normal_load_stats(ds)
    fb = solver_stats(ds, "nmpc")
    return {"lap_time_s": lap, "ocp_lap_time_s": reference.period,
            "lap_ratio": None if lap is None else lap / reference.period,
            "max_path_distance_m": float(np.max(np.abs(e))), "corridor_m": corridor,
            "within_corridor": bool(np.max(np.abs(e)) <= corridor),
            "wheel_lift": loads["wheel_lift_time_s"] is not None, **loads,
            "fallbacks": fb.get("fallbacks"), "solve_time_median_s": fb.get("solve_time_median_s"),
            "t_end_s": float(t[-1]), "max_roll_deg": float(np.degrees(np.max(np.abs(ds["phi_b"].values)))),
            "_distance": e, "_tau": taus}


def plot_lap_tracking(run: LapRun, path: Path | str, curve: str = "agile-eight-laptime") -> Path:
    """Ground track (closed loop, OCP line, corridor) and speed against the path parameter; saved to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from singletrack.analysis.plots import save_figure

    ds, ref, m = run.dataset, run.reference, run.metrics
    cv = PATHS[curve]()
    s = np.linspace(0, float(cv.period), 800)
    d = np.asarray(cv.evaluate(s, 1), dtype=float)
    nrm = np.stack([-d[1, :, 1], d[1, :, 0]], axis=1) / np.hypot(d[1, :, 0], d[1, :, 1])[:, None]
    fig, ax = plt.subplots(1, 2, figsize=(12, 5))
    for sign in (-1, 1):
        edge = d[0] + sign * m["corridor_m"] * nrm
        ax[0].plot(edge[:, 0], edge[:, 1], "0.6", lw=0.8)
    ix, iy = ref.state_names.index("X"), ref.state_names.index("Y")
    ax[0].plot(ref.x_dense[:, ix], ref.x_dense[:, iy], "k--", lw=1, label=f"OCP lap {ref.period:.3f} s")
    n = m["_distance"].size
    lap = m["lap_time_s"]
    ax[0].plot(ds["X"].values[:n], ds["Y"].values[:n], "C0", lw=1.2,
               label=f"NMPC {lap:.3f} s" if lap else "NMPC (no lap)")
    ax[0].set(xlabel="X, m", ylabel="Y, m", aspect="equal", title=f"ground track, corridor +-{m['corridor_m']:.1f} m")
    ax[0].legend(loc="best", fontsize=8)
    it = ref.state_names.index("tau")
    iv = ref.state_names.index("v_rx")
    ax[1].plot(ref.x_dense[:, it], ref.x_dense[:, iv], "k--", lw=1, label="OCP")
    ax[1].plot(m["_tau"], ds["v_rx"].values[:n], "C0", lw=1, label="NMPC (closed loop)")
    ax[1].set(xlabel="path parameter tau of (2.67)", ylabel="v_rx, m/s", title="speed along the path")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    save_figure(fig, path, dpi=120)  # atomic: a kill leaves no partial PNG (issue 18)
    plt.close(fig)
    return path
