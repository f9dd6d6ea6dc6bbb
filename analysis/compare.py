"""Side-by-side comparison of NMPC, EIC and the velocity field on the Ch.2 eight scenarios (issue 5, part 2).

`run_compare` runs every controller on the same scenario with the same plant,
the same noise, the same start and the same actuator limits, then a
robustness set, and writes ``report.md``, its figures and ``comparison.json``
(`singletrack.analysis.compare_report`).

What is shared by every run of one scenario
-------------------------------------------
* **Plant:** `singletrack.models.motorcycle` with the scenario's exact tire law
  (`SCENARIOS`: piecewise for ``eight-tracking``, coupled (2.61)-(2.62) for
  ``eight-path`` and ``agile-eight``), RK4 with 2 substeps of dt = 5 ms,
  50 Hz sample-and-hold, a fall detector at |phi_b| > 60 deg: the settings of
  `singletrack.analysis.scenarios.run_scenario`.
* **Noise:** the §2.6.3 noise (`MeasurementNoise.dissertation`) on *all three*
  scenarios, seed ``seed`` for every controller (the simulator draws the whole
  sequence up front, so every controller sees the same numbers).
  ``run_scenario`` has no noise on ``eight-tracking`` (Figs 2.10-2.11 have
  none); the comparison adds it so that every scenario is compared under
  the same sensor.
* **Actuator limits:** `ACTUATOR_LIMITS` (steering rate +-1 1/s, front slip
  ratio 0..0.1 (front brakes only, Remark 2.3), rear +-0.1), clipped in the
  simulator for every controller; they are the defaults of `EICLimits` and
  `NMPCLimits`, so no controller is clipped by the plant where it did not
  clip itself.
* **Start:** on the reference at its speed, on its steady turn
  (`scenario_initial_state` with ``v0 = None``).  The text's 0.1 m/s start of
  ``eight-path``/``agile-eight`` is not used: near walking pace no steering
  controller can balance this model (the steering's roll authority changes
  sign at 1.3 m/s, docs/reproduction.md) and every controller falls in the
  first second, which compares nothing.

Which controller does what
--------------------------
* ``nmpc``: on a smooth-tire prediction model (``smooth`` for a piecewise
  plant, ``coupled_smooth`` for a coupled one), with the NMPC's default
  options (real-time iteration, N = 40, dt = 0.05 s; N = 20 with ``quick``):
  `NMPCTracking` of the timed reference on ``eight-tracking``;
  `NMPCPathFollowing` (contouring and lag errors, progress reward, the path
  parameter as a state) on the path scenarios ``eight-path`` and
  ``agile-eight``, where, like the velocity field, it paces itself and its
  error is the distance to the path point ``P(s)`` it paces on
  (``CompareOptions.nmpc_path_following = False``: `NMPCTracking` with tau = t).
* ``eic``: `EICTracking`, the §2.5 baseline, tracking the same timed reference.
* ``velocity-field``: `VelocityFieldPathFollowing` (§2.6.2) on the same curve,
  with ``tau`` in place of ``t`` (self-paced), in the ``"augmented"`` variant
  of ``run_scenario`` (path acceleration fed forward, errors scaled by 10 m,
  h = 3 m/s: as printed it falls on both path scenarios,
  docs/reproduction.md), with the scenario's beta_1, beta_2.  On
  ``eight-tracking`` this is "the velocity field on the same path": it follows
  the "8" but paces itself instead of keeping the trajectory's timing.

The position error of the velocity field (and of the path-following NMPC) is
the distance to the path point it is pacing on, ``X_d(tau)``, while that of
EIC (and of the tracking NMPC) is the distance to ``X_d(t)``: the first is a
path-following error, the second a tracking error; the report says so beside
the table.  The lap time of a tracking controller
is the reference period whenever the run lasted that long (`metrics`).

Robustness set (`ROBUSTNESS_CASES`)
-----------------------------------
Plant mass ``m``, CoG height ``h_b`` and all tire stiffnesses at +-20 % from the
controllers' prediction models (which keep the nominal parameters); a 20 ms
measurement delay; 3x the §2.6.3 noise.  A run *succeeds* (`run_success`) when
it completed without a fall (|phi_b| < 60 deg throughout) and its maximum
position error stayed below 5 m.  The success rate of a controller is the
fraction of robustness cases it passed (the nominal run is reported apart).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import xarray as xr

from singletrack.analysis.metrics import METRIC_KEYS, scenario_metrics
from singletrack.analysis.scenarios import SCENARIOS, scenario_initial_state, scenario_reference
from singletrack.errors import ConfigError
from singletrack.models import IntegratorOptions, motorcycle
from singletrack.models.core import Model
from singletrack.mpc.eic import EICTracking
from singletrack.mpc.filtered import FilteredController, ModelStateFilter, StateFilterOptions
from singletrack.mpc.nmpc import NMPCLimits, NMPCOptions, NMPCPathFollowing, NMPCTracking, NMPCWeights
from singletrack.mpc.simulate import MeasurementNoise, Termination, roll_limit, simulate
from singletrack.mpc.velocity_field import VelocityFieldOptions, VelocityFieldPathFollowing

__all__ = [
    "CONTROLLERS",
    "COMPARE_SCENARIOS",
    "ACTUATOR_LIMITS",
    "TIRE_STIFFNESS_PARAMETERS",
    "RobustnessCase",
    "ROBUSTNESS_CASES",
    "QUICK_ROBUSTNESS_CASES",
    "CompareOptions",
    "RunResult",
    "ScenarioComparison",
    "run_success",
    "input_rate_rms",
    "run_case",
    "nmpc_is_path_following",
    "nominal_t_final",
    "robustness_t_final",
    "compare_scenario",
    "run_compare",
    "quick_options",
]

CONTROLLERS = ("nmpc", "eic", "velocity-field")
COMPARE_SCENARIOS = ("eight-tracking", "eight-path", "agile-eight")

#: Plant-side actuator limits, control name -> (lo, hi): the `EICLimits`/`NMPCLimits` defaults
#: (steering rate 1/s; slip ratios 1; front tire brakes only, Remark 2.3).
ACTUATOR_LIMITS = {"omega_sigma": (-1.0, 1.0), "lambda_fs": (0.0, 0.1), "lambda_rs": (-0.1, 0.1)}

#: Every tire-stiffness parameter a motorcycle model may carry (Table 2.1; coupled law (2.61)-(2.62)).
#: Scaling all of them by one factor scales the piecewise law's k_lambda, k_gamma, k_phi and the
#: coupled law's k_0x, k_0y (its camber ratio k_phi/k_gamma is unchanged).
TIRE_STIFFNESS_PARAMETERS = ("k_lambda", "k_gamma", "k_phi", "k_0x", "k_0y")

#: Alias accepted in `RobustnessCase.parameter_scale` for all of `TIRE_STIFFNESS_PARAMETERS`.
TIRE_ALIAS = "tire_stiffness"

#: Normalization of the inputs in the input-rate metric, as in `metrics` (nominal limits).
INPUT_SCALE = {"omega_sigma": 1.0, "lambda_fs": 0.1, "lambda_rs": 0.1}

Progress = Callable[[str], None]


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------- robustness cases
@dataclass(frozen=True)
class RobustnessCase:
    """One deviation of the simulated world from what the controllers assume.

    Attributes
    ----------
    name : str
        Short identifier (a key of ``comparison.json``).
    parameter_scale : tuple of (str, float)
        Multipliers of plant parameters, by name, or `TIRE_ALIAS` for all tire
        stiffnesses the plant has; the prediction models keep the nominal values.
    measurement_delay : float
        Sensor delay, s (a multiple of the plant step, `simulate`).
    noise_scale : float
        Multiplier of the §2.6.3 noise standard deviations.
    """

    name: str
    parameter_scale: tuple[tuple[str, float], ...] = ()
    measurement_delay: float = 0.0
    noise_scale: float = 1.0

    def __post_init__(self) -> None:
        raw = self.parameter_scale
        items = raw.items() if isinstance(raw, Mapping) else raw
        try:
            pairs = tuple((str(k), float(v)) for k, v in items)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"RobustnessCase.parameter_scale = {raw!r}; accepted: pairs (name, factor)") from exc
        for k, v in pairs:
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"RobustnessCase.parameter_scale[{k!r}] = {v!r}; accepted: finite > 0")
        object.__setattr__(self, "parameter_scale", pairs)
        if not (math.isfinite(self.measurement_delay) and self.measurement_delay >= 0):
            raise ConfigError(f"RobustnessCase.measurement_delay = {self.measurement_delay!r} s; accepted: >= 0")
        if not (math.isfinite(self.noise_scale) and self.noise_scale >= 0):
            raise ConfigError(f"RobustnessCase.noise_scale = {self.noise_scale!r}; accepted: finite >= 0")

    def plant_parameters(self, plant: Model) -> np.ndarray:
        """The plant's parameter vector with this case's multipliers applied, shape (n_p,).

        Raises
        ------
        ConfigError
            A name that is neither a parameter of ``plant`` nor `TIRE_ALIAS`.
        """
        p = np.array(plant.p_default, dtype=float)
        names = list(plant.parameter_names)
        for key, factor in self.parameter_scale:
            targets = [n for n in TIRE_STIFFNESS_PARAMETERS if n in names] if key == TIRE_ALIAS else [key]
            for n in targets:
                if n not in names:
                    raise ConfigError(f"RobustnessCase {self.name!r}: unknown plant parameter {n!r}; "
                                      f"accepted: {names} or {TIRE_ALIAS!r}")
                p[names.index(n)] *= factor
        return p

    def describe(self) -> str:
        """One line for the report."""
        parts = [f"{'tire stiffnesses' if k == TIRE_ALIAS else k} x{v:g}" for k, v in self.parameter_scale]
        if self.measurement_delay:
            parts.append(f"measurement delay {1e3 * self.measurement_delay:g} ms")
        if self.noise_scale != 1.0:
            parts.append(f"noise x{self.noise_scale:g}")
        return ", ".join(parts) or "nominal"


NOMINAL = RobustnessCase("nominal")

ROBUSTNESS_CASES = (
    RobustnessCase("mass+20%", (("m", 1.2),)),
    RobustnessCase("mass-20%", (("m", 0.8),)),
    RobustnessCase("h_b+20%", (("h_b", 1.2),)),
    RobustnessCase("h_b-20%", (("h_b", 0.8),)),
    RobustnessCase("tires+20%", ((TIRE_ALIAS, 1.2),)),
    RobustnessCase("tires-20%", ((TIRE_ALIAS, 0.8),)),
    RobustnessCase("delay-20ms", measurement_delay=0.02),
    RobustnessCase("noise-x3", noise_scale=3.0),
)

#: The reduced set of ``quick=True``: a higher CoG, softer tires, the delay and the noise.
QUICK_ROBUSTNESS_CASES = tuple(c for c in ROBUSTNESS_CASES
                               if c.name in ("h_b+20%", "tires-20%", "delay-20ms", "noise-x3"))


# --------------------------------------------------------------------------- options
#: Input-rate weights of the compared NMPC (steering rate, front and rear slip ratio): the slip-ratio
#: rates 10x the NMPC's default.  With the default, the NMPC answered each noisy sample with slip-ratio
#: jumps (0 -> 0.057 front, -0.025 -> -0.086 rear in 20 ms) that lifted a wheel under 3x noise; with
#: these, every eight-tracking robustness case passes on seeds 0-2 and the nominal rms error is
#: unchanged (0.0526 -> 0.0508 m, 10 s runs; measured with `run_case`, issue 5 closing note).
NMPC_INPUT_RATE_WEIGHTS = (10.0, 1000.0, 1000.0)


#: Slip-ratio limits of the compared NMPC's plans (front brake, rear both ways), inside the plant's
#: actuator limits of 0.1 (`ACTUATOR_LIMITS`, which every controller gets).  The prediction model has
#: no wheel lift, and with plans up to 0.1 the path-following NMPC lifted a wheel on agile-eight
#: (rear slip at its 0.1 bound; negative normal load at 2.90 s, 1 of 8 robustness cases passed); with
#: 0.05 the nominal 60 s run keeps every load above 78 N (lap 10.26 s, rms 0.071 m) and 6 of 8 cases
#: pass, while eight-tracking is unchanged (rms 0.0203 m).  Measured with `run_case`, issue 5 note.
NMPC_SLIP_RATIO_LIMIT = 0.05


def _default_nmpc() -> NMPCOptions:
    # The NMPC's defaults (real-time iteration, N = 40, 4 RK4 substeps: `singletrack.mpc.nmpc`) with
    # NMPC_INPUT_RATE_WEIGHTS and NMPC_SLIP_RATIO_LIMIT.
    return NMPCOptions(weights=NMPCWeights(input_rates=NMPC_INPUT_RATE_WEIGHTS),
                       limits=NMPCLimits(lambda_front_max=NMPC_SLIP_RATIO_LIMIT,
                                         lambda_rear_max=NMPC_SLIP_RATIO_LIMIT))


@dataclass(frozen=True)
class CompareOptions:
    """Settings of one comparison.

    Attributes
    ----------
    t_final : float or None
        Simulated time of the nominal runs, s; None: the scenario's (`SCENARIOS`).
    robustness_t_final : float or None
        Simulated time of the robustness runs, s; None: one reference period, at most
        the nominal time (`robustness_t_final`).
    dt, control_period : float
        Plant step and controller period, s (those of ``run_scenario``).
    substeps : int
        RK4 substeps per plant step.
    nmpc : NMPCOptions
        NMPC options (RTI by default: the full NLP is not real time, `singletrack.mpc.nmpc`).
    vf_variant : {"augmented", "text"}
        Velocity-field variant (see the module docstring).
    fall_roll_deg : float
        Fall threshold, deg.
    error_limit_m : float
        Success needs a maximum position error below this, m.
    save_datasets : bool
        Write the nominal runs as ``trajectory_<controller>.nc``.
    nmpc_path_following : bool
        On the path scenarios (``eight-path``, ``agile-eight``) the ``nmpc`` is
        `NMPCPathFollowing` (contouring/lag cost, progress as a state); False:
        `NMPCTracking` of the path with tau = t there too.
    max_run_wall_s : float or None
        Wall-clock budget of one run, s: a run still going after it is stopped and
        counted as a failure (``success_reason`` "wall-time budget ..."); None: no budget.
    nmpc_filter : bool
        Feed the NMPC the state of an EKF over its own prediction model
        (`singletrack.mpc.filtered.ModelStateFilter`, R from the §2.6.3 design noise) instead of
        the raw measurement.  EIC and the velocity field get the raw measurement (they are the
        dissertation's controllers as printed); the report says so.
    """

    t_final: float | None = None
    robustness_t_final: float | None = None
    dt: float = 0.005
    control_period: float = 0.02
    substeps: int = 2
    nmpc: NMPCOptions = field(default_factory=_default_nmpc)
    vf_variant: str = "augmented"
    fall_roll_deg: float = 60.0
    error_limit_m: float = 5.0
    save_datasets: bool = True
    nmpc_path_following: bool = True
    max_run_wall_s: float | None = None
    nmpc_filter: bool = True

    def __post_init__(self) -> None:
        for name in ("t_final", "robustness_t_final"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ConfigError(f"CompareOptions.{name} = {v!r} s; accepted: None or finite > 0")
        if self.vf_variant not in ("augmented", "text"):
            raise ConfigError(f"CompareOptions.vf_variant = {self.vf_variant!r}; accepted: 'augmented', 'text'")
        if not isinstance(self.nmpc, NMPCOptions):
            raise ConfigError(f"CompareOptions.nmpc of type {type(self.nmpc).__name__}; accepted: NMPCOptions")
        if self.max_run_wall_s is not None and not (math.isfinite(self.max_run_wall_s) and self.max_run_wall_s > 0):
            raise ConfigError(f"CompareOptions.max_run_wall_s = {self.max_run_wall_s!r} s; accepted: None or > 0")
        for name in ("fall_roll_deg", "error_limit_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"CompareOptions.{name} = {v!r}; accepted: finite > 0")


# --------------------------------------------------------------------------- metrics beyond `metrics`
def input_rate_rms(ds: xr.Dataset) -> float:
    """RMS rate of the applied inputs between control instants, normalized by `INPUT_SCALE`, 1/s.

    ``sqrt(mean_j sum_i ((u_i(t_{j+1}) - u_i(t_j)) / (T s_i))^2)`` over the
    controller calls ``t_j`` (period ``T``), with ``s_i`` the nominal limit of
    input ``i`` (1 1/s, 0.1, 0.1); 0 for fewer than two calls.
    """
    tc = ds["control_time"].values
    if tc.size < 2:
        return 0.0
    T = np.diff(tc)
    acc = np.zeros(tc.size - 1)
    for name, s in INPUT_SCALE.items():
        u = ds[name].sel(time=tc).values
        acc += (np.diff(u) / (T * s)) ** 2
    return float(np.sqrt(np.mean(acc)))


WALL_BUDGET_REASON = "wall-time budget exceeded"


def _stop_rule(plant: Model, options: CompareOptions) -> Callable[[float, np.ndarray], str | None]:
    """The fall detector, plus the wall-clock budget of `CompareOptions.max_run_wall_s` when set."""
    fall = roll_limit(plant, options.fall_roll_deg)
    budget = options.max_run_wall_s
    if budget is None:
        return fall
    deadline: list[float] = []  # set at the first call (the initial state, after the controller's reset)

    def rule(t: float, x: np.ndarray) -> str | None:
        reason = fall(t, x)
        if reason:
            return reason
        if not deadline:
            deadline.append(time.perf_counter() + budget)
            return None
        return f"{WALL_BUDGET_REASON} ({budget:g} s)" if time.perf_counter() > deadline[0] else None

    return rule


def run_success(metrics: Mapping, error_limit_m: float = 5.0, fall_roll_deg: float = 60.0) -> tuple[bool, str]:
    """The success rule of the robustness study: ``(success, reason)``.

    A run succeeds when it completed (no fall: |phi_b| stayed below
    ``fall_roll_deg``; no NaN, integrator failure or exception) and its
    maximum position error is below ``error_limit_m``.  ``reason`` is ``"ok"``
    or says what failed first (fall time, error size, termination).
    """
    lift = metrics.get("wheel_lift_time_s")
    if isinstance(lift, (int, float)) and math.isfinite(lift):
        # the model has no wheel lift: once a normal load is negative the plant is nonphysical
        return False, f"wheel lift at {lift:.2f} s"
    term = str(metrics.get("termination", ""))
    if term != Termination.COMPLETED.value:
        t_end = metrics.get("t_end_s")
        when = f" at {t_end:.2f} s" if isinstance(t_end, (int, float)) and math.isfinite(t_end) else ""
        detail = str(metrics.get("termination_detail", ""))
        if term == Termination.STOP_WHEN.value and not detail.startswith(WALL_BUDGET_REASON):
            return False, f"fell{when}"
        if term == Termination.STOP_WHEN.value:
            return False, f"{WALL_BUDGET_REASON}{when}"
        detail = str(metrics.get("termination_detail", ""))[:80]
        return False, f"{term}{when}" + (f" ({detail})" if detail else "")
    roll = metrics.get("max_roll_deg")
    if roll is None or not math.isfinite(roll) or roll >= fall_roll_deg:
        return False, f"roll {roll} deg"
    err = metrics.get("max_position_error_m")
    if err is None or not math.isfinite(err) or err >= error_limit_m:
        return False, f"error {err:.2f} m" if isinstance(err, float) and math.isfinite(err) else "error undefined"
    return True, "ok"


# --------------------------------------------------------------------------- one run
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


#: Lines of solver output kept per run in ``solver_output.log`` (a failing QP dumps whole matrices).
LOG_LINES_PER_RUN = 200


@contextlib.contextmanager
def _native_output_to(log: Path | None, label: str = "") -> Iterator[None]:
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


def nmpc_is_path_following(scenario: str, options: CompareOptions) -> bool:
    """Whether the ``nmpc`` of ``scenario`` is `NMPCPathFollowing` (path scenarios) or `NMPCTracking`."""
    return options.nmpc_path_following and SCENARIOS[scenario].default_controller == "velocity-field"


def _prediction_tire(tire: str) -> str:
    return {"piecewise": "smooth", "coupled": "coupled_smooth"}.get(tire, tire)


def _make_controller(kind: str, scenario: str, plant: Model, reference, options: CompareOptions):
    spec = SCENARIOS[scenario]
    if kind == "nmpc":
        prediction = motorcycle(tire=_prediction_tire(spec.tire))
        if nmpc_is_path_following(scenario, options):
            ctrl = NMPCPathFollowing(prediction, reference, options.nmpc)
        else:
            ctrl = NMPCTracking(prediction, reference, options.nmpc)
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
    raise ConfigError(f"controller {kind!r}; accepted: {', '.join(CONTROLLERS)}")


def _normal_load_stats(ds: xr.Dataset) -> dict:
    """``min_normal_load_N`` and ``wheel_lift_time_s`` (first time a normal load < 0; None if never).

    The Ch.2 model keeps both wheels on the ground: loads follow (2.31) and may turn negative, and
    the tire forces (proportional to the load) then reverse.  A run is only physical up to the
    first negative load (docs/errata.md, "Numerics and tools").
    """
    if "F_fz" not in ds or "F_rz" not in ds or ds["F_fz"].size == 0:
        return {"min_normal_load_N": None, "wheel_lift_time_s": None}
    loads = np.minimum(ds["F_fz"].values, ds["F_rz"].values)
    finite = np.isfinite(loads)
    lifted = np.flatnonzero(finite & (loads < 0.0))
    t = ds["F_fz"][ds["F_fz"].dims[0]].values
    return {"min_normal_load_N": float(loads[finite].min()) if finite.any() else None,
            "wheel_lift_time_s": float(t[lifted[0]]) if lifted.size else None}


def _solver_stats(ds: xr.Dataset, kind: str) -> dict:
    out: dict = {}
    wall = ds["controller_wall_time"].values if "controller_wall_time" in ds else np.array([])
    out["step_time_median_s"] = float(np.median(wall)) if wall.size else None
    out["step_time_max_s"] = float(wall.max()) if wall.size else None
    if kind == "nmpc":
        st = ds["info_solve_time"].values if "info_solve_time" in ds else np.array([])
        st = st[np.isfinite(st)]
        out["solve_time_median_s"] = float(np.median(st)) if st.size else None
        out["solve_time_p95_s"] = float(np.percentile(st, 95)) if st.size else None
        out["solve_time_max_s"] = float(st.max()) if st.size else None
        fb = ds["info_fallback"].values if "info_fallback" in ds else np.array([])
        out["fallbacks"] = int(np.nansum(fb.astype(float))) if fb.size else 0
    return out


def run_case(scenario: str, controller: str, case: RobustnessCase = NOMINAL, *, seed: int = 0,
             options: CompareOptions | None = None, t_final: float | None = None,
             native_log: Path | None = None) -> RunResult:
    """Run one controller on one scenario under one robustness case.

    Parameters
    ----------
    scenario : str
        One of `COMPARE_SCENARIOS` (any key of `SCENARIOS` works).
    controller : {"nmpc", "eic", "velocity-field"}
    case : RobustnessCase
        Plant perturbation, delay and noise scale (`NOMINAL` by default).
    seed : int
        Noise seed.
    options : CompareOptions, optional
    t_final : float, optional
        Simulated time, s; default ``options.t_final`` or the scenario's.
    native_log : path, optional
        File receiving the solvers' C-level prints during the run.

    Returns
    -------
    RunResult
        ``metrics`` holds `METRIC_KEYS` and ``termination``, ``termination_detail``,
        ``t_end_s``, ``success``, ``success_reason``, ``input_rate_rms``,
        ``step_time_median_s``, ``step_time_max_s``, ``clip_count``, ``build_time_s``
        and, for NMPC, ``solve_time_median_s``, ``solve_time_p95_s``,
        ``solve_time_max_s``, ``fallbacks``.  A controller that raises is a
        failed run (``termination = "exception"``), not an exception.
    """
    if scenario not in SCENARIOS:
        raise ConfigError(f"unknown scenario {scenario!r}; accepted: {', '.join(SCENARIOS)}")
    if controller not in CONTROLLERS:
        raise ConfigError(f"controller {controller!r}; accepted: {', '.join(CONTROLLERS)}")
    o = options or CompareOptions()
    spec = replace(SCENARIOS[scenario], v0=None)  # start on the reference at its speed (module docstring)
    T = float(t_final) if t_final is not None else nominal_t_final(scenario, o)
    plant = motorcycle(tire=spec.tire)
    reference = scenario_reference(scenario)
    x0 = scenario_initial_state(plant, reference, spec)
    noise = MeasurementNoise.dissertation(plant).scaled(case.noise_scale)
    p = case.plant_parameters(plant)
    base = {"scenario": scenario, "controller": controller, "case": case.name, "seed": seed,
            "t_final_s": T, "measurement_delay_s": case.measurement_delay, "noise_scale": case.noise_scale}
    ds = None
    t0 = time.perf_counter()
    try:
        with _native_output_to(native_log, f"{scenario} {controller} {case.name}"):
            ctrl = _make_controller(controller, scenario, plant, reference, o)
            build = time.perf_counter() - t0
            t1 = time.perf_counter()
            ds = simulate(plant, ctrl, x0, T, o.dt, control_period=o.control_period, noise=noise, seed=seed, p=p,
                          actuator_limits=ACTUATOR_LIMITS, integrator=IntegratorOptions("rk4", substeps=o.substeps),
                          stop_when=_stop_rule(plant, o), measurement_delay=case.measurement_delay)
            ds.attrs["wall_time"] = time.perf_counter() - t1
    except Exception as exc:  # a controller bug or solver crash is a failed run; the comparison goes on
        m = {k: None for k in METRIC_KEYS}
        m.update(base, termination="exception", termination_detail=f"{type(exc).__name__}: {exc}"[:300],
                 t_end_s=0.0, wall_time_s=time.perf_counter() - t0, build_time_s=None, input_rate_rms=None,
                 clip_count=None, step_time_median_s=None, step_time_max_s=None)
        if controller == "nmpc":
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
             t_end_s=float(ds["time"].values[-1]), build_time_s=build, input_rate_rms=input_rate_rms(ds),
             clip_count=int(sum(int(ds[f"clipped_{n}"].values.sum()) for n in ACTUATOR_LIMITS)))
    m.update(_solver_stats(ds, controller))
    m.update(_normal_load_stats(ds))
    m["success"], m["success_reason"] = run_success(m, o.error_limit_m, o.fall_roll_deg)
    return RunResult(scenario, controller, case, m, ds)


# --------------------------------------------------------------------------- one scenario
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
            "nmpc_prediction_tire": _prediction_tire(SCENARIOS[self.scenario].tire),
            "nmpc_controller": ("NMPCPathFollowing" if nmpc_is_path_following(self.scenario, o)
                                else "NMPCTracking"),
            "dt_s": o.dt, "control_period_s": o.control_period, "rk4_substeps": o.substeps,
            "actuator_limits": {k: list(v) for k, v in ACTUATOR_LIMITS.items()},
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


def nominal_t_final(scenario: str, options: CompareOptions) -> float:
    """Simulated time of the nominal runs, s: ``options.t_final`` or the scenario's."""
    return float(options.t_final if options.t_final is not None else SCENARIOS[scenario].t_final)


def robustness_t_final(scenario: str, options: CompareOptions) -> float:
    """Simulated time of the robustness runs, s.

    ``options.robustness_t_final`` when given, else one period of the
    reference (one lap: 49.7 s on ``eight-tracking``, 40 s on ``eight-path``,
    8 s on ``agile-eight``), at most the nominal time.
    """
    if options.robustness_t_final is not None:
        return float(options.robustness_t_final)
    T = nominal_t_final(scenario, options)
    period = getattr(scenario_reference(scenario), "period", None)
    return float(min(T, period)) if period else T


def _line(i: int, n: int, r: RunResult) -> str:
    m = r.metrics
    err = m.get("rms_position_error_m")
    mx = m.get("max_position_error_m")
    errs = f"rms {err:.3f} m, max {mx:.3f} m" if err is not None else "no data"
    return (f"[{i}/{n}] {r.scenario} {r.controller:14s} {r.case.name:11s} {m['success_reason']:16s} "
            f"t_end {m['t_end_s']:6.2f} s, {errs} ({m['wall_time_s']:.1f} s wall)")


def compare_scenario(scenario: str, *, controllers: Sequence[str] = CONTROLLERS, cases: Sequence[RobustnessCase] = (),
                     seed: int = 0, options: CompareOptions | None = None, quick: bool = False,
                     progress: Progress | None = None, native_log: Path | None = None,
                     counter: list | None = None) -> ScenarioComparison:
    """Nominal runs of ``controllers`` on ``scenario``, then every robustness case (see `run_case`).

    ``counter`` is ``[done, total]`` for the progress lines (shared across scenarios).
    """
    o = options or CompareOptions()
    counter = counter if counter is not None else [0, len(controllers) * (1 + len(cases))]
    t0 = time.perf_counter()
    nominal, robust = {}, {c: {} for c in controllers} if cases else {}

    def note(r: RunResult) -> None:
        counter[0] += 1
        if progress is not None:
            progress(_line(counter[0], counter[1], r))

    for c in controllers:
        r = run_case(scenario, c, NOMINAL, seed=seed, options=o, native_log=native_log)
        nominal[c] = r
        note(r)
    T_rob = robustness_t_final(scenario, o)
    for case in cases:
        for c in controllers:
            r = run_case(scenario, c, case, seed=seed, options=o, t_final=T_rob, native_log=native_log)
            robust[c][case.name] = replace(r, dataset=None)
            note(r)
    return ScenarioComparison(scenario, nominal, robust, tuple(cases), o, seed, quick, time.perf_counter() - t0)


# --------------------------------------------------------------------------- entry point
#: ``quick=True``: simulated time of every run, s (the first eighth of the eight-tracking lap),
#: and the NMPC horizon (1 s instead of 2 s at dt = 0.05 s: an RTI step and the build take about
#: half as long).  Together with `QUICK_ROBUSTNESS_CASES` they keep ``make demo`` under 3 minutes
#: on the shared 2-core machine.
QUICK_T_FINAL = 6.0
QUICK_NMPC_HORIZON = 20
QUICK_SCENARIO = "eight-tracking"


def quick_options(options: CompareOptions | None = None) -> CompareOptions:
    """The options of ``quick=True``: `QUICK_T_FINAL` unless ``t_final`` is set; with ``options``
    None also the `QUICK_NMPC_HORIZON` (explicit NMPC options are kept)."""
    if options is None:
        o = CompareOptions()
        o = replace(o, nmpc=replace(o.nmpc, horizon=QUICK_NMPC_HORIZON))
    else:
        o = options
    return replace(o, t_final=o.t_final if o.t_final is not None else QUICK_T_FINAL)


def run_compare(scenario: str = "all", out: str | os.PathLike = "results/compare", quick: bool = False,
                seed: int = 0, controllers: Sequence[str] = CONTROLLERS, robustness: bool = True,
                progress: Progress | None = _stderr, options: CompareOptions | None = None) -> dict:
    """Run the comparison and write ``report.md``, its figures and ``comparison.json`` into ``out``.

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
    controllers : sequence of {"nmpc", "eic", "velocity-field"}
    robustness : bool
        Run the robustness set.
    progress : callable(str), optional
        Receives one line per finished run (default: printed to stderr); None: silent.
    options : CompareOptions, optional
        Overrides; with ``quick`` its ``t_final`` defaults to `QUICK_T_FINAL`.

    Returns
    -------
    dict
        The ``comparison.json`` content (per scenario for ``"all"``).
    """
    from singletrack.analysis.compare_report import write_scenario_report, write_summary_report
    from singletrack.analysis.io import save_json

    if scenario != "all" and scenario not in COMPARE_SCENARIOS:
        raise ConfigError(f"scenario {scenario!r}; accepted: {', '.join(COMPARE_SCENARIOS)} or 'all'")
    controllers = tuple(controllers)
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad or not controllers or len(set(controllers)) != len(controllers):
        raise ConfigError(f"controllers = {controllers!r}; accepted: distinct names among {CONTROLLERS}")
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
    results = {}
    for name in names:
        folder = out if len(names) == 1 else out / name
        folder.mkdir(parents=True, exist_ok=True)
        comp = compare_scenario(name, controllers=controllers, cases=cases, seed=int(seed), options=o, quick=quick,
                                progress=progress, native_log=log, counter=counter)
        data = comp.to_json()
        write_scenario_report(comp, folder)
        save_json(data, folder / "comparison.json")
        results[name] = (comp, data)
    if len(names) == 1:
        return results[names[0]][1]
    summary = {n: d for n, (_, d) in results.items()}
    save_json(summary, out / "comparison.json")
    write_summary_report([c for c, _ in results.values()], out)
    return summary
