"""Per-step solve time of the NMPC: RTI (one Gauss-Newton QP; OSQP or HPIPM) versus the full Ipopt NLP, one process.

The QP solvers (issue 16): ``rti_osqp`` (the QP over the original variables, OSQP warm-started) and
``rti_condensed`` (the states eliminated, a dense QP in the inputs solved by qpOASES hot-started,
`singletrack.mpc.nmpc.condensing`) and ``rti_hpipm`` (the QP in OCP form, previous control lifted into the state, HPIPM's Riccati interior
point through `casadi.conic` with N, nx, nu, ng given) run the same closed loop, then replay the same
linearization points interleaved (``paired``), and iterate RTI to convergence from ten of them
(``converged_plans``: same plans?).  The acados numbers of issue 16 come from another run and are
compared as such (``cross_run_*``).  ``--quick`` runs only these two.

RTI also runs two older ways in the same process (the machine is shared and noisy, so compare the ratios):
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

The general builder (issue 16): ``rti_v1`` is `NMPCTracking` as it was before it became an instance of
`singletrack.mpc.nmpc.builder.NMPC` (loaded from git, ``--v1-commit``, `bench/nmpc_thin.py`), the
baseline of the speed goal; ``rti_osqp`` is the current one and ``rti_threads`` the same with the stage
map on two threads (``NMPCOptions.threads``).  The closed loops of ``rti_v1`` and ``rti_osqp`` are the
same to 1e-14, so their i-th linearization points are the same and ``paired`` replays each variant on
its own points (the parameter layouts differ).  Each run's ``overhead`` is the rest of the controller's
step (shift, references, parameters, info: ``info["overhead_time"]``, ``overhead_cpu``).  ``--repeats R``
runs the v1 / current pair R times alternately and reports the CPU-median ratio of each repeat.

Run: ``.venv/bin/python bench/nmpc.py [--scenario eight-tracking] [--rti-time 6] [--nlp-time 0.2] [--quick]
[--repeats 2]``; writes ``bench/results/nmpc.json`` (``nmpc_quick.json`` with ``--quick``).

The speed goal of issue 16 (``qpsol="daqp-condensed"``, `singletrack.mpc.nmpc.dense_qp`):
``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/nmpc.py --goal [--scenario agile-eight] [--rti-time 6]
[--repeats 3] [--substeps 3]`` runs the old path (``rti_v1``; on agile-eight the current OSQP path),
OSQP, DAQP condensed and DAQP with other substeps alternately, then a paired replay and the RK4
one-interval errors per substep count; writes ``bench/results/nmpc_goal_<scenario>.json``.
"""

from __future__ import annotations

import argparse
import sys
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


