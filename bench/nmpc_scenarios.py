"""NMPC (RTI) beside the EIC baseline on the Ch.2 scenarios: RMS/max position error, lap time, step times.

    .venv/bin/python bench/nmpc_scenarios.py [--t-final 20] [--scenarios eight-tracking agile-eight ...]

Same set-up as `singletrack.analysis.compare` for both controllers: plant `motorcycle(tire=spec.tire)`
(piecewise for eight-tracking/general, coupled for eight-path/agile-eight), prediction model the smooth
variant of the plant's tire law, start on the reference at its speed (`scenario_initial_state` with
``v0 = None``), the §2.6.3 noise (`MeasurementNoise.dissertation`, seed 0), 50 Hz sample-and-hold, plant
step 5 ms (RK4, 2 substeps), run stops at |phi_b| > 60 deg.  The NMPC runs slower than real time here
(see bench/nmpc.py), so the runs are shortened to ``--t-final`` s (both controllers alike).

Writes bench/results/nmpc_scenarios.json.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from singletrack.analysis import scenarios
from singletrack.analysis.metrics import scenario_metrics
from singletrack.models import IntegratorOptions, motorcycle
from singletrack.mpc.eic import EICTracking
from singletrack.mpc.nmpc import NMPCOptions, NMPCTracking
from singletrack.mpc.simulation import MeasurementNoise, roll_limit, simulate

PREDICTION_TIRE = {"piecewise": "smooth", "coupled": "coupled_smooth"}


def run(name: str, kind: str, t_final: float, options: NMPCOptions) -> dict:
    spec = replace(scenarios.SCENARIOS[name], v0=None)
    plant = motorcycle(tire=spec.tire)
    reference = scenarios.scenario_reference(name)
    x0 = scenarios.scenario_initial_state(plant, reference, spec)
    if kind == "nmpc":
        ctrl = NMPCTracking(motorcycle(tire=PREDICTION_TIRE.get(spec.tire, spec.tire)), reference, options)
    else:
        ctrl = EICTracking(plant, reference)
    t0 = time.perf_counter()
    ds = simulate(plant, ctrl, x0, t_final, 0.005, control_period=0.02, noise=MeasurementNoise.dissertation(plant),
                  seed=0, integrator=IntegratorOptions("rk4", substeps=2), stop_when=roll_limit(plant, 60.0))
    wall = time.perf_counter() - t0
    m = scenario_metrics(ds, getattr(reference, "period", None))
    row = {"scenario": name, "controller": kind, "termination": str(ds.attrs["termination"]),
           "t_end_s": float(ds["time"].values[-1]), "t_final_s": t_final, "wall_s": wall, **m}
    if kind == "nmpc":
        solve = ds["info_solve_time"].values
        row.update({"fallbacks": int(ds["info_failures"].values[-1]), "median_step_s": float(np.median(solve)),
                    "p95_step_s": float(np.percentile(solve, 95)), "max_step_s": float(solve.max())})
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=20.0)
    ap.add_argument("--scenarios", nargs="+", default=["eight-tracking", "eight-path", "agile-eight", "general"])
    ap.add_argument("--controllers", nargs="+", default=["nmpc", "eic"])
    args = ap.parse_args()
    options = NMPCOptions(mode="rti")
    rows = []
    out = Path(__file__).resolve().parent / "results" / "nmpc_scenarios.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    for name in args.scenarios:
        for kind in args.controllers:
            row = run(name, kind, args.t_final, options)
            rows.append(row)
            extra = (f" fallbacks={row['fallbacks']} step median {1e3 * row['median_step_s']:.1f} ms "
                     f"max {1e3 * row['max_step_s']:.1f} ms") if kind == "nmpc" else ""
            print(f"{name:15s} {kind:5s} {row['termination']:10s} t={row['t_end_s']:6.1f} s "
                  f"rms={row['rms_position_error_m']:.3f} m max={row['max_position_error_m']:.3f} m{extra}", flush=True)
            out.write_text(json.dumps({"nmpc_options": repr(options), "rows": rows}, indent=2, default=str))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
