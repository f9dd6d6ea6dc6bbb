"""Side-by-side comparison of NMPC, EIC and the velocity field on the Ch.2 eight scenarios (issue 5, part 2).

`run_compare` runs every controller on the same scenario with the same plant,
the same noise, the same start and the same actuator limits, then a
robustness set, and writes ``report.md``, its figures and ``comparison.json``
(`singletrack.analysis.compare_report`).

Modules: `cases` (scenarios, controllers, the shared actuator limits, the
robustness cases, `CompareOptions`), `runner` (one run: its controller, its
guards, its metrics), `metrics` (input rate, solver and load statistics, the
success rule), `study` (the set of runs of a scenario, `run_compare`).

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
* **Actuator limits:** `ACTUATOR_LIMITS`, the `ActuatorLimits` of
  `singletrack.models.ch2_motorcycle.motorcycle_actuator_limits` (steering rate
  +-1 1/s, front slip ratio 0..0.1 (front brakes only, Remark 2.3), rear
  +-0.1), clipped in the simulator for every controller; they are the
  defaults of `EICLimits` and `NMPCLimits`, so no controller is clipped by the
  plant where it did not clip itself.  ``ACTUATOR_LIMITS.scale(name)``
  normalizes the inputs in the input-rate metric.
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

from singletrack.analysis.compare.cases import (
    ACTUATOR_LIMITS,
    COMPARE_SCENARIOS,
    CONTROLLERS,
    NMPC_INPUT_RATE_WEIGHTS,
    NMPC_SLIP_RATIO_LIMIT,
    NOMINAL,
    QUICK_NMPC_HORIZON,
    QUICK_ROBUSTNESS_CASES,
    QUICK_SCENARIO,
    QUICK_T_FINAL,
    ROBUSTNESS_CASES,
    TIRE_ALIAS,
    TIRE_STIFFNESS_PARAMETERS,
    CompareOptions,
    RobustnessCase,
    nmpc_is_path_following,
    nominal_t_final,
    prediction_tire,
    quick_options,
    robustness_t_final,
)
from singletrack.analysis.compare.metrics import (
    WALL_BUDGET_REASON,
    input_rate_rms,
    normal_load_stats,
    run_success,
    solver_stats,
)
from singletrack.analysis.compare.runner import LOG_LINES_PER_RUN, RunResult, native_output_to, run_case, stop_rule
from singletrack.analysis.compare.study import Progress, ScenarioComparison, compare_scenario, run_compare

__all__ = [
    "CONTROLLERS", "COMPARE_SCENARIOS", "ACTUATOR_LIMITS", "TIRE_STIFFNESS_PARAMETERS",
    "TIRE_ALIAS", "RobustnessCase", "NOMINAL", "ROBUSTNESS_CASES", "QUICK_ROBUSTNESS_CASES",
    "NMPC_INPUT_RATE_WEIGHTS", "NMPC_SLIP_RATIO_LIMIT", "CompareOptions", "nmpc_is_path_following",
    "prediction_tire", "nominal_t_final", "robustness_t_final", "QUICK_T_FINAL", "QUICK_NMPC_HORIZON",
    "QUICK_SCENARIO", "quick_options", "WALL_BUDGET_REASON", "input_rate_rms", "solver_stats", "normal_load_stats",
    "run_success", "RunResult", "LOG_LINES_PER_RUN", "native_output_to", "stop_rule", "run_case", "Progress",
    "ScenarioComparison", "compare_scenario", "run_compare",
]
