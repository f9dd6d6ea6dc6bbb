"""The comparison's robustness cases for ``nmpc-multistage`` (and ``nmpc``), several runs in parallel (issue 19, part 2).

Usage: ``.venv/bin/python bench/multistage_cases.py --scenario agile-eight --t-final 20 --processes 4
[--controllers nmpc-multistage nmpc] [--cases h_b+20% tires-20% ...] [--no-codegen]``.  Each run is
`singletrack.analysis.compare.run_case` with the comparison's default options (as
``singletrack compare --robustness-t-final T`` runs it, seed 0), so the outcome of a case is the one
``singletrack compare`` reports; this script only orders the runs (the multi-stage NMPC's first) and
spreads them over processes, each process building each controller once.  Metrics as JSON lines to
bench/results/multistage_cases_<scenario>.jsonl.  Wall times are inflated on the shared 2-core machine.

``--no-codegen``: the NMPCs' QP data in CasADi's virtual machine instead of compiled C (the same
function, so the same closed loop to rounding; slower steps).  With codegen (default) the multi-stage
QP data compile under `singletrack.mpc.nmpc.multistage.MULTISTAGE_COMPILE` (an hour's limit; gcc -O1
took 2 min of CPU, 6-8 min of wall time at load 7-9: ``bench/multistage_compile.py``), cached once.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_CACHE: dict = {}


class _Cache:
    """Per-process controller cache with the interface `run_case` expects (``get``, ``discard``)."""

    def get(self, key, build):
        if key in _CACHE:
            return _CACHE[key], True
        _CACHE[key] = build()
        return _CACHE[key], False

    def discard(self, key):
        _CACHE.pop(key, None)


def _run(job):
    scenario, controller, case_name, t_final, codegen = job
    from dataclasses import replace

    from singletrack.analysis.compare import ROBUSTNESS_CASES, run_case
    from singletrack.analysis.compare.cases import CompareOptions

    case = {c.name: c for c in ROBUSTNESS_CASES}[case_name]
    o = CompareOptions(save_datasets=False)
    if not codegen:
        o = replace(o, nmpc=replace(o.nmpc, codegen=False))
    t0, c0 = time.perf_counter(), time.process_time()
    res = run_case(scenario, controller, case, seed=0, options=o, t_final=t_final, solvers=_Cache())
    m = {k: v for k, v in res.metrics.items() if isinstance(v, (int, float, str, bool, type(None)))}
    m.update(run_wall_s=time.perf_counter() - t0, run_cpu_s=time.process_time() - c0, codegen=codegen)
    return m


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="agile-eight")
    ap.add_argument("--t-final", type=float, default=20.0)
    ap.add_argument("--processes", type=int, default=4)
    ap.add_argument("--controllers", nargs="+", default=["nmpc-multistage", "nmpc"])
    ap.add_argument("--cases", nargs="+", default=["h_b+20%", "tires-20%", "mass+20%", "mass-20%", "h_b-20%",
                                                   "tires+20%", "delay-20ms", "noise-x3"])
    ap.add_argument("--no-codegen", action="store_true", help="QP data in CasADi's VM (module docstring)")
    a = ap.parse_args()
    jobs = [(a.scenario, c, k, a.t_final, not a.no_codegen) for c in a.controllers for k in a.cases]
    out = ROOT / "bench" / "results" / f"multistage_cases_{a.scenario}.jsonl"
    out.parent.mkdir(parents=True, exist_ok=True)
    with mp.get_context("spawn").Pool(a.processes) as pool, open(out, "a") as fh:
        for m in pool.imap_unordered(_run, jobs):
            fh.write(json.dumps(m) + "\n")
            fh.flush()
            print(m["controller"], m["case"], m["success"], m["success_reason"], f"t_end {m['t_end_s']:.2f}",
                  f"min load {m.get('min_normal_load_N')}", f"step median {m['step_time_median_s']}", flush=True)


if __name__ == "__main__":
    main()
