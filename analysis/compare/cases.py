"""What the comparison runs: scenarios, controllers, the shared actuator limits, the robustness cases, options.

Everything here is a definition; `singletrack.analysis.compare.runner` runs one
(scenario, controller, case) triple and `singletrack.analysis.compare.study`
runs the set.  The reasons behind each choice are in the package docstring
(`singletrack.analysis.compare`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from singletrack._validate import instance_of, one_of, positive
from singletrack.analysis.scenarios import SCENARIOS, scenario_reference
from singletrack.errors import ConfigError
from singletrack.models.ch2_motorcycle import motorcycle, motorcycle_actuator_limits
from singletrack.models.core import Model
from singletrack.models.tires.sets import TIRE_SETS, tire_set_params
from singletrack.mpc.nmpc import NMPCLimits, NMPCOptions, NMPCWeights

__all__ = [
    "CONTROLLERS",
    "EXTRA_CONTROLLERS",
    "KNOWN_CONTROLLERS",
    "NMPC_CONTROLLERS",
    "COMPARE_SCENARIOS",
    "ACTUATOR_LIMITS",
    "TIRE_STIFFNESS_PARAMETERS",
    "TIRE_ALIAS",
    "RobustnessCase",
    "NOMINAL",
    "ROBUSTNESS_CASES",
    "QUICK_ROBUSTNESS_CASES",
    "NMPC_INPUT_RATE_WEIGHTS",
    "NMPC_SLIP_RATIO_LIMIT",
    "CompareOptions",
    "nmpc_is_path_following",
    "prediction_tire",
    "tire_set_motorcycle",
    "nominal_t_final",
    "robustness_t_final",
    "QUICK_T_FINAL",
    "QUICK_ROBUSTNESS_T_FINAL",
    "QUICK_NMPC_HORIZON",
    "QUICK_SCENARIO",
    "quick_options",
]

CONTROLLERS = ("nmpc", "eic", "velocity-field")
#: Controllers run only when named (``controllers=``, ``--controllers``): the robust multi-stage NMPC
#: (`singletrack.mpc.nmpc.multistage.MultiStageNMPC` of the compared ``nmpc`` over h_b, mass and tire
#: stiffness at +-20 %, 7 scenarios; its step is several times the nominal one's).
EXTRA_CONTROLLERS = ("nmpc-multistage",)
#: Every controller `run_case` builds.
KNOWN_CONTROLLERS = CONTROLLERS + EXTRA_CONTROLLERS
#: The receding-horizon controllers (their runs report solve times and fallbacks).
NMPC_CONTROLLERS = ("nmpc", "nmpc-multistage")
COMPARE_SCENARIOS = ("eight-tracking", "eight-path", "agile-eight")

#: Plant-side actuator limits, clipped in the simulator for every controller: the `EICLimits`/`NMPCLimits`
#: defaults (steering rate 1/s; slip ratios 0.1 at the peaks of Table 2.1; front tire brakes only, Remark 2.3).
#: ``ACTUATOR_LIMITS.scale(name)`` is the normalization of that input in the input-rate metric.
ACTUATOR_LIMITS = motorcycle_actuator_limits()

#: Every tire-stiffness parameter a motorcycle model may carry (Table 2.1; coupled law (2.61)-(2.62)).
#: Scaling all of them by one factor scales the piecewise law's k_lambda, k_gamma, k_phi and the
#: coupled law's k_0x, k_0y (its camber ratio k_phi/k_gamma is unchanged).
TIRE_STIFFNESS_PARAMETERS = ("k_lambda", "k_gamma", "k_phi", "k_0x", "k_0y")

#: Alias accepted in `RobustnessCase.parameter_scale` for all of `TIRE_STIFFNESS_PARAMETERS`.
TIRE_ALIAS = "tire_stiffness"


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
            positive(f"RobustnessCase.parameter_scale[{k!r}]", v)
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
        Velocity-field variant (see the package docstring).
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
    tire_set : {"table-2-1", "road"}
        Tire gains of the plant and of every controller's model
        (`singletrack.models.tires.sets`): as printed, or scaled to a road
        tyre's peak friction 1.2 (TRL PPR496).  The robustness cases scale
        the plant's from there.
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
    tire_set: str = "table-2-1"

    def __post_init__(self) -> None:
        one_of("CompareOptions.tire_set", self.tire_set, TIRE_SETS)
        for name in ("t_final", "robustness_t_final"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ConfigError(f"CompareOptions.{name} = {v!r} s; accepted: None or finite > 0")
        one_of("CompareOptions.vf_variant", self.vf_variant, ("augmented", "text"))
        instance_of("CompareOptions.nmpc", self.nmpc, NMPCOptions)
        if self.max_run_wall_s is not None and not (math.isfinite(self.max_run_wall_s) and self.max_run_wall_s > 0):
            raise ConfigError(f"CompareOptions.max_run_wall_s = {self.max_run_wall_s!r} s; accepted: None or > 0")
        for name in ("fall_roll_deg", "error_limit_m"):
            positive(f"CompareOptions.{name}", getattr(self, name))


def nmpc_is_path_following(scenario: str, options: CompareOptions) -> bool:
    """Whether the ``nmpc`` of ``scenario`` is `NMPCPathFollowing` (path scenarios) or `NMPCTracking`."""
    return options.nmpc_path_following and SCENARIOS[scenario].default_controller == "velocity-field"


def tire_set_motorcycle(tire: str, options: CompareOptions) -> Model:
    """The Ch.2 motorcycle with tire law ``tire`` and the gains of ``options.tire_set`` (plant or prediction)."""
    params, tire_params = tire_set_params(options.tire_set)
    return motorcycle(params, tire, tire_params=tire_params)


def prediction_tire(tire: str) -> str:
    """Tire law of the NMPC's prediction model for a plant with ``tire``: the smooth variant of the same law."""
    return {"piecewise": "smooth", "coupled": "coupled_smooth"}.get(tire, tire)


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


