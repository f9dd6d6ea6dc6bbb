"""Why Ipopt/MUMPS stalls from N = 400: MUMPS' own statistics of every factorization, per ordering and pivoting option.

agile-eight-laptime, spatial, default `ManeuverOptions`, the stage builder
compiled (``compile=True``), from the kinematic guess.  Each case runs in a
fresh interpreter (wall cap ``--cap`` s) with Ipopt's ``mumps_print_level = 2``:
MUMPS then prints, after each numerical factorization, the number of delayed
pivots (INFOG(13)), the largest front (INFOG(11)), the operations in node
elimination (RINFOG(3)), the smallest pivot (RINFOG(19)), the factorization time and
any ``INFO(1) = -9`` (workspace too small: Ipopt raises ``mumps_mem_percent``
and factors again).  The case's Ipopt CPU time (``t_proc_solve``) and the
build are measured as in ``bench/ocp_scale.py``.  A case that hits the cap
reports the factorizations completed so far.

The first factorization is the least-squares multiplier estimate's
(``constr_mult_init_max``), the later ones the iterations'.  2 shared cores:
CPU times; MUMPS' elapsed times are wall.

Usage::

    python bench/ocp_mumps.py [--cap S] [--max-iter K] [--out FILE] N[:KEY=VALUE,...] ...
    python bench/ocp_mumps.py 200 400 400:mumps_pivot_order=5 400:mumps_pivtol=0 400:residual=rate

(``residual=rate`` is not an Ipopt option: the collocation rows divided by h,
``ManeuverOptions(residual="rate")``.)  With ``mumps_print_level=4`` (and
``--max-iter 0``: the output is ~9 MB per 100 intervals) the range of MUMPS'
MC64 scaling is reported too (`mc64_duals`).

writes bench/results/ocp_mumps.json after every case.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

OUT = Path(__file__).resolve().parent / "results" / "ocp_mumps.json"
_PAT = {
    "delayed": r"INFOG \(13\) Number of delayed pivots\s+=\s+(\S+)",
    "max_front": r"INFOG \(11\) Maximum front size\s+=\s+(\S+)",
    "ops": r"------ \(3\) Operations in node elimination\s+=\s+(\S+)",
    "smallest_pivot": r"RINFOG\(19\) Smallest pivot WITH perturbed pivots\s+=\s+(\S+)",
    "time_s": r"Elapsed time for (?:\(failed\) )?factorization\s+=\s+(\S+)",
}


def _float(text: str) -> float:
    """A Fortran number (``1.0D+05``, ``2.223-162``) as a float."""
    t = text.replace("D", "E")
    t = re.sub(r"(\d)([+-]\d{2,3})$", r"\1E\2", t) if "E" not in t else t
    return float(t)


def parse(stdout: str) -> list[dict]:
    """One dict per numerical factorization MUMPS reported in ``stdout``."""
    blocks = stdout.split("Leaving factorization with")
    out = []
    for i, after in enumerate(blocks[1:]):
        before = blocks[i]
        row = {"failed_workspace": "INFO(1)=   -9" in after.split("Entering DMUMPS")[0]}
        for key, pat in _PAT.items():
            m = re.search(pat, before if key == "time_s" else after)
            if key == "time_s":
                ms = re.findall(pat, before)
                row[key] = _float(ms[-1]) if ms else None
            else:
                row[key] = _float(m.group(1)) if m else None
        out.append(row)
    return out


def mc64_duals(stdout: str) -> dict | None:
    """The range of MUMPS' maximum-product matching duals (``mumps_print_level >= 4`` prints them as DW).

    MC64 (ICNTL(6) = 5, "maximize product diagonal and scale") returns the dual
    variables ``u`` (rows) and ``v`` (columns) of the matching, in natural logarithms;
    its scaling factors are ``exp(u_i)``, ``exp(v_j)`` and the symmetric scaling
    ``exp((u_i + v_i) / 2)``.  Returned: min and max of ``(u + v) / 2`` in decades (log10).
    """
    if "DW(M+1:M+N)" not in stdout:
        return None
    i, j = stdout.index("DW(1:M)"), stdout.index("DW(M+1:M+N)")
    num = re.compile(r"-?\d+\.\d+(?:[DE][+-]?\d+)?")
    u = [_float(x) for x in num.findall(stdout[i + 7:j])]
    v = [_float(x) for x in num.findall(stdout[j + 11:j + 11 + (j - i) + 2000])][:len(u)]
    s = [(a + b) / 2 / 2.302585092994046 for a, b in zip(u, v)]
    return {"n": len(u), "u_min": min(u), "v_max": max(v), "sym_log10_min": min(s), "sym_log10_max": max(s)}


def case(N: int, opts: dict, max_iter: int) -> dict:
    """Build and solve in this process with MUMPS' printing on; prints the Ipopt log and a JSON line."""
    from singletrack.ocp.maneuvers import ManeuverOptions, build_maneuver

    c0 = time.process_time()
    opts = dict(opts)
    residual = opts.pop("residual", "difference")  # not an Ipopt option: ManeuverOptions.residual
    ocp, _, guess = build_maneuver("agile-eight-laptime", ManeuverOptions(N=N, residual=residual))
    # the pieces (and the compile cache lookup) first, without any factorization
    ocp.solve("ipopt", {"max_iter": 0, "constr_mult_init_max": 0}, guess, compile=True, verify=False)
    build = time.process_time() - c0
    r = ocp.solve("ipopt", {"max_iter": max_iter, "mumps_print_level": 2, **opts}, guess, compile=True,
                  verify=False)
    return dict(N=N, options=opts, residual=residual, build_cpu_s=build, iterations=r.iterations, ipopt_cpu_s=r.stats["t_proc_solve"],
                cost=r.cost, status=r.status.name)


