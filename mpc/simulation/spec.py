"""The validated arguments of one closed-loop run (`RunSpec`): the grid, the vectors, the limits.

`RunSpec.build` checks every argument of `simulate` and converts it to its
canonical form: the plant grid (``n_steps`` steps of ``dt``), the control and
sensor-delay periods as integer multiples of ``dt``, the initial state and the
parameters as vectors in the plant's order, and the actuator limits as one
`singletrack.models.limits.ActuatorLimits` read by the plant's control names.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from singletrack._validate import finite, instance_of, integer, nonnegative, positive
from singletrack.errors import ConfigError, ModelError
from singletrack.models.core import IntegratorOptions, Model
from singletrack.models.limits import ActuatorLimits
from singletrack.mpc.controller import Controller
from singletrack.mpc.simulation.noise import Disturbance, MeasurementNoise
from singletrack.mpc.simulation.plant import scalar_output_names
from singletrack.mpc.simulation.termination import StopCondition

__all__ = ["RunSpec", "actuator_limits_of"]

# Relative tolerance when checking that control_period / dt and t_final / dt are integers:
# far above double rounding of a quotient (~1e-16), far below any intended fractional step.
_GRID_RTOL = 1e-9

_LIMITS_ACCEPTED = "None, 'model', ActuatorLimits or mapping name -> (lo, hi)"


@dataclass(frozen=True)
class RunSpec:
    """Everything `simulate` was asked to do, checked and in canonical form.

    Attributes
    ----------
    plant : Model
    controller : Controller
    x0 : numpy.ndarray, shape (n_x,)
        True initial state.
    p : numpy.ndarray, shape (n_p,)
        Plant parameters.
    u_init : numpy.ndarray, shape (n_u,), read-only
        Control assumed applied before ``t0``.
    t0, t_final, dt, control_period, measurement_delay : float
        s; ``t_final`` is the requested length of the run.
    n_steps : int
        Plant steps of the requested run.
    m : int
        ``control_period / dt``.
    n_delay : int
        ``measurement_delay / dt``.
    noise : MeasurementNoise or None
    seed : int
    disturbance : Disturbance or None
    limits : ActuatorLimits or None
        None: commands are applied as they are.
    integrator : IntegratorOptions
    stop_when : callable or None
    progress : bool
    outputs : tuple of str
        The plant's scalar outputs (what a sensor measures).
    """

    plant: Model
    controller: Controller
    x0: np.ndarray
    p: np.ndarray
    u_init: np.ndarray
    t0: float
    t_final: float
    dt: float
    control_period: float
    measurement_delay: float
    n_steps: int
    m: int
    n_delay: int
    noise: MeasurementNoise | None
    seed: int
    disturbance: Disturbance | None
    limits: ActuatorLimits | None
    integrator: IntegratorOptions
    stop_when: StopCondition | None
    progress: bool
    outputs: tuple[str, ...]

    @classmethod
    def build(cls, plant, controller, x0, t_final, dt, *, control_period, noise, seed, p, disturbance,
              actuator_limits, integrator, progress, stop_when, t0, u_init, measurement_delay) -> RunSpec:
        """Validate the arguments of `simulate` (see there for their meaning and the errors raised)."""
        _check_types(plant, controller, integrator, noise, disturbance, stop_when)
        seed = integer("seed", seed, minimum=0)
        t_final = positive("t_final", t_final, unit="s")
        dt = positive("dt", dt, unit="s")
        t0 = finite("t0", t0, unit="s")
        control_period = dt if control_period is None else positive("control_period", control_period, unit="s")
        m = _multiple("control_period", control_period, dt, minimum=1)
        n_steps = _n_steps(t_final, dt)
        measurement_delay = nonnegative("measurement_delay", measurement_delay, unit="s")
        n_delay = _multiple("measurement_delay", measurement_delay, dt, minimum=0)
        clash = sorted((set(plant.state_names) | set(plant.control_names)) & set(plant.output_names))
        if clash:
            raise ModelError(f"{plant.name}: outputs {clash} have the same names as states/controls; rename them")
        return cls(
            plant=plant, controller=controller, x0=_state_vector(plant, x0), p=_parameter_vector(plant, p),
            u_init=_control_vector(plant, u_init), t0=t0, t_final=t_final, dt=dt, control_period=control_period,
            measurement_delay=measurement_delay, n_steps=n_steps, m=m, n_delay=n_delay, noise=noise, seed=seed,
            disturbance=disturbance, limits=actuator_limits_of(plant, actuator_limits), integrator=integrator,
            stop_when=stop_when, progress=bool(progress), outputs=scalar_output_names(plant),
        )

    @property
    def with_du(self) -> bool:
        """A control disturbance acts."""
        return self.disturbance is not None and self.disturbance.control is not None

    @property
    def with_w(self) -> bool:
        """A right-hand-side (xdot) disturbance acts."""
        return self.disturbance is not None and self.disturbance.state is not None

    @property
    def n_calls(self) -> int:
        """Most controller calls the run can make: one every ``m`` steps."""
        return self.n_steps // self.m + 1

    @property
    def times(self) -> np.ndarray:
        """The plant grid ``t0 + k*dt``, k = 0..n_steps, s."""
        return self.t0 + self.dt * np.arange(self.n_steps + 1)

    def limit_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(lower, upper)`` in the plant's control order, shape (n_u,) each; None without limits."""
        if self.limits is None:
            return None
        names = self.plant.control_names
        return self.limits.lower(names), self.limits.upper(names)


