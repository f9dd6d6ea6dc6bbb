"""Report of a maneuver OCP: ``solution.nc``, figures and ``result.json``; the ``singletrack maneuver`` CLI helper.

``result.json`` keys: ``maneuver, status, message, solver, transcription,
mesh_intervals, final_time_s, lap_time_s, cost, iterations, solve_time_s,
wall_time_s, baseline_time_s, verify_max_position_error_m,
verify_max_roll_error_deg, max_verify_deviation, verify_open_loop_position_error_m,
max_constraint_violation``.  ``baseline_time_s`` is null: the velocity-field
baseline does not complete (2.67) (it falls, ``bench/results/ch2_scenarios.json``).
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

__all__ = ["result_summary", "write_report", "maneuver_cli", "add_maneuver_arguments"]


def result_summary(name: str, res: OCPResult, model: Model) -> dict:
    """The ``result.json`` dictionary of a solved (or failed) maneuver."""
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
        "wall_time_s": res.wall_time_s, "baseline_time_s": None,
        "verify_max_position_error_m": pos, "verify_max_roll_error_deg": roll,
        "max_verify_deviation": v.max_state_deviation, "verify_open_loop_position_error_m": pos_ol,
        "max_constraint_violation": v.max_constraint_violation, "max_path_violation": v.max_path_violation,
    }


def write_report(name: str, res: OCPResult, model: Model, out, options: ManeuverOptions | None = None) -> dict:
    """Write ``solution.nc``, ``path.png``, ``states.png``, ``tires.png`` and ``result.json`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ds = res.to_dataset(model)
    save_dataset(ds, out / "solution.nc")
    summary = result_summary(name, res, model)
    if options is not None:
        summary["options"] = {k: getattr(options, k) for k in options.__dataclass_fields__}
    try:
        plot_xy(ds, out / "path.png", reference=maneuver_curve(name), x="X", y="Y", title=f"{name}: T = {res.final_time:.3f} s ({res.status.value})")
        plot_timeseries(ds, ["v_rx", "phi_b", "sigma", "omega_sigma"], out / "states.png", title=name)
        tire_vars = [k for k in ("lambda_fs", "lambda_rs", "lambda_fgamma", "lambda_rgamma", "F_fy", "F_ry",
                                 "F_fz", "F_rz") if k in ds]
        plot_timeseries(ds, tire_vars, out / "tires.png", title=f"{name}: slips and tire forces")
    except Exception as exc:  # a figure must not lose the solution already written
        summary["figure_error"] = repr(exc)
    save_json(summary, out / "result.json")
    return summary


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


def maneuver_cli(args) -> int:
    """Run ``singletrack maneuver`` from parsed arguments; 0 when the OCP solved, 1 otherwise."""
    from singletrack.ocp.maneuvers import build_maneuver

    opts = dict(N=args.N, solver=args.solver, transcription=args.transcription, degree=args.degree,
                corridor=args.corridor, max_iter=args.max_iter)
    res = run_maneuver(args.name, **opts)
    model = build_maneuver(args.name, ManeuverOptions(**opts))[1]
    if args.out:
        summary = write_report(args.name, res, model, args.out, ManeuverOptions(**opts))
    else:
        summary = result_summary(args.name, res, model)
    print(f"{args.name}: {summary['status']} ({summary['message']}), T = {summary['final_time_s']:.4f} s, "
          f"{summary['iterations']} iterations, {summary['solve_time_s']:.2f} s solve, "
          f"verify position error {summary['verify_max_position_error_m']:.2e} m")
    return 0 if res.success else 1
