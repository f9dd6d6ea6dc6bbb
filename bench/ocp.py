"""OCP benchmark: agile-eight-laptime with Ipopt, FATROP and a naive CasADi Opti formulation, in one process.

For each N: solve time, iterations, lap time and status of
* ``OCP`` + Ipopt (Radau-3 and multiple shooting RK4),
* ``OCP`` + FATROP (same NLPs; when the plugin is present),
* a plain ``casadi.Opti`` multiple-shooting RK4 formulation written here
  (the baseline of the ratios), started from the same kinematic guess.
All start from the homotopy's tracking solution where it succeeded.

Usage: ``python bench/ocp.py [N ...]`` (default 50 100 200 400); writes bench/results/ocp.json.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

from singletrack.ocp.maneuvers import ManeuverOptions, build_maneuver
from singletrack.ocp.ocp import solver_available
from singletrack.ocp.transcription import TranscriptionOptions

NAME = "agile-eight-laptime"


def naive_opti(N: int, max_iter: int) -> dict:
    """Same problem as a straightforward Opti multiple-shooting RK4 transcription (no scaling, no ordering)."""
    ocp, md, guess = build_maneuver(NAME, ManeuverOptions(N=N, transcription="multiple-shooting"))
    opti = ca.Opti()
    X = opti.variable(md.nx, N + 1)
    U = opti.variable(md.nu, N)
    T = opti.variable()
    p = ca.DM(md.p_default)
    h = T / N
    for k in range(N):
        xk, uk = X[:, k], U[:, k]
        k1 = md.f(xk, uk, p)
        k2 = md.f(xk + h / 2 * k1, uk, p)
        k3 = md.f(xk + h / 2 * k2, uk, p)
        k4 = md.f(xk + h * k3, uk, p)
        opti.subject_to(X[:, k + 1] == xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    for k in range(N + 1):
        uk = U[:, min(k, N - 1)]
        for c in ocp._path:  # the same constraint functions the OCP uses
            val = c.fun(X[:, k], uk, p)
            opti.subject_to(opti.bounded(ca.DM(c.lower), val, ca.DM(c.upper)))
        opti.subject_to(opti.bounded(ocp.x_lo, X[:, k], ocp.x_hi))
    for k in range(N):
        opti.subject_to(opti.bounded(ocp.u_lo, U[:, k], ocp.u_hi))
    for c in ocp._boundary:
        opti.subject_to(opti.bounded(ca.DM(c.lower), c.fun(X[:, 0], X[:, N], T), ca.DM(c.upper)))
    opti.subject_to(X[md.x.index("tau"), 0] == ocp.x0_lo[md.x.index("tau")])
    opti.subject_to(X[md.x.index("tau"), N] == ocp.xf_lo[md.x.index("tau")])
    opti.subject_to(opti.bounded(ocp.T_bounds[0], T, ocp.T_bounds[1]))
    opti.minimize(T)
    xg, ug = guess.at(np.linspace(0, 1, N + 1))
    opti.set_initial(X, xg.T)
    opti.set_initial(U, ug[:-1].T)
    opti.set_initial(T, guess.final_time)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "max_iter": max_iter})
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        Tv, ok = float(sol.value(T)), True
    except RuntimeError:
        Tv, ok = float(opti.debug.value(T)), False
    wall = time.perf_counter() - t0
    st = opti.stats()
    return {"method": "opti-naive-ms-rk4", "solver": "ipopt", "N": N, "status": st.get("return_status"),
            "success": ok, "lap_time_s": Tv, "iterations": int(st.get("iter_count", -1)), "solve_time_s": wall}


def ours(N: int, solver: str, transcription: str, max_iter: int) -> dict:
    opts = ManeuverOptions(N=N, transcription=transcription, solver=solver, max_iter=max_iter)
    ocp, md, guess = build_maneuver(NAME, opts)
    res = ocp.solve(solver, {"max_iter": max_iter}, initial_guess=guess)
    return {"method": TranscriptionOptions(method=transcription).label, "solver": solver, "N": N,
            "status": res.status.value, "message": res.message, "success": res.success,
            "lap_time_s": res.final_time, "iterations": res.iterations, "solve_time_s": res.wall_time_s,
            "constraint_violation": res.constraint_violation}


def main(argv: list[str]) -> None:
    Ns = [int(a) for a in argv] or [50, 100, 200, 400]
    max_iter = 1000
    rows = []
    for N in Ns:
        base = naive_opti(N, max_iter)
        rows.append(base)
        print(json.dumps(base), flush=True)
        for solver in ("ipopt", "fatrop"):
            if not solver_available(solver):
                rows.append({"solver": solver, "N": N, "skipped": "plugin missing"})
                continue
            for tr in ("radau", "multiple-shooting"):
                r = ours(N, solver, tr, max_iter)
                r["ratio_to_opti_naive"] = r["solve_time_s"] / base["solve_time_s"] if base["solve_time_s"] else math.nan
                rows.append(r)
                print(json.dumps(r), flush=True)
    ratios = {}
    for N in Ns:
        for tr in ("radau3", "ms-rk4x1"):
            ip = [r for r in rows if r.get("N") == N and r.get("method") == tr and r.get("solver") == "ipopt"]
            fa = [r for r in rows if r.get("N") == N and r.get("method") == tr and r.get("solver") == "fatrop"]
            if ip and fa:
                ratios[f"N={N} {tr} ipopt/fatrop time"] = ip[0]["solve_time_s"] / fa[0]["solve_time_s"]
    out = {"maneuver": NAME, "rows": rows, "ratios": ratios, "casadi": ca.__version__}
    dest = Path(__file__).parent / "results" / "ocp.json"
    dest.parent.mkdir(exist_ok=True)
    tmp = dest.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(out, indent=2, default=str))
    tmp.replace(dest)
    print(json.dumps(ratios, indent=2))


if __name__ == "__main__":
    main(sys.argv[1:])