def run(name: str, options: NMPCOptions, t_final: float, cls=NMPCTracking, progress: str | None = None) -> dict:
    """One closed loop of controller class ``cls``; per-step times of the solver call (wall, and CPU of this process), s.

    Prints a line when the build starts and ends and every 50 closed-loop steps (``progress``: the
    label; default mode/qpsol)."""
    spec = replace(scenarios.SCENARIOS[name], v0=None)  # on the reference at its speed, as `singletrack compare`
    plant = motorcycle(tire=spec.tire)
    reference = scenarios.scenario_reference(name)
    x0 = scenarios.scenario_initial_state(plant, reference, spec)
    t0 = time.perf_counter()
    label = progress or f"{options.mode}/{options.qpsol}"
    print(f"[{time.strftime('%H:%M:%S')}] {label}: building (a first C compile can take minutes under load)",
          flush=True)
    ctrl = cls(motorcycle(tire=PREDICTION_TIRE.get(spec.tire, spec.tire)), reference, options)
    build = time.perf_counter() - t0
    print(f"[{time.strftime('%H:%M:%S')}] {label}: built in {build:.1f} s; closed loop of {t_final:g} s", flush=True)
    rec = {"step": [], "step_cpu": [], "qp_data": [], "qp": [], "cpu_qp_data": [], "cpu_qp": [], "points": []}
    pb = ctrl.problem
    solve = "rti_step" if options.mode == "rti" else "solve_nlp"
    timed_solve = _Timed(getattr(pb, solve), rec["step"], rec["step_cpu"])

    def solve_and_record(w, p, *a, **k):
        rec["points"].append((w.copy(), p.copy()))
        out = timed_solve(w, p, *a, **k)
        n = len(rec["step_cpu"])
        if n % 50 == 0:
            print(f"[{time.strftime('%H:%M:%S')}] {label}: {n} steps, cpu median so far "
                  f"{1e3 * float(np.median(rec['step_cpu'])):.2f} ms", flush=True)
        if "qp_data_time" in out[1]:  # the step's split as rti_step measures it (wall and CPU)
            for k in ("qp_data", "qp"):
                rec[k].append(out[1][f"{k}_time"])
                rec[f"cpu_{k}"].append(out[1][f"{k}_cpu"])
        return out
    setattr(pb, solve, solve_and_record)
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
    overhead = {f"{k}_{q}_s": v for k, var in (("overhead", "info_overhead_time"), ("cpu_overhead", "info_overhead_cpu"))
                if var in ds for q, v in _stats(ds[var].values).items()}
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
            **{f"{k}_{q}_s": v for k in ("qp_data", "qp", "cpu_qp_data", "cpu_qp") if rec[k]
               for q, v in _stats(rec[k]).items()},
            **overhead, "rms_error_m": float(np.sqrt(np.mean(e**2))),
            "max_error_m": float(e.max()), "fallbacks": int(ds.info_failures.values[-1]),
            "_problem": pb, "_points": rec["points"], "_ctrl": ctrl}


def paired(problems: dict, points) -> dict:
    """Replay the same (w, p) sequence through each problem, interleaved point by point.

    Each variant sees the same linearization points in the same order (its own QP warm start),
    and the variants alternate within milliseconds, so slow changes of the machine's load cancel
    in the per-point ratios.  Returns per-variant medians and maxima (wall, CPU; the whole step and
    its QP-data / QP split as `MultipleShootingProblem.rti_step` measures it), the medians of the
    per-point ratios against the first variant, and the largest difference of the new plans from
    the first variant's on the same points (the QPs are the same problem).
    """
    names = list(problems)
    keys = ("step", "step_cpu", "qp_data", "qp", "qp_data_cpu", "qp_cpu")
    t = {n: {k: [] for k in keys} for n in names}
    dw = {n: [] for n in names}
    own = isinstance(points, dict)  # each variant on its own points (same linearizations, other layouts)
    for i in range(len(points[names[0]]) if own else len(points)):
        plans = {}
        for n in names:
            pb = problems[n]
            w, p = points[n][i] if own else points[i]
            c0, t0 = time.process_time(), time.perf_counter()
            plans[n], st = pb.rti_step(w, p)
            t[n]["step"].append(time.perf_counter() - t0)
            t[n]["step_cpu"].append(time.process_time() - c0)
            for k in ("qp_data", "qp"):
                t[n][k].append(st[f"{k}_time"])
                t[n][f"{k}_cpu"].append(st[f"{k}_cpu"])
        for n in names:
            ok = plans[n] is not None and plans[names[0]] is not None
            dw[n].append(float(np.max(np.abs(plans[n] - plans[names[0]]))) if ok else float("nan"))
    base = names[0]
    out = {}
    for n in names:
        out[n] = {f"{k}_median_s": float(np.median(v)) for k, v in t[n].items()}
        out[n].update({f"{k}_max_s": float(np.max(v)) for k, v in t[n].items()})
        out[n]["max_plan_difference"] = float(np.nanmax(dw[n]))
        out[n]["failed_points"] = int(np.sum(np.isnan(dw[n])))
        if n != base:
            out[n].update({f"{base}_over_this_{k}_median": float(np.median(np.array(t[base][k]) / np.array(v)))
                           for k, v in t[n].items()})
    return out


