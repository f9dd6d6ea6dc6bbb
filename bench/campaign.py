"""Campaign engine: speed-up of 2 workers over 1 on 40 short closed loops, solver reuse, and the engine's overhead (issue 17).

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/campaign.py [--cases 40] [--t-final 0.5]
[--controllers nmpc,eic] [--repeats 1] [--seed 0] [--no-unchunked] [--dask-defaults]``;
writes ``bench/results/campaign.json``.

What is measured (all in this process; the runs alternated ``--repeats`` times):

* **Speed-up** = ``cases_wall_s(1 worker) / cases_wall_s(2 workers)``: the time from the first
  submission to the last committed record, on the same 40 closed-loop cases (``--controllers``,
  default NMPC (horizon 20) and EIC, on 20 perturbed plants of eight-tracking, ``t_final`` s each;
  `robustness_cases`), both with the per-worker solver cache (`SolverCachePlugin`).  Cluster
  start-up (spawning workers, importing the numerics through the preload plugin) is excluded and
  reported apart (``startup_s``); the baseline is the same engine with one worker.
* **Chunks** (the engine's default: several short cases per dask task, `singletrack.analysis.campaign.chunks`)
  against the previous engine (``chunking=False``: one task per case), both kept callable here and run in
  the same process (``--unchunked``, default on): ``wall_chunked_over_unchunked`` per worker count, the
  2-over-1 speed-up of each (``speedup_2_over_1``: chunked, the goal; ``speedup_2_over_1_unchunked``),
  the chunk sizes used (``chunk_sizes``: ``{size: tasks}`` per run, ``tasks``), and CPU time per case,
  which a loaded machine does not distort as much as wall time: ``driver_cpu_ms_per_case`` (the driver
  process: client, scheduler, store) and ``workers_cpu_outside_cases_ms_per_case`` (the nannies' and
  workers' CPU between the first and last record minus the cases' own; psutil).
* **Controller builds**: each worker builds each controller once (its first case of it), so 2 workers
  build twice what 1 worker builds.  ``build_cpu_s`` (a first case's CPU over the median of the same
  controller's reused cases) and ``case_cpu_2_over_1_without_builds`` separate that from the cases' CPU
  inflation when 2 run at once (``case_cpu_2_over_1``).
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
* **Cluster settings**: with ``--dask-defaults`` (default off since the lean settings were measured no
  slower, docs/design-notes.md) every repeat also runs the chunked engine on 1 and 2 workers with dask's
  default cluster settings (``cluster_config={}``: the worker profiler sampling stacks every 10 ms, the
  nannies' 100 ms memory polls): ``speedup_2_over_1_dask_defaults``.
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

import psutil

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


def _children_cpu_s() -> float:
    """CPU seconds (user + system) of this process's children so far: the nannies and workers of a local cluster."""
    total = 0.0
    for p in psutil.Process().children(recursive=True):
        try:
            t = p.cpu_times()
            total += t.user + t.system
        except psutil.Error:  # exited meanwhile
            pass
    return total


