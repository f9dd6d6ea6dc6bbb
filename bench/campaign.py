"""Campaign engine: speed-up of 2 workers over 1 on 40 short closed loops, solver reuse, and the engine's overhead (issue 17).

Run: ``.venv/bin/python bench/campaign.py [--cases 40] [--t-final 0.5] [--controllers nmpc,eic] [--repeats 1]
[--no-dask-defaults]``;
writes ``bench/results/campaign.json``.

What is measured (all in this process; the runs alternated ``--repeats`` times):

* **Speed-up** = ``cases_wall_s(1 worker) / cases_wall_s(2 workers)``: the time from the first
  submission to the last committed record, on the same 40 closed-loop cases (``--controllers``,
  default NMPC (horizon 20) and EIC, on 20 perturbed plants of eight-tracking, ``t_final`` s each;
  `robustness_cases`), both with the per-worker solver cache (`SolverCachePlugin`).  Cluster
  start-up (spawning workers, importing the numerics through the preload plugin) is excluded and
  reported apart (``startup_s``); the baseline is the same engine with one worker.
* **Solver reuse** = ``cases_wall_s(1 worker, no cache) / cases_wall_s(1 worker, cache)``: the old
  behaviour (every case builds its plant, reference and controller; no plugin) kept callable
  beside the new one, same cases, same worker count.
* ``speedup_cpu_time``: the 1-worker run's summed case CPU time over the case CPU time of the
  busiest of the 2 workers (the critical path in CPU seconds): the speed-up the same schedule
  gives when each worker has a core, measured under any load.
* The 1-minute load average before and after every run (the machine is shared), and
  ``speedup_per_obtained_core``: the speed-up rescaled by the core share each worker obtained
  (``cores_obtained / workers``), i.e. the speed-up if every worker had had a core of its own.
* **Engine overhead** = ``(workers * cases_wall_s - sum(case wall_time_s)) / sum(case wall_time_s)``:
  the share of worker time spent outside the case functions (submission, scheduling, transfer,
  the SQLite commit, idle ends).  Also measured on trivial probe cases (no work): the engine's
  cost per case in ms, the floor of that share.
* **Order**: each repeat runs every variant once in an order shuffled by ``--seed`` (``variant_orders``
  in the JSON); ``speedup_of_medians`` pools the repeats (median 1-worker wall / median 2-worker wall).
* **Cluster settings**: with ``--dask-defaults`` (default on) every repeat also runs 1 and 2 workers
  with dask's default cluster settings (``cluster_config={}``: the worker profiler sampling stacks
  every 10 ms, the nannies' 100 ms memory polls; the previous engine) beside the engine's
  `LOCAL_CLUSTER_CONFIG`: ``speedup_2_over_1_dask_defaults`` and ``case_cpu_defaults_over_lean``.
  ``driver_cpu_share_of_a_core``: the driver process's CPU (client, scheduler, nannies, store)
  between the first and the last record, per wall second: CPU the workers cannot have.
* ``cpu_over_wall``: the cases' CPU time over their wall time, and ``cores_obtained``: the cases'
  CPU time over ``cases_wall_s`` (at most the worker count).  The machine has 2 cores shared
  with other jobs; below 1, the workers waited for a core, and the wall speed-up cannot reach 2.
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

from singletrack.analysis.campaign import (
    Case,
    SolverCachePlugin,
    closed_loop_case,
    load_records,
    probe_case,
    robustness_cases,
    run_campaign,
)
from singletrack.analysis.io import save_json

RESULTS = Path(__file__).resolve().parent / "results"


def _run(fn, cases, workers: int, preload=(), cache: bool = False, cluster_config: dict | None = None) -> dict:
    load_before = os.getloadavg()[0]
    marks = []  # (wall, driver CPU) at each committed record: the driver's CPU while cases run

    def on_record(record):
        marks.append((time.perf_counter(), time.process_time()))

    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
        t0 = time.perf_counter()
        r = run_campaign(fn, cases, Path(tmp) / "c", workers=workers, preload=preload,
                         worker_plugins=(SolverCachePlugin(),) if cache else (), on_record=on_record,
                         cluster_config=cluster_config)
        total = time.perf_counter() - t0
        df = load_records(Path(tmp) / "c")
    (w0, c0), (w1, c1) = marks[0], marks[-1]
    wall = float(df["wall_time_s"].sum())
    cpu = float(df["cpu_time_s"].sum())
    cw = float(r.summary["cases_wall_s"])
    reused = df["metrics.controller_reused"] if "metrics.controller_reused" in df else None
    return {"workers": workers, "solver_cache": cache, "cases": len(cases), "cases_wall_s": cw, "total_s": total,
            "cluster_config": "dask defaults" if cluster_config == {} else "LOCAL_CLUSTER_CONFIG",
            # driver process (client, scheduler, nannies) CPU between the first and last record, per wall second
            "driver_cpu_share_of_a_core": (c1 - c0) / (w1 - w0) if w1 > w0 else None,
            "load_average_before": load_before, "load_average_after": os.getloadavg()[0],
            "controllers_reused": int(reused.fillna(False).astype(bool).sum()) if reused is not None else None,
            "build_time_sum_s": float(df["metrics.build_time_s"].sum()) if "metrics.build_time_s" in df else None,
            "startup_s": total - cw, "case_wall_sum_s": wall, "case_cpu_sum_s": cpu,
            "case_wall_median_s": float(df["wall_time_s"].median()),
            "case_cpu_max_per_worker_s": float(df.groupby("worker")["cpu_time_s"].sum().max()),
            "cpu_over_wall": cpu / wall if wall else None,
            "cores_obtained": cpu / cw if cw else None,
            "overhead_share": (workers * cw - wall) / wall if wall else None,
            "engine_ms_per_case": 1e3 * (workers * cw - wall) / len(cases),
            "failed": int((df["status"] != "done").sum()),
            "successes": int(df.get("metrics.success", []).sum()) if "metrics.success" in df else None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=40)
    ap.add_argument("--t-final", type=float, default=0.5)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0, help="seed of the order of the variants in each repeat")
    ap.add_argument("--controllers", default="nmpc,eic")
    ap.add_argument("--nmpc-horizon", type=int, default=20)
    ap.add_argument("--probe-cases", type=int, default=200)
    ap.add_argument("--dask-defaults", action=argparse.BooleanOptionalAction, default=True,
                    help="also run with dask's default cluster settings (the previous engine)")
    args = ap.parse_args(argv)

    controllers = tuple(args.controllers.split(","))
    cases = robustness_cases("eight-tracking", controllers, args.cases // len(controllers), 0, args.t_final,
                             nmpc_horizon=args.nmpc_horizon if "nmpc" in controllers else None)
    runs = {1: [], 2: []}
    old = []  # 1 worker without the solver cache: the previous behaviour
    pre = ("singletrack.analysis.compare",)

    def show(rep, r):
        print(f"repeat {rep}: {r['workers']} worker(s), cache {r['solver_cache']}: {r['cases_wall_s']:.1f} s for "
              f"{r['cases']} cases (start-up {r['startup_s']:.1f} s), case median {r['case_wall_median_s']:.2f} s, "
              f"case cpu sum {r['case_cpu_sum_s']:.1f} s, cpu/wall {r['cpu_over_wall']:.2f}, cores obtained "
              f"{r['cores_obtained']:.2f}, overhead {100 * r['overhead_share']:.1f} %, driver "
              f"{100 * (r['driver_cpu_share_of_a_core'] or 0):.1f} % of a core, {r['cluster_config']}, reused "
              f"{r['controllers_reused']}, load {r['load_average_before']:.1f} -> {r['load_average_after']:.1f}",
              flush=True)

    defaults = {1: [], 2: []}  # dask's own cluster settings (profiler at 10 ms, ...): the previous engine
    # Every repeat runs each variant once, in an order shuffled by --seed: a variant that always ran
    # first (or right after another) would carry the machine's drift and warm-up as its own effect.
    variants = [("old", 1), ("lean", 1), ("lean", 2)] + ([("defaults", 1), ("defaults", 2)] if args.dask_defaults else [])
    rng = random.Random(args.seed)
    orders = []
    for rep in range(args.repeats):
        order = rng.sample(variants, len(variants))
        orders.append([f"{v}-{w}" for v, w in order])
        for variant, w in order:
            if variant == "old":
                r = _run(closed_loop_case, cases, 1, preload=pre, cache=False)
                old.append(r)
            else:
                r = _run(closed_loop_case, cases, w, preload=pre, cache=True,
                         cluster_config={} if variant == "defaults" else None)
                (runs if variant == "lean" else defaults)[w].append(r)
            show(rep, r)
    reuse = [a["cases_wall_s"] / b["cases_wall_s"] for a, b in zip(old, runs[1])]
    reuse_cpu = [a["case_cpu_sum_s"] / b["case_cpu_sum_s"] for a, b in zip(old, runs[1])]
    speedups = [a["cases_wall_s"] / b["cases_wall_s"] for a, b in zip(runs[1], runs[2])]
    probe = [Case(f"p{i}", {"x": float(i)}, i) for i in range(args.probe_cases)]
    pr = {w: _run(probe_case, probe, w) for w in (1, 2)}
    for w, r in pr.items():
        print(f"probe, {w} worker(s): {r['cases']} trivial cases in {r['cases_wall_s']:.2f} s: "
              f"{r['engine_ms_per_case']:.1f} ms of worker time per case outside the case", flush=True)
    median_case = statistics.median(r["case_wall_median_s"] for r in runs[1] + runs[2])
    out = {
        "machine": f"{os.cpu_count()} cores, shared with other jobs (load average at the end: "
                   f"{os.getloadavg()[0]:.1f})",
        "command": " ".join([sys.executable, *sys.argv]),
        "cases": f"{len(cases)} closed loops, {','.join(controllers)} on eight-tracking, t_final {args.t_final} s",
        "variant_orders": orders,
        "speedup_2_over_1": speedups, "speedup_median": statistics.median(speedups),
        # pooled over the repeats: the median 1-worker wall over the median 2-worker wall
        "speedup_of_medians": statistics.median(r["cases_wall_s"] for r in runs[1])
                              / statistics.median(r["cases_wall_s"] for r in runs[2]),
        "speedup_of_medians_dask_defaults": (statistics.median(r["cases_wall_s"] for r in defaults[1])
                                             / statistics.median(r["cases_wall_s"] for r in defaults[2]))
                                            if args.dask_defaults else None,
        # the configurations against each other at the same worker count (below 1: lean is faster)
        "wall_lean_over_defaults": {w: statistics.median(r["cases_wall_s"] for r in runs[w])
                                       / statistics.median(r["cases_wall_s"] for r in defaults[w])
                                    for w in (1, 2)} if args.dask_defaults else None,
        # the wall speed-up rescaled by the core share each worker obtained (cores_obtained / workers):
        # what 2 workers would give over 1 if every worker had had a core of its own
        "speedup_per_obtained_core": [(a["cases_wall_s"] / b["cases_wall_s"]) * a["cores_obtained"]
                                      / (b["cores_obtained"] / 2) for a, b in zip(runs[1], runs[2])],
        # CPU-time speed-up: the 1-worker run's case CPU over the busiest worker's case CPU with 2 workers
        # (the critical path in CPU seconds; what the wall speed-up would be with a free core per worker)
        "speedup_cpu_time": [a["case_cpu_sum_s"] / b["case_cpu_max_per_worker_s"] for a, b in zip(runs[1], runs[2])],
        "solver_reuse_wall_ratio": reuse, "solver_reuse_cpu_ratio": reuse_cpu,
        # the same with dask's default cluster settings, and the 2-worker case CPU of defaults over lean
        "speedup_2_over_1_dask_defaults": [a["cases_wall_s"] / b["cases_wall_s"]
                                           for a, b in zip(defaults[1], defaults[2])],
        "case_cpu_defaults_over_lean": {w: [a["case_cpu_sum_s"] / b["case_cpu_sum_s"]
                                            for a, b in zip(defaults[w], runs[w])] for w in (1, 2)},
        "runs_dask_defaults": defaults,
        "goal_speedup": 1.8,
        "overhead_share_1_worker": [r["overhead_share"] for r in runs[1]],
        "overhead_share_2_workers": [r["overhead_share"] for r in runs[2]],
        "goal_overhead_share": 0.05,
        "probe_engine_ms_per_case": {w: r["engine_ms_per_case"] for w, r in pr.items()},
        "probe_ms_over_median_case": {w: 1e-3 * r["engine_ms_per_case"] / median_case for w, r in pr.items()},
        "runs": runs, "runs_without_cache": old, "probe_runs": pr,
    }
    RESULTS.mkdir(exist_ok=True)
    save_json(out, RESULTS / "campaign.json")
    def pct(rs):
        return ", ".join(f"{100 * r['overhead_share']:.1f}" for r in rs)

    print(f"solver reuse (1 worker, no cache / cache): wall {', '.join(f'{x:.2f}' for x in reuse)}, case CPU "
          f"{', '.join(f'{x:.2f}' for x in reuse_cpu)}")
    cpu_speedups = out["speedup_cpu_time"]
    print(f"CPU-time speed-up (1-worker case CPU / busiest of 2 workers' case CPU): "
          f"{', '.join(f'{x:.2f}' for x in cpu_speedups)}; per obtained core: "
          f"{', '.join(f'{x:.2f}' for x in out['speedup_per_obtained_core'])}")
    if args.dask_defaults:
        print(f"dask defaults: speed-up {', '.join(f'{x:.2f}' for x in out['speedup_2_over_1_dask_defaults'])}; "
              f"case CPU defaults / lean: 1 worker "
              f"{', '.join(f'{x:.3f}' for x in out['case_cpu_defaults_over_lean'][1])}, 2 workers "
              f"{', '.join(f'{x:.3f}' for x in out['case_cpu_defaults_over_lean'][2])}")
    if args.dask_defaults:
        print(f"medians over the repeats: speed-up lean {out['speedup_of_medians']:.2f}, dask defaults "
              f"{out['speedup_of_medians_dask_defaults']:.2f}; wall lean / defaults: 1 worker "
              f"{out['wall_lean_over_defaults'][1]:.3f}, 2 workers {out['wall_lean_over_defaults'][2]:.3f}")
    print(f"speed-up 2 over 1 worker: {', '.join(f'{s:.2f}' for s in speedups)} (goal >= 1.8); overhead "
          f"1 worker {pct(runs[1])} %, 2 workers {pct(runs[2])} % (goal <= 5 %); wrote {RESULTS / 'campaign.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
