"""Per-step solve time of the NMPC: RTI (one Gauss-Newton QP, OSQP) versus the full Ipopt NLP, one process.

Scenario (``--scenario``, default ``eight-tracking``; the issue asks for ``agile-eight``, on which every
tracking controller falls because its timed reference needs 63 deg of roll, so the timing would be
of a falling run): plant `motorcycle(tire=spec.tire)`, prediction its smooth variant, start on the
reference at its speed, §2.6.3 noise (seed 0), control period 20 ms (50 Hz), plant step 5 ms (RK4, 2
substeps), N = 40, dt = 0.05 s, 4 RK4 substeps.  RTI runs ``--rti-time`` s of closed loop; the full NLP
``--nlp-time`` s (it is ~100x slower than real time).  Times are wall-clock ``perf_counter`` around
the solver call, on whatever load the machine has (2 shared cores).

Run: ``.venv/bin/python bench/nmpc.py [--scenario eight-tracking] [--rti-time 6] [--nlp-time 0.2]``;
writes ``bench/results/nmpc.json``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from singletrack.analysis import scenarios
from singletrack.analysis.io import save_json
from singletrack.models import IntegratorOptions, motorcycle
from singletrack.mpc.nmpc import NMPCOptions, NMPCTracking
from singletrack.mpc.simulate import MeasurementNoise, roll_limit, simulate

CONTROL_PERIOD = 0.02  # s, 50 Hz (§2.6)
PREDICTION_TIRE = {"piecewise": "smooth", "coupled": "coupled_smooth"}


def run(name: str, options: NMPCOptions, t_final: float) -> dict:
    spec = replace(scenarios.SCENARIOS[name], v0=None)
    plant = motorcycle(tire=spec.tire)
    reference = scenarios.scenario_reference(name)
    x0 = scenarios.scenario_initial_state(plant, reference, spec)
    t0 = time.perf_counter()
    ctrl = NMPCTracking(motorcycle(tire=PREDICTION_TIRE.get(spec.tire, spec.tire)), reference, options)
    build = time.perf_counter() - t0
    ds = simulate(plant, ctrl, x0, t_final, 0.005, control_period=CONTROL_PERIOD,
                  noise=MeasurementNoise.dissertation(plant), seed=0,
                  integrator=IntegratorOptions("rk4", substeps=2), stop_when=roll_limit(plant, 60.0))
    st = ds.info_solve_time.values
    e = ds.info_position_error.values
    return {"mode": options.mode, "solver": options.solver if options.mode == "nlp" else f"gauss-newton+{options.qpsol}",
            "horizon": options.horizon, "dt": options.dt, "substeps": options.substeps,
            "t_final_s": float(ds.time[-1]), "termination": str(ds.attrs.get("termination", "")), "build_s": build,
            "steps": int(st.size), "median_step_s": float(np.median(st)), "p95_step_s": float(np.percentile(st, 95)),
            "max_step_s": float(st.max()), "fraction_of_period_median": float(np.median(st)) / CONTROL_PERIOD,
            "max_error_m": float(e.max()), "fallbacks": int(ds.info_failures.values[-1])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="eight-tracking", choices=sorted(scenarios.SCENARIOS))
    ap.add_argument("--rti-time", type=float, default=6.0)
    ap.add_argument("--nlp-time", type=float, default=0.2)
    args = ap.parse_args()
    runs = {"rti_osqp": run(args.scenario, NMPCOptions(mode="rti"), args.rti_time),
            "full_ipopt": run(args.scenario, NMPCOptions(mode="nlp", solver="ipopt"), args.nlp_time)}
    for name, r in runs.items():
        print(f"{name:12s} steps {r['steps']:5d}  median {1e3 * r['median_step_s']:8.1f} ms  "
              f"p95 {1e3 * r['p95_step_s']:8.1f} ms  max {1e3 * r['max_step_s']:8.1f} ms  "
              f"({r['fraction_of_period_median']:.2f} x period)  max err {r['max_error_m']:.3f} m  "
              f"fallbacks {r['fallbacks']}  {r['termination']} at {r['t_final_s']:.2f} s  build {r['build_s']:.1f} s")
    rti, full = runs["rti_osqp"], runs["full_ipopt"]
    out = {"scenario": args.scenario, "control_period_s": CONTROL_PERIOD,
           "rti_median_step_s": rti["median_step_s"], "rti_p95_step_s": rti["p95_step_s"],
           "rti_max_step_s": rti["max_step_s"], "full_median_step_s": full["median_step_s"],
           "full_solver": "ipopt", "full_over_rti_median": full["median_step_s"] / rti["median_step_s"],
           "runs": runs}
    print(f"full / rti median step time: {out['full_over_rti_median']:.1f}")
    save_json(out, Path(__file__).resolve().parent / "results" / "nmpc.json")


if __name__ == "__main__":
    main()