def _run(fn, cases, workers: int, preload=(), cache: bool = False, cluster_config: dict | None = None,
         chunking: bool = True) -> dict:
    load_before = os.getloadavg()[0]
    marks = []  # (wall, driver CPU) at each committed record: the driver's CPU while cases run
    workers_cpu = []  # the cluster's processes' CPU at the first and the last record

    def on_record(record):
        marks.append((time.perf_counter(), time.process_time()))
        if len(marks) in (1, len(cases)):
            workers_cpu.append((time.time(), _children_cpu_s()))

    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
        t0 = time.perf_counter()
        r = run_campaign(fn, cases, Path(tmp) / "c", workers=workers, preload=preload,
                         worker_plugins=(SolverCachePlugin(),) if cache else (), on_record=on_record,
                         cluster_config=cluster_config, chunking=chunking)
        total = time.perf_counter() - t0
        df = load_records(Path(tmp) / "c")
    (w0, c0), (w1, c1) = marks[0], marks[-1]
    wall = float(df["wall_time_s"].sum())
    cpu = float(df["cpu_time_s"].sum())
    cw = float(r.summary["cases_wall_s"])
    reused = df["metrics.controller_reused"] if "metrics.controller_reused" in df else None
    # the cases' CPU after the first record (a case running then counts by the share of its wall time after it)
    t_mark = workers_cpu[0][0] if workers_cpu else 0.0
    ends, walls, cpus = df["finished_at"], df["wall_time_s"].fillna(0.0), df["cpu_time_s"].fillna(0.0)
    share = ((ends - (ends - walls).clip(lower=t_mark)).clip(lower=0.0) / walls.where(walls > 0, 1.0)).clip(upper=1.0)
    cpu_in_window = float((cpus * share).sum())
    tasks = r.summary.get("tasks", {})
    # the CPU of building controllers: each worker builds each controller once (its first case of it);
    # a first case's CPU over the median of the same controller's reused cases
    build_cpu = None
    if "metrics.controller_reused" in df and "params.controller" in df:
        build_cpu = 0.0
        for _, g in df.groupby("params.controller"):
            reused_cpu = g.loc[g["metrics.controller_reused"].fillna(False).astype(bool), "cpu_time_s"]
            fresh = g.loc[~g["metrics.controller_reused"].fillna(False).astype(bool), "cpu_time_s"]
            base = float(reused_cpu.median()) if len(reused_cpu) else 0.0
            build_cpu += float((fresh - base).clip(lower=0.0).sum())
    return {"workers": workers, "solver_cache": cache, "cases": len(cases), "cases_wall_s": cw, "total_s": total,
            "chunking": chunking, "tasks": tasks.get("tasks"), "chunk_sizes": tasks.get("chunk_sizes"),
            # the driver's CPU per committed record (client, scheduler, store), ms
            "driver_cpu_ms_per_case": 1e3 * (c1 - c0) / (len(marks) - 1) if len(marks) > 1 else None,
            # CPU of the nannies and workers between the first and the last record outside the case functions
            # (task handling, events, heartbeats, idle loops), per case, ms
            "workers_cpu_outside_cases_ms_per_case": (1e3 * (workers_cpu[-1][1] - workers_cpu[0][1] - cpu_in_window)
                                                      / (len(cases) - 1)) if len(workers_cpu) == 2 else None,
            "cluster_config": "dask defaults" if cluster_config == {} else "LOCAL_CLUSTER_CONFIG",
            # driver process (client, scheduler, nannies) CPU between the first and last record, per wall second
            "driver_cpu_share_of_a_core": (c1 - c0) / (w1 - w0) if w1 > w0 else None,
            "load_average_before": load_before, "load_average_after": os.getloadavg()[0],
            "controllers_reused": int(reused.fillna(False).astype(bool).sum()) if reused is not None else None,
            "build_time_sum_s": float(df["metrics.build_time_s"].sum()) if "metrics.build_time_s" in df else None,
            "startup_s": total - cw, "case_wall_sum_s": wall, "case_cpu_sum_s": cpu,
            "controllers_built": int((~reused.fillna(False).astype(bool)).sum()) if reused is not None else None,
            "build_cpu_s": build_cpu,
            "case_cpu_sum_without_builds_s": cpu - build_cpu if build_cpu is not None else None,
            "case_wall_median_s": float(df["wall_time_s"].median()),
            "case_cpu_max_per_worker_s": float(df.groupby("worker")["cpu_time_s"].sum().max()),
            "cpu_over_wall": cpu / wall if wall else None,
            "cores_obtained": cpu / cw if cw else None,
            "overhead_share": (workers * cw - wall) / wall if wall else None,
            "engine_ms_per_case": 1e3 * (workers * cw - wall) / len(cases),
            "failed": int((df["status"] != "done").sum()),
            "successes": int(df.get("metrics.success", []).sum()) if "metrics.success" in df else None}


def _med(rs, key="cases_wall_s"):
    return statistics.median(r[key] for r in rs)


