"""Step time of the robust multi-stage NMPC against the nominal NMPC, in one process (issue 19, part 2).

Usage: ``.venv/bin/python bench/multistage.py [--scenario agile-eight] [--t-final 2.0] [--repeats 2]
[--case nominal]``.  Both controllers are the comparison's (`singletrack.analysis.compare.run_case`,
``nmpc`` and ``nmpc-multistage``: the same nominal NMPC and its 7-scenario tree), run on the same
plant, noise seed and start, alternately ``--repeats`` times; the step's process CPU time is the
RTI step's QP data + QP + overhead (``info_qp_data_cpu + info_qp_cpu + info_overhead_cpu``), its
median per run, and the ratio multi-stage / nominal of the medians of each pair.  JSON to
bench/results/multistage_<scenario>.json.  The machine has 2 cores shared with other jobs: CPU
time, paired runs, ratios only.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _cpu_per_step(ds) -> np.ndarray:
    parts = [np.asarray(ds[f"info_{k}"].values, dtype=float) for k in ("qp_data_cpu", "qp_cpu", "overhead_cpu")]
    total = sum(parts)
    return total[np.isfinite(total)]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="agile-eight")
    ap.add_argument("--t-final", type=float, default=2.0, help="simulated time of each run, s")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--case", default="nominal", help="nominal or a robustness case name (ROBUSTNESS_CASES)")
    a = ap.parse_args()
    from singletrack.analysis.compare import NOMINAL, ROBUSTNESS_CASES, run_case
    from singletrack.analysis.compare.cases import CompareOptions

    case = NOMINAL if a.case == "nominal" else {c.name: c for c in ROBUSTNESS_CASES}[a.case]
    o = CompareOptions(save_datasets=False)
    rows = []
    for r in range(a.repeats):
        row = {}
        for c in ("nmpc", "nmpc-multistage"):
            t0 = time.perf_counter()
            res = run_case(a.scenario, c, case, seed=0, options=o, t_final=a.t_final)
            cpu = _cpu_per_step(res.dataset)
            row[c] = {"median_step_cpu_s": float(np.median(cpu)), "p95_step_cpu_s": float(np.percentile(cpu, 95)),
                      "steps": int(cpu.size), "step_time_median_s": res.metrics["step_time_median_s"],
                      "build_time_s": res.metrics["build_time_s"], "wall_s": time.perf_counter() - t0,
                      "success": bool(res.metrics["success"]), "fallbacks": res.metrics.get("fallbacks")}
            print(r, c, json.dumps(row[c]), flush=True)
        row["ratio_cpu"] = row["nmpc-multistage"]["median_step_cpu_s"] / row["nmpc"]["median_step_cpu_s"]
        rows.append(row)
        print(r, "ratio multistage/nominal (median step CPU):", round(row["ratio_cpu"], 2), flush=True)
    out = ROOT / "bench" / "results" / f"multistage_{a.scenario}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"scenario": a.scenario, "case": a.case, "t_final_s": a.t_final, "runs": rows,
                               "note": "process CPU per RTI step; 2 shared cores"}, indent=1))
    print("ratios:", [round(r["ratio_cpu"], 2) for r in rows], "->", out)


if __name__ == "__main__":
    main()
