"""One run of the comparison: build the controller of a (scenario, controller, case) triple, simulate it
under the shared plant, noise, start and actuator limits, and measure it.

Also the two guards of a run: the solvers' C-level output goes to a log file
instead of the terminal (`native_output_to`), and a wall-clock budget stops a
run that takes too long (`stop_rule`, `CompareOptions.max_run_wall_s`).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import xarray as xr

from singletrack.analysis.compare.cases import (
    ACTUATOR_LIMITS,
    KNOWN_CONTROLLERS,
    NMPC_CONTROLLERS,
    NOMINAL,
    CompareOptions,
    RobustnessCase,
    nmpc_is_path_following,
    nominal_t_final,
    prediction_tire,
    tire_set_motorcycle,
)
from singletrack.analysis.compare.metrics import (
    WALL_BUDGET_REASON,
    input_rate_rms,
    normal_load_stats,
    run_success,
    solver_stats,
)
from singletrack.analysis.metrics import METRIC_KEYS, scenario_metrics
from singletrack.analysis.scenarios import SCENARIOS, scenario_initial_state, scenario_reference
from singletrack.errors import ConfigError
from singletrack.models import IntegratorOptions, Model
from singletrack.mpc import (
    EICTracking,
    FilteredController,
    MeasurementNoise,
    ModelStateFilter,
    NMPCPathFollowing,
    NMPCTracking,
    StateFilterOptions,
    VelocityFieldOptions,
    VelocityFieldPathFollowing,
    simulate,
)
from singletrack.mpc.nmpc.multistage import MultiStageNMPC
from singletrack.mpc.simulation import roll_limit

__all__ = ["RunResult", "LOG_LINES_PER_RUN", "native_output_to", "stop_rule", "run_case"]


@dataclass(frozen=True)
class RunResult:
    """One closed-loop run of the comparison.

    Attributes
    ----------
    scenario, controller : str
    case : RobustnessCase
    metrics : dict
        `METRIC_KEYS` plus the comparison's keys (`run_case`).
    dataset : xarray.Dataset or None
        The `simulate` result (None when the run raised before simulating).
    """

    scenario: str
    controller: str
    case: RobustnessCase
    metrics: dict
    dataset: xr.Dataset | None


# --------------------------------------------------------------------------- guards of a run
#: Lines of solver output kept per run in ``solver_output.log`` (a failing QP dumps whole matrices).
LOG_LINES_PER_RUN = 200


@contextlib.contextmanager
def native_output_to(log: Path | None, label: str = "") -> Iterator[None]:
    """Send file descriptors 1 and 2 (C-level solver prints, e.g. OSQP/CasADi dumps) to ``log``.

    The QP solvers print whole matrices to the process's stdout/stderr when a
    step fails; a falling NMPC would flood the terminal.  The output goes to a
    temporary file; its first `LOG_LINES_PER_RUN` lines and its line count are
    appended to ``log`` under the heading ``label``.  ``None``: no redirection.
    """
    if log is None:
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile() as tmp:
        try:
            os.dup2(tmp.fileno(), 1)
            os.dup2(tmp.fileno(), 2)
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            tmp.seek(0)
            head, n = [], 0
            for line in tmp:
                if n < LOG_LINES_PER_RUN:
                    head.append(line)
                n += 1
            if n:
                with open(log, "ab") as fh:
                    fh.write(f"==== {label}: {n} lines of solver output".encode()
                             + (f", first {LOG_LINES_PER_RUN} kept\n" if n > LOG_LINES_PER_RUN else "\n").encode())
                    fh.writelines(head)


def stop_rule(plant: Model, options: CompareOptions) -> Callable[[float, np.ndarray], str | None]:
    """The fall detector, plus the wall-clock budget of `CompareOptions.max_run_wall_s` when set.

    The budget starts at the rule's first call (the initial state, after the
    controller's reset); past it the rule returns ``"wall-time budget exceeded (B s)"``.
    """
    fall = roll_limit(plant, options.fall_roll_deg)
    budget = options.max_run_wall_s
    if budget is None:
        return fall
    deadline: list[float] = []  # set at the first call

    def rule(t: float, x: np.ndarray) -> str | None:
        reason = fall(t, x)
        if reason:
            return reason
        if not deadline:
            deadline.append(time.perf_counter() + budget)
            return None
        return f"{WALL_BUDGET_REASON} ({budget:g} s)" if time.perf_counter() > deadline[0] else None

    return rule


# --------------------------------------------------------------------------- one run
def _make_controller(kind: str, scenario: str, plant: Model, reference, options: CompareOptions):
    """The controller ``kind`` of ``scenario`` (package docstring, "Which controller does what")."""
    spec = SCENARIOS[scenario]
    if kind in NMPC_CONTROLLERS:
        prediction = tire_set_motorcycle(prediction_tire(spec.tire), options)
        if nmpc_is_path_following(scenario, options):
            ctrl = NMPCPathFollowing(prediction, reference, options.nmpc)
        else:
            ctrl = NMPCTracking(prediction, reference, options.nmpc)
        if kind == "nmpc-multistage":  # the same NMPC over the default scenario tree (h_b, m, tires +-20 %)
            ctrl = MultiStageNMPC(ctrl)
        if options.nmpc_filter:
            ctrl = FilteredController(ctrl, ModelStateFilter(
                prediction, MeasurementNoise.dissertation(prediction).as_dict(),
                StateFilterOptions(period=options.control_period)))  # nominal parameters, like the NMPC
        return ctrl
    if kind == "eic":
        return EICTracking(plant, reference)
    if kind == "velocity-field":
        extra = dict(feedforward_acceleration=True, error_length=10.0, h=3.0) \
            if options.vf_variant == "augmented" else {}
        return VelocityFieldPathFollowing(plant, reference,
                                          VelocityFieldOptions(beta_1=spec.beta_1, beta_2=spec.beta_2, **extra))
    raise ConfigError(f"controller {kind!r}; accepted: {', '.join(KNOWN_CONTROLLERS)}")


def _controller_options(o: CompareOptions) -> CompareOptions:
    """``o`` without the fields that only shape a run (its length, budget, saving, success rule): the cache key."""
    return replace(o, t_final=None, robustness_t_final=None, max_run_wall_s=None, save_datasets=False,
                   fall_roll_deg=1.0, error_limit_m=1.0)


def _cached(solvers, key, build):
    """``(object, reused)`` from ``solvers`` (see `run_case`), or a fresh ``build()`` without one."""
    if solvers is None:
        return build(), False
    return solvers.get(key, build)


def run_case(scenario: str, controller: str, case: RobustnessCase = NOMINAL, *, seed: int = 0,
             options: CompareOptions | None = None, t_final: float | None = None,
             native_log: Path | None = None, solvers=None) -> RunResult:
    """Run one controller on one scenario under one robustness case.

    Parameters
    ----------
    scenario : str
        One of `COMPARE_SCENARIOS` (any key of `SCENARIOS` works).
    controller : {"nmpc", "eic", "velocity-field", "nmpc-multistage"}
    case : RobustnessCase
        Plant perturbation, delay and noise scale (`NOMINAL` by default).
    seed : int
        Noise seed.
    options : CompareOptions, optional
    t_final : float, optional
        Simulated time, s; default ``options.t_final`` or the scenario's.
    native_log : path, optional
        File receiving the solvers' C-level prints during the run.
    solvers : object, optional
        A cache with ``get(key, build) -> (object, reused)`` (e.g.
        `singletrack.analysis.campaign.solvers.SolverCache`): the plant model, the reference and
        the controller are taken from it, keyed by (scenario, controller, the options that shape
        the controller), and built on a miss; `simulate` resets a reused controller.  None (default):
        built for this run alone.

    Returns
    -------
    RunResult
        ``metrics`` holds `METRIC_KEYS` and ``termination``, ``termination_detail``,
        ``t_end_s``, ``success``, ``success_reason``, ``input_rate_rms``,
        ``step_time_median_s``, ``step_time_max_s``, ``clip_count``, ``build_time_s``
        and, for NMPC, ``solve_time_median_s``, ``solve_time_p95_s``,
        ``solve_time_max_s``, ``fallbacks``; ``controller_reused`` (a cached controller).  A controller that raises is a
        failed run (``termination = "exception"``), not an exception.
    """
    if scenario not in SCENARIOS:
        raise ConfigError(f"unknown scenario {scenario!r}; accepted: {', '.join(SCENARIOS)}")
    if controller not in KNOWN_CONTROLLERS:
        raise ConfigError(f"controller {controller!r}; accepted: {', '.join(KNOWN_CONTROLLERS)}")
    o = options or CompareOptions()
    spec = replace(SCENARIOS[scenario], v0=None)  # start on the reference at its speed (package docstring)
    T = float(t_final) if t_final is not None else nominal_t_final(scenario, o)
    plant, reference = _cached(solvers, ("plant-reference", scenario, o.tire_set),
                               lambda: (tire_set_motorcycle(spec.tire, o), scenario_reference(scenario)))[0]
    x0 = scenario_initial_state(plant, reference, spec)
    noise = MeasurementNoise.dissertation(plant).scaled(case.noise_scale)
    p = case.plant_parameters(plant)
    base = {"scenario": scenario, "controller": controller, "case": case.name, "seed": seed,
            "t_final_s": T, "measurement_delay_s": case.measurement_delay, "noise_scale": case.noise_scale}
    ds = None
    ckey = ("controller", scenario, controller, _controller_options(o))
    t0 = time.perf_counter()
    try:
        with native_output_to(native_log, f"{scenario} {controller} {case.name}"):
            ctrl, reused = _cached(solvers, ckey, lambda: _make_controller(controller, scenario, plant, reference, o))
            build = time.perf_counter() - t0
            t1 = time.perf_counter()
            ds = simulate(plant, ctrl, x0, T, o.dt, control_period=o.control_period, noise=noise, seed=seed, p=p,
                          actuator_limits=ACTUATOR_LIMITS,
                          integrator=IntegratorOptions("rk4", substeps=o.substeps),
                          stop_when=stop_rule(plant, o), measurement_delay=case.measurement_delay)
            ds.attrs["wall_time"] = time.perf_counter() - t1
    except Exception as exc:  # a controller bug or solver crash is a failed run; the comparison goes on
        if solvers is not None:  # a controller that raised mid-run is not reused
            solvers.discard(ckey)
        m = {k: None for k in METRIC_KEYS}
        m.update(base, termination="exception", termination_detail=f"{type(exc).__name__}: {exc}"[:300],
                 t_end_s=0.0, wall_time_s=time.perf_counter() - t0, build_time_s=None, controller_reused=None,
                 input_rate_rms=None,
                 clip_count=None, step_time_median_s=None, step_time_max_s=None)
        if controller in NMPC_CONTROLLERS:
            m.update(solve_time_median_s=None, solve_time_p95_s=None, solve_time_max_s=None, fallbacks=None)
        m["success"], m["success_reason"] = False, f"exception: {type(exc).__name__}"
        return RunResult(scenario, controller, case, m, None)
    ds.attrs.update(scenario=scenario, compare_controller=controller, compare_case=case.name)
    if ds.sizes["control_time"] == 0:  # stopped at t0 (x0 already past a limit): nothing to measure
        m = {k: None for k in METRIC_KEYS}
        m["wall_time_s"] = float(ds.attrs["wall_time"])
    else:
        m = scenario_metrics(ds, getattr(reference, "period", None))
    m.update(base)
    m.update(termination=str(ds.attrs["termination"]), termination_detail=str(ds.attrs.get("termination_detail", "")),
             t_end_s=float(ds["time"].values[-1]), build_time_s=build, controller_reused=reused,
             input_rate_rms=input_rate_rms(ds),
             clip_count=int(sum(int(ds[f"clipped_{n}"].values.sum()) for n in ACTUATOR_LIMITS.names)))
    m.update(solver_stats(ds, controller))
    m.update(normal_load_stats(ds))
    m["success"], m["success_reason"] = run_success(m, o.error_limit_m, o.fall_roll_deg)
    return RunResult(scenario, controller, case, m, ds)