def _check_types(plant, controller, integrator, noise, disturbance, stop_when) -> None:
    instance_of("plant", plant, Model, "singletrack.models.core.Model")
    if not isinstance(controller, Controller):
        raise ConfigError(
            f"controller of type {type(controller).__name__} does not implement Controller "
            "(reset(t0, x0) and step(t, y) -> (u, info))"
        )
    instance_of("integrator", integrator, IntegratorOptions)
    if noise is not None:
        instance_of("noise", noise, MeasurementNoise, "MeasurementNoise or None")
    if disturbance is not None:
        instance_of("disturbance", disturbance, Disturbance, "Disturbance(control=..., state=...) or None")
    if stop_when is not None and not callable(stop_when):
        raise ConfigError(f"stop_when of type {type(stop_when).__name__}; accepted: callable (t, x) -> str | None")


def _multiple(name: str, value: float, dt: float, *, minimum: int) -> int:
    """``value / dt`` as an integer >= ``minimum`` (within a relative 1e-9), else `ConfigError`."""
    ratio = value / dt
    k = round(ratio)
    if k < minimum or abs(ratio - k) > _GRID_RTOL * max(1.0, ratio):
        raise ConfigError(
            f"{name} = {value!r} is not an integer multiple of dt = {dt!r} "
            f"(ratio {ratio!r}); accepted: k*dt with integer k >= {minimum}"
        )
    return k


def _n_steps(t_final: float, dt: float) -> int:
    """``floor(t_final / dt)``, rounded to the nearest integer when within a relative 1e-9."""
    q = t_final / dt
    n_steps = round(q) if abs(q - round(q)) <= _GRID_RTOL * max(1.0, q) else math.floor(q)
    if n_steps < 1:
        raise ConfigError(f"t_final = {t_final!r} is shorter than dt = {dt!r}; accepted: t_final >= dt")
    return n_steps


def _state_vector(model: Model, x0) -> np.ndarray:
    names = model.state_names
    if isinstance(x0, Mapping):
        unknown = sorted(set(x0) - set(names))
        missing = [n for n in names if n not in x0]
        if unknown or missing:
            raise ModelError(
                f"x0 mapping: unknown states {unknown}, missing states {missing}; expected keys {list(names)}"
            )
        x0 = [x0[n] for n in names]
    try:
        arr = np.array(x0, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"x0 = {x0!r} is not numeric; expected shape ({model.nx},) for states {list(names)}") from exc
    if arr.shape != (model.nx,):
        raise ModelError(f"x0 has shape {arr.shape}, expected ({model.nx},) for states {list(names)}")
    return arr


def _parameter_vector(model: Model, p) -> np.ndarray:
    if p is None:
        return model.p_default.astype(float).copy()
    if isinstance(p, Mapping):
        unknown = sorted(set(p) - set(model.parameter_names))
        if unknown:
            raise ConfigError(f"p: unknown parameters {unknown}; known: {list(model.parameter_names)}")
        return model.parameters(**p)
    arr = np.array(p, dtype=float).reshape(-1) if np.ndim(p) <= 1 else np.array(p, dtype=float)
    if arr.shape != (model.n_p,):
        raise ModelError(f"p has shape {np.shape(p)}, expected ({model.n_p},) for parameters "
                         f"{list(model.parameter_names)}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"p contains NaN/inf: {dict(zip(model.parameter_names, arr.tolist()))}")
    return arr


def _control_vector(model: Model, u_init) -> np.ndarray:
    nu = model.nu
    if u_init is None:
        u = np.zeros(nu)
    else:
        u = np.array(u_init, dtype=float).reshape(-1) if np.ndim(u_init) <= 1 else np.array(u_init, dtype=float)
        if u.shape != (nu,):
            raise ModelError(f"u_init has shape {np.shape(u_init)}, expected ({nu},) for controls "
                             f"{list(model.control_names)}")
    if not np.all(np.isfinite(u)):
        raise ConfigError(f"u_init = {u.tolist()} contains NaN/inf; accepted: finite ({nu},) array")
    u.setflags(write=False)
    return u


def actuator_limits_of(model: Model, value) -> ActuatorLimits | None:
    """The ``actuator_limits`` argument of `simulate` as an `ActuatorLimits` on ``model``'s controls.

    Parameters
    ----------
    model : Model
    value : None, "model", ActuatorLimits or mapping control name -> (lo, hi)
        ``"model"`` takes the plant's control bounds (``model.u.lower``/``upper``).

    Returns
    -------
    ActuatorLimits or None
        None when ``value`` is None (no clipping).

    Raises
    ------
    ConfigError
        Another string, another type, a name that is not a control, ``lo > hi`` or NaN.
    """
    if value is None:
        return None
    if isinstance(value, str):
        if value != "model":
            raise ConfigError(f"actuator_limits = {value!r}; accepted: {_LIMITS_ACCEPTED}")
        value = {v.name: (lo, hi) for v, lo, hi in zip(model.u, model.u.lower, model.u.upper)}
    limits = value if isinstance(value, ActuatorLimits) else ActuatorLimits(value)
    for name in limits.names:
        if name not in model.u:
            raise ConfigError(f"actuator_limits: unknown control {name!r}; known: {list(model.control_names)}")
    return limits
