"""Report of a maneuver OCP: ``solution.nc``, figures and ``result.json``; the ``singletrack maneuver`` CLI helper.

``result.json`` keys: ``maneuver, status, message, solver, transcription,
mesh_intervals, final_time_s, lap_time_s, cost, iterations, solve_time_s,
wall_time_s, baseline_time_s, verify_max_position_error_m,
verify_max_roll_error_deg, max_verify_deviation, verify_open_loop_position_error_m,
max_constraint_violation, mesh_history, total_solve_time_s, baseline``.

``baseline_time_s`` is the lap time of the velocity-field baseline (Sec. 2.6.2,
the "augmented" variant of `singletrack.analysis.scenarios.run_scenario`,
which completes laps where the printed one falls) on the same curve, run
here when ``baseline=True``: (2.66) completes a lap; on (2.67) the baseline
falls (``bench/results/ch2_scenarios.json``), so the value is null and
``baseline.termination`` says why.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from singletrack.analysis.io import save_dataset, save_json
from singletrack.analysis.plots import plot_timeseries, plot_xy
from singletrack.models.core import Model
from singletrack.ocp.maneuvers import MANEUVERS, ManeuverOptions, maneuver_curve, run_maneuver
from singletrack.ocp.result import OCPResult

__all__ = ["result_summary", "write_report", "maneuver_cli", "add_maneuver_arguments", "baseline_lap"]

#: maneuver -> (scenario of `singletrack.analysis.scenarios`, run_scenario overrides) of the velocity-field baseline
_BASELINE = {
    "agile-eight-laptime": ("agile-eight", {"v0": 0.0, "variant": "augmented"}),
    "eight-laptime": ("eight-path", {"v0": 0.0, "variant": "augmented", "t_final": 82.0}),
}


def baseline_lap(name: str) -> dict:
    """Velocity-field baseline on the maneuver's curve: ``{"lap_time_s", "termination", ...}`` (None: no baseline)."""
    if name not in _BASELINE:
        return {"lap_time_s": None, "termination": "no velocity-field baseline for this maneuver"}
    from singletrack.analysis.scenarios import run_scenario

    scen, kw = _BASELINE[name]
    m = run_scenario(scen, "velocity-field", **kw).metrics
    return {"scenario": scen, **kw, "lap_time_s": m.get("lap_time_s"), "termination": m.get("termination"),
            "termination_detail": m.get("termination_detail"), "max_position_error_m": m.get("max_position_error_m")}


def result_summary(name: str, res: OCPResult, model: Model, baseline: dict | None = None) -> dict:
    """The ``result.json`` dictionary of a solved (or failed) maneuver (``baseline``: `baseline_lap`)."""
    v = res.verify(model)
    pos = max(v.max_state_deviation_by_name.get("X", math.nan), v.max_state_deviation_by_name.get("Y", math.nan))
    pos_ol = max(v.open_loop_max_deviation_by_name.get("X", math.nan),
                 v.open_loop_max_deviation_by_name.get("Y", math.nan))
    roll = math.degrees(v.max_state_deviation_by_name.get("phi_b", math.nan))
    return {
        "maneuver": name, "status": res.status.value, "message": res.message, "solver": res.solver,
        "transcription": res.transcription, "mesh_intervals": res.N,
        "final_time_s": res.final_time, "lap_time_s": res.final_time if "laptime" in name else None,
        "cost": res.cost, "iterations": res.iterations, "solve_time_s": res.wall_time_s,
        "wall_time_s": res.wall_time_s,
        "baseline_time_s": (baseline or {}).get("lap_time_s"), "baseline": baseline,
        "mesh_history": res.stats.get("mesh_history"), "total_solve_time_s": res.stats.get("total_solve_time_s"),
        "verify_max_position_error_m": pos, "verify_max_roll_error_deg": roll,
        "max_verify_deviation": v.max_state_deviation, "verify_open_loop_position_error_m": pos_ol,
        "max_constraint_violation": v.max_constraint_violation, "max_path_violation": v.max_path_violation,
        "entry_speed_m_s": float(res.state("v_rx")[0]) if name == "lane-change" else None,
    }


