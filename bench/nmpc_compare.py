"""The closed loop of issue 16's QP variants on every `singletrack compare` scenario (nominal + robustness).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/nmpc_compare.py VARIANT [--robustness-t-final 20] [--no-robustness] [--scenario NAME]

``VARIANT``: ``osqp`` (today's default: OSQP on the sparse QP, 4 RK4 substeps), ``daqp`` (``qpsol=
"daqp-condensed"``, 4 RK4 substeps) or ``daqp-radau`` (``daqp-condensed`` with ``integrator="radau"``,
2 steps).  Runs `singletrack.analysis.compare.run_compare` (``scenario="all"``, controller ``nmpc``
only, the robustness set, the compare's NMPC options with only these fields replaced) into
``results/nmpc_compare_<variant>/`` and writes the scores (rms / max position error, fallbacks,
solve times, robustness successes) to ``bench/results/nmpc_compare_<variant>.json``.  The goal of
issue 16: rms within 5 % of ``osqp``'s on every scenario, 0 fallbacks nominal, robustness successes
no fewer (8/8, 8/8, 6/8 today).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

from singletrack.analysis.compare import run_compare
from singletrack.analysis.compare.cases import CompareOptions

VARIANTS = {"osqp": {}, "daqp": {"qpsol": "daqp-condensed"},
            "daqp-radau": {"qpsol": "daqp-condensed", "integrator": "radau", "substeps": 2}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("variant", choices=sorted(VARIANTS))
    ap.add_argument("--robustness-t-final", type=float, default=20.0)
    ap.add_argument("--no-robustness", action="store_true", help="nominal runs only")
    ap.add_argument("--scenario", default="all", help="one compare scenario, or all")
    a = ap.parse_args()
    base = CompareOptions()
    o = replace(base, robustness_t_final=a.robustness_t_final, nmpc=replace(base.nmpc, **VARIANTS[a.variant]))
    t0, c0 = time.perf_counter(), time.process_time()
    tag = a.variant if a.scenario == "all" else f"{a.variant}_{a.scenario}"
    data = run_compare(a.scenario, out=f"results/nmpc_compare_{tag}", controllers=("nmpc",), options=o,
                       robustness=not a.no_robustness)
    out = {"variant": a.variant, "nmpc_options": repr(o.nmpc), "wall_s": time.perf_counter() - t0,
           "cpu_s": time.process_time() - c0, "load_average": list(os.getloadavg()), "scenarios": {}}
    if a.scenario != "all":  # one scenario: run_compare returns its comparison itself
        data = {a.scenario: data}
    for name, comp in data.items():
        if not isinstance(comp, dict) or "nmpc" not in comp:
            continue
        m = comp["nmpc"]
        rob = m.get("robustness", {})
        out["scenarios"][name] = {k: m.get(k) for k in m if k != "robustness"}
        out["scenarios"][name]["robustness"] = rob
        print(name, json.dumps({k: m.get(k) for k in ("rms_position_error_m", "max_position_error_m", "fallbacks",
                                                         "robustness_success_rate", "solve_time_median_s")}),
              flush=True)
    path = Path(__file__).resolve().parent / "results" / f"nmpc_compare_{tag}.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=2, default=str))
    print("wrote", path)


if __name__ == "__main__":
    main()
