"""Are FATROP's and Ipopt's agile-eight optima both local optima of the same NLP?  Restart each from the other's.

agile-eight-laptime, spatial, default `ManeuverOptions`, N intervals, the compiled per-stage derivatives
for both solvers (`bench/ocp_fatrop.py`).  Ipopt and FATROP solve from the kinematic guess (tol 1e-8);
then Ipopt restarts from FATROP's point with FATROP's multipliers (``warm_start_init_point``, mu_init 1e-6:
`OCP.solve`'s warm start) and FATROP from Ipopt's point with a small barrier (``mu_init`` 1e-6; FATROP
1.x takes no multipliers).  A restart that stops within a few iterations at the start's cost says the
start is a local optimum for that solver too: then a cost difference between the two is a choice
between local optima of the nonconvex lap, not a solver error.

Usage: ``python bench/ocp_fatrop_cross.py [N]``; writes bench/results/ocp_fatrop_cross.json.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parent / "results" / "ocp_fatrop_cross.json"


def main(N: int) -> None:
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    from singletrack.ocp.maneuvers import ManeuverOptions, build_maneuver

    ocp, _, guess = build_maneuver("agile-eight-laptime", ManeuverOptions(N=N))
    rows = []

    def rec(name, res, start=None):
        rows.append(dict(case=name, N=N, status=res.status.name, iterations=int(res.iterations), cost=float(res.cost),
                         cpu_s=res.stats.get("t_proc_solve"), start_cost=start, load1=os.getloadavg()[0]))
        print(json.dumps(rows[-1]), flush=True)
        OUT.parent.mkdir(exist_ok=True)
        OUT.write_text(json.dumps(rows, indent=1))

    tol = {"tol": 1e-8, "max_iter": 3000}
    a = ocp.solve("ipopt", tol, guess, compile=True, verify=False, warm_start=False)
    rec("ipopt", a)
    b = ocp.solve("fatrop", tol, guess, compile=True, verify=False, warm_start=False)
    rec("fatrop", b)
    rec("ipopt-from-fatrop", ocp.solve("ipopt", tol, b, compile=True, verify=False, warm_start=True), b.cost)
    rec("ipopt-from-ipopt", ocp.solve("ipopt", tol, a, compile=True, verify=False, warm_start=True), a.cost)
    rec("fatrop-from-ipopt", ocp.solve("fatrop", {**tol, "mu_init": 1e-6}, a, compile=True, verify=False), a.cost)
    rec("fatrop-from-fatrop", ocp.solve("fatrop", {**tol, "mu_init": 1e-6}, b, compile=True, verify=False), b.cost)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 50)
