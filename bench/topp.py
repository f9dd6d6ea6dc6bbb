"""Wall time of the TOPP methods against grid size, in one process.

Problem: the "8" of eq. (2.66), point mass with the friction circle mu = 1,
rest to rest.  Methods: ``reachability`` (ours, exact circle), ``reachability``
on the same 16-gon toppra gets (apples to apples), ``toppra`` (16-gon,
circumscribed; toppra 0.6 seidel) and ``socp`` (cvxpy + Clarabel, exact cones).
Times are `TOPPProfile.solve_time_s` (the method call: compiling the stage data,
the solver setup and the solve; the problem's curvature evaluation is
excluded), best of ``repeats``.  Ratios are against toppra in the same process.

Run: ``.venv/bin/python bench/topp.py``; writes ``bench/results/topp.json``.
"""

from __future__ import annotations

import platform
from pathlib import Path

import numpy as np

from singletrack.analysis.io import save_json
from singletrack.ocp import paths
from singletrack.ocp.topp import PolygonOptions, TOPPProblem, solve_topp
from singletrack.ocp.topp.constraints import FrictionPolygon, G, point_mass_constraints

GRIDS = (100, 1000, 10000)
REPEATS = {100: 30, 1000: 15, 10000: 7}
SOCP_REPEATS = {100: 3, 1000: 2, 10000: 1}


def best(problem, method, repeats, **kw):
    runs = [solve_topp(problem, method, **kw) for _ in range(repeats)]
    return min(r.solve_time_s for r in runs), runs[0]


def main() -> dict:
    path = paths.eight_2_66().path()
    solve_topp(TOPPProblem(path, 50, point_mass_constraints(1.0)), "toppra")  # import/warm-up
    solve_topp(TOPPProblem(path, 50, point_mass_constraints(1.0)), "socp")
    rows = []
    for n in GRIDS:
        pr = TOPPProblem(path, n, point_mass_constraints(1.0))
        pp = TOPPProblem(path, n, (FrictionPolygon(G, G, 16, "circumscribed"),))
        t_r, r = best(pr, "reachability", REPEATS[n])
        t_rp, rp = best(pp, "reachability", REPEATS[n])
        t_t, tp = best(pr, "toppra", max(1, REPEATS[n] // 3), polygon=PolygonOptions(16, "circumscribed"))
        t_s, s = best(pr, "socp", SOCP_REPEATS[n])
        row = {
            "N": n,
            "time_s": {"reachability": t_r, "reachability_16gon": t_rp, "toppra_16gon": t_t, "socp": t_s},
            "us_per_grid_point": {"reachability": 1e6 * t_r / n, "reachability_16gon": 1e6 * t_rp / n,
                                  "toppra_16gon": 1e6 * t_t / n, "socp": 1e6 * t_s / n},
            "ratio_vs_toppra": {"reachability": t_r / t_t, "reachability_16gon": t_rp / t_t},
            "speedup_vs_socp": {"reachability": t_s / t_r},
            "lap_time_s": {"reachability": r.lap_time, "reachability_16gon": rp.lap_time,
                           "toppra_16gon": tp.lap_time, "socp": s.lap_time},
            "rel_gap": {"reachability_vs_socp": (r.lap_time - s.lap_time) / s.lap_time,
                        "reachability_16gon_vs_toppra": (rp.lap_time - tp.lap_time) / tp.lap_time,
                        "toppra_16gon_vs_exact": (tp.lap_time - r.lap_time) / r.lap_time},
            "status": {"reachability": r.status.value, "toppra_16gon": tp.status.value, "socp": s.status.value},
        }
        rows.append(row)
        print(f"N={n:6d}  reach {1e6 * t_r / n:7.2f} us/pt  reach16 {1e6 * t_rp / n:7.2f}  toppra16 "
              f"{1e6 * t_t / n:7.2f}  socp {1e6 * t_s / n:8.1f}  | ratio vs toppra {t_r / t_t:.3f}  "
              f"speedup vs socp {t_s / t_r:6.0f}x  | T = {r.lap_time:.6f} s (socp {s.lap_time:.6f}, "
              f"16-gon {tp.lap_time:.6f})")
    t = np.array([row["time_s"]["reachability"] for row in rows])
    ns = np.array(GRIDS, dtype=float)
    slope = float(np.polyfit(np.log(ns[1:]), np.log(t[1:]), 1)[0])
    out = {
        "problem": "eq. (2.66) eight, point mass, friction circle mu = 1, rest to rest",
        "machine": platform.platform(),
        "rows": rows,
        "reachability_loglog_slope_1000_10000": slope,
        "notes": "times are TOPPProfile.solve_time_s, best of repeats; toppra 0.6 seidel solver wrapper",
    }
    print(f"reachability scaling exponent (N = 1000 -> 10000): {slope:.3f}")
    save_json(out, Path(__file__).resolve().parent / "results" / "topp.json")
    return out


if __name__ == "__main__":
    main()
