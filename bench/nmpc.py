"""Per-step solve time of the NMPC: full NLP (Ipopt) versus RTI (one SQP step, OSQP / qpOASES), one process.

The headline ``rti_*`` keys are RTI with OSQP and the Gauss-Newton Hessian (the default).

Scenario (the issue 5 acceptance case, not yet agile-eight): plant = `motorcycle(tire="piecewise")`,
prediction = `motorcycle(tire="smooth")`, 40 m circle at 12 m/s, start on the steady turn with a
0.5 m lateral offset, control period 20 ms (50 Hz), plant step 5 ms (RK4, 2 substeps), N = 20,
dt = 0.05 s.  Each controller runs the same closed loop; the full NLP only over ``--nlp-time``
seconds (it is ~10x slower than real time).  Times are wall-clock ``perf_counter`` around the
solver call, on whatever load the machine has.

Run: ``.venv/bin/python bench/nmpc.py [--rti-time 20] [--nlp-time 5]``; writes
``bench/results/nmpc.json``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from singletrack.analysis.io import save_json
from singletrack.models import IntegratorOptions, motorcycle
from singletrack.models.ch2_motorcycle import steady_turn
from singletrack.mpc.nmpc import NMPCOptions, NMPCTracking
from singletrack.mpc.simulate import simulate
from singletrack.ocp.paths import circle_trajectory

CONTROL_PERIOD = 0.02  # s, 50 Hz (§2.6)
R, V, OFFSET = 40.0, 12.0, 0.5


def run(options: NMPCOptions, t_final: float) -> dict:
    plant, pred = motorcycle(tire="piecewise"), motorcycle(tire="smooth")
    st = steady_turn(plant, V, plant.p_default[plant.p.index("l")] / R)
    x0 = st.state.copy()
    x0[1] += OFFSET
    t0 = time.perf_counter()
    ctrl = NMPCTracking(pred, circle_trajectory(R, V), options)
    build = time.perf_counter() - t0
    ds = simulate(plant, ctrl, x0, t_final, 0.005, control_period=CONTROL_PERIOD,
                  integrator=IntegratorOptions("rk4", substeps=2),
                  stop_when=lambda t, x: "fall" if abs(x[3]) > 1.0 else None)
    st_ = ds.info_solve_time.values
    e = ds.info_position_error.values
    return {"mode": options.mode, "solver": options.solver if options.mode == "nlp" else f"sqpmethod+{options.qpsol}",
            "hessian": options.resolved_hessian,
            "horizon": options.horizon, "dt": options.dt, "t_final_s": float(ds.time[-1]),
            "termination": str(ds.attrs.get("termination", "")), "build_s": build,
            "steps": int(st_.size), "median_step_s": float(np.median(st_)),
            "p95_step_s": float(np.percentile(st_, 95)), "max_step_s": float(st_.max()),
            "max_step_after_first_s": float(st_[1:].max()) if st_.size > 1 else float("nan"),
            "fraction_of_period_median": float(np.median(st_)) / CONTROL_PERIOD,
            "final_error_m": float(e[-1]), "max_error_m": float(e.max()),
            "fallbacks": int(ds.info_failures.values[-1]),
            "median_iterations": float(np.median(ds.info_iterations.values))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rti-time", type=float, default=20.0)
    ap.add_argument("--nlp-time", type=float, default=5.0)
    args = ap.parse_args()
    runs = {"rti_osqp": run(NMPCOptions(mode="rti", qpsol="osqp"), args.rti_time),  # Gauss-Newton
            "rti_osqp_exact": run(NMPCOptions(mode="rti", qpsol="osqp", hessian="exact"), args.rti_time),
            "rti_qpoases": run(NMPCOptions(mode="rti", qpsol="qpoases"), args.rti_time),
            "full_ipopt": run(NMPCOptions(mode="nlp", solver="ipopt"), args.nlp_time)}
    for name, r in runs.items():
        print(f"{name:12s} steps {r['steps']:5d}  median {1e3 * r['median_step_s']:7.1f} ms  "
              f"p95 {1e3 * r['p95_step_s']:7.1f} ms  max {1e3 * r['max_step_s']:7.1f} ms  "
              f"({r['fraction_of_period_median']:.2f} x period)  err end {r['final_error_m']:.4f} m  "
              f"fallbacks {r['fallbacks']}  {r['termination']} at {r['t_final_s']:.2f} s")
    rti, full = runs["rti_osqp"], runs["full_ipopt"]
    out = {"scenario": f"circle R={R} m v={V} m/s offset={OFFSET} m (not agile-eight)",
           "control_period_s": CONTROL_PERIOD,
           "rti_median_step_s": rti["median_step_s"], "rti_p95_step_s": rti["p95_step_s"],
           "rti_max_step_s": rti["max_step_s"], "full_median_step_s": full["median_step_s"],
           "full_solver": "ipopt", "full_over_rti_median": full["median_step_s"] / rti["median_step_s"],
           "runs": runs}
    print(f"full / rti median step time: {out['full_over_rti_median']:.1f}")
    save_json(out, Path(__file__).resolve().parent / "results" / "nmpc.json")


if __name__ == "__main__":
    main()
