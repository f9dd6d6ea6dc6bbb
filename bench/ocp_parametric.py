"""Parametric re-solve of the lane change: warm re-solve against a fresh build and solve, in one process.

Problem: the double lane change of the Ch.2 motorcycle
(`singletrack.ocp.maneuvers.build_lane_change`, default `ManeuverOptions`:
N = 40, Radau-3, contact limits), maximum entry speed ``v_rx(0)``, with
the entry speed bounded by a parameter::

    ocp.parameter("v_entry_max")
    ocp.add_boundary_constraint(lambda x0, xT, T, p: x0["v_rx"] - p["v_entry_max"], -inf, 0)

Steps, for each configuration (``--compile off``: CasADi's VM, the default
of `OCP.solve`; ``on``: the stage derivatives compiled to C, loaded from
the on-disk cache of `singletrack.codegen`, so a "fresh build" there
generates the C source and loads the cached shared object, no gcc):

1. ``first``: build, ``v_entry_max = 100 m/s`` (inactive), solve from the
   lane change's guess: the unconstrained optimum v* (verified once, CVODES).
2. For each repeat and each fraction f of ``--fractions`` (bound f v*;
   f >= 1 leaves the bound inactive, f < 1 makes it active):

   * ``warm``: the same OCP, ``set_value("v_entry_max", f v*)``, re-solved
     from the first solution, primal and dual (``initial_guess=`` that
     `OCPResult`: Ipopt ``warm_start_init_point``, the options
     `singletrack.ocp.nlp_solve.WARM_IPOPT`, adaptive barrier);
   * ``warm_old``: the same, with the warm options before issue 15's change
     (``mu_strategy = "monotone"`` from ``mu_init = 1e-6``), kept callable
     for the in-process ratio;
   * ``fresh``: a new OCP built and solved from the guess (build + solve, cold,
     the default options).

   With ``--chain`` each bound's warm re-solves start from the previous
   bound's warm solution instead (a sweep of the parameter).

Timed with ``verify=False`` (the CVODES re-simulation costs the same in
all paths).  Reported per bound: CPU and wall seconds, iterations, whether
the bound is active at the optimum, ``fresh / warm`` as CPU and wall, and
the distance between the warm and the fresh optimum (cost, and the states
divided by their scales).  The machine has 2 cores shared with other
sessions: CPU-time ratios are the figures to trust (the load average is
recorded beside each run); repeat with ``--repeat``.

Usage::

    python bench/ocp_parametric.py [--fractions 1.05 0.99 0.95 0.9 0.8 0.6] [--repeat 3] [--compile off on]
                                   [--chain] [--out bench/results/ocp_parametric.json]

writes bench/results/ocp_parametric.json (or ``--out``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results" / "ocp_parametric.json"
#: the warm options before issue 15's change, on top of WARM_IPOPT (kept callable for the ratio)
OLD_WARM = {"mu_strategy": "monotone"}


def build():
    """The lane change with the entry-speed bound as a parameter; (ocp, model, guess, wall s, CPU s)."""
    from singletrack.ocp.maneuvers import ManeuverOptions, build_lane_change

    t0, c0 = time.perf_counter(), time.process_time()
    ocp, md, guess = build_lane_change(ManeuverOptions())
    ocp.parameter("v_entry_max")
    ocp.add_boundary_constraint(lambda x0, xT, T, p: x0["v_rx"] - p["v_entry_max"], -math.inf, 0.0,
                                name="entry_speed")
    return ocp, md, guess, time.perf_counter() - t0, time.process_time() - c0


def timed_solve(ocp, guess, compile: bool, options=None):
    """Solve (no verification); (result, dict of timings and outcome)."""
    t0, c0 = time.perf_counter(), time.process_time()
    res = ocp.solve("ipopt", {"max_iter": 3000, **(options or {})}, initial_guess=guess, verify=False,
                    compile=compile)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return res, {"wall_s": wall, "cpu_s": cpu, "iterations": res.iterations, "status": res.status.value,
                 "cost": res.cost, "v_entry": float(res.state("v_rx")[0]),
                 "ipopt_cpu_s": res.stats.get("t_proc_solve"), "nlpsol_build_s": res.stats.get("t_wall_nlpsol_build"),
                 "warm_start": res.stats.get("warm_start")}


def _distance(a, b, x_scale) -> dict:
    return {"cost": abs(a.cost - b.cost), "x_scaled": float(np.max(np.abs((a.x - b.x) / x_scale))),
            "u": float(np.max(np.abs(a.u - b.u))), "t_final": abs(a.t_final - b.t_final)}


def run_config(compile: bool, fractions, repeat: int, chain: bool = False) -> dict:
    from singletrack.ocp.verification import VerifyOptions, check_result

    ocp, md, guess, bw, bc = build()
    ocp.set_value("v_entry_max", 100.0)
    r0, first = timed_solve(ocp, guess, compile)
    first.update(build_wall_s=bw, build_cpu_s=bc, load=os.getloadavg()[0])
    chk = check_result(r0, md, ocp.u_scale, VerifyOptions())
    first.update(verified=chk["verified"], verify_reasons=list(chk["verify_reasons"]))
    v_star = first["v_entry"]
    print(f"compile={compile}: first solve {first['cpu_s']:.2f} s CPU ({first['iterations']} it), v* = {v_star:.6f} "
          f"m/s, verified {first['verified']}", flush=True)
    out = {"compile": compile, "chain": chain, "first": first, "v_star": v_star, "bounds": []}
    start, start_old = r0, r0
    for f in fractions:
        bound = f * v_star
        reps = []
        for _ in range(repeat):
            load = os.getloadavg()[0]
            ocp.set_value("v_entry_max", bound)
            rw, warm = timed_solve(ocp, start, compile)
            ro, old = timed_solve(ocp, start_old, compile, OLD_WARM)
            o2, _, g2, bw2, bc2 = build()
            o2.set_value("v_entry_max", bound)
            rf, fresh = timed_solve(o2, g2, compile)
            fresh.update(build_wall_s=bw2, build_cpu_s=bc2, total_wall_s=fresh["wall_s"] + bw2,
                         total_cpu_s=fresh["cpu_s"] + bc2)
            reps.append({"load": load, "warm": warm, "warm_old": old, "fresh": fresh,
                         "warm_vs_fresh": _distance(rw, rf, ocp.x_scale), "old_vs_fresh": _distance(ro, rf, ocp.x_scale),
                         "ratio_cpu": fresh["total_cpu_s"] / warm["cpu_s"],
                         "ratio_wall": fresh["total_wall_s"] / warm["wall_s"],
                         "ratio_cpu_old": fresh["total_cpu_s"] / old["cpu_s"]})
        if chain:  # the next bound starts from this bound's solution
            start, start_old = rw, ro
        active = abs(reps[0]["fresh"]["v_entry"] - bound) <= 1e-6 * bound  # the optimum sits on the bound
        med = {k: statistics.median(r[k] for r in reps) for k in ("ratio_cpu", "ratio_wall", "ratio_cpu_old")}
        entry = {"fraction": f, "bound_m_s": bound, "active": active, "median": med, "repeats": reps}
        out["bounds"].append(entry)
        r = reps[-1]
        print(f"  f={f:<5} bound {bound:7.3f} m/s {'active  ' if active else 'inactive'}: "
              f"warm {statistics.median(x['warm']['cpu_s'] for x in reps):.3f} s CPU ({r['warm']['iterations']} it), "
              f"old warm {statistics.median(x['warm_old']['cpu_s'] for x in reps):.3f} s ({r['warm_old']['iterations']} it), "
              f"fresh build+solve {statistics.median(x['fresh']['total_cpu_s'] for x in reps):.3f} s "
              f"({r['fresh']['iterations']} it); fresh/warm {med['ratio_cpu']:.1f}x CPU, {med['ratio_wall']:.1f}x wall "
              f"(old warm {med['ratio_cpu_old']:.1f}x); |dcost| {max(x['warm_vs_fresh']['cost'] for x in reps):.1e}, "
              f"|dx/x_scale| {max(x['warm_vs_fresh']['x_scaled'] for x in reps):.1e}; "
              f"load {min(x['load'] for x in reps):.1f}-{max(x['load'] for x in reps):.1f}", flush=True)
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fractions", type=float, nargs="+", default=[1.05, 0.99, 0.95, 0.9, 0.8, 0.6])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--compile", choices=("off", "on"), nargs="+", default=["off", "on"])
    ap.add_argument("--chain", action="store_true",
                    help="each bound warm-starts from the previous bound's solution (a sweep), not from v*'s")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    out = {"machine": "2 cores shared with other sessions; CPU-time ratios are the figures to trust",
           "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"), "configs": []}
    for c in args.compile:
        out["configs"].append(run_config(c == "on", args.fractions, args.repeat, args.chain))
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1, default=str))
    return out


if __name__ == "__main__":
    main()