def _fmt(xs, digits=2):
    return ", ".join(f"{x:.{digits}f}" for x in xs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=40)
    ap.add_argument("--t-final", type=float, default=0.5)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0, help="seed of the order of the variants in each repeat")
    ap.add_argument("--controllers", default="nmpc,eic")
    ap.add_argument("--nmpc-horizon", type=int, default=20)
    ap.add_argument("--probe-cases", type=int, default=200)
    ap.add_argument("--unchunked", action=argparse.BooleanOptionalAction, default=True,
                    help="also run the engine without chunks (one dask task per case: the previous engine)")
    ap.add_argument("--dask-defaults", action=argparse.BooleanOptionalAction, default=False,
                    help="also run with dask's default cluster settings (chunked)")
    args = ap.parse_args(argv)
    for name in ("cases", "repeats", "nmpc_horizon", "probe_cases"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} = {getattr(args, name)}; accepted: an integer >= 1")
    if not args.t_final > 0:
        ap.error(f"--t-final = {args.t_final}; accepted: > 0 s")

    controllers = tuple(args.controllers.split(","))
    cases = robustness_cases("eight-tracking", controllers, args.cases // len(controllers), 0, args.t_final,
                             nmpc_horizon=args.nmpc_horizon if "nmpc" in controllers else None)
    pre = ("singletrack.analysis.compare",)
    # lean: the engine (solver cache, LOCAL_CLUSTER_CONFIG, chunks); unchunked: the same, one task per case
    # (the previous engine); defaults: chunked on dask's default cluster settings; old: 1 worker, unchunked,
    # no solver cache (every case builds its controller)
    runs = {v: {1: [], 2: []} for v in ("lean", "unchunked", "defaults", "old")}

    def show(rep, variant, r):
        print(f"repeat {rep}: {variant}, {r['workers']} worker(s): {r['cases_wall_s']:.2f} s for {r['cases']} cases "
              f"in {r['tasks']} tasks {r['chunk_sizes'] or ''} (start-up {r['startup_s']:.1f} s), case median "
              f"{r['case_wall_median_s']:.3f} s, case cpu sum {r['case_cpu_sum_s']:.2f} s, cpu/wall "
              f"{r['cpu_over_wall']:.2f}, cores obtained {r['cores_obtained']:.2f}, overhead "
              f"{100 * r['overhead_share']:.1f} %, driver {100 * (r['driver_cpu_share_of_a_core'] or 0):.1f} % of a "
              f"core = {r['driver_cpu_ms_per_case'] or 0:.2f} ms/case, workers outside cases "
              f"{r['workers_cpu_outside_cases_ms_per_case'] or 0:.2f} ms/case, load {r['load_average_before']:.1f} "
              f"-> {r['load_average_after']:.1f}", flush=True)

    # Every repeat runs each variant once, in an order shuffled by --seed: a variant that always ran
    # first (or right after another) would carry the machine's drift and warm-up as its own effect.
    variants = [("old", 1), ("lean", 1), ("lean", 2)]
    variants += [("unchunked", 1), ("unchunked", 2)] if args.unchunked else []
    variants += [("defaults", 1), ("defaults", 2)] if args.dask_defaults else []
    rng = random.Random(args.seed)
    orders = []
    for rep in range(args.repeats):
        order = rng.sample(variants, len(variants))
        orders.append([f"{v}-{w}" for v, w in order])
        for variant, w in order:
            r = _run(closed_loop_case, cases, w, preload=pre, cache=variant != "old",
                     cluster_config={} if variant == "defaults" else None,
                     chunking=variant not in ("old", "unchunked"))
            runs[variant][w].append(r)
            show(rep, variant, r)
    lean, unch, defaults = runs["lean"], runs["unchunked"], runs["defaults"]
    reuse = [a["cases_wall_s"] / b["cases_wall_s"] for a, b in zip(runs["old"][1], unch[1] or lean[1])]
    reuse_cpu = [a["case_cpu_sum_s"] / b["case_cpu_sum_s"] for a, b in zip(runs["old"][1], unch[1] or lean[1])]

    def speedups(v):
        return [a["cases_wall_s"] / b["cases_wall_s"] for a, b in zip(v[1], v[2])]

    def pooled(v):
        return _med(v[1]) / _med(v[2]) if v[1] and v[2] else None

    def per_case(v, key):
        return {w: [r[key] for r in v[w]] for w in (1, 2)}

    probe = [Case(f"p{i}", {"x": float(i)}, i) for i in range(args.probe_cases)]
    pr = {"chunked": {w: _run(probe_case, probe, w) for w in (1, 2)}}
    if args.unchunked:
        pr["unchunked"] = {w: _run(probe_case, probe, w, chunking=False) for w in (1, 2)}
    for mode, by_w in pr.items():
        for w, r in by_w.items():
            print(f"probe, {mode}, {w} worker(s): {r['cases']} trivial cases in {r['cases_wall_s']:.2f} s "
                  f"({r['tasks']} tasks): {r['engine_ms_per_case']:.2f} ms of worker time per case outside the case, "
                  f"driver {r['driver_cpu_ms_per_case'] or 0:.2f} ms CPU per case", flush=True)
    median_case = statistics.median(r["case_wall_median_s"] for r in lean[1] + lean[2])
    out = {
        "machine": f"{os.cpu_count()} cores, shared with other jobs (load average at the end: "
                   f"{os.getloadavg()[0]:.1f})",
        "command": " ".join([sys.executable, *sys.argv]),
        "cases": f"{len(cases)} closed loops, {','.join(controllers)} on eight-tracking, t_final {args.t_final} s",
        "variant_orders": orders,
        # the goal: the engine (chunked) with 2 workers against 1
        "speedup_2_over_1": speedups(lean), "speedup_median": statistics.median(speedups(lean)),
        # pooled over the repeats: the median 1-worker wall over the median 2-worker wall
        "speedup_of_medians": pooled(lean),
        "speedup_2_over_1_unchunked": speedups(unch), "speedup_of_medians_unchunked": pooled(unch),
        # chunked against unchunked at the same worker count, same process (below 1: chunks are faster)
        "wall_chunked_over_unchunked": {w: [a["cases_wall_s"] / b["cases_wall_s"] for a, b in zip(lean[w], unch[w])]
                                        for w in (1, 2)},
        "wall_chunked_over_unchunked_of_medians": {w: _med(lean[w]) / _med(unch[w]) for w in (1, 2)}
                                                  if args.unchunked else None,
        "chunk_sizes": {w: [r["chunk_sizes"] for r in lean[w]] for w in (1, 2)},
        "tasks": {w: [r["tasks"] for r in lean[w]] for w in (1, 2)},
        "driver_cpu_ms_per_case": {"chunked": per_case(lean, "driver_cpu_ms_per_case"),
                                   "unchunked": per_case(unch, "driver_cpu_ms_per_case")},
        "driver_cpu_share_of_a_core": {"chunked": per_case(lean, "driver_cpu_share_of_a_core"),
                                       "unchunked": per_case(unch, "driver_cpu_share_of_a_core")},
        "workers_cpu_outside_cases_ms_per_case": {"chunked": per_case(lean, "workers_cpu_outside_cases_ms_per_case"),
                                                  "unchunked": per_case(unch, "workers_cpu_outside_cases_ms_per_case")},
        # the cases' CPU with 2 workers over 1 worker (the inflation from running 2 at once), per repeat
        "case_cpu_2_over_1": {v: [b["case_cpu_sum_s"] / a["case_cpu_sum_s"] for a, b in zip(runs[v][1], runs[v][2])]
                              for v in ("lean", "unchunked")},
        # the same without the controllers' builds (each worker builds each controller once: 2 workers build twice)
        "case_cpu_2_over_1_without_builds": {
            v: [b["case_cpu_sum_without_builds_s"] / a["case_cpu_sum_without_builds_s"]
                for a, b in zip(runs[v][1], runs[v][2]) if a["case_cpu_sum_without_builds_s"]]
            for v in ("lean", "unchunked")},
        "build_cpu_s": {v: {w: [r["build_cpu_s"] for r in runs[v][w]] for w in (1, 2)} for v in ("lean", "unchunked")},
        # the wall speed-up rescaled by the core share each worker obtained (cores_obtained / workers):
        # what 2 workers would give over 1 if every worker had had a core of its own
        "speedup_per_obtained_core": [(a["cases_wall_s"] / b["cases_wall_s"]) * a["cores_obtained"]
                                      / (b["cores_obtained"] / 2) for a, b in zip(lean[1], lean[2])],
        # CPU-time speed-up: the 1-worker run's case CPU over the busiest worker's case CPU with 2 workers
        # (the critical path in CPU seconds; what the wall speed-up would be with a free core per worker)
        "speedup_cpu_time": [a["case_cpu_sum_s"] / b["case_cpu_max_per_worker_s"] for a, b in zip(lean[1], lean[2])],
        "solver_reuse_wall_ratio": reuse, "solver_reuse_cpu_ratio": reuse_cpu,
        "speedup_2_over_1_dask_defaults": speedups(defaults), "speedup_of_medians_dask_defaults": pooled(defaults),
        "goal_speedup": 1.8,
        "overhead_share_1_worker": [r["overhead_share"] for r in lean[1]],
        "overhead_share_2_workers": [r["overhead_share"] for r in lean[2]],
        "goal_overhead_share": 0.05,
        "probe_engine_ms_per_case": {m: {w: r["engine_ms_per_case"] for w, r in by_w.items()} for m, by_w in pr.items()},
        "probe_driver_cpu_ms_per_case": {m: {w: r["driver_cpu_ms_per_case"] for w, r in by_w.items()}
                                         for m, by_w in pr.items()},
        "probe_ms_over_median_case": {m: {w: 1e-3 * r["engine_ms_per_case"] / median_case for w, r in by_w.items()}
                                      for m, by_w in pr.items()},
        "runs": lean, "runs_unchunked": unch, "runs_dask_defaults": defaults, "runs_without_cache": runs["old"],
        "probe_runs": pr,
    }
    RESULTS.mkdir(exist_ok=True)
    save_json(out, RESULTS / "campaign.json")

    def pct(rs):
        return _fmt([100 * r["overhead_share"] for r in rs], 1)

    print(f"solver reuse (1 worker, no cache / cache): wall {_fmt(reuse)}, case CPU {_fmt(reuse_cpu)}")
    print(f"CPU-time speed-up (1-worker case CPU / busiest of 2 workers' case CPU): {_fmt(out['speedup_cpu_time'])}; "
          f"per obtained core: {_fmt(out['speedup_per_obtained_core'])}")
    print(f"case CPU 2 workers / 1 worker: chunked {_fmt(out['case_cpu_2_over_1']['lean'], 3)}, unchunked "
          f"{_fmt(out['case_cpu_2_over_1']['unchunked'], 3)}; without the controllers' builds: chunked "
          f"{_fmt(out['case_cpu_2_over_1_without_builds']['lean'], 3)}, unchunked "
          f"{_fmt(out['case_cpu_2_over_1_without_builds']['unchunked'], 3)}; build CPU (s) "
          f"{out['build_cpu_s']}")
    if args.unchunked:
        wc = out["wall_chunked_over_unchunked"]
        print(f"unchunked: speed-up {_fmt(out['speedup_2_over_1_unchunked'])} (pooled "
              f"{out['speedup_of_medians_unchunked']:.2f}); wall chunked / unchunked: 1 worker {_fmt(wc[1], 3)}, "
              f"2 workers {_fmt(wc[2], 3)}")
    if args.dask_defaults:
        print(f"dask defaults: speed-up {_fmt(out['speedup_2_over_1_dask_defaults'])}")
    print(f"speed-up 2 over 1 worker (chunked): {_fmt(speedups(lean))}, pooled {out['speedup_of_medians']:.2f} "
          f"(goal >= 1.8); overhead 1 worker {pct(lean[1])} %, 2 workers {pct(lean[2])} % (goal <= 5 %); "
          f"wrote {RESULTS / 'campaign.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
