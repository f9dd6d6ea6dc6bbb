"""OCP at scale: build time, peak RSS and time per iteration of the legacy (expanded) NLP against the stage NLP.

Problem: ``agile-eight-laptime`` in the spatial formulation
(`singletrack.ocp.maneuvers.build_maneuver`, default `ManeuverOptions`:
Radau-3, slip regularization), started from its default guess.  Cases:

* ``expanded``: ``OCP.solve(builder="expanded")``, the legacy builder (one MX
  call per row, the whole NLP expanded to SX, CasADi's SX Hessian);
* ``stages``: ``OCP.solve()`` (one SX stage function mapped over the
  intervals, per-stage symbolic Jacobian and Hessian, `singletrack.ocp.stages`);
* ``stages-t``: ``stages`` with the per-stage derivative maps run by 2
  threads (`singletrack.ocp.stage_derivatives.MAP_PARALLELIZATION`);
* ``stages-c``: the same with the stage derivatives compiled to C
  (``compile=True``; the compile time counts in the build unless the cache
  under ``$SINGLETRACK_CACHE_DIR`` is warm: the JSON says which);
* a ``-rate`` suffix (``stages-c-rate``, ``stages-rate``): the same with the
  collocation rows divided by h (``ManeuverOptions(residual="rate")``,
  `singletrack.ocp.transcription.TranscriptionOptions.residual`).

Every case runs in a fresh interpreter, itself started by a small watcher
process that reads ``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` after
the case ends (so the peak RSS is that case's alone), with a wall cap
(``--cap`` s, default 900).  Reported per case: build time (wall, s:
everything before the solver call: model, transcription, nlpsol
construction), solve wall and CPU time, iterations, CPU time per
iteration, the lap time (the cost, s), the status and peak RSS (MB).

The machine has 2 cores shared with other sessions: wall times are noisy;
the CPU time per iteration (``t_proc_solve / iterations``) is the figure
to compare, and the ratios are taken between cases of one run.

Usage::

    python bench/ocp_scale.py [--cap S] [--max-iter K] [--openblas1] [--ipopt KEY=VALUE ...] [--out FILE] CASE:N[:SOLVER] ...
    python bench/ocp_scale.py expanded:50 stages:50 stages:50:fatrop stages-c:100

writes bench/results/ocp_scale.json after every case.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

OUT = Path(__file__).resolve().parent / "results" / "ocp_scale.json"
WATCH = ("import resource, subprocess, sys, json\n"
         "try:\n"
         "    r = subprocess.run(sys.argv[2:], timeout=float(sys.argv[1]), capture_output=True, text=True)\n"
         "    out, rc = r.stdout, r.returncode\n"
         "except subprocess.TimeoutExpired as e:\n"
         "    out, rc = (e.stdout or b'').decode() if isinstance(e.stdout, bytes) else (e.stdout or ''), 'timeout'\n"
         "print(json.dumps({'stdout': out, 'rc': rc,\n"
         "                  'maxrss_mb': resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}))\n")


def _ocp_objects(d) -> set:
    """The OCP's shared objects in the compile cache (the cache is shared with other processes: count ours only)."""
    return {f for f in os.listdir(d) if f.startswith("ocp_")} if d.exists() else set()


