"""The comparison as a study: every controller on a scenario, nominal and under the robustness set,
collected into a `ScenarioComparison` and written as ``report.md``, figures and ``comparison.json``."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from singletrack._validate import integer
from singletrack.analysis.compare.cases import (
    ACTUATOR_LIMITS,
    COMPARE_SCENARIOS,
    CONTROLLERS,
    KNOWN_CONTROLLERS,
    NOMINAL,
    QUICK_ROBUSTNESS_CASES,
    QUICK_SCENARIO,
    ROBUSTNESS_CASES,
    CompareOptions,
    RobustnessCase,
    nmpc_is_path_following,
    nominal_t_final,
    prediction_tire,
    quick_options,
    robustness_t_final,
)
from singletrack.analysis.compare.runner import RunResult, run_case
from singletrack.analysis.scenarios import SCENARIOS
from singletrack.errors import ConfigError

__all__ = ["Progress", "ScenarioComparison", "compare_scenario", "run_compare"]

#: Receives one line per finished run.
Progress = Callable[[str], None]


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class ScenarioComparison:
    """All runs of one scenario.

    Attributes
    ----------
    scenario : str
    nominal : dict
        Controller name -> nominal `RunResult`.
    robustness : dict
        Controller name -> {case name -> `RunResult` (dataset dropped)}.
    cases : tuple of RobustnessCase
    options : CompareOptions
    seed : int
    quick : bool
    wall_time_s : float
    """

    scenario: str
    nominal: dict
    robustness: dict
    cases: tuple
    options: CompareOptions
    seed: int
    quick: bool
    wall_time_s: float

    def success_rate(self, controller: str) -> float | None:
        """Fraction of robustness cases passed by ``controller`` (None without a robustness set)."""
        runs = self.robustness.get(controller, {})
        if not runs:
            return None
        return sum(bool(r.metrics["success"]) for r in runs.values()) / len(runs)

    def to_json(self) -> dict:
        """The ``comparison.json`` map: controller name -> metrics (+ robustness), and ``meta``."""
        out: dict = {}
        for name, run in self.nominal.items():
            entry = dict(run.metrics)
            rob = self.robustness.get(name, {})
            entry["robustness_success_rate"] = self.success_rate(name)
            entry["robustness"] = {c: {k: r.metrics.get(k) for k in (
                "success", "success_reason", "termination", "t_end_s", "rms_position_error_m",
                "max_position_error_m", "max_roll_deg", "lap_time_s")} for c, r in rob.items()}
            out[name] = entry
        o = self.options
        out["meta"] = {
            "scenario": self.scenario, "quick": self.quick, "seed": self.seed,
            "plant_tire": SCENARIOS[self.scenario].tire,
            "tire_set": o.tire_set,
            "nmpc_prediction_tire": prediction_tire(SCENARIOS[self.scenario].tire),
            "nmpc_controller": ("NMPCPathFollowing" if nmpc_is_path_following(self.scenario, o)
                                else "NMPCTracking"),
            "dt_s": o.dt, "control_period_s": o.control_period, "rk4_substeps": o.substeps,
            "actuator_limits": {k: list(v) for k, v in ACTUATOR_LIMITS.as_dict().items()},
            "noise": "§2.6.3 (MeasurementNoise.dissertation)", "vf_variant": o.vf_variant,
            "nmpc_options": {"mode": o.nmpc.mode, "horizon": o.nmpc.horizon, "dt": o.nmpc.dt,
                             "solver": o.nmpc.solver, "qpsol": o.nmpc.qpsol, "hessian": o.nmpc.resolved_hessian},
            "t_final_s": nominal_t_final(self.scenario, o),
            "robustness_t_final_s": robustness_t_final(self.scenario, o) if self.cases else None,
            "fall_roll_deg": o.fall_roll_deg, "error_limit_m": o.error_limit_m,
            "robustness_cases": {c.name: c.describe() for c in self.cases},
            "robustness_success_rates": {n: self.success_rate(n) for n in self.nominal},
            "wall_time_s": self.wall_time_s,
        }
        return out


def _line(i: int, n: int, r: RunResult) -> str:
    m = r.metrics
    err = m.get("rms_position_error_m")
    mx = m.get("max_position_error_m")
    errs = f"rms {err:.3f} m, max {mx:.3f} m" if err is not None else "no data"
    return (f"[{i}/{n}] {r.scenario} {r.controller:14s} {r.case.name:11s} {m['success_reason']:16s} "
            f"t_end {m['t_end_s']:6.2f} s, {errs} ({m['wall_time_s']:.1f} s wall)")


def _jobs(scenario: str, controllers: Sequence[str], cases: Sequence[RobustnessCase], o: CompareOptions) -> list:
    """The runs of one scenario in the serial order: nominal per controller, then each case x controller.

    Each is ``(controller, case, t_final, nominal)``; ``t_final`` None is the nominal time.
    """
    T_rob = robustness_t_final(scenario, o) if cases else None
    return ([(c, NOMINAL, None, True) for c in controllers]
            + [(c, case, T_rob, False) for case in cases for c in controllers])


def compare_scenario(scenario: str, *, controllers: Sequence[str] = CONTROLLERS, cases: Sequence[RobustnessCase] = (),
                     seed: int = 0, options: CompareOptions | None = None, quick: bool = False,
                     progress: Progress | None = None, native_log: Path | None = None,
                     counter: list | None = None, done: dict | None = None) -> ScenarioComparison:
    """Nominal runs of ``controllers`` on ``scenario``, then every robustness case (see `run_case`).

    ``counter`` is ``[done, total]`` for the progress lines (shared across scenarios).  ``done``
    maps ``(controller, case name, nominal)`` to a `RunResult` run elsewhere (`run_compare` with
    ``workers``): those runs are taken as they are, the others run here, in order.
    """
    o = options or CompareOptions()
    counter = counter if counter is not None else [0, len(controllers) * (1 + len(cases))]
    t0 = time.perf_counter()
    nominal, robust = {}, {c: {} for c in controllers} if cases else {}

    def note(r: RunResult) -> None:
        counter[0] += 1
        if progress is not None:
            progress(_line(counter[0], counter[1], r))

    for c, case, T, is_nominal in _jobs(scenario, controllers, cases, o):
        r = (done or {}).get((c, case.name, is_nominal))
        if r is None:
            r = run_case(scenario, c, case, seed=seed, options=o, t_final=T, native_log=native_log)
            note(r)
        if is_nominal:
            nominal[c] = r
        else:
            robust[c][case.name] = replace(r, dataset=None)
    return ScenarioComparison(scenario, nominal, robust, tuple(cases), o, seed, quick, time.perf_counter() - t0)


def _run_on_engine(names, controllers, cases, seed: int, o: CompareOptions, out: Path, workers, scheduler,
                   log: Path, progress: Progress | None, counter: list) -> dict:
    """Every run of every scenario on the campaign engine; ``{scenario: done}`` for `compare_scenario`."""
    from singletrack.analysis.campaign.compare_runs import CompareJob, run_compare_jobs

    jobs = [CompareJob(name, c, case, T, is_nominal)
            for name in names for c, case, T, is_nominal in _jobs(name, controllers, cases, o)]

    def note(r: RunResult) -> None:
        counter[0] += 1
        if progress is not None:
            progress(_line(counter[0], counter[1], r))

    results = run_compare_jobs(jobs, seed=seed, options=o, out=out, workers=workers, scheduler=scheduler,
                               native_log=log, on_result=note)
    done: dict = {name: {} for name in names}
    for j in jobs:
        done[j.scenario][(j.controller, j.case.name, j.keep_dataset)] = results[j.case_id]
    return done


def run_compare(scenario: str = "all", out: str | os.PathLike = "results/compare", quick: bool = False,
                seed: int = 0, controllers: Sequence[str] = CONTROLLERS, robustness: bool = True,
                progress: Progress | None = _stderr, options: CompareOptions | None = None,
                workers: int | None = None, scheduler: str | None = None) -> dict:
    """Run the comparison and write ``report.md``, its figures, ``comparison.json`` and the interactive
    ``report.html`` (`singletrack.analysis.campaign.report.compare_report`) into ``out``.

    Parameters
    ----------
    scenario : str
        One of `COMPARE_SCENARIOS`, or ``"all"`` (each into ``out/<scenario>/``,
        with a summary ``out/report.md`` and ``out/comparison.json`` mapping
        scenario -> that scenario's map).  With ``quick`` and ``"all"``, only
        ``eight-tracking`` runs (written directly into ``out``).
    out : path
        Output folder (created).
    quick : bool
        Demo size: `QUICK_T_FINAL` s per run, `QUICK_ROBUSTNESS_CASES`, and the NMPC horizon
        `QUICK_NMPC_HORIZON` unless ``options`` is given (`quick_options`).
    seed : int
        Noise seed of every run.
    controllers : sequence of {"nmpc", "eic", "velocity-field", "nmpc-multistage"}
    robustness : bool
        Run the robustness set.
    progress : callable(str), optional
        Receives one line per finished run (default: printed to stderr); None: silent.
    options : CompareOptions, optional
        Overrides; with ``quick`` its ``t_final`` defaults to `QUICK_T_FINAL`.
    workers : int, optional
        None or 1 (default): every run in this process, one after another.  >= 2: the runs go to a
        dask `LocalCluster` of that many single-thread worker processes through the campaign
        engine (`singletrack.analysis.campaign.compare_runs`; store in ``out/campaign/``), with
        the same results run for run (each run builds its own controllers, as the serial loop does).
    scheduler : str, optional
        Address of a running dask scheduler to run on instead (any ``workers``).

    Returns
    -------
    dict
        The ``comparison.json`` content (per scenario for ``"all"``).
    """
    # the report sits above the study (it draws a ScenarioComparison): imported here, not at the top
    from singletrack.analysis.campaign.report import compare_report
    from singletrack.analysis.compare.optimal import OPTIMAL_SCENARIOS, run_optimal_scenario
    from singletrack.analysis.compare_report import write_scenario_report, write_summary_report
    from singletrack.analysis.io import save_json

    if scenario in OPTIMAL_SCENARIOS:  # one controller with an OCP reference (issue 19)
        return run_optimal_scenario(scenario, out, seed=int(seed), progress=progress)
    if scenario != "all" and scenario not in COMPARE_SCENARIOS:
        raise ConfigError(f"scenario {scenario!r}; accepted: {', '.join(COMPARE_SCENARIOS)} or 'all'")
    controllers = tuple(controllers)
    bad = [c for c in controllers if c not in KNOWN_CONTROLLERS]
    if bad or not controllers or len(set(controllers)) != len(controllers):
        raise ConfigError(f"controllers = {controllers!r}; accepted: distinct names among {KNOWN_CONTROLLERS}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed = {seed!r}; accepted: integer >= 0")
    o = quick_options(options) if quick else (options or CompareOptions())
    cases = (QUICK_ROBUSTNESS_CASES if quick else ROBUSTNESS_CASES) if robustness else ()
    names = (QUICK_SCENARIO,) if (scenario == "all" and quick) else (COMPARE_SCENARIOS if scenario == "all"
                                                                       else (scenario,))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "solver_output.log"
    log.write_bytes(b"")
    counter = [0, len(names) * len(controllers) * (1 + len(cases))]
    if workers is not None:
        integer("workers", workers, minimum=1)
    parallel = scheduler is not None or (workers is not None and workers > 1)
    done = _run_on_engine(names, controllers, cases, int(seed), o, out, workers, scheduler, log, progress,
                          counter) if parallel else {}
    results = {}
    for name in names:
        folder = out if len(names) == 1 else out / name
        folder.mkdir(parents=True, exist_ok=True)
        comp = compare_scenario(name, controllers=controllers, cases=cases, seed=int(seed), options=o, quick=quick,
                                progress=progress, native_log=log, counter=counter, done=done.get(name))
        data = comp.to_json()
        write_scenario_report(comp, folder)
        compare_report(comp, folder)
        save_json(data, folder / "comparison.json")
        results[name] = (comp, data)
    if len(names) == 1:
        return results[names[0]][1]
    summary = {n: d for n, (_, d) in results.items()}
    save_json(summary, out / "comparison.json")
    write_summary_report([c for c, _ in results.values()], out)
    return summary
