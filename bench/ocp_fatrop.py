"""FATROP against Ipopt on agile-eight-laptime (spatial), the same compiled per-stage derivatives, one process.

Problem: ``agile-eight-laptime``, spatial formulation, default `ManeuverOptions` (Radau-3, contact
limits), N intervals, from the kinematic guess.  Both solvers get the per-stage derivatives of
`singletrack.ocp.stage_derivatives` compiled to C (Ipopt through its ``grad_f``/``jac_g``/``hess_lag``
options, FATROP through the external oracle library of `singletrack.ocp.fatrop_oracle`), tolerance
1e-8 for both (``--tol``).  The first solve of each solver builds its nlpsol (and FATROP's library,
cached on disk after the first run): ``build_wall_s``; the solve is then repeated ``--repeat`` times
(a fresh cold start, the same nlpsol) and the fastest CPU time reported.

Per solve: status, iterations, cost, CPU of the solve (``cpu_s``, process time), the CPU of CasADi's
function evaluations (``fun_cpu_s``: ``t_proc_nlp_*``), the rest (``linalg_cpu_s = cpu_s -
fun_cpu_s``: Ipopt's MUMPS and vector work, FATROP's Riccati recursion and line search), per
iteration; FATROP's own ``compute_sd_time`` (its Riccati solves, wall).  When the two costs differ by
more than 1e-6 relative, each solver is restarted from the other's solution (``cross``): a solver that
stays put says the other point is a local optimum of the same NLP too.

Usage::

    python bench/ocp_fatrop.py [--N 50 100 200] [--repeat 2] [--ipopt-options JSON] [--out FILE]

writes bench/results/ocp_fatrop.json after every solve.  2 shared cores: CPU times, with the load.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

OUT = Path(__file__).resolve().parent / "results" / "ocp_fatrop.json"
FUN_KEYS = ("t_proc_nlp_f", "t_proc_nlp_g", "t_proc_nlp_grad_f", "t_proc_nlp_jac_g", "t_proc_nlp_hess_l",
            "t_proc_nlp_grad")


def _row(solver, N, res, extra=None) -> dict:
    s = res.stats
    cpu = float(s.get("t_proc_solve", float("nan")))
    fun = float(sum(s.get(k, 0.0) for k in FUN_KEYS))
    it = max(int(res.iterations), 1)
    return dict(solver=solver, N=N, status=res.status.name, message=res.message, iterations=int(res.iterations),
                cost=float(res.cost), cpu_s=cpu, wall_s=float(res.solve_time_s), fun_cpu_s=fun,
                linalg_cpu_s=cpu - fun, cpu_per_iter_s=cpu / it, fun_per_iter_s=fun / it,
                linalg_per_iter_s=(cpu - fun) / it, fatrop_sd_s=s.get("fatrop.compute_sd_time"),
                build_wall_s=float(s.get("t_wall_nlpsol_build", 0.0)), load1=os.getloadavg()[0], **(extra or {}))


def run(N: int, repeat: int, tol: float, ipopt_extra: dict, rows: list, out: Path) -> None:
    from singletrack.ocp.maneuvers import ManeuverOptions, build_maneuver

    ocp, _, guess = build_maneuver("agile-eight-laptime", ManeuverOptions(N=N))
    t0 = time.perf_counter()
    ocp.solve("ipopt", {"max_iter": 0}, guess, compile=True, verify=False)
    pieces_s = time.perf_counter() - t0
    opts = {"fatrop": {"tol": tol, "max_iter": 3000}, "ipopt": {"tol": tol, "max_iter": 3000, **ipopt_extra}}
    best = {}
    for solver in ("fatrop", "ipopt"):
        for rep in range(repeat):
            res = ocp.solve(solver, opts[solver], guess, compile=True, verify=False, warm_start=False)
            row = _row(solver, N, res, dict(repeat=rep, pieces_build_wall_s=pieces_s, options=opts[solver]))
            rows.append(row)
            out.write_text(json.dumps(rows, indent=1))
            print(json.dumps(row), flush=True)
            if solver not in best or row["cpu_s"] < best[solver][0]["cpu_s"]:
                best[solver] = (row, res)
    a, b = best["fatrop"][1], best["ipopt"][1]
    rel = abs(a.cost - b.cost) / abs(b.cost)
    summary = dict(summary=True, N=N, cost_rel_diff=rel, fatrop_cpu_s=best["fatrop"][0]["cpu_s"],
                   ipopt_cpu_s=best["ipopt"][0]["cpu_s"], ipopt_over_fatrop_cpu=best["ipopt"][0]["cpu_s"]
                   / best["fatrop"][0]["cpu_s"], ipopt_over_fatrop_per_iter=best["ipopt"][0]["cpu_per_iter_s"]
                   / best["fatrop"][0]["cpu_per_iter_s"], load1=os.getloadavg()[0])
    if rel > 1e-6 and a.success and b.success:  # which local optimum: restart each solver from the other's point
        for solver, start in (("fatrop", b), ("ipopt", a)):
            res = ocp.solve(solver, opts[solver], start, compile=True, verify=False, warm_start=False)
            summary[f"cross_{solver}"] = _row(solver, N, res, dict(started_at_cost=float(start.cost)))
    rows.append(summary)
    out.write_text(json.dumps(rows, indent=1))
    print(json.dumps(summary), flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[50, 100, 200])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--tol", type=float, default=1e-8)
    ap.add_argument("--ipopt-options", type=json.loads, default={})
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    a.out.parent.mkdir(exist_ok=True)
    rows = []
    for N in a.N:
        run(N, a.repeat, a.tol, a.ipopt_options, rows, a.out)


if __name__ == "__main__":
    main()
