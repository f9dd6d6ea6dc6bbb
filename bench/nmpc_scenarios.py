"""NMPC (RTI) on the Ch.2 EIC scenarios, beside EIC's result: a first side-by-side data point.

    .venv/bin/python bench/nmpc_scenarios.py

Writes bench/results/nmpc_scenarios.json. Same plant (piecewise tires), limits, start state and
50 Hz sample-and-hold as `singletrack closed-loop --scenario ...`; no noise.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from singletrack.analysis import scenarios
from singletrack.analysis.metrics import scenario_metrics
from singletrack.models import IntegratorOptions, motorcycle
from singletrack.mpc.nmpc import NMPCOptions, NMPCTracking
from singletrack.mpc.simulate import roll_limit, simulate


def main():
    plant, prediction = motorcycle(tire="piecewise"), motorcycle(tire="smooth")
    rows = []
    for name, t_final in (("eight-tracking", 60.0), ("general", 170.0)):
        reference = scenarios.scenario_reference(name)
        x0 = scenarios.scenario_initial_state(plant, reference, scenarios.SCENARIOS[name])
        ctrl = NMPCTracking(prediction, reference, NMPCOptions(mode="rti"))
        t0 = time.perf_counter()
        ds = simulate(plant, ctrl, x0, t_final, 0.005, control_period=0.02,
                      integrator=IntegratorOptions("rk4", substeps=2), stop_when=roll_limit(plant, 60.0))
        ds.attrs["wall_time"] = time.perf_counter() - t0
        m = scenario_metrics(ds, getattr(reference, "period", None))
        solve = ds["info_solve_time"].values
        row = {"scenario": name, "controller": "nmpc-rti", "termination": ds.attrs["termination"],
               "t_end_s": float(ds["time"].values[-1]), "fallbacks": int(ds["info_failures"].values[-1]),
               "median_step_s": float(np.median(solve)), "max_step_s": float(solve.max()), **m}
        rows.append(row)
        print(f"{name:15s} {row['termination']:10s} t={row['t_end_s']:6.1f} s rms={m['rms_position_error_m']:.3f} m "
              f"max={m['max_position_error_m']:.3f} m fallbacks={row['fallbacks']} "
              f"step median {1e3 * row['median_step_s']:.1f} ms max {1e3 * row['max_step_s']:.1f} ms")
    out = Path(__file__).resolve().parent / "results" / "nmpc_scenarios.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=2, default=str))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
