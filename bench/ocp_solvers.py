"""Ipopt versus FATROP on generic `OCP` problems, one process: time per iteration, split into function
evaluation and linear algebra.

Problems (all through `singletrack.ocp.ocp.OCP`, Radau-3 collocation, the stage-wise layout of its
module docstring; none uses `singletrack.ocp.maneuvers`):

``moto-track``
    The Ch.2 motorcycle (`motorcycle(options=MotorcycleOptions(tire="smooth"))`, n_x = 8, n_u = 3)
    tracks the sine ``Y_ref(X) = A sin(2 pi X / L)`` (A = 2 m, L = 40 m) for a fixed T = 4 s from an
    upright straight-running start at 10 m/s; cost ``int (Y - Y_ref)^2 + (v_rx - 10)^2 + 0.1
    omega_sigma^2 + 0.01 ((lambda_fs/0.05)^2 + (lambda_rs/0.05)^2) dt`` (the slip term removes the flat
    direction of the front/rear braking split).
``moto-track-periodic``
    Same, but periodic in every state except X (the stage copies ``c_k`` of x(0)).
``moto-mintime``
    Free final time (the stage copies ``T_k``): minimum time from the same start to X(T) = L inside a
    0.5 m corridor around Y_ref, plus a small control regularization.
``moto-mintime-periodic``
    Free time and periodic (``T_k`` and ``c_k``): the structure of the agile-eight lap.
``cartpole-swingup``
    A cart-pole (n_x = 4, n_u = 1, a ~30-instruction right-hand side) swinging up in a fixed 3 s with
    ``int F^2 dt``: the same layout with cheap functions, so the linear algebra dominates.

For each problem and N both solvers start from the same primal guess, with the same tolerance
(1e-8), Ipopt capped by ``max_wall_time``, FATROP by ``max_iter``.  Reported per solve: status,
iterations, cost, wall time of the solve (``solve_s``, CasADi's call, without building the
solver: ``build_s``), and the split

* ``fun_s``: sum of CasADi's ``t_wall_nlp_{f,g,grad_f,jac_g,hess_l}`` (function evaluation, the same
  expanded SX functions for both solvers);
* ``linalg_s``: the rest, ``solve_s - fun_s`` (Ipopt: MUMPS factorizations, solves and the algorithm's
  vector work; FATROP: its Riccati recursion ``fatrop.compute_sd_time`` plus its bookkeeping);
* the same split in process CPU time (``cpu_*``: ``t_proc_solve`` and CasADi's ``t_proc_nlp_*``), which
  other engineers' jobs on the 2 shared cores disturb less than the wall clock.

Ratios per (problem, N): Ipopt/FATROP total time, time per iteration, linear algebra per
iteration, and the relative cost difference (the "same optimum" check).

Transcriptions (``--transcriptions``): ``radau3`` (default; helpers z_k are stage controls, n_u = 27
on the motorcycle, 24 equality rows per stage) and ``ms-rk4x2`` (multiple shooting, 2 RK4 steps per
interval: n_u = 3, no stage equalities), to measure how the stage layout changes the linear algebra.

Each solve runs in a forked child killed after ``SOLVE_TIMEOUT_S`` (status "timeout"): FATROP 1.1.8's
restoration phase was seen to hang on ``moto-mintime`` (no output, no iteration count, > 8 min).

Usage: ``python bench/ocp_solvers.py [--problems P ...] [--N 50 100 200 400] [--transcriptions ...]
[--out FILE] [--resume]``; writes bench/results/ocp_solvers.json (default ``--out``) after every solve (through a
temp file).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import queue
import time
from pathlib import Path

import casadi as ca
import numpy as np

from singletrack.models.ch2_motorcycle import MotorcycleOptions, motorcycle
from singletrack.models.core import Model
from singletrack.ocp.ocp import OCP, InitialGuess
from singletrack.ocp.solvers import solver_available
from singletrack.ocp.transcription import TranscriptionOptions

TOL = 1e-8
IPOPT_WALL_CAP_S = 60.0  # per Ipopt solve: the machine is 2 shared cores
FATROP_MAX_ITER = 300  # FATROP has no wall-time option
SOLVE_TIMEOUT_S = 150.0  # per solve incl. build, in a child process: FATROP 1.1.8's restoration phase can hang
V0, AMP, LENGTH, T_TRACK = 10.0, 2.0, 40.0, 4.0  # m/s, m, m, s
PROBLEMS = ("moto-track", "moto-track-periodic", "moto-mintime", "moto-mintime-periodic", "cartpole-swingup")
TRANSCRIPTIONS = {"radau3": TranscriptionOptions(method="radau", degree=3),
                  "ms-rk4x2": TranscriptionOptions(method="multiple-shooting", integrator="rk4", substeps=2)}
_FUN_KEYS = ("t_wall_nlp_f", "t_wall_nlp_g", "t_wall_nlp_grad_f", "t_wall_nlp_jac_g", "t_wall_nlp_hess_l")


def cartpole() -> Model:
    """Cart-pole: states (p, theta, dp, dtheta) in m, rad, m/s, rad/s; control F, N (cart 1 kg, pole 0.1 kg, 0.5 m)."""
    x, F = ca.SX.sym("x", 4), ca.SX.sym("F")
    mc, mp, ll, g = 1.0, 0.1, 0.5, 9.81
    th, dth = x[1], x[3]
    s, c = ca.sin(th), ca.cos(th)
    den = mc + mp * s**2
    ddp = (F + mp * s * (ll * dth**2 + g * c)) / den
    ddth = (-F * c - mp * ll * dth**2 * c * s - (mc + mp) * g * s) / (ll * den)
    return Model.from_casadi("cartpole", x, F, ca.vertcat(x[2], x[3], ddp, ddth),
                             state_names=["p", "theta", "dp", "dtheta"], control_names=["F"],
                             control_bounds=([-20.0], [20.0]))


def _moto_guess(md: Model, T: float) -> InitialGuess:
    t = np.linspace(0.0, T, 201)
    X = LENGTH * t / T
    x = np.zeros((t.size, md.nx))
    x[:, md.x.index("X")] = X
    x[:, md.x.index("Y")] = AMP * np.sin(2 * math.pi * X / LENGTH)
    x[:, md.x.index("psi")] = np.arctan(2 * math.pi * AMP / LENGTH * np.cos(2 * math.pi * X / LENGTH))
    x[:, md.x.index("v_rx")] = LENGTH / T
    return InitialGuess(t, x, np.zeros((t.size, md.nu)), T)


def build(problem: str, N: int, transcription: str = "radau3") -> tuple[OCP, InitialGuess]:
    """The OCP ``problem`` on N intervals (transcription a key of `TRANSCRIPTIONS`) and its initial guess."""
    tr = TRANSCRIPTIONS[transcription]
    if problem == "cartpole-swingup":
        md = cartpole()
        ocp = OCP(md, N, t_final=3.0, transcription=tr)
        ocp.set_state_bounds(p=(-2.0, 2.0))
        ocp.fix_initial(p=0.0, theta=0.0, dp=0.0, dtheta=0.0)
        ocp.fix_final(p=0.0, theta=math.pi, dp=0.0, dtheta=0.0)
        ocp.set_lagrange(lambda x, u, p: u[0] ** 2)
        t = np.linspace(0.0, 3.0, 31)
        xg = np.zeros((t.size, 4))
        xg[:, 1] = math.pi * t / 3.0
        return ocp, InitialGuess(t, xg, np.zeros((t.size, 1)), 3.0)
    md = motorcycle(options=MotorcycleOptions(tire="smooth"))
    ix, iu = md.x.index, md.u.index
    free = "mintime" in problem
    ocp = OCP(md, N, t_final=None if free else T_TRACK, t_final_bounds=(0.5 * T_TRACK, 2.0 * T_TRACK),
              t_final_guess=T_TRACK, transcription=tr,
              x_scale={"X": 10.0, "v_rx": 10.0, "phi_b": 0.5, "sigma": 0.2},
              u_scale={"lambda_fs": 0.05, "lambda_rs": 0.05})
    ocp.set_state_bounds(phi_b=(-1.0, 1.0), v_rx=(2.0, math.inf), sigma=(-0.5, 0.5))
    ocp.set_control_bounds(omega_sigma=(-2.0, 2.0), lambda_fs=(0.0, 0.1), lambda_rs=(-0.1, 0.1))

    def yref(X):
        return AMP * ca.sin(2 * math.pi * X / LENGTH)

    def slip_reg(u):  # front and rear slip both drive v_rx: without it their split is a flat direction
        return 0.01 * ((u[iu("lambda_fs")] / 0.05) ** 2 + (u[iu("lambda_rs")] / 0.05) ** 2)

    if free:
        ocp.add_path_constraint(lambda x, u, p: x[ix("Y")] - yref(x[ix("X")]), -0.5, 0.5, name="corridor")
        ocp.fix_final(X=LENGTH)
        ocp.minimize_final_time()
        ocp.set_lagrange(lambda x, u, p: 0.01 * u[iu("omega_sigma")] ** 2 + slip_reg(u))
    else:
        ocp.set_lagrange(lambda x, u, p: (x[ix("Y")] - yref(x[ix("X")])) ** 2 + (x[ix("v_rx")] - V0) ** 2
                         + 0.1 * u[iu("omega_sigma")] ** 2 + slip_reg(u))
    ocp.fix_initial(X=0.0)
    if "periodic" in problem:
        ocp.periodic(*[n for n in md.state_names if n != "X"])
    else:
        ocp.fix_initial(Y=0.0, psi=math.atan(2 * math.pi * AMP / LENGTH), phi_b=0.0, dphi_b=0.0, v_rx=V0,
                        v_ry=0.0, sigma=0.0)
    return ocp, _moto_guess(md, T_TRACK)


def run(problem: str, N: int, solver: str, transcription: str = "radau3") -> dict:
    ocp, guess = build(problem, N, transcription)
    opts = {"max_iter": 3000, "tol": TOL, "max_wall_time": IPOPT_WALL_CAP_S} if solver == "ipopt" \
        else {"max_iter": FATROP_MAX_ITER, "tol": TOL}
    t0 = time.perf_counter()
    res = ocp.solve(solver, opts, initial_guess=guess)
    total = time.perf_counter() - t0
    st = res.stats
    fun = sum(float(st.get(k, 0.0)) for k in _FUN_KEYS)
    cpu = float(st.get("t_proc_solve", math.nan))
    cpu_fun = sum(float(st.get(k.replace("t_wall", "t_proc"), 0.0)) for k in _FUN_KEYS)
    it = max(res.iterations, 1)
    row = {"problem": problem, "transcription": transcription, "N": N, "solver": solver,
           "status": res.status.value, "message": res.message,
           "success": res.success, "iterations": res.iterations, "cost": res.cost, "t_final": res.t_final,
           "constraint_violation": res.constraint_violation, "solve_s": res.solve_time_s,
           "build_s": total - res.solve_time_s, "fun_s": fun, "linalg_s": res.solve_time_s - fun,
           "hess_s": float(st.get("t_wall_nlp_hess_l", 0.0)), "jac_s": float(st.get("t_wall_nlp_jac_g", 0.0)),
           "per_iter_s": res.solve_time_s / it, "fun_per_iter_s": fun / it,
           "linalg_per_iter_s": (res.solve_time_s - fun) / it,
           "cpu_solve_s": cpu, "cpu_fun_s": cpu_fun, "cpu_per_iter_s": cpu / it, "cpu_fun_per_iter_s": cpu_fun / it,
           "cpu_linalg_per_iter_s": (cpu - cpu_fun) / it,
           "stage_nx": int(ocp.model.nx + (1 if ocp.free_time else 0) + (ocp.model.nx if "periodic" in problem
                                                                         else 0))}
    if solver == "fatrop":
        row["fatrop_compute_sd_s"] = float(st.get("fatrop.compute_sd_time", math.nan))
        row["fatrop_return_flag"] = st.get("fatrop.return_flag")
    return row


def _child(q, args) -> None:
    q.put(run(*args))


def run_isolated(problem: str, N: int, solver: str, transcription: str, timeout: float = SOLVE_TIMEOUT_S) -> dict:
    """`run` in a forked child process, killed after ``timeout`` s (a row with status "timeout")."""
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    proc = ctx.Process(target=_child, args=(q, (problem, N, solver, transcription)))
    t0 = time.perf_counter()
    proc.start()
    try:
        row = q.get(timeout=timeout)
    except queue.Empty:
        row = {"problem": problem, "transcription": transcription, "N": N, "solver": solver, "status": "timeout",
               "message": f"killed after {timeout:.0f} s (build + solve)", "success": False, "iterations": -1,
               "cost": math.nan, "solve_s": time.perf_counter() - t0}
        proc.kill()
    proc.join()
    return row


def ratios(rows: list) -> dict:
    out = {}
    for r in rows:
        if r["solver"] != "fatrop":
            continue
        ip = [q for q in rows if q["solver"] == "ipopt" and q["problem"] == r["problem"] and q["N"] == r["N"]
              and q["transcription"] == r["transcription"]]
        if not ip:
            continue
        a = ip[0]
        if "timeout" in (a["status"], r["status"]):
            out[f"{r['problem']} {r['transcription']} N={r['N']}"] = {"timeout": [a["status"], r["status"]]}
            continue
        out[f"{r['problem']} {r['transcription']} N={r['N']}"] = {
            "ipopt/fatrop solve time": a["solve_s"] / r["solve_s"],
            "ipopt/fatrop time per iteration": a["per_iter_s"] / r["per_iter_s"],
            "ipopt/fatrop linear algebra per iteration": a["linalg_per_iter_s"] / r["linalg_per_iter_s"],
            "ipopt/fatrop CPU time": a["cpu_solve_s"] / r["cpu_solve_s"],
            "ipopt/fatrop CPU per iteration": a["cpu_per_iter_s"] / r["cpu_per_iter_s"],
            "ipopt/fatrop CPU linear algebra per iteration": a["cpu_linalg_per_iter_s"] / r["cpu_linalg_per_iter_s"],
            "CPU function share ipopt, fatrop": [a["cpu_fun_s"] / a["cpu_solve_s"], r["cpu_fun_s"] / r["cpu_solve_s"]],
            "function share of ipopt solve": a["fun_s"] / a["solve_s"],
            "function share of fatrop solve": r["fun_s"] / r["solve_s"],
            "iterations ipopt, fatrop": [a["iterations"], r["iterations"]],
            "both converged": bool(a["success"] and r["success"]),
            "cost relative difference": abs(r["cost"] - a["cost"]) / max(abs(a["cost"]), 1e-300),
        }
    return out


def write(rows: list, args, partial: bool) -> dict:
    rat = ratios(rows)
    out = {"partial": partial, "problems": args.problems, "transcriptions": args.transcriptions, "N": args.N,
           "tol": TOL,
           "ipopt_wall_cap_s": IPOPT_WALL_CAP_S, "fatrop_max_iter": FATROP_MAX_ITER, "casadi": ca.__version__,
           "load_average": list(os.getloadavg()), "rows": rows, "ratios": rat}
    dest = Path(args.out)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(out, indent=2, default=str))
    tmp.replace(dest)
    return rat


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", nargs="+", default=list(PROBLEMS), choices=PROBLEMS)
    ap.add_argument("--N", nargs="+", type=int, default=[50, 100, 200, 400])
    ap.add_argument("--transcriptions", nargs="+", default=["radau3"], choices=list(TRANSCRIPTIONS))
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "ocp_solvers.json"))
    ap.add_argument("--resume", action="store_true", help="keep the rows already in --out, run the others")
    args = ap.parse_args(argv)
    rows = json.loads(Path(args.out).read_text())["rows"] if args.resume and Path(args.out).exists() else []
    done = {(r["problem"], r["transcription"], r["N"], r["solver"]) for r in rows}
    for problem in args.problems:
        for transcription in args.transcriptions:
            for N in args.N:
                for solver in ("ipopt", "fatrop"):
                    if not solver_available(solver) or (problem, transcription, N, solver) in done:
                        continue
                    r = run_isolated(problem, N, solver, transcription)
                    rows.append(r)
                    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()
                                      if k != "message"}), flush=True)
                    write(rows, args, partial=True)
    print(json.dumps(write(rows, args, partial=False), indent=1))


if __name__ == "__main__":
    main()