def case(kind: str, N: int, solver: str, max_iter: int, ipopt: dict | None = None) -> dict:
    """One build + solve in this process; returns the measurements."""

    from singletrack.codegen import cache_dir
    from singletrack.ocp.maneuvers import ManeuverOptions, build_maneuver

    t0 = time.perf_counter()
    c0 = time.process_time()
    residual = "rate" if kind.endswith("-rate") else "difference"
    kind = kind.removesuffix("-rate")
    ocp, _, guess = build_maneuver("agile-eight-laptime", ManeuverOptions(N=N, residual=residual))
    cache_before = _ocp_objects(cache_dir())
    builder = "expanded" if kind == "expanded" else "stages"
    opts = {"max_iter": max_iter, **(ipopt or {})}
    if kind == "stages-t":
        from singletrack.ocp import stage_derivatives

        stage_derivatives.MAP_PARALLELIZATION = "thread"
    # verify=False: the CVODES re-simulation is not part of the build or the solve being compared
    res = ocp.solve(solver, opts, guess, builder=builder, compile=kind == "stages-c", verify=False)
    total = time.perf_counter() - t0
    cpu_total = time.process_time() - c0
    cache_after = _ocp_objects(cache_dir())
    it = max(int(res.iterations), 1)
    t_proc = float(res.stats.get("t_proc_solve", float("nan")))
    return dict(case=kind + ("-rate" if residual == "rate" else ""), N=N, solver=solver, ipopt=ipopt or {}, status=res.status.name, iterations=int(res.iterations),
                lap_time_s=float(res.cost), build_s=total - res.solve_time_s,
                build_cpu_s=cpu_total - t_proc, solve_wall_s=res.solve_time_s, solve_cpu_s=t_proc,
                cpu_per_iter_s=t_proc / it, wall_per_iter_s=res.solve_time_s / it,
                hess_cpu_s=res.stats.get("t_proc_nlp_hess_l"), jac_cpu_s=res.stats.get("t_proc_nlp_jac_g"),
                grad_cpu_s=res.stats.get("t_proc_nlp_grad_f"), f_cpu_s=res.stats.get("t_proc_nlp_f"),
                g_cpu_s=res.stats.get("t_proc_nlp_g"),
                hess_wall_s=res.stats.get("t_wall_nlp_hess_l"), jac_wall_s=res.stats.get("t_wall_nlp_jac_g"),
                openblas_threads=os.environ.get("OPENBLAS_NUM_THREADS"),
                compiled_new=len(cache_after - cache_before) if kind == "stages-c" else 0,
                constraint_violation=res.constraint_violation)


def _number(text: str):
    """``text`` as an int, else a float, else itself (an Ipopt option value from the command line)."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def main(argv: list[str]) -> None:
    cap, max_iter, specs, ipopt, out = 900.0, 3000, [], {}, OUT
    i = 0
    while i < len(argv):
        if argv[i] == "--cap":
            cap, i = float(argv[i + 1]), i + 2
        elif argv[i] == "--openblas1":  # OPENBLAS_NUM_THREADS=1 in the children (MUMPS' BLAS, no spinning)
            os.environ["OPENBLAS_NUM_THREADS"], i = "1", i + 1
        elif argv[i] == "--max-iter":
            max_iter, i = int(argv[i + 1]), i + 2
        elif argv[i] == "--out":  # another JSON file (appended to), for a second run beside a running one
            out, i = Path(argv[i + 1]), i + 2
        elif argv[i] == "--ipopt":  # KEY=VALUE, an Ipopt option (an int or float when it parses as one)
            k, v = argv[i + 1].split("=", 1)
            ipopt[k] = _number(v)
            i += 2
        else:
            specs.append(argv[i])
            i += 1
    rows = json.loads(out.read_text()) if out.exists() else []
    for spec in specs or ["expanded:50", "stages:50", "stages:100", "stages:200"]:
        parts = spec.split(":")
        kind, N, solver = parts[0], int(parts[1]), parts[2] if len(parts) > 2 else "ipopt"
        child = [sys.executable, __file__, "--child", kind, str(N), solver, str(max_iter), json.dumps(ipopt)]
        t0 = time.perf_counter()
        w = subprocess.run([sys.executable, "-c", WATCH, str(cap), *child], capture_output=True, text=True)
        wall = time.perf_counter() - t0
        try:
            info = json.loads(w.stdout.strip().splitlines()[-1])
        except (IndexError, json.JSONDecodeError):
            info = {"stdout": "", "rc": w.returncode, "maxrss_mb": float("nan")}
        row = {"case": kind, "N": N, "solver": solver, "rc": info["rc"], "wall_s": wall,
               "maxrss_mb": info["maxrss_mb"], "cap_s": cap, "load1": os.getloadavg()[0], "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        lines = [ln for ln in info["stdout"].splitlines() if ln.startswith("{")]
        if lines:
            row.update(json.loads(lines[-1]))
        rows.append(row)
        out.parent.mkdir(exist_ok=True)
        out.write_text(json.dumps(rows, indent=1))
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        kind, N, solver, max_iter = sys.argv[2], int(sys.argv[3]), sys.argv[4], int(sys.argv[5])
        print(json.dumps(case(kind, N, solver, max_iter, json.loads(sys.argv[6]) if len(sys.argv) > 6 else None)),
              flush=True)
    else:
        main(sys.argv[1:])