def converged_plans(problems: dict, points: list, iterations: int = 30) -> dict:
    """RTI iterated to convergence (step < 1e-9 or `iterations`) from the same points by each problem.

    The fixed point of the Gauss-Newton iteration is the NLP's solution, whichever QP solver
    computes the steps; the largest difference from the first variant's converged plan tells
    whether the solvers give the same plans.
    """
    names = list(problems)
    diffs = {n: [] for n in names[1:]}
    for w0, p in points:
        plans = {}
        for n in names:
            pb, w = problems[n], w0
            pb.reset_warm_start()
            for _ in range(iterations):
                w_new, _st = pb.rti_step(w, p)
                if w_new is None:
                    break
                done = np.max(np.abs(w_new - w)) < 1e-9
                w = w_new
                if done:
                    break
            plans[n] = w
            pb.reset_warm_start()
        for n in names[1:]:
            diffs[n].append(float(np.max(np.abs(plans[n] - plans[names[0]]))))
    return {n: {"max": float(np.max(v)), "median": float(np.median(v)), "points": len(v)} for n, v in diffs.items()}


#: The outside measurement of issue 16 (acados SQP_RTI + HPIPM, partial condensing 10, same problem and
#: closed loop, another run on this machine under load): RTI step medians, s.  acados is not installed
#: here, so ratios against these are cross-run comparisons, not in-process ratios.
ACADOS_ISSUE16 = {"wall_median_s": 16.4e-3, "cpu_median_s": 11.5e-3, "sensitivities_s": (12e-3, 13e-3),
                  "hpipm_s": (2.0e-3, 2.5e-3)}
#: Our RTI + OSQP in the same outside run (issue 16): wall / CPU medians, s.
OSQP_ISSUE16 = {"wall_median_s": 14.4e-3, "cpu_median_s": 9.8e-3}


def _line(name: str, r: dict) -> str:
    split = (f"  [qp_data {1e3 * r['qp_data_median_s']:.2f} ms (cpu {1e3 * r['cpu_qp_data_median_s']:.2f}), "
             f"qp {1e3 * r['qp_median_s']:.2f} ms (cpu {1e3 * r['cpu_qp_median_s']:.2f}, max "
             f"{1e3 * r['cpu_qp_max_s']:.2f})" + (f", overhead cpu {1e3 * r['cpu_overhead_median_s']:.2f}"
                                                  if "cpu_overhead_median_s" in r else "") + "]"
             if "qp_median_s" in r else "")
    return (f"{name:17s} steps {r['steps']:4d}  wall median {1e3 * r['median_step_s']:7.2f} ms  "
            f"p95 {1e3 * r['p95_step_s']:7.2f}  max {1e3 * r['max_step_s']:7.2f} "
            f"({r['fraction_of_period_median']:.3f} x period)  cpu median {1e3 * r['cpu_median_step_s']:7.2f} ms  "
            f"p95 {1e3 * r['cpu_p95_step_s']:7.2f}  max {1e3 * r['cpu_max_step_s']:7.2f}{split}  "
            f"rms err {r['rms_error_m']:.4f} m  max err {r['max_error_m']:.3f} m  fallbacks {r['fallbacks']}  "
            f"{r['termination']} at {r['t_final_s']:.2f} s  build {r['build_s']:.1f} s")


