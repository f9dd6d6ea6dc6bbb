"""agile-eight-laptime at N = 200 (the issue's "solves in <= 20 s"): what the iteration count depends on.

Problem: ``agile-eight-laptime``, spatial formulation, default
`ManeuverOptions` (Radau-3, contact limits, no slip regularization), the
stage builder with its per-stage derivatives compiled to C
(``compile=True``; the compile cache under ``$SINGLETRACK_CACHE_DIR`` is
warm after the first run, and its key does not depend on N: the JSON's
``compiled_new`` counts shared objects built by the case).  Each case runs
in a fresh interpreter (peak RSS of that case alone), ``OPENBLAS_NUM_THREADS=1``.

A case is ``NAME`` from `CASES`: the initial guess (``kinematic`` or
``topp``), the Ipopt options, and the mesh chain: ``(200,)`` solves at
N = 200 directly; ``(50, 100, 200)`` solves at N = 50, then N = 100 from
that solution (interpolated onto the finer mesh, primal only: the layouts
differ), then N = 200.  Everything counts: the reported ``total_wall_s``
and ``total_cpu_s`` are from the first model build to the last solve's
end (every build, every compile-cache lookup, every solve of the chain);
``solve_wall_s`` sums the solver calls alone.

The lap of every case is compared to the lap of the direct N = 200 solve
from the kinematic guess (``kin``; run it in the same invocation).

The machine has 2 cores shared with other sessions: wall times are
inflated (by up to 3-6x during the session); the CPU times are the
figures to compare.

Usage::

    python bench/ocp_n200.py [--N 200] [--cap S] [--out FILE] CASE ...
    python bench/ocp_n200.py kin kin-adaptive topp chain

writes bench/results/ocp_n200.json after every case.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

OUT = Path(__file__).resolve().parent / "results" / "ocp_n200.json"
ADAPTIVE = {"mu_strategy": "adaptive"}
#: name -> (guess, Ipopt options, mesh chain as fractions of the final N)
CASES = {
    "kin": ("kinematic", {}, (1,)),
    "kin-adaptive": ("kinematic", ADAPTIVE, (1,)),
    "topp": ("topp", {}, (1,)),
    "topp-adaptive": ("topp", ADAPTIVE, (1,)),
    "chain": ("kinematic", {}, (4, 2, 1)),  # N/4 -> N/2 -> N
    "chain2": ("kinematic", {}, (2, 1)),  # N/2 -> N
    "chain-adaptive": ("kinematic", ADAPTIVE, (4, 2, 1)),
    "topp-chain": ("topp", {}, (4, 2, 1)),
    # MUMPS with the AMD ordering (Ipopt's mumps_pivot_order = 0; default 7, MUMPS' choice): 10 iterations at
    # N = 200 took 1.63 s CPU against 2.38-2.79 s with the default, the same iterates (cost equal to 4e-12)
    "kin-amd": ("kinematic", {"mumps_pivot_order": 0}, (1,)),
    "chain-amd": ("kinematic", {"mumps_pivot_order": 0}, (4, 2, 1)),
    # the chain with an interior-point warm start on the finer meshes (their start is the coarser optimum,
    # primal only): a small barrier parameter and small bound pushes keep it, instead of Ipopt's mu_init = 0.1
    "chain-warm": ("kinematic", {"mumps_pivot_order": 0}, (4, 2, 1)),
}
#: primal-dual chains (`singletrack.ocp.mesh_warm.doubled_start`: the coarser solution's multipliers mapped onto
#: the doubled mesh, Ipopt warm_start_init_point) with AMD ordering
CASES.update({
    "dual-chain": ("kinematic", {"mumps_pivot_order": 0}, (4, 2, 1)),
    "dual-chain8": ("kinematic", {"mumps_pivot_order": 0}, (8, 4, 2, 1)),
    "dual-chain-mumps7": ("kinematic", {}, (4, 2, 1)),  # the same with Ipopt's default ordering
    # FATROP (`singletrack.ocp.fatrop_oracle`: the same compiled per-stage derivatives), the options are
    # FATROP's; its chain is primal only (FATROP 1.x has no warm_start_init_point)
    "fatrop": ("kinematic", {}, (1,)),
    "fatrop-chain": ("kinematic", {}, (4, 2, 1)),
    "fatrop-chain-mu": ("kinematic", {}, (4, 2, 1)),
})
#: Ipopt options of the finer meshes of a chain, per case (the first mesh uses the case's own options)
WARM = {"chain-warm": {"mu_init": 1e-4, "bound_push": 1e-8, "bound_frac": 1e-8},
        "dual-chain": {"mu_init": 1e-2}, "dual-chain8": {"mu_init": 1e-2}, "dual-chain-mumps7": {"mu_init": 1e-2},
        "fatrop-chain-mu": {"mu_init": 1e-4}}
WATCH = ("import resource, subprocess, sys, json\n"
         "try:\n"
         "    r = subprocess.run(sys.argv[2:], timeout=float(sys.argv[1]), capture_output=True, text=True)\n"
         "    out, rc, err = r.stdout, r.returncode, r.stderr[-2000:]\n"
         "except subprocess.TimeoutExpired as e:\n"
         "    out, rc, err = (e.stdout or b'').decode() if isinstance(e.stdout, bytes) else (e.stdout or ''), 'timeout', ''\n"
         "print(json.dumps({'stdout': out, 'rc': rc, 'stderr': err,\n"
         "                  'maxrss_mb': resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}))\n")


def _ocp_objects(d) -> set:
    """The OCP's shared objects in the compile cache (the cache is shared with other processes: count ours only)."""
    return {f for f in os.listdir(d) if f.startswith("ocp_")} if d.exists() else set()


