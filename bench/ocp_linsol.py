"""Ipopt's MUMPS options on the stage NLP: CPU of the first iterations with each ordering, in one process.

agile-eight-laptime, spatial, default `ManeuverOptions`, N intervals, the
stage builder compiled (``compile=True``), from the kinematic guess;
``max_iter`` iterations per case (default 10), each case a new ``nlpsol``
on the same NLP pieces (the first case includes nothing of the build: the
OCP's pieces are built before the loop by a 0-iteration solve).  Per case:
Ipopt's CPU time (``t_proc_solve``), the function-evaluation share and the
cost at the last iterate (equal costs = the same iterates).  2 shared
cores: CPU times; the default ordering runs first and last to show the noise.

Usage::

    python bench/ocp_linsol.py [N] [--max-iter K] [--levers] [--out FILE]

writes bench/results/ocp_linsol.json.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

OUT = Path(__file__).resolve().parent / "results" / "ocp_linsol.json"
#: Ipopt's mumps_pivot_order: 0 AMD, 2 AMF, 5 METIS, 7 MUMPS' choice (Ipopt's default); and no MUMPS scaling
CASES = ({}, {"mumps_pivot_order": 0}, {"mumps_pivot_order": 5}, {"mumps_pivot_order": 2},
         {"mumps_permuting_scaling": 0, "mumps_scaling": 0}, {})
#: ``--levers``: the threshold-pivoting and scaling levers against delayed pivots (Ipopt's defaults:
#: mumps_pivtol 1e-6, mumps_pivtolmax 0.1, mumps_permuting_scaling 7, mumps_scaling 77), alone and with AMD
LEVERS = ({}, {"mumps_pivot_order": 0}, {"mumps_pivtol": 1e-8}, {"mumps_pivtol": 1e-8, "mumps_pivot_order": 0},
          {"mumps_permuting_scaling": 0}, {"mumps_scaling": 0}, {"mumps_scaling": 8},
          {"mumps_pivot_order": 0, "mumps_permuting_scaling": 0, "mumps_scaling": 0},
          {"nlp_scaling_method": "none"}, {"mumps_pivot_order": 0, "mumps_pivtol": 1e-4}, {})


def main(argv=None) -> list:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("N", type=int, nargs="?", default=200)
    ap.add_argument("--max-iter", type=int, default=10)
    ap.add_argument("--levers", action="store_true", help="the LEVERS cases instead of CASES")
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    from singletrack.ocp.maneuvers import ManeuverOptions, build_maneuver

    ocp, _, g = build_maneuver("agile-eight-laptime", ManeuverOptions(N=a.N))
    ocp.solve("ipopt", {"max_iter": 0}, g, compile=True, verify=False)  # builds the pieces (shared below)
    rows = []
    keys = ("t_proc_nlp_hess_l", "t_proc_nlp_jac_g", "t_proc_nlp_grad_f", "t_proc_nlp_f", "t_proc_nlp_g")
    for extra in (LEVERS if a.levers else CASES):
        r = ocp.solve("ipopt", {"max_iter": a.max_iter, **extra}, g, compile=True, verify=False)
        s = r.stats
        rows.append(dict(N=a.N, options=extra, iterations=r.iterations, ipopt_cpu_s=s["t_proc_solve"],
                         functions_cpu_s=sum(s.get(k, 0.0) for k in keys), cost=r.cost,
                         wall_s=r.solve_time_s, load1=os.getloadavg()[0]))
        print(json.dumps(rows[-1]), flush=True)
        a.out.parent.mkdir(exist_ok=True)
        a.out.write_text(json.dumps({"machine": "2 shared cores; CPU times", "rows": rows}, indent=1))
    return rows


if __name__ == "__main__":
    main()