def discretization_errors(ctrl, plant, points, substeps=(1, 2, 3, 4), fine: int = 64, radau=(1, 2, 3)) -> dict:
    """One interval's prediction error of RK4 with ``substeps`` (and of Radau IIA, 2 stages, 1 Newton
    iteration, with ``radau`` steps: ``radau_<s>_max_error``) against RK4 with ``fine`` substeps.

    On the stages (x_k, u_k) of the recorded plans ``points``: the largest |F_s - F_fine| per state
    for each s, beside the model error (the plant's model, its exact tires, at ``fine`` substeps,
    against the prediction model's at ``fine``): the accuracy that the substeps buy, next to the
    mismatch that the closed loop sees anyway.
    """
    import copy

    def F(s, model=None, integrator="rk4"):
        c = copy.copy(ctrl)
        c.options = replace(ctrl.options, substeps=s, integrator=integrator)
        c._radau_fns = None  # (built for these options)
        if model is not None:
            c.prediction = model
        return c._dynamics().map(ctrl.options.horizon, "serial")
    pb = ctrl.problem
    fine_pred, fine_plant = F(fine), F(fine, plant)
    out = {"states": list(ctrl.prediction.state_names), "fine_substeps": fine}
    errs = {s: [] for s in substeps}
    rerrs = {s: [] for s in radau}
    radau_F = {s: F(s, integrator="radau") for s in radau}
    model_err = []
    for w, _p in points:
        Xs, Us = pb.split(w)
        X, U = Xs[:-1].T, Us.T
        ref = np.array(fine_pred(X, U))
        for s in substeps:
            errs[s].append(np.max(np.abs(np.array(F(s)(X, U)) - ref), axis=1))
        for s in radau:
            rerrs[s].append(np.max(np.abs(np.array(radau_F[s](X, U)) - ref), axis=1))
        model_err.append(np.max(np.abs(np.array(fine_plant(X, U)) - ref), axis=1))
    for s, v in errs.items():
        out[f"rk4_{s}_max_error"] = np.max(v, axis=0).tolist()
    for s, v in rerrs.items():
        out[f"radau_{s}_max_error"] = np.max(v, axis=0).tolist()
    out["model_error_max"] = np.max(model_err, axis=0).tolist()
    return out