def write_report(name: str, res: OCPResult, model: Model, out, options: ManeuverOptions | None = None,
                 baseline: bool = False) -> dict:
    """Write ``solution.nc``, ``path.png``, ``states.png``, ``tires.png`` and ``result.json`` into ``out``.

    With ``baseline`` the velocity-field baseline is simulated on the same curve (`baseline_lap`, ~20 s).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ds = res.to_dataset(model)
    save_dataset(ds, out / "solution.nc")
    base = baseline_lap(name) if baseline else None
    summary = result_summary(name, res, model, base)
    bt = summary["baseline_time_s"]
    btxt = f"baseline {bt:.2f} s" if bt is not None else ("baseline: " + str((base or {}).get("termination_detail")
                                                                           or "not run"))
    if options is not None:
        summary["options"] = {k: getattr(options, k) for k in options.__dataclass_fields__}
    try:
        plot_xy(ds, out / "path.png", reference=_reference_xy(name), x="X", y="Y", title=f"{name}: T = {res.final_time:.3f} s ({res.status.value}); {btxt}")
        plot_timeseries(ds, ["v_rx", "phi_b", "sigma", "omega_sigma"], out / "states.png", title=name)
        tire_vars = [k for k in ("lambda_fs", "lambda_rs", "lambda_fgamma", "lambda_rgamma", "F_fy", "F_ry",
                                 "F_fz", "F_rz") if k in ds]
        plot_timeseries(ds, tire_vars, out / "tires.png", title=f"{name}: slips and tire forces")
        _plot_friction(ds, model, out / "friction.png", f"{name}: tire force / friction limit; {btxt}")
    except Exception as exc:  # a figure must not lose the solution already written
        summary["figure_error"] = repr(exc)
    save_json(summary, out / "result.json")
    return summary


def _reference_xy(name: str):
    """The maneuver's reference curve for the path figure: the closed curve, or the lane change's cone edges."""
    if name != "lane-change":
        return maneuver_curve(name)
    from singletrack.ocp.maneuvers import LaneChange

    lc = LaneChange()
    X = np.linspace(0.0, lc.length, 600)
    lo, hi = lc.edges(X)
    return np.vstack([np.column_stack([X, lo]), [[np.nan, np.nan]], np.column_stack([X, hi])])


def _plot_friction(ds, model: Model, path: Path, title: str) -> None:
    """Each tire's force magnitude over its peak (1 = the friction limit of the smooth law's peaks)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    P = dict(zip(model.parameter_names, np.asarray(model.p_default, float)))
    mu_x = P["k_lambda"] * P["lambda_sm"] / P["F_z_nominal"]
    mu_y = P["k_gamma"] * math.tan(P["lambda_gm"]) / P["F_z_nominal"]
    t = ds["control_time"].values
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for w in ("f", "r"):
        fz = np.maximum(ds[f"F_{w}z"].values, 1e-9)
        ratio = np.hypot(ds[f"F_{w}x"].values / (mu_x * fz), ds[f"F_{w}y"].values / (mu_y * fz))
        ax.step(t, ratio, where="post", label={"f": "front", "r": "rear"}[w])
    ax.axhline(1.0, color="k", ls="--", lw=0.8, label="friction limit")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|(F_x/F_x,max, F_y/F_y,max)|")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def add_maneuver_arguments(parser) -> None:
    """Arguments of ``singletrack maneuver`` on an `argparse.ArgumentParser`."""
    parser.add_argument("name", choices=MANEUVERS)
    parser.add_argument("--out", default=None, help="directory for solution.nc, figures, result.json")
    parser.add_argument("--solver", default="ipopt", choices=("ipopt", "fatrop", "sqpmethod"))
    parser.add_argument("--transcription", default="radau", choices=("radau", "hermite-simpson", "multiple-shooting"))
    parser.add_argument("-N", type=int, default=ManeuverOptions.N, help="mesh intervals")
    parser.add_argument("--degree", type=int, default=ManeuverOptions.degree, help="Radau degree")
    parser.add_argument("--corridor", type=float, default=ManeuverOptions.corridor, help="half width w, m")
    parser.add_argument("--max-iter", type=int, default=ManeuverOptions.max_iter)
    parser.add_argument("--no-refine", action="store_true", help="no automatic mesh refinement")
    parser.add_argument("--baseline", action="store_true", help="also simulate the velocity-field baseline (~20 s)")


def maneuver_cli(args) -> int:
    """Run ``singletrack maneuver`` from parsed arguments; 0 when the OCP solved, 1 otherwise."""
    from singletrack.ocp.maneuvers import build_maneuver

    opts = dict(N=args.N, solver=args.solver, transcription=args.transcription, degree=args.degree,
                corridor=args.corridor, max_iter=args.max_iter, refine=not getattr(args, "no_refine", False))
    res = run_maneuver(args.name, **opts)
    model = build_maneuver(args.name, ManeuverOptions(**opts))[1]
    if args.out:
        summary = write_report(args.name, res, model, args.out, ManeuverOptions(**opts),
                               baseline=getattr(args, "baseline", False))
    else:
        summary = result_summary(args.name, res, model)
    print(f"{args.name}: {summary['status']} ({summary['message']}), T = {summary['final_time_s']:.4f} s, "
          f"{summary['iterations']} iterations, {summary['solve_time_s']:.2f} s solve, "
          f"verify position error {summary['verify_max_position_error_m']:.2e} m")
    return 0 if res.success else 1