# --------------------------------------------------------------------------- the quick set
#: ``quick=True``: simulated time of the nominal runs, s: one whole lap of the eight-tracking "8"
#: (its reference period is 49.67 s), so the demo's overlay figure shows the whole "8".
QUICK_T_FINAL = 49.7
#: ``quick=True``: simulated time of the robustness runs, s (the first eighth of the lap, as the
#: whole quick demo was before): 12 full-lap robustness runs would add ~4 CPU-minutes.
QUICK_ROBUSTNESS_T_FINAL = 6.0
#: ``quick=True``: the NMPC horizon (1 s instead of 2 s at dt = 0.05 s: an RTI step and the build
#: take about half as long).  With `QUICK_ROBUSTNESS_CASES` these keep ``make demo`` near 2 minutes
#: (measured beside the demo line in README.md).
QUICK_NMPC_HORIZON = 20
QUICK_SCENARIO = "eight-tracking"


def quick_options(options: CompareOptions | None = None) -> CompareOptions:
    """The options of ``quick=True``: `QUICK_T_FINAL` unless ``t_final`` is set, and
    `QUICK_ROBUSTNESS_T_FINAL` (at most the nominal time) unless ``robustness_t_final`` is set;
    with ``options`` None also the `QUICK_NMPC_HORIZON` (explicit NMPC options are kept)."""
    if options is None:
        o = CompareOptions()
        o = replace(o, nmpc=replace(o.nmpc, horizon=QUICK_NMPC_HORIZON))
    else:
        o = options
    t_final = o.t_final if o.t_final is not None else QUICK_T_FINAL
    t_rob = o.robustness_t_final if o.robustness_t_final is not None else min(QUICK_ROBUSTNESS_T_FINAL, t_final)
    return replace(o, t_final=t_final, robustness_t_final=t_rob)