def goal(args) -> None:
    """The speed goal of issue 16: ``daqp-condensed`` (4 and fewer substeps) against the old path, one process.

    ``--goal``: on eight-tracking the old path is ``rti_v1`` (the first `NMPCTracking`, from git) and the
    current default ``rti_osqp``; on agile-eight (`NMPCPathFollowing`) the current OSQP path.  The
    variants run alternately ``--repeats`` times; per repeat the CPU-median ratios of the RTI step
    (``rti_step``: QP data + QP) against the old path.  Then a paired replay of the same points.
    """
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from singletrack.mpc.nmpc import NMPCPathFollowing
    path = args.scenario != "eight-tracking"
    cls = NMPCPathFollowing if path else NMPCTracking
    variants = {"rti_osqp": NMPCOptions(mode="rti", qpsol="osqp"),
                "rti_daqp": NMPCOptions(mode="rti", qpsol="daqp-condensed")}
    for ss in args.substeps:
        variants[f"rti_daqp_ss{ss}"] = NMPCOptions(mode="rti", qpsol="daqp-condensed", substeps=ss)
    for ss in args.radau:  # Radau IIA (2 stages, 1 Newton iteration) with ss steps per interval
        variants[f"rti_daqp_radau{ss}"] = NMPCOptions(mode="rti", qpsol="daqp-condensed", integrator="radau",
                                                      substeps=ss)
    for n in args.skip:  # e.g. rti_daqp on agile-eight: the path follower's proxqp backup hangs there
        variants.pop(n, None)
    classes = {n: cls for n in variants}
    base = "rti_osqp"
    if not path:
        from nmpc_thin import old_module
        variants = {"rti_v1": NMPCOptions(mode="rti", qpsol="osqp"), **variants}
        classes["rti_v1"] = old_module(args.v1_commit).NMPCTracking
        base = "rti_v1"
    reps, last = [], {}
    for rep in range(args.repeats):
        runs = {n: run(args.scenario, o, args.rti_time, classes[n], progress=f"repeat {rep} {n}")
                for n, o in variants.items()}
        for n, r in runs.items():
            print(f"repeat {rep} " + _line(n, r))
        reps.append({n: {k: v for k, v in r.items() if not k.startswith("_")} for n, r in runs.items()})
        for n in runs:
            reps[-1][n][f"cpu_step_over_{base}"] = runs[n]["cpu_median_step_s"] / runs[base]["cpu_median_step_s"]
        print(f"repeat {rep} cpu median step / {base}'s: " + ", ".join(
            f"{n} {reps[-1][n][f'cpu_step_over_{base}']:.3f}" for n in runs))
        last = runs
    same = {n: last[n]["_problem"] for n in variants if n != "rti_v1"}
    for pb in same.values():
        if "rti_step" in pb.__dict__:
            del pb.rti_step
    points = last["rti_osqp"]["_points"]
    pair = paired(same, points[:: max(1, len(points) // 100)])
    for n, r in pair.items():
        print(f"paired {n:17s} step cpu {1e3 * r['step_cpu_median_s']:7.3f} ms  qp_data cpu "
              f"{1e3 * r['qp_data_cpu_median_s']:6.3f} ms  qp cpu {1e3 * r['qp_cpu_median_s']:6.3f} ms  "
              f"max |plan - rti_osqp's| {r['max_plan_difference']:.1e}" + "".join(
                  f"  {k.split('_over_this_')[1]} {v:.2f}x" for k, v in r.items() if "_over_this_" in k))
    ratios = {n: r["step_cpu_median_s"] / pair["rti_osqp"]["step_cpu_median_s"] for n, r in pair.items()}
    print("paired step cpu median / rti_osqp's (same QPs; <= 0.5 is the goal on agile-eight): "
          + ", ".join(f"{n} {v:.3f}" for n, v in ratios.items()))
    closed = {n: [rep[n][f"cpu_step_over_{base}"] for rep in reps] for n in variants}
    print(f"closed-loop cpu median step / {base}'s per repeat: "
          + "; ".join(f"{n} " + ", ".join(f"{v:.3f}" for v in vs) for n, vs in closed.items()))
    out = {"scenario": args.scenario, "base": base, "repeats": reps, "paired": pair,
           "paired_step_cpu_over_rti_osqp": ratios, "closed_loop_cpu_step_over_base": closed,
           "load_average": list(__import__("os").getloadavg()),
           "machine": "2 cores shared with other jobs; process CPU time; OPENBLAS_NUM_THREADS="
                      + str(__import__("os").environ.get("OPENBLAS_NUM_THREADS"))}
    if not path:  # (the path follower's prediction has states the plant has not)
        spec = scenarios.SCENARIOS[args.scenario]
        out["discretization"] = discretization_errors(last["rti_osqp"]["_ctrl"], motorcycle(tire=spec.tire),
                                                      points[:: max(1, len(points) // 20)])
        for k, v in out["discretization"].items():
            if k.endswith("error") or k.endswith("error_max"):
                print(f"{k:22s} " + " ".join(f"{n}={e:.1e}" for n, e in zip(out["discretization"]["states"], v)))
    print("load average", out["load_average"])
    save_json(out, Path(__file__).resolve().parent / "results" / f"nmpc_goal_{args.scenario}.json")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="eight-tracking", choices=sorted(scenarios.SCENARIOS))
    ap.add_argument("--rti-time", type=float, default=6.0)
    ap.add_argument("--nlp-time", type=float, default=0.2)
    ap.add_argument("--quick", action="store_true", help="only the OSQP and HPIPM RTI variants (no VM, monolithic, Ipopt)")
    ap.add_argument("--repeats", type=int, default=2, help="alternating v1 / current closed loops")
    ap.add_argument("--v1-commit", default="89e5a33", help="git commit of the first NMPCTracking")
    ap.add_argument("--goal", action="store_true", help="only the speed goal's variants (old path, OSQP, DAQP)")
    ap.add_argument("--substeps", type=int, nargs="*", default=[2], help="--goal: DAQP also with these RK4 substeps")
    ap.add_argument("--skip", nargs="*", default=[], help="--goal: leave these variants out (e.g. rti_daqp)")
    ap.add_argument("--radau", type=int, nargs="*", default=[2],
                    help="--goal: DAQP also with Radau IIA (2 stages) of these steps per interval")
    args = ap.parse_args()
    if args.goal:
        goal(args)
        return
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from nmpc_thin import old_module
    v1 = old_module(args.v1_commit).NMPCTracking
    variants = {"rti_osqp": NMPCOptions(mode="rti", qpsol="osqp"),
                "rti_v1": NMPCOptions(mode="rti", qpsol="osqp"),
                "rti_threads": NMPCOptions(mode="rti", qpsol="osqp", threads=2),
                "rti_hpipm": NMPCOptions(mode="rti", qpsol="hpipm"),
                "rti_condensed": NMPCOptions(mode="rti", qpsol="qpoases-condensed")}
    if not args.quick:
        variants.update({"rti_structured_vm": NMPCOptions(mode="rti", qpsol="osqp", codegen=False),
                         "rti_monolithic": NMPCOptions(mode="rti", qpsol="osqp", qp_data="monolithic")})
    runs = {n: run(args.scenario, o, args.rti_time, v1 if n == "rti_v1" else NMPCTracking) for n, o in variants.items()}
    repeats = []  # alternating closed loops: current / v1 CPU and wall medians per repeat
    for _ in range(max(args.repeats - 1, 0)):
        a = run(args.scenario, variants["rti_v1"], args.rti_time, v1)
        b = run(args.scenario, variants["rti_osqp"], args.rti_time)
        repeats.append({q: b[f"{c}median_step_s"] / a[f"{c}median_step_s"] for c, q in (("cpu_", "cpu"), ("", "wall"))})
    repeats.insert(0, {q: runs["rti_osqp"][f"{c}median_step_s"] / runs["rti_v1"][f"{c}median_step_s"]
                       for c, q in (("cpu_", "cpu"), ("", "wall"))})
    if not args.quick:
        runs["full_ipopt"] = run(args.scenario, NMPCOptions(mode="nlp", solver="ipopt"), args.nlp_time)
    for name, r in runs.items():
        print(_line(name, r))
    problems = {n: runs[n].pop("_problem") for n in variants}
    points = runs["rti_osqp"]["_points"]
    own_points = {n: runs[n]["_points"] for n in ("rti_osqp", "rti_v1")}
    for r in runs.values():
        r.pop("_points", None)
        r.pop("_problem", None)
        r.pop("_ctrl", None)
    for pb in problems.values():  # the closed-loop timing wrapper off
        del pb.rti_step  # the instance attribute: the class method again
    same_layout = {n: pb for n, pb in problems.items() if n != "rti_v1"}
    pair = paired(same_layout, points[:: max(1, len(points) // 100)])
    n_own = min(len(v) for v in own_points.values())
    pair_v1 = paired({n: problems[n] for n in ("rti_v1", "rti_osqp")},
                     {n: v[:n_own:max(1, n_own // 100)] for n, v in own_points.items()})
    for n, r in pair_v1.items():
        print(f"paired (own points) {n:10s} step cpu {1e3 * r['step_cpu_median_s']:6.2f} ms  qp_data cpu "
              f"{1e3 * r['qp_data_cpu_median_s']:6.2f} ms  qp cpu {1e3 * r['qp_cpu_median_s']:6.2f} ms  "
              f"max |plan - rti_v1's| {r['max_plan_difference']:.1e}" + "".join(
                  f"  {k.split('_over_this_')[1]} {v:.2f}x" for k, v in r.items() if "_over_this_" in k))
    print("current / v1 closed-loop median step per repeat: " + "; ".join(
        f"cpu {r['cpu']:.3f}, wall {r['wall']:.3f}" for r in repeats))
    for n, r in pair.items():
        print(f"paired {n:17s} step wall {1e3 * r['step_median_s']:7.2f} ms (max {1e3 * r['step_max_s']:6.2f})  "
              f"cpu {1e3 * r['step_cpu_median_s']:7.2f} ms (max {1e3 * r['step_cpu_max_s']:6.2f})  "
              f"qp_data cpu {1e3 * r['qp_data_cpu_median_s']:6.2f} ms  qp cpu {1e3 * r['qp_cpu_median_s']:6.2f} ms  "
              f"max |plan - rti_osqp's| {r['max_plan_difference']:.1e}" + "".join(
                  f"  {k.split('_over_this_')[1]} {v:.2f}x" for k, v in r.items() if "_over_this_" in k))
    conv = converged_plans({n: problems[n] for n in ("rti_osqp", "rti_hpipm", "rti_condensed")}, points[:: max(1, len(points) // 10)])
    for n, c in conv.items():
        print(f"converged RTI plans, max |{n} - rti_osqp|: " + ", ".join(f"{k} {v:.1e}" for k, v in c.items()))
    rti, hp = runs["rti_osqp"], runs["rti_hpipm"]
    out = {"scenario": args.scenario, "control_period_s": CONTROL_PERIOD,
           "machine": "2 cores shared with other jobs; wall times include waiting for a core",
           "rti_median_step_s": rti["median_step_s"], "rti_p95_step_s": rti["p95_step_s"],
           "rti_max_step_s": rti["max_step_s"], "rti_cpu_median_step_s": rti["cpu_median_step_s"],
           "rti_cpu_p95_step_s": rti["cpu_p95_step_s"], "rti_cpu_max_step_s": rti["cpu_max_step_s"],
           "hpipm_over_osqp_closed_loop": {q: hp[f"{c}{q}_step_s"] / rti[f"{c}{q}_step_s"]
                                           for c in ("", "cpu_") for q in ("median", "max")},
           "converged_plans_hpipm_vs_osqp": conv, "paired": pair, "paired_v1_own_points": pair_v1,
           "current_over_v1_median_step_per_repeat": repeats, "runs": runs,
           "acados_issue16": ACADOS_ISSUE16, "osqp_issue16": OSQP_ISSUE16,
           "cross_run_acados_over_ours_wall": {n: ACADOS_ISSUE16["wall_median_s"] / runs[n]["median_step_s"]
                                               for n in variants},
           "cross_run_acados_over_ours_cpu": {n: ACADOS_ISSUE16["cpu_median_s"] / runs[n]["cpu_median_step_s"]
                                              for n in variants}}
    print("hpipm / osqp closed-loop step: " + ", ".join(f"{k} {v:.2f}" for k, v in out["hpipm_over_osqp_closed_loop"].items()))
    print("cross-run (acados median from issue 16, another run) / ours: wall " + ", ".join(
        f"{n} {v:.2f}" for n, v in out["cross_run_acados_over_ours_wall"].items()) + "; cpu " + ", ".join(
        f"{n} {v:.2f}" for n, v in out["cross_run_acados_over_ours_cpu"].items()))
    if "rti_monolithic" in runs:
        mono = runs["rti_monolithic"]
        out["monolithic_over_rti"] = {f"{c}{q}": mono[f"{c}{q}_step_s"] / rti[f"{c}{q}_step_s"]
                                      for c in ("", "cpu_") for q in ("median", "p95", "max")}
    if "full_ipopt" in runs:
        out["full_median_step_s"] = runs["full_ipopt"]["median_step_s"]
        out["full_over_rti_median"] = runs["full_ipopt"]["median_step_s"] / rti["median_step_s"]
    save_json(out, Path(__file__).resolve().parent / "results" / ("nmpc_quick.json" if args.quick else "nmpc.json"))


if __name__ == "__main__":
    main()
