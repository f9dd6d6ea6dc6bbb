"""OCP benchmark: agile-eight-laptime with Ipopt, FATROP and a naive CasADi Opti formulation, in one process.

The maneuver is the default (spatial) formulation: ``tau`` the independent
variable, the lap time the state ``t(tau_end)``.  A reference optimum is
computed first (`run_maneuver` with mesh refinement).  For each N, every
solver starts from that reference, interpolated onto its mesh (the same
primal start for all).  Every solve (NLP construction + solve) runs in a
forked child process killed after ``CHILD_TIMEOUT_S`` (FATROP 1.1.8's
restoration can hang, ignoring ``max_iter``; at N = 400 the construction
of the expanded NLP's Hessian took more than 15 min and 14.6 GB):

* ``OCP`` (Radau-3, stage-wise layout) + Ipopt,
* ``OCP`` (same NLP) + FATROP (structure detection "manual"),
* a plain ``casadi.Opti`` multiple-shooting RK4 formulation of the same
  spatial model written here (no scaling, no stage ordering) + Ipopt: the
  baseline of the ratios.

Reported per N: solve time, iterations, lap time, status; ratios
``ipopt/fatrop`` time and ``opti/ours`` time, and the relative lap-time
difference of FATROP against Ipopt (the "same optimum" check).

The maneuver's ``slip_regularization`` (``--slip-regularization R``,
default 0.01) removes the flat direction of the front/rear slip split
during braking that kept both solvers from converging at N >= 50 with R = 0
(bench/ocp_solvers.py's finding on the tracking problem, measured here too).

Usage: ``python bench/ocp.py [--slip-regularization R] [N ...]`` (default 50 100 200 400);
writes bench/results/ocp.json after every row.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import queue
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

from singletrack.ocp.maneuvers import ManeuverOptions, build_maneuver, run_maneuver, spatial_guess, time_domain_lap
from singletrack.ocp.ocp import InitialGuess
from singletrack.ocp.solvers import solver_available

NAME = "agile-eight-laptime"
WALL_CAP_S = 300.0  # per Ipopt solve (Ipopt's max_wall_time)
OPTI_WALL_CAP_S = 120.0  # the naive baseline; its time per iteration is what we compare where it does not converge
FATROP_MAX_ITER = 1000  # FATROP has no wall-time option; the child timeout bounds it
CHILD_TIMEOUT_S = 480.0  # per solve, NLP construction included


def naive_opti(N: int, guess: InitialGuess, max_iter: int, reg: float) -> dict:
    """Same spatial problem as a straightforward Opti multiple-shooting RK4 transcription (no scaling, no ordering)."""
    ocp, sm, _ = build_maneuver(NAME, ManeuverOptions(N=N, transcription="multiple-shooting", slip_regularization=reg))
    opti = ca.Opti()
    Z = opti.variable(sm.nx, N + 1)
    U = opti.variable(sm.nu, N)
    p = ca.DM(sm.p_default)
    h = float(ocp.t_final) / N  # the independent variable is tau, on [0, period]
    for k in range(N):
        zk, uk = Z[:, k], U[:, k]
        k1 = sm.f(zk, uk, p)
        k2 = sm.f(zk + h / 2 * k1, uk, p)
        k3 = sm.f(zk + h / 2 * k2, uk, p)
        k4 = sm.f(zk + h * k3, uk, p)
        opti.subject_to(Z[:, k + 1] == zk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    for k in range(N + 1):
        uk = U[:, min(k, N - 1)]
        for c in ocp._path:  # the same constraint functions the OCP uses
            val = c.fun(Z[:, k], uk, p)
            opti.subject_to(opti.bounded(ca.DM(c.lower), val, ca.DM(c.upper)))
        opti.subject_to(opti.bounded(ocp.x_lo, Z[:, k], ocp.x_hi))
    for k in range(N):
        opti.subject_to(opti.bounded(ocp.u_lo, U[:, k], ocp.u_hi))
    for c in ocp._boundary:
        opti.subject_to(opti.bounded(ca.DM(c.lower), c.fun(Z[:, 0], Z[:, N], ocp.t_final), ca.DM(c.upper)))
    it_, itau = sm.x.index("t"), sm.x.index("tau")
    opti.subject_to(Z[it_, 0] == 0)
    opti.subject_to(Z[itau, 0] == 0)
    cost = Z[it_, N]
    if ocp._lagrange is not None:  # the slip regularization, by the rectangle rule on the naive mesh
        cost = cost + sum(h * ocp._lagrange(Z[:, k], U[:, k], p) for k in range(N))
    opti.minimize(cost)
    zg, _ = guess.at(np.linspace(0, 1, N + 1))
    _, ug = guess.at((np.arange(N) + 0.5) / N)
    opti.set_initial(Z, zg.T)
    opti.set_initial(U, ug.T)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "max_iter": max_iter,
                                                  "max_wall_time": OPTI_WALL_CAP_S})
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        Tv, ok = float(sol.value(Z[it_, N])), True
    except RuntimeError:
        Tv, ok = float(opti.debug.value(Z[it_, N])), False
    wall = time.perf_counter() - t0
    st = opti.stats()
    it = int(st.get("iter_count", -1))
    return {"method": "opti-naive-ms-rk4", "solver": "ipopt", "N": N, "status": st.get("return_status"),
            "success": ok, "lap_time_s": Tv, "iterations": it, "solve_time_s": wall,
            "time_per_iteration_s": wall / max(it, 1)}


def ours(N: int, solver: str, guess: InitialGuess, max_iter: int, reg: float) -> dict:
    opts = ManeuverOptions(N=N, solver=solver, slip_regularization=reg)
    ocp, sm, _ = build_maneuver(NAME, opts)
    sopts = {"max_iter": max_iter, "max_wall_time": WALL_CAP_S} if solver == "ipopt" else {"max_iter": FATROP_MAX_ITER}
    res = ocp.solve(solver, sopts, initial_guess=guess)
    lap = time_domain_lap(res, sm, opts, NAME)
    return {"method": "radau3", "solver": solver, "N": N, "status": res.status.value, "message": res.message,
            "success": res.success, "lap_time_s": lap.t_final, "cost": res.cost, "iterations": res.iterations,
            "solve_time_s": res.solve_time_s, "cpu_time_s": res.stats.get("t_proc_solve"),
            "constraint_violation": res.constraint_violation,
            "time_per_iteration_s": res.solve_time_s / max(res.iterations, 1)}


def isolated(fn, *args, label: dict) -> dict:
    """``fn(*args)`` in a forked child killed after ``CHILD_TIMEOUT_S`` (then a row with status "timeout")."""
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    proc = ctx.Process(target=lambda: q.put(fn(*args)))
    t0 = time.perf_counter()
    proc.start()
    try:
        row = q.get(timeout=CHILD_TIMEOUT_S)
    except queue.Empty:
        row = dict(label, status="timeout", success=False, iterations=-1, lap_time_s=math.nan,
                   solve_time_s=time.perf_counter() - t0, time_per_iteration_s=math.nan,
                   message=f"killed after {CHILD_TIMEOUT_S:.0f} s (NLP construction + solve)")
        proc.kill()
    proc.join()
    return row


def main(argv: list[str]) -> None:
    reg = 0.01
    if "--slip-regularization" in argv:
        i = argv.index("--slip-regularization")
        reg = float(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    Ns = [int(a) for a in argv] or [50, 100, 200, 400]
    max_iter = 1000
    t0 = time.perf_counter()
    ref = run_maneuver(NAME, slip_regularization=reg)
    ref_row = {"method": "reference (run_maneuver, refined)", "N": ref.N, "status": ref.status.value,
               "lap_time_s": ref.t_final, "slip_regularization": reg, "mesh_history": ref.stats.get("mesh_history"),
               "total_time_s": time.perf_counter() - t0}
    print(json.dumps(ref_row, default=str), flush=True)
    guess = spatial_guess(build_maneuver(NAME, ManeuverOptions(N=8))[1], ref)  # the reference, in tau
    rows = [ref_row]
    for N in Ns:
        base = isolated(naive_opti, N, guess, max_iter, reg,
                        label={"method": "opti-naive-ms-rk4", "solver": "ipopt", "N": N})
        rows.append(base)
        print(json.dumps(base), flush=True)
        _write(rows, Ns, partial=True)
        for solver in ("ipopt", "fatrop"):
            if not solver_available(solver):
                rows.append({"solver": solver, "N": N, "skipped": "plugin missing"})
                continue
            r = isolated(ours, N, solver, guess, max_iter, reg, label={"method": "radau3", "solver": solver, "N": N})
            r["ratio_opti_naive_to_this"] = base["solve_time_s"] / r["solve_time_s"] if r["solve_time_s"] else math.nan
            rows.append(r)
            print(json.dumps(r), flush=True)
            _write(rows, Ns, partial=True)
    ratios = _write(rows, Ns, partial=False)
    print(json.dumps(ratios, indent=2))


def _write(rows: list, Ns: list, partial: bool) -> dict:
    """Ratios of ``rows``; writes bench/results/ocp.json through a temp file (after every row: a crash keeps them)."""
    ratios = {}
    for N in Ns:
        ip = [r for r in rows if r.get("N") == N and r.get("method") == "radau3" and r.get("solver") == "ipopt"]
        fa = [r for r in rows if r.get("N") == N and r.get("method") == "radau3" and r.get("solver") == "fatrop"]
        op = [r for r in rows if r.get("N") == N and r.get("method") == "opti-naive-ms-rk4"]
        if ip and fa:
            ratios[f"N={N} ipopt/fatrop time"] = ip[0]["solve_time_s"] / fa[0]["solve_time_s"]
            ratios[f"N={N} fatrop vs ipopt lap time, relative"] = abs(fa[0]["lap_time_s"] - ip[0]["lap_time_s"]) \
                / ip[0]["lap_time_s"]
            if "cost" in ip[0] and "cost" in fa[0]:
                ratios[f"N={N} fatrop vs ipopt cost, relative"] = abs(fa[0]["cost"] - ip[0]["cost"]) \
                    / abs(ip[0]["cost"])
            ratios[f"N={N} both converged"] = bool(ip[0]["success"] and fa[0]["success"])
            ratios[f"N={N} ipopt/fatrop time per iteration"] = ip[0]["time_per_iteration_s"] \
                / fa[0]["time_per_iteration_s"]
        if ip and op:
            ratios[f"N={N} opti-naive/ipopt time"] = op[0]["solve_time_s"] / ip[0]["solve_time_s"]
            ratios[f"N={N} opti-naive/ipopt time per iteration"] = op[0]["time_per_iteration_s"] \
                / ip[0]["time_per_iteration_s"]
    out = {"maneuver": NAME, "partial": partial, "wall_cap_s": WALL_CAP_S, "opti_wall_cap_s": OPTI_WALL_CAP_S,
           "fatrop_max_iter": FATROP_MAX_ITER, "child_timeout_s": CHILD_TIMEOUT_S,
           "load_average": list(os.getloadavg()), "rows": rows, "ratios": ratios, "casadi": ca.__version__}
    dest = Path(__file__).parent / "results" / "ocp.json"
    dest.parent.mkdir(exist_ok=True)
    tmp = dest.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(out, indent=2, default=str))
    tmp.replace(dest)
    return ratios


if __name__ == "__main__":
    main(sys.argv[1:])