def _opts(text: str) -> dict:
    out = {}
    for kv in filter(None, text.split(",")):
        k, v = kv.split("=", 1)
        for kind in (int, float, str):
            try:
                out[k] = kind(v)
                break
            except ValueError:
                pass
    return out


def main(argv=None) -> list:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+", help="N or N:KEY=VALUE,KEY=VALUE (Ipopt options)")
    ap.add_argument("--cap", type=float, default=300.0, help="wall cap per case, s")
    ap.add_argument("--max-iter", type=int, default=1)
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "GFORTRAN_UNBUFFERED_ALL": "1"}  # MUMPS output survives the cap
    rows = json.loads(a.out.read_text()) if a.out.exists() else []
    for spec in a.cases:
        n, _, rest = spec.partition(":")
        opts = _opts(rest)
        cmd = [sys.executable, __file__, "--child", n, json.dumps(opts), str(a.max_iter)]
        t0 = time.perf_counter()
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=a.cap, env=env)
            stdout, rc = p.stdout, p.returncode
        except subprocess.TimeoutExpired as e:
            stdout = e.stdout.decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
            rc = "timeout"
        row = dict(N=int(n), options=opts, rc=rc, wall_s=time.perf_counter() - t0, cap_s=a.cap,
                   load1=os.getloadavg()[0], factorizations=parse(stdout), mc64=mc64_duals(stdout))
        js = [ln for ln in stdout.splitlines() if ln.startswith("{")]
        if js:
            row.update(json.loads(js[-1]))
        rows.append(row)
        a.out.parent.mkdir(exist_ok=True)
        a.out.write_text(json.dumps(rows, indent=1))
        f = row["factorizations"]
        print(json.dumps({k: row.get(k) for k in ("N", "options", "rc", "ipopt_cpu_s", "build_cpu_s", "iterations")}
                         | {"delayed": [x["delayed"] for x in f], "max_front": [x["max_front"] for x in f],
                            "ops": [x["ops"] for x in f], "fact_s": [x["time_s"] for x in f],
                            "failed_workspace": sum(x["failed_workspace"] for x in f), "mc64": row["mc64"]}),
              flush=True)
    return rows


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        print(json.dumps(case(int(sys.argv[2]), json.loads(sys.argv[3]), int(sys.argv[4]))), flush=True)
    else:
        main()