def case(name: str, N: int, max_iter: int) -> dict:
    """One case in this process (see the module docstring)."""
    from dataclasses import replace

    from singletrack.codegen import cache_dir
    from singletrack.ocp.maneuvers import ManeuverOptions, build_maneuver
    from singletrack.ocp.mesh_warm import doubled_start
    from singletrack.ocp.nlp_solve import ocp_pieces

    guess_kind, ipopt, chain = CASES[name]
    cache_before = _ocp_objects(cache_dir())
    t0, c0 = time.perf_counter(), time.process_time()
    opts = ManeuverOptions(N=N, guess=guess_kind)
    guess, steps, prev = None, [], None
    for div in chain:
        n = N // div
        ocp, _, g0 = build_maneuver("agile-eight-laptime", replace(opts, N=n))
        extra = WARM.get(name, {}) if guess is not None else {}
        if name.startswith("dual-") and guess is not None:  # the coarser solution with its multipliers
            guess = doubled_start(guess, ocp_pieces(prev, "stages", True), ocp, ocp_pieces(ocp, "stages", True))
        solver = "fatrop" if name.startswith("fatrop") else "ipopt"
        res = ocp.solve(solver, {"max_iter": max_iter, **ipopt, **extra}, g0 if guess is None else guess,
                        compile=True, verify=False, warm_start=solver == "ipopt")
        prev = ocp
        steps.append(dict(N=n, status=res.status.name, warm=bool(res.stats.get("warm_start")),
                          cpu_since_start_s=time.process_time() - c0, load1=os.getloadavg()[0],
                          iterations=int(res.iterations), lap_time_s=float(res.cost),
                          solve_wall_s=res.solve_time_s, solve_cpu_s=float(res.stats.get("t_proc_solve", 0.0)),
                          hess_cpu_s=res.stats.get("t_proc_nlp_hess_l"), jac_cpu_s=res.stats.get("t_proc_nlp_jac_g")))
        if not res.success:
            break
        guess = res
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    cache_after = _ocp_objects(cache_dir())
    last = steps[-1]
    return dict(case=name, N=N, guess=guess_kind, ipopt=ipopt, chain=[s["N"] for s in steps], steps=steps,
                status=last["status"], lap_time_s=last["lap_time_s"], final_N=last["N"],
                iterations=sum(s["iterations"] for s in steps), solve_wall_s=sum(s["solve_wall_s"] for s in steps),
                solve_cpu_s=sum(s["solve_cpu_s"] for s in steps), total_wall_s=total, total_cpu_s=cpu,
                compiled_new=len(cache_after - cache_before), openblas_threads=os.environ.get("OPENBLAS_NUM_THREADS"))


def main(argv: list[str]) -> None:
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("cases", nargs="+", choices=sorted(CASES))
    ap.add_argument("--N", type=int, default=200)
    ap.add_argument("--cap", type=float, default=900.0)
    ap.add_argument("--max-iter", type=int, default=3000)
    ap.add_argument("--out", type=Path, default=OUT, help="JSON file (appended to)")
    a = ap.parse_args(argv)
    out = a.out
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    rows = json.loads(out.read_text()) if out.exists() else []
    ref = None
    for name in a.cases:
        child = [sys.executable, __file__, "--child", name, str(a.N), str(a.max_iter)]
        t0 = time.perf_counter()
        w = subprocess.run([sys.executable, "-c", WATCH, str(a.cap), *child], capture_output=True, text=True)
        try:
            info = json.loads(w.stdout.strip().splitlines()[-1])
        except (IndexError, json.JSONDecodeError):
            info = {"stdout": "", "rc": w.returncode, "maxrss_mb": float("nan"), "stderr": w.stderr[-2000:]}
        row = {"case": name, "N": a.N, "rc": info["rc"], "wall_s": time.perf_counter() - t0,
               "maxrss_mb": info["maxrss_mb"], "cap_s": a.cap, "load1": os.getloadavg()[0],
               "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        lines = [ln for ln in info["stdout"].splitlines() if ln.startswith("{")]
        if lines:
            row.update(json.loads(lines[-1]))
        else:
            row["stderr"] = info.get("stderr", "")
        if name == "kin" and "lap_time_s" in row:
            ref = row["lap_time_s"]
        if ref is not None and "lap_time_s" in row:
            row["lap_rel_to_kin"] = (row["lap_time_s"] - ref) / ref
        rows.append(row)
        out.parent.mkdir(exist_ok=True)
        out.write_text(json.dumps(rows, indent=1))
        print(json.dumps({k: v for k, v in row.items() if k != "steps"}), flush=True)
        for s in row.get("steps", []):
            print("   ", json.dumps(s), flush=True)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        print(json.dumps(case(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))), flush=True)
    else:
        main(sys.argv[1:])
