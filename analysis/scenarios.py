"""The four Ch.2 simulation scenarios of the dissertation, runnable by name.

=================  ===============================================================
``general``        EIC on the general course (Figs 2.7-2.9), piecewise tires
``eight-tracking`` EIC on the R = 25 m "8" with a varying speed (Figs 2.10-2.11)
``eight-path``     velocity field on (2.66) from (0, 40) at 0.1 m/s, beta_2 = 100,
                   beta_1 = 0.0025, §2.6.3 noise, coupled tires (Figs 2.13-2.16)
``agile-eight``    velocity field on (2.67) from (0, 15), beta_2 = 80,
                   beta_1 = 0.00825, same noise (Figs 2.17-2.20)
=================  ===============================================================

Either controller runs on any scenario's reference: EIC tracks a reference
``(X_d(t), Y_d(t))`` in time; the velocity field follows the same curve with
``tau`` in place of ``t``.  The plant and the controller's prediction model
share the tire law the text uses for the scenario.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np

from singletrack.analysis.io import save_dataset, save_json
from singletrack.analysis.metrics import scenario_metrics
from singletrack.analysis.plots import plot_timeseries, plot_xy
from singletrack.errors import ConfigError
from singletrack.models import IntegratorOptions, motorcycle
from singletrack.models.ch2_motorcycle import motorcycle_state, steady_turn
from singletrack.mpc.eic import EICTracking
from singletrack.mpc.simulation import MeasurementNoise, roll_limit, simulate
from singletrack.mpc.velocity_field import VelocityFieldOptions, VelocityFieldPathFollowing
from singletrack.ocp import paths

__all__ = ["ScenarioSpec", "SCENARIOS", "ScenarioResult", "run_scenario", "scenario_reference",
           "scenario_initial_state"]

ControllerKind = Literal["eic", "velocity-field"]


@dataclass(frozen=True)
class ScenarioSpec:
    """One Ch.2 scenario.

    Attributes
    ----------
    name : str
    default_controller : {"eic", "velocity-field"}
    tire : str
        Tire law of plant and prediction model.
    t_final : float
        Simulated time, s.
    start : tuple or None
        Start position (X, Y), m; None: the reference's start.
    v0 : float or None
        Initial speed, m/s; None: the reference speed at its start.
    noise : bool
        §2.6.3 measurement noise.
    beta_1, beta_2 : float
        Velocity-field parameters (2.63)-(2.64).
    figures : str
        The dissertation's figures this scenario corresponds to.
    """

    name: str
    default_controller: ControllerKind
    tire: str
    t_final: float
    start: tuple[float, float] | None = None
    v0: float | None = None
    noise: bool = False
    beta_1: float = 0.0025
    beta_2: float = 100.0
    figures: str = ""


SCENARIOS = {
    "general": ScenarioSpec("general", "eic", "piecewise", 170.0, figures="2.7-2.9"),
    "eight-tracking": ScenarioSpec("eight-tracking", "eic", "piecewise", 100.0, figures="2.10-2.11"),
    "eight-path": ScenarioSpec("eight-path", "velocity-field", "coupled", 100.0, start=(0.0, 40.0), v0=0.1,
                               noise=True, beta_1=0.0025, beta_2=100.0, figures="2.13-2.16"),
    "agile-eight": ScenarioSpec("agile-eight", "velocity-field", "coupled", 60.0, start=(0.0, 15.0), v0=0.1,
                                noise=True, beta_1=0.00825, beta_2=80.0, figures="2.17-2.20"),
}


def scenario_reference(name: str):
    """The reference trajectory of scenario ``name`` (a `singletrack.ocp.paths` trajectory)."""
    if name == "general":
        return paths.general_trajectory()
    if name == "eight-tracking":
        # 10 m curvature transitions at the crossing (the default 4 m flips the roll by 29 deg in 0.8 s,
        # faster than the EIC's roll loop can follow; docs/reproduction.md).
        return paths.eight_25m_trajectory(transition_length=10.0)
    if name == "eight-path":
        return paths.eight_2_66()
    if name == "agile-eight":
        return paths.agile_eight_2_67()
    raise ConfigError(f"unknown scenario {name!r}; accepted: {', '.join(SCENARIOS)}")


@dataclass(frozen=True)
class ScenarioResult:
    """What `run_scenario` produced."""

    spec: ScenarioSpec
    controller: str
    dataset: object
    metrics: dict
    files: tuple[Path, ...]


def scenario_initial_state(model, reference, spec: ScenarioSpec) -> np.ndarray:
    """Start state of a scenario: on the reference, on its steady turn when v0 >= 1 m/s, shape (8,)."""
    d = np.asarray(reference.evaluate(0.0, 2), dtype=float)
    speed_ref = float(np.hypot(*d[1]))
    heading = math.atan2(d[1, 1], d[1, 0])
    v0 = speed_ref if spec.v0 is None else spec.v0
    X0, Y0 = (d[0, 0], d[0, 1]) if spec.start is None else spec.start
    # Curvature of the reference at its start sets the initial steering; roll from the steady turn.
    curvature = (d[1, 0] * d[2, 1] - d[1, 1] * d[2, 0]) / speed_ref**3
    l = model.p_default[model.p.index("l")]
    sigma = l * curvature
    if v0 >= 1.0:
        turn = steady_turn(model, v0, sigma)
        x = turn.state.copy()
    else:  # creeping start (the text's 0.1 m/s): upright, straight
        x = motorcycle_state(v_rx=v0)
    x[model.x.index("X")], x[model.x.index("Y")], x[model.x.index("psi")] = X0, Y0, heading
    return x


def run_scenario(
    name: str,
    controller: ControllerKind | None = None,
    *,
    out: str | Path | None = None,
    seed: int = 0,
    t_final: float | None = None,
    beta_2: float | None = None,
    v0: float | None = None,
    variant: Literal["text", "augmented"] = "text",
    noise_scale: float = 1.0,
    progress: bool = False,
) -> ScenarioResult:
    """Run one scenario and (with ``out``) write ``trajectory.nc``, figures and ``metrics.json``.

    Parameters
    ----------
    name : str
        A key of `SCENARIOS`.
    controller : {"eic", "velocity-field"}, optional
        Defaults to the scenario's controller.
    out : path, optional
        Output folder.
    seed : int
        Noise seed.
    t_final : float, optional
        Override of the simulated time, s.
    beta_2 : float, optional
        Override of the self-pacing parameter (the Fig. 2.16 sweep).
    v0 : float, optional
        Override of the initial speed, m/s (``0`` or negative: the reference speed at its start).
    variant : {"text", "augmented"}
        Velocity field as printed (``"text"``), or with our two additions
        (``"augmented"``: the path's acceleration fed forward and the errors in
        (2.63)-(2.64) scaled by 10 m, with ``h = 3 m/s``; see
        `singletrack.mpc.velocity_field.VelocityFieldOptions`).
    noise_scale : float
        Multiplier of the §2.6.3 noise (robustness runs).
    progress : bool
        Show a progress bar.
    """
    if name not in SCENARIOS:
        raise ConfigError(f"unknown scenario {name!r}; accepted: {', '.join(SCENARIOS)}")
    spec = SCENARIOS[name]
    if beta_2 is not None:
        spec = replace(spec, beta_2=float(beta_2))
    if t_final is not None:
        spec = replace(spec, t_final=float(t_final))
    if v0 is not None:
        spec = replace(spec, v0=float(v0) if v0 > 0 else None)
    if variant not in ("text", "augmented"):
        raise ConfigError(f"variant {variant!r}; accepted: 'text', 'augmented'")
    kind = controller or spec.default_controller
    if kind not in ("eic", "velocity-field"):
        raise ConfigError(f"controller {kind!r}; accepted: 'eic', 'velocity-field'")
    plant = motorcycle(tire=spec.tire)
    reference = scenario_reference(name)
    x0 = scenario_initial_state(plant, reference, spec)
    if kind == "eic":
        ctrl = EICTracking(plant, reference)
    else:
        extra = dict(feedforward_acceleration=True, error_length=10.0, h=3.0) if variant == "augmented" else {}
        ctrl = VelocityFieldPathFollowing(plant, reference, VelocityFieldOptions(beta_1=spec.beta_1,
                                                                                 beta_2=spec.beta_2, **extra))
    noise = MeasurementNoise.dissertation(plant).scaled(noise_scale) if spec.noise else None
    t0 = time.perf_counter()
    ds = simulate(plant, ctrl, x0, spec.t_final, 0.005, control_period=0.02, noise=noise, seed=seed,
                  integrator=IntegratorOptions("rk4", substeps=2), progress=progress,
                  stop_when=roll_limit(plant, 60.0))
    wall = time.perf_counter() - t0
    ds.attrs["wall_time"] = wall
    ds.attrs["scenario"] = name
    period = getattr(reference, "period", None)
    metrics = scenario_metrics(ds, period)
    metrics.update({"scenario": name, "controller": kind, "variant": variant if kind == "velocity-field" else None,
                    "termination": str(ds.attrs.get("termination")),
                    "termination_detail": str(ds.attrs.get("termination_detail", "")),
                    "t_end_s": float(ds["time"].values[-1]), "seed": seed, "v0_m_s": float(x0[plant.x.index("v_rx")]),
                    "beta_2": spec.beta_2 if kind == "velocity-field" else None})
    files: list[Path] = []
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        title = f"{name} ({kind}): Figs {spec.figures}"
        files.append(save_dataset(ds, out / "trajectory.nc"))
        t_ref = np.linspace(0.0, float(period) if period else spec.t_final, 2000)
        ref_xy = np.asarray(reference.evaluate(t_ref, 0), dtype=float)[0]
        files.append(plot_xy(ds, out / "trajectory.png", reference=ref_xy, title=title, y_down=True))
        files.append(plot_timeseries(ds, ["phi_b", "phi_s", "v_rx", "v_ry"], out / "states.png", title=title))
        files.append(plot_timeseries(ds, ["lambda_fs", "lambda_rs", "gamma_f", "gamma_r"], out / "slips.png",
                                     title=title))
        extra = ["info_position_error"] + (["info_tau_dot"] if kind == "velocity-field" else [])
        files.append(plot_timeseries(ds, extra, out / "error.png", title=title))
        files.append(save_json(metrics, out / "metrics.json"))
    return ScenarioResult(spec, kind, ds, metrics, tuple(files))
