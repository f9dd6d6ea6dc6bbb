"""Per-step solve time of the NMPC: RTI (one Gauss-Newton QP, OSQP) versus the full Ipopt NLP, one process.

RTI runs three ways in the same process (the machine is shared and noisy, so compare the ratios):
``rti_monolithic`` (the first implementation: the whole-horizon SX graph differentiated at once, in
CasADi's VM), ``rti_structured_vm`` (one stage function with RK4 forward sensitivities, mapped over
the N stages, VM) and ``rti_osqp`` (the default: the same compiled to C, `singletrack.codegen`).
Each step's time is split into the QP data evaluation (``qp_data``) and the QP solve (``qp``), and
measured twice: wall clock (``*_step_s``, what the issue asks) and the CPU time of this process
(``cpu_*_step_s``: on a 2-core machine shared with ~5 CPU-bound jobs the wall time of a ~3 ms step is
mostly waiting for a core, observed median wall 11 ms against 3.1 ms CPU).

Scenario (``--scenario``, default ``eight-tracking``; the issue asks for ``agile-eight``, on which every
tracking controller falls because its timed reference needs 63 deg of roll, so the timing would be
of a falling run): plant `motorcycle(tire=spec.tire)`, prediction its smooth variant, start on the
reference at its speed, §2.6.3 noise (seed 0), control period 20 ms (50 Hz), plant step 5 ms (RK4, 2
substeps), N = 40, dt = 0.05 s, 4 RK4 substeps.  RTI runs ``--rti-time`` s of closed loop; the full NLP
``--nlp-time`` s (it is ~100x slower than real time).  Times are wall-clock ``perf_counter`` around
the solver call, on whatever load the machine has (2 shared cores).

Run: ``.venv/bin/python bench/nmpc.py [--scenario eight-tracking] [--rti-time 6] [--nlp-time 0.2]``;
writes ``bench/results/nmpc.json``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from singletrack.analysis import scenarios
from singletrack.analysis.io import save_json
from singletrack.models import IntegratorOptions, motorcycle
from singletrack.mpc.nmpc import NMPCOptions, NMPCTracking
from singletrack.mpc.simulation import MeasurementNoise, roll_limit, simulate

CONTROL_PERIOD = 0.02  # s, 50 Hz (§2.6)
PREDICTION_TIRE = {"piecewise": "smooth", "coupled": "coupled_smooth"}


class _Timed:
    """A casadi.Function (or method) stand-in recording wall and process-CPU time per call."""

    def __init__(self, fn, wall: list, cpu: list | None = None) -> None:
        self.fn, self.wall, self.cpu = fn, wall, cpu

    def __call__(self, *a, **k):
        t, c = time.perf_counter(), time.process_time()
        out = self.fn(*a, **k)
        self.wall.append(time.perf_counter() - t)
        if self.cpu is not None:
            self.cpu.append(time.process_time() - c)
        return out

    def __getattr__(self, name):
        return getattr(self.fn, name)


def _stats(v) -> dict:
    v = np.asarray(v, dtype=float)
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "max": float(v.max())}


def run(name: str, options: NMPCOptions, t_final: float) -> dict:
    """One closed loop; per-step times of the solver call (wall, and CPU of this process), s."""
    spec = replace(scenarios.SCENARIOS[name], v0=None)
    plant = motorcycle(tire=spec.tire)
    reference = scenarios.scenario_reference(name)
    x0 = scenarios.scenario_initial_state(plant, reference, spec)
    t0 = time.perf_counter()
    ctrl = NMPCTracking(motorcycle(tire=PREDICTION_TIRE.get(spec.tire, spec.tire)), reference, options)
    build = time.perf_counter() - t0
    rec = {"step": [], "step_cpu": [], "qp_data": [], "qp": [], "points": []}
    pb = ctrl.problem
    solve = "rti_step" if options.mode == "rti" else "solve_nlp"
    timed_solve = _Timed(getattr(pb, solve), rec["step"], rec["step_cpu"])

    def solve_and_record(w, p, *a):
        rec["points"].append((w.copy(), p.copy()))
        return timed_solve(w, p, *a)
    setattr(pb, solve, solve_and_record)
    if options.mode == "rti":  # split the step (the wrappers add ~1 us)
        pb.qp_data, pb.qp = _Timed(pb.qp_data, rec["qp_data"]), _Timed(pb.qp, rec["qp"])
    reset = ctrl.reset

    def reset_and_clear(*a):  # the reset's Gauss-Newton iterations are not closed-loop steps
        reset(*a)
        for v in rec.values():
            v.clear()
    ctrl.reset = reset_and_clear
    ds = simulate(plant, ctrl, x0, t_final, 0.005, control_period=CONTROL_PERIOD,
                  noise=MeasurementNoise.dissertation(plant), seed=0,
                  integrator=IntegratorOptions("rk4", substeps=2), stop_when=roll_limit(plant, 60.0))
    st = ds.info_solve_time.values
    e = ds.info_position_error.values
    cpu = _stats(rec["step_cpu"])
    solver = options.solver if options.mode == "nlp" else f"gauss-newton+{options.qpsol}"
    return {"mode": options.mode, "solver": solver,
            "horizon": options.horizon, "dt": options.dt, "substeps": options.substeps, "qp_data": options.qp_data,
            "codegen": bool(getattr(pb, "codegen", False)),
            "t_final_s": float(ds.time[-1]), "termination": str(ds.attrs.get("termination", "")), "build_s": build,
            "steps": int(st.size), "median_step_s": float(np.median(st)), "p95_step_s": float(np.percentile(st, 95)),
            "max_step_s": float(st.max()), "fraction_of_period_median": float(np.median(st)) / CONTROL_PERIOD,
            "cpu_median_step_s": cpu["median"], "cpu_p95_step_s": cpu["p95"], "cpu_max_step_s": cpu["max"],
            "cpu_fraction_of_period_median": cpu["median"] / CONTROL_PERIOD,
            **{f"{k}_{q}_s": v for k in ("qp_data", "qp") if rec[k] for q, v in _stats(rec[k]).items()},
            "max_error_m": float(e.max()), "fallbacks": int(ds.info_failures.values[-1]),
            "_problem": pb, "_points": rec["points"]}


def paired(problems: dict, points: list) -> dict:
    """Replay the same (w, p) sequence through each problem, interleaved point by point.

    Each variant sees the same linearization points in the same order (its own OSQP warm start),
    and the variants alternate within microseconds, so slow changes of the machine's load cancel
    in the per-point ratios.  Returns per-variant medians (wall, CPU) and the medians of the per-point
    ratios against the first variant.
    """
    names = list(problems)
    t = {n: {"step": [], "step_cpu": [], "qp_data": []} for n in names}
    for w, p in points:
        for n in names:
            pb = problems[n]
            t0 = time.perf_counter()
            pb.qp_data(w, p)
            t[n]["qp_data"].append(time.perf_counter() - t0)
            c0, t0 = time.process_time(), time.perf_counter()
            pb.rti_step(w, p)
            t[n]["step"].append(time.perf_counter() - t0)
            t[n]["step_cpu"].append(time.process_time() - c0)
    base = names[0]
    out = {}
    for n in names:
        out[n] = {f"{k}_median_s": float(np.median(v)) for k, v in t[n].items()}
        out[n].update({f"{k}_max_s": float(np.max(v)) for k, v in t[n].items()})
        if n != base:
            out[n].update({f"{base}_over_this_{k}_median": float(np.median(np.array(t[base][k]) / np.array(v)))
                           for k, v in t[n].items()})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="eight-tracking", choices=sorted(scenarios.SCENARIOS))
    ap.add_argument("--rti-time", type=float, default=6.0)
    ap.add_argument("--nlp-time", type=float, default=0.2)
    args = ap.parse_args()
    runs = {"rti_osqp": run(args.scenario, NMPCOptions(mode="rti"), args.rti_time),
            "rti_structured_vm": run(args.scenario, NMPCOptions(mode="rti", codegen=False), args.rti_time),
            "rti_monolithic": run(args.scenario, NMPCOptions(mode="rti", qp_data="monolithic"), args.rti_time),
            "full_ipopt": run(args.scenario, NMPCOptions(mode="nlp", solver="ipopt"), args.nlp_time)}
    for name, r in runs.items():
        split = (f"  [qp_data {1e3 * r['qp_data_median_s']:.2f} ms, qp {1e3 * r['qp_median_s']:.2f} ms]"
                 if "qp_median_s" in r else "")
        print(f"{name:17s} steps {r['steps']:4d}  wall median {1e3 * r['median_step_s']:7.2f} ms  "
              f"p95 {1e3 * r['p95_step_s']:7.2f}  max {1e3 * r['max_step_s']:7.2f} "
              f"({r['fraction_of_period_median']:.3f} x period)  cpu median {1e3 * r['cpu_median_step_s']:7.2f} ms  "
              f"p95 {1e3 * r['cpu_p95_step_s']:7.2f}  max {1e3 * r['cpu_max_step_s']:7.2f} "
              f"({r['cpu_fraction_of_period_median']:.3f} x period){split}  max err {r['max_error_m']:.3f} m  "
              f"fallbacks {r['fallbacks']}  {r['termination']} at {r['t_final_s']:.2f} s  build {r['build_s']:.1f} s")
    problems = {n: runs[n].pop("_problem") for n in ("rti_monolithic", "rti_structured_vm", "rti_osqp")}
    points = runs["rti_osqp"]["_points"]
    for r in runs.values():
        r.pop("_points", None)
        r.pop("_problem", None)
    for pb in problems.values():  # the closed-loop timing wrappers off
        del pb.rti_step  # the instance attribute: the class method again
        pb.qp_data, pb.qp = pb.qp_data.fn, pb.qp.fn
    pair = paired(problems, points[:: max(1, len(points) // 100)])
    for n, r in pair.items():
        print(f"paired {n:17s} step wall {1e3 * r['step_median_s']:7.2f} ms  "
              f"cpu {1e3 * r['step_cpu_median_s']:7.2f} ms  "
              f"qp_data {1e3 * r['qp_data_median_s']:7.2f} ms" + "".join(
                  f"  {k.split('_over_this_')[1]} {v:.1f}x" for k, v in r.items() if "_over_this_" in k))
    rti, full, mono = runs["rti_osqp"], runs["full_ipopt"], runs["rti_monolithic"]
    speedup = {f"{c}{q}": mono[f"{c}{q}_step_s"] / rti[f"{c}{q}_step_s"]
               for c in ("", "cpu_") for q in ("median", "p95", "max")}
    print("monolithic / default RTI step time: " + ", ".join(f"{q} {v:.1f}x" for q, v in speedup.items()))
    out = {"scenario": args.scenario, "control_period_s": CONTROL_PERIOD,
           "rti_median_step_s": rti["median_step_s"], "rti_p95_step_s": rti["p95_step_s"],
           "rti_max_step_s": rti["max_step_s"], "rti_cpu_median_step_s": rti["cpu_median_step_s"],
           "rti_cpu_p95_step_s": rti["cpu_p95_step_s"], "rti_cpu_max_step_s": rti["cpu_max_step_s"],
           "full_median_step_s": full["median_step_s"],
           "full_solver": "ipopt", "full_over_rti_median": full["median_step_s"] / rti["median_step_s"],
           "rti_codegen": rti["codegen"], "monolithic_over_rti": speedup, "paired": pair, "runs": runs}
    print(f"full / rti median step time: {out['full_over_rti_median']:.1f}")
    save_json(out, Path(__file__).resolve().parent / "results" / "nmpc.json")


if __name__ == "__main__":
    main()
