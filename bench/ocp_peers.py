"""The lane change in rockit (rockit-meco, the optional ``[peers]`` extra) beside singletrack, build + solve.

Problem: `singletrack.ocp.maneuvers.build_lane_change` (default
`ManeuverOptions`: the coupled-smooth-tire motorcycle, contact limits,
free final time, maximum entry speed).  The rockit OCP is made from the
singletrack OCP's own pieces, so the model expression, the bounds, the
path rows, the scales, the initial guess and Ipopt's options are the same:

* dynamics ``md.f`` (the same CasADi Function), states and controls scaled
  by the OCP's ``x_scale``/``u_scale``;
* the same state/control bounds, fixed initial and final states, T bounds;
* every path row (cones, tire and steer, contact limits) with its bounds;
* ``DirectCollocation(N, degree=3, scheme="radau")``, Ipopt, ``expand``.

What differs (rockit's defaults, not ours): rockit imposes path
constraints and bounds on the control grid (the mesh nodes) only; ours
also at every collocation point, and the control-dependent rows at each
interval's end.  At t_f rockit imposes only the rows that do not depend on
a control (below).  So rockit's NLP is a relaxation of ours: its optimum
may be slightly faster, and the JSON reports both entry speeds.

rockit + FATROP (``--solver fatrop``, CasADi's FATROP with
``structure_detection = "auto"``, T localized per interval) runs with
``--method ms`` once no row couples two stages.  What made CasADi reject it
before: rockit evaluates a path row "at t_f" with the last interval's
control, so that row depends on ``u_{N-1}`` and ``x_N`` at once and fits no
stage ("specified structure of A does not correspond"; the debug matrices
show exactly those rows against ``u_{N-1}``'s columns).  rockit documents
``include_last="auto"`` for this (impose at t_f only what does not depend
on a control) but 0.6.7 treats the string as True, so the bench passes
``include_last=False`` to each control-dependent row itself.  With
``DirectCollocation`` the detection still reports "Constraint found
depending on a state of the previous interval".

Each case runs in this process, in sequence; build + solve wall and CPU
time are reported (rockit transcribes inside ``solve``, so build + solve is
the comparable figure).  2 shared cores: CPU-time ratios are the figures
to trust.

Usage::

    python bench/ocp_peers.py [--N 40 ...] [--solver fatrop ipopt] [--ours ipopt|fatrop] [--compile] [--method ms|radau]

writes bench/results/ocp_peers.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results" / "ocp_peers.json"


#: ``--method``: the transcription of both tools (Radau-3 collocation, or multiple shooting with one RK4 step)
TRANSCRIPTIONS = {"radau": "radau", "ms": "multiple-shooting"}


def singletrack_case(N: int, solver: str = "ipopt", compile: bool = False, method: str = "radau") -> dict:
    from singletrack.ocp.maneuvers import ManeuverOptions, build_lane_change

    t0, c0 = time.perf_counter(), time.process_time()
    ocp, md, guess = build_lane_change(ManeuverOptions(N=N, transcription=TRANSCRIPTIONS[method]))
    res = ocp.solve(solver, {"max_iter": 3000}, initial_guess=guess, verify=False, compile=compile)
    return {"tool": "singletrack", "solver": solver, "compile": compile, "method": method, "N": N, "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0, "iterations": res.iterations, "status": res.status.value,
            "entry_speed_m_s": float(res.state("v_rx")[0]), "T_s": res.t_final}


def rockit_case(N: int, solver: str = "ipopt", method: str = "radau", solver_options=None, debug: bool = False) -> dict:
    """rockit's build + solve of the lane change; ``solver_options`` update FATROP's / Ipopt's own options."""
    import casadi as ca
    from rockit import DirectCollocation, FreeTime, MultipleShooting, Ocp

    from singletrack.ocp.maneuvers import ManeuverOptions, build_lane_change
    from singletrack.ocp.views import cb

    t0, c0 = time.perf_counter(), time.process_time()
    so, md, guess = build_lane_change(ManeuverOptions(N=N, transcription=TRANSCRIPTIONS[method]))
    ocp = Ocp(T=FreeTime(float(guess.t_final)))
    Xs = [ocp.state(scale=float(sc)) for sc in so.x_scale]  # one variable each: rockit's set_initial wants them
    Us = [ocp.control(scale=float(sc)) for sc in so.u_scale]
    X, U = ca.vertcat(*Xs), ca.vertcat(*Us)
    P = ca.DM(so.p)
    ocp.set_der(X, md.f(X, U, P))

    # A path row that depends on a control is not imposed at t_f (rockit documents include_last="auto" for this,
    # but 0.6.7 treats the string as True): there rockit evaluates it with the last interval's control, a row on
    # u_{N-1} and x_N at once, which no stage of FATROP's structure holds ("specified structure of A does not
    # correspond").  Applied for both solvers, so rockit + Ipopt and rockit + FATROP solve one NLP.
    def box(expr, lo, hi, at=None):
        for i in range(lo.size):
            e = expr[i] if at is None else at(expr[i])
            last = not ca.depends_on(e, U)
            if lo[i] == hi[i]:
                ocp.subject_to(e == lo[i], include_last=last)
                continue
            if math.isfinite(lo[i]):
                ocp.subject_to(e >= lo[i], include_last=last)
            if math.isfinite(hi[i]):
                ocp.subject_to(e <= hi[i], include_last=last)

    box(X, so.x_lo, so.x_hi)
    box(U, so.u_lo, so.u_hi)
    fix0 = np.where(so.x0_lo == so.x0_hi, so.x0_lo, np.nan)
    fixT = np.where(so.xf_lo == so.xf_hi, so.xf_lo, np.nan)
    for i in np.flatnonzero(np.isfinite(fix0)):
        ocp.subject_to(ocp.at_t0(X[int(i)]) == float(fix0[i]))
    for i in np.flatnonzero(np.isfinite(fixT)):
        ocp.subject_to(ocp.at_tf(X[int(i)]) == float(fixT[i]))
    ocp.subject_to(so.T_bounds[0] <= (ocp.T <= so.T_bounds[1]))
    for c in so._path:
        e = cb(c.fun, X, U, P, ca.DM(0, 1))
        for r in range(c.lower.size):
            last = not ca.depends_on(e[r], U)
            if math.isfinite(c.lower[r]):
                ocp.subject_to(e[r] / c.scale[r] >= c.lower[r] / c.scale[r], include_last=last)
            if math.isfinite(c.upper[r]):
                ocp.subject_to(e[r] / c.scale[r] <= c.upper[r] / c.scale[r], include_last=last)
    ocp.add_objective(-ocp.at_t0(X[md.x.index("v_rx")]) / 10.0)
    from rockit.sampling_method import UniformGrid

    # FATROP needs the stage structure: T as a per-interval variable (localize_T), structure detected by CasADi
    # (with DirectCollocation it reports "constraint depending on a state of the previous interval": use "ms")
    grid = {"grid": UniformGrid(localize_T=True)} if solver == "fatrop" else {}
    if method == "ms":
        ocp.method(MultipleShooting(N=N, M=1, intg="rk", **grid))
    else:
        ocp.method(DirectCollocation(N=N, degree=3, scheme="radau", **grid))
    if solver == "fatrop":
        ocp.solver("fatrop", {"print_time": False, "expand": True, "structure_detection": "auto", "debug": debug,
                              "fatrop": {"print_level": 0, "max_iter": 3000, **(solver_options or {})}})
    else:
        ocp.solver("ipopt", {"print_time": False, "expand": True,
                             "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 3000, **(solver_options or {})}})
    # the guess as functions of time (rockit 0.6.7's matrix form fails in DirectCollocation: `kron` undefined)
    tg = (guess.t - guess.t[0]).tolist()
    ug = guess.u if guess.u.shape[0] == len(tg) else np.vstack([guess.u, guess.u[-1:]])
    for i in range(md.nx):
        ocp.set_initial(Xs[i], ca.interpolant(f"gx{i}", "linear", [tg], guess.x[:, i].tolist())(ocp.t))
    for i in range(md.nu):
        ocp.set_initial(Us[i], ca.interpolant(f"gu{i}", "linear", [tg], ug[:, i].tolist())(ocp.t))
    try:
        sol = ocp.solve()
        status, v = "solved", float(sol.value(ocp.at_t0(X[md.x.index("v_rx")])))
        T = float(sol.value(ocp.T))
        it = int(sol.stats.get("iter_count", -1))
    except RuntimeError as exc:
        status, v, T, it = f"failed: {str(exc).strip()[:1500]}", math.nan, math.nan, -1
    return {"tool": "rockit", "solver": solver, "method": method, "N": N, "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0,
            "iterations": it, "status": status, "entry_speed_m_s": v, "T_s": T}


def main(argv=None) -> list:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[40])
    ap.add_argument("--solver", choices=("ipopt", "fatrop"), nargs="+", default=["fatrop"],
                    help="rockit's solver(s) (FATROP: CasADi's structure detection, T per interval)")
    ap.add_argument("--ours", choices=("ipopt", "fatrop"), default="ipopt", help="singletrack's solver")
    ap.add_argument("--compile", action="store_true", help="singletrack's stage derivatives compiled to C")
    ap.add_argument("--method", choices=sorted(TRANSCRIPTIONS), default="radau",
                    help="transcription of both: Radau-3 collocation or multiple shooting (RK4, one step)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    rows, ratios = [], []
    for N in args.N:
        load = os.getloadavg()[0]
        ours = singletrack_case(N, args.ours, args.compile, args.method)
        ours["load"] = load
        rows.append(ours)
        print(json.dumps(ours), flush=True)
        for solver in args.solver:
            load = os.getloadavg()[0]
            peer = rockit_case(N, solver, args.method)
            peer["load"] = load
            rows.append(peer)
            print(json.dumps(peer)[:2000], flush=True)
            if peer["status"] == "solved":
                r = {"N": N, "rockit_solver": solver, "ours": f"{args.ours}{'+C' if args.compile else ''}",
                     "ratio_cpu": peer["cpu_s"] / ours["cpu_s"], "ratio_wall": peer["wall_s"] / ours["wall_s"],
                     "entry_speed_difference": abs(peer["entry_speed_m_s"] - ours["entry_speed_m_s"])}
                ratios.append(r)
                print(f"N={N}: rockit+{solver} / singletrack+{r['ours']}: {r['ratio_cpu']:.2f}x CPU, "
                      f"{r['ratio_wall']:.2f}x wall (load {load:.1f})", flush=True)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps({"machine": "2 shared cores; CPU ratios are the figures to trust",
                                            "method": args.method, "rows": rows, "ratios": ratios}, indent=1))
    return rows


if __name__ == "__main__":
    main()
