"""Compile time of the multi-stage NMPC's QP data, per compiler flag set (issue 19, part 2).

Usage: ``.venv/bin/python bench/multistage_compile.py --scenario agile-eight --flags=-O1 [--timeout 5400]``.
Builds the comparison's ``nmpc-multistage`` of the scenario (`singletrack.analysis.compare`'s
controller, its default options) with its QP data in CasADi's VM, then compiles those data with
`singletrack.codegen.compile_function` (the shared cache: a cached shared object is loaded, not
rebuilt; the JSON says which) and reports the C source size, the compiler's wall and CPU time (the
child processes' user + system time) and the time of one evaluation of the QP data, VM against
compiled (median of ``--evals``, process CPU).  JSON lines to
bench/results/multistage_compile.jsonl.  The machine has 2 cores shared with other jobs: the
compiler's CPU time is the comparable number, its wall time is inflated by the load.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _eval_cpu(fn, args, n: int) -> float:
    out = []
    for _ in range(n):
        c0 = time.process_time()
        fn(*args)
        out.append(time.process_time() - c0)
    return float(np.median(out))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="agile-eight")
    ap.add_argument("--flags", default="-O1", help="compiler flags, one string: --flags=-O1")
    ap.add_argument("--timeout", type=float, default=5400.0, help="compiler wall-time limit, s")
    ap.add_argument("--evals", type=int, default=20)
    a = ap.parse_args()
    import casadi as ca

    from singletrack.analysis.compare.cases import CompareOptions, tire_set_motorcycle
    from singletrack.analysis.compare.runner import _make_controller
    from singletrack.analysis.scenarios import SCENARIOS, scenario_reference
    from singletrack.codegen import cache_dir, compile_function

    o = CompareOptions(save_datasets=False)
    o = replace(o, nmpc=replace(o.nmpc, codegen=False))
    plant = tire_set_motorcycle(SCENARIOS[a.scenario].tire, o)
    t0 = time.perf_counter()
    ctrl = _make_controller("nmpc-multistage", a.scenario, plant, scenario_reference(a.scenario), o)
    ctrl = getattr(ctrl, "controller", ctrl)  # the NMPC inside the comparison's state filter
    build_s = time.perf_counter() - t0
    fn = ctrl.problem.qp_data
    gen = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
    gen.add(fn)
    src_bytes = len(gen.dump())
    before = set(os.listdir(cache_dir())) if cache_dir().exists() else set()
    t0, c0 = time.perf_counter(), _children_cpu()
    compiled = compile_function(fn, tuple(a.flags.split()), timeout=a.timeout)
    compile_wall, compile_cpu = time.perf_counter() - t0, _children_cpu() - c0
    cached = not (set(os.listdir(cache_dir())) - before)
    rng = np.random.default_rng(0)
    args = [ca.DM(np.asarray(ctrl.problem.lbw.clip(-1, 1) + 0.01 * rng.standard_normal(fn.size1_in(0)))),
            ca.DM(0.01 * rng.standard_normal(fn.size1_in(1)))]
    row = {"scenario": a.scenario, "flags": a.flags.split(), "timeout_s": a.timeout, "S": ctrl.S,
           "n_w": int(fn.size1_in(0)), "c_source_bytes": src_bytes, "build_vm_s": build_s,
           "compiled": compiled is not None, "loaded_from_cache": cached and compiled is not None,
           "compile_wall_s": compile_wall, "compile_cpu_s": compile_cpu,
           "eval_vm_cpu_s": _eval_cpu(fn, args, a.evals),
           "eval_compiled_cpu_s": None if compiled is None else _eval_cpu(compiled, args, a.evals),
           "load": os.getloadavg()[0]}
    if compiled is not None:  # the same function: the same numbers to rounding
        row["max_abs_diff"] = max(float(np.max(np.abs(np.asarray(ca.densify(x)) - np.asarray(ca.densify(y))),
                                                   initial=0.0))
                                  for x, y in zip(fn(*args), compiled(*args)))
    print(json.dumps(row), flush=True)
    out = ROOT / "bench" / "results" / "multistage_compile.jsonl"
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "a") as fh:
        fh.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
