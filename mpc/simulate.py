"""Closed-loop simulation: plant `Model` + `Controller` with sample-and-hold, noise, limits.

`simulate` integrates a plant ``xdot = f(x, u, p) [+ w(t, x)]`` on a fixed grid
``t_k = t0 + k*dt`` with the step map of `Model.discretize` (RK4 substeps by
default, CVODES/IDAS through `IntegratorOptions`). Every ``control_period``
(an integer multiple ``m`` of ``dt``) the controller receives a noisy
`Measurement` and returns a control that is clipped to the actuator limits and
held for the next ``m`` plant steps.

Dataset layout (returned by `simulate`)
---------------------------------------
Dimensions

* ``time`` (K+1 samples, s): the plant grid ``t0 + k*dt``, k = 0..K. K = n_steps
  unless the run stopped early.
* ``control_time`` (one sample per controller call, s): ``t0 + j*m*dt`` for
  every ``j*m < K``; the controller is not called at the final sample, whose
  control would act after the run. Its values are bit-identical to the
  matching ``time`` values, so ``ds.phi_b.sel(time=ds.control_time)`` picks
  the true state at control instants.

Data variables on ``time`` (attribute ``units``; ``kind`` says which group)

* every state, by ``model.x`` name (``kind="state"``);
* every control, by ``model.u`` name, *as applied* after actuator limits
  (``kind="control"``). ``u[k]`` acts on ``[t_k, t_{k+1})``; the last sample
  repeats the held value (NaN if no control was ever applied);
* every model output, by name (``kind="output"``), evaluated once at the end
  for the whole trajectory as ``h(x_k, u_k + d_u,k, p)``. Scalar outputs are
  1-D; a vector output gets an extra dimension ``<name>_index``, a matrix
  output ``<name>_row`` and ``<name>_col``;
* with a `Disturbance`: ``dist_u_<control>`` and/or ``dist_x_<state>``
  (``kind="disturbance"``), the values held over each plant step.

Data variables on ``control_time``

* ``meas_<name>`` for each variable with a noise standard deviation in the
  `MeasurementNoise` spec (``kind="measurement"``): the value the controller
  saw. Other measured values equal the true ones (states at control instants;
  outputs ``h(x_k, u_{k-1})``, see `Measurement`);
* ``cmd_<control>``: the controller's command before limits (``kind="command"``);
* ``clipped_<control>`` (bool) when ``actuator_limits`` is given (``kind="clip"``);
* ``info_<key>`` for every numeric, bool or string scalar that the controller
  put in its info dict (``kind="info"``): int64, bool, float64 or str. A key
  missing (or None) at some call is NaN there, the variable then being float64
  (ints and bools as 0/1), or ``""`` for strings. Non-scalar values (arrays,
  dicts) are not stored; their keys are listed in ``attrs["info_skipped"]``;
* ``controller_wall_time`` (s): wall time of each ``controller.step`` call.

Global attributes (all NetCDF-safe: str, int, float)

``model``, ``controller``, ``t0``, ``t_final`` (requested), ``dt``,
``control_period``, ``n_steps`` (requested), ``seed``, ``measurement_delay`` (s), ``noise`` (JSON, std by
name in SI/rad), ``parameters`` (JSON name->value), ``integrator`` (JSON),
``actuator_limits`` (JSON), ``clip_counts`` (JSON name->count), ``termination``
(a `Termination` value), ``termination_time`` (s), ``termination_detail``
(offending variable names or the ``stop_when`` reason), ``nonfinite_outputs``
(JSON list), ``info_skipped`` (JSON list of info keys that were not scalars),
``loop_wall_time`` (s, set-up and time loop), ``steps_per_second`` (plant
steps over ``loop_wall_time``) and ``wall_time`` (s, the whole call).
"""

from __future__ import annotations

import json
import math
import time as _time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from enum import Enum
from types import MappingProxyType
from typing import Any

import casadi as ca
import numpy as np
import xarray as xr

from singletrack.errors import ConfigError, ModelError
from singletrack.models.core import IntegratorOptions, Model
from singletrack.mpc.controller import Controller, Measurement

__all__ = [
    "simulate",
    "roll_limit",
    "MeasurementNoise",
    "Disturbance",
    "SimulationWarning",
    "Termination",
]

_DEG = math.pi / 180.0


def roll_limit(model: Model, degrees: float = 60.0, state: str = "phi_b") -> Callable[[float, np.ndarray], str | None]:
    """A ``stop_when`` for `simulate` that ends the run when ``|state| > degrees`` (a fall).

    Parameters
    ----------
    model : Model
        Model whose state ``state`` (rad) is watched.
    degrees : float
        Limit, deg (> 0).
    state : str
        State name.
    """
    if not (degrees > 0 and math.isfinite(degrees)):
        raise ConfigError(f"roll_limit: degrees = {degrees!r}; accepted: finite > 0")
    i, limit = model.x.index(state), degrees * _DEG
    reason = f"fall: |{state}| > {degrees:g} deg"
    return lambda t, x: reason if abs(x[i]) > limit else None

# Relative tolerance when checking that control_period / dt and t_final / dt are integers:
# far above double rounding of a quotient (~1e-16), far below any intended fractional step.
_GRID_RTOL = 1e-9


class SimulationWarning(UserWarning):
    """A simulation stopped or produced non-finite values; the dataset attributes say where."""


class Termination(str, Enum):
    """Why a simulation ended (stored as ``ds.attrs["termination"]``)."""

    COMPLETED = "completed"
    STOP_WHEN = "stop_when"
    NAN_STATE = "nan_state"
    NAN_CONTROL = "nan_control"
    NAN_DISTURBANCE = "nan_disturbance"
    INTEGRATOR_ERROR = "integrator_error"


def _normalize_unit(unit: str) -> str:
    return unit.replace(" ", "").replace("**", "^").replace("s-2", "s^-2")


_ACCEL_UNITS = {"m/s^2", "ms^-2", "m/s2"}


@dataclass(frozen=True)
class MeasurementNoise:
    """Additive zero-mean white Gaussian measurement noise, by variable name.

    Parameters
    ----------
    std : Mapping[str, float]
        Standard deviation per state or scalar-output name, in that variable's
        SI unit (rad for angles). Stored as a sorted tuple of pairs so the
        object is immutable and hashable.

    Notes
    -----
    At each control instant the simulator draws one standard normal vector
    from ``numpy.random.Generator(PCG64(seed))``; all draws for the run are
    made up front in a fixed order (states in model order, then outputs in
    model order), so two controllers simulated with the same seed see the
    same noise sequence, whatever they do and however long they survive.
    Names are checked against the plant in `simulate`: an unknown name raises
    `ConfigError`.
    """

    std: tuple[tuple[str, float], ...] = field(default=())

    def __post_init__(self) -> None:
        raw = self.std
        items = raw.items() if isinstance(raw, Mapping) else raw
        try:
            pairs = [(str(k), float(v)) for k, v in items]
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"MeasurementNoise.std = {raw!r}; accepted: mapping name -> float") from exc
        names = [k for k, _ in pairs]
        if len(set(names)) != len(names):
            raise ConfigError(f"MeasurementNoise.std has duplicate names: {names}")
        for k, v in pairs:
            if not (math.isfinite(v) and v >= 0.0):
                raise ConfigError(f"MeasurementNoise.std[{k!r}] = {v!r}; accepted: finite >= 0")
        object.__setattr__(self, "std", tuple(sorted(pairs)))

    def as_dict(self) -> dict[str, float]:
        """Standard deviations by name (SI units, rad for angles)."""
        return dict(self.std)

    def scaled(self, k: float) -> "MeasurementNoise":
        """Noise with every standard deviation multiplied by ``k`` (>= 0), e.g. 3 for robustness runs."""
        k = float(k)
        if not (math.isfinite(k) and k >= 0):
            raise ConfigError(f"MeasurementNoise.scaled: k = {k!r}; accepted: finite >= 0")
        return MeasurementNoise({n: s * k for n, s in self.std})

    @classmethod
    def dissertation(cls, model: Model) -> "MeasurementNoise":
        """The noise of §2.6.3 (Zhang 2014) mapped onto a model's variables.

        "We add white noise with standard variations 0.02 m/s, 0.005 m/s^2,
        0.3 degs, and 0.6 degs to velocity, acceleration, roll angle, and yaw
        angle measurements."

        * every state with unit ``m/s`` (e.g. ``v_rx``, ``v_ry``) -> 0.02 m/s;
        * every state or scalar output with unit ``m/s^2`` -> 0.005 m/s^2;
        * ``phi_b`` (roll) -> 0.3 deg = 5.236e-3 rad, ``psi`` (yaw) -> 0.6 deg
          = 1.047e-2 rad, when the model has them.

        Angular rates (rad/s) and positions are noise-free, as in the text.

        Parameters
        ----------
        model : Model

        Returns
        -------
        MeasurementNoise
        """
        std: dict[str, float] = {}
        for v in model.x:
            unit = _normalize_unit(v.unit)
            if unit == "m/s":
                std[v.name] = 0.02
            elif unit in _ACCEL_UNITS:
                std[v.name] = 0.005
        for name, unit in model.output_units.items():
            if _normalize_unit(unit) in _ACCEL_UNITS and name in _scalar_output_names(model):
                std[name] = 0.005
        if "phi_b" in model.x:
            std["phi_b"] = 0.3 * _DEG
        if "psi" in model.x:
            std["psi"] = 0.6 * _DEG
        return cls(std)


@dataclass(frozen=True)
class Disturbance:
    """Exogenous inputs acting on the plant (not seen by the controller).

    Parameters
    ----------
    control : callable ``(t, x) -> array (n_u,)``, optional
        Added to the applied control *after* actuator limits (an input torque
        or force disturbance acting beside the actuator). Units of the controls.
    state : callable ``(t, x) -> array (n_x,)``, optional
        Added to the right-hand side: ``xdot = f(x, u, p) + w``. Units of
        ``xdot`` (state unit per s).

    Notes
    -----
    Both are evaluated at the start of each plant step with the true
    ``(t_k, x_k)`` and held constant over ``[t_k, t_{k+1})``. A non-finite
    value stops the run with ``termination="nan_disturbance"``.
    """

    control: Callable[[float, np.ndarray], Any] | None = None
    state: Callable[[float, np.ndarray], Any] | None = None

    def __post_init__(self) -> None:
        for label in ("control", "state"):
            fn = getattr(self, label)
            if fn is not None and not callable(fn):
                raise ConfigError(f"Disturbance.{label} of type {type(fn).__name__}; accepted: callable (t, x) -> array")


# --------------------------------------------------------------------------- helpers
def _scalar_output_names(model: Model) -> tuple[str, ...]:
    h = model.output_function
    if h is None:
        return ()
    return tuple(n for n in model.output_names if h.size_out(n) == (1, 1))


def _positive(value, label: str) -> float:
    try:
        val = float(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{label} = {value!r}; accepted: finite float > 0") from exc
    if not (math.isfinite(val) and val > 0):
        raise ConfigError(f"{label} = {value!r}; accepted: finite float > 0")
    return val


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
        raise ModelError(f"p has shape {np.shape(p)}, expected ({model.n_p},) for parameters {list(model.parameter_names)}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"p contains NaN/inf: {dict(zip(model.parameter_names, arr.tolist()))}")
    return arr


def _limits(model: Model, actuator_limits) -> tuple[np.ndarray, np.ndarray] | None:
    if actuator_limits is None:
        return None
    if isinstance(actuator_limits, str):
        if actuator_limits != "model":
            raise ConfigError(f"actuator_limits = {actuator_limits!r}; accepted: None, 'model' or mapping name -> (lo, hi)")
        return model.u.lower.copy(), model.u.upper.copy()
    if not isinstance(actuator_limits, Mapping):
        raise ConfigError(
            f"actuator_limits of type {type(actuator_limits).__name__}; accepted: None, 'model' or mapping name -> (lo, hi)"
        )
    lo = np.full(model.nu, -np.inf)
    hi = np.full(model.nu, np.inf)
    for name, bounds in actuator_limits.items():
        if name not in model.u:
            raise ConfigError(f"actuator_limits: unknown control {name!r}; known: {list(model.control_names)}")
        try:
            a, b = (float(v) for v in bounds)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"actuator_limits[{name!r}] = {bounds!r}; accepted: (lo, hi) floats") from exc
        if math.isnan(a) or math.isnan(b) or a > b:
            raise ConfigError(f"actuator_limits[{name!r}] = {bounds!r}; accepted: lo <= hi, not NaN")
        i = model.u.index(name)
        lo[i], hi[i] = a, b
    return lo, hi


class _Buffered:
    """Low-overhead numeric evaluation of a dense casadi.Function via its buffer API.

    ``Function.__call__`` costs ~50 us of Python/DM conversion per call; the
    buffer evaluates in-place on numpy arrays for ~0.2 us of overhead.
    """

    def __init__(self, fun: ca.Function, args: list[np.ndarray]) -> None:
        self.fun = fun
        self.args = args
        self.res = np.zeros(fun.nnz_out(0))
        for i in range(fun.n_in()):
            if fun.nnz_in(i) != fun.numel_in(i):
                raise ModelError(f"{fun.name()}: input {i} is sparse; the simulator needs dense inputs")
        if fun.nnz_out(0) != fun.numel_out(0):
            raise ModelError(f"{fun.name()}: output 0 is sparse; the simulator needs a dense output")
        self._buf, self._eval = fun.buffer()
        for i, a in enumerate(args):
            self._buf.set_arg(i, memoryview(a))
        self._buf.set_res(0, memoryview(self.res))

    def __call__(self) -> np.ndarray:
        self._eval()
        return self.res


def _plant_step(model: Model, dt: float, options: IntegratorOptions, with_w: bool) -> ca.Function:
    """``F(x, u, p[, w]) -> x_next`` built once; with ``w`` an additive xdot held over the step."""
    if not with_w:
        return model.discretize(dt, options)
    xs, us, ps = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu), ca.SX.sym("p", model.n_p)
    ws = ca.SX.sym("w", model.nx)
    xdot = model.f(xs, us, ps) + ws
    aug = Model.from_casadi(
        f"{model.name}_disturbed",
        xs,
        ca.vertcat(us, ws),
        xdot,
        ps if model.n_p else None,
        state_names=model.state_names,
        control_names=list(model.control_names) + [f"w_{n}" for n in model.state_names],
        parameter_names=model.parameter_names if model.n_p else None,
        p_default=model.p_default if model.n_p else None,
    )
    F = aug.discretize(dt, options)
    xm, um, pm, wm = (ca.MX.sym(n, k) for n, k in (("x", model.nx), ("u", model.nu), ("p", model.n_p), ("w", model.nx)))
    return ca.Function(f"{model.name}_step_w", [xm, um, pm, wm], [F(xm, ca.vertcat(um, wm), pm)],
                       ["x", "u", "p", "w"], ["x_next"])


def _scalar_output_function(model: Model, names: tuple[str, ...]) -> ca.Function | None:
    if not names:
        return None
    h = model.output_function
    xs, us, ps = ca.MX.sym("x", model.nx), ca.MX.sym("u", model.nu), ca.MX.sym("p", model.n_p)
    res = h(x=xs, u=us, p=ps)
    return ca.Function(f"{model.name}_h_scalar", [xs, us, ps], [ca.vertcat(*[res[n] for n in names])])


def _as_info_scalar(value):
    """Info value as bool/int/float/str, or None if it is not a scalar."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, str):
        return value
    if isinstance(value, Enum):
        return _as_info_scalar(value.value) if not isinstance(value.value, Enum) else str(value)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return _as_info_scalar(value.item())
    return None


def _info_arrays(infos: list[dict]) -> tuple[dict[str, np.ndarray], list[str]]:
    """Per-call info dicts -> one array per key (control_time), and the keys skipped as non-scalar.

    A key absent (or None) at some call is NaN for numbers and bools (stored as
    float then), ``""`` for strings.
    """
    keys: list = []
    for d in infos:
        for k in d:
            if k not in keys:
                keys.append(k)
    out: dict[str, np.ndarray] = {}
    skipped: list[str] = []
    n = len(infos)
    for k in keys:
        raw = [d.get(k) for d in infos]
        vals = [None if v is None else _as_info_scalar(v) for v in raw]
        if any(v is None and r is not None for v, r in zip(vals, raw)):
            skipped.append(str(k))  # some value is an array, list, dict...
            continue
        present = [v for v in vals if v is not None]
        full = len(present) == n
        if all(isinstance(v, str) for v in present):
            out[str(k)] = np.array(["" if v is None else v for v in vals], dtype=str)
        elif all(isinstance(v, bool) for v in present) and full:
            out[str(k)] = np.array(vals, dtype=bool)
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in present) and full:
            out[str(k)] = np.array(vals, dtype=np.int64)
        elif all(isinstance(v, (bool, int, float)) for v in present):
            out[str(k)] = np.array([np.nan if v is None else float(v) for v in vals], dtype=float)
        else:
            skipped.append(str(k))  # mixed strings and numbers
    return out, skipped


def _finite(arr: np.ndarray) -> bool:
    # ~0.5 us for a short vector, vs ~3 us for np.all(np.isfinite(arr)): this runs every step.
    return all(map(math.isfinite, arr.tolist()))


def _nonfinite_names(arr: np.ndarray, names) -> list[str]:
    return [n for n, v in zip(names, arr) if not math.isfinite(v)]


# --------------------------------------------------------------------------- simulate
def simulate(
    plant: Model,
    controller: Controller,
    x0,
    t_final: float,
    dt: float,
    control_period: float | None = None,
    noise: MeasurementNoise | None = None,
    seed: int = 0,
    p=None,
    disturbance: Disturbance | None = None,
    actuator_limits: Mapping[str, tuple[float, float]] | str | None = None,
    integrator: IntegratorOptions = IntegratorOptions(),
    progress: bool = False,
    stop_when: Callable[[float, np.ndarray], str | None] | None = None,
    *,
    t0: float = 0.0,
    u_init=None,
    measurement_delay: float = 0.0,
) -> xr.Dataset:
    """Simulate a plant in closed loop with a sample-and-hold controller.

    Parameters
    ----------
    plant : Model
        The plant, ``xdot = f(x, u, p)``.
    controller : Controller
        Called every ``control_period`` with a `Measurement`; see
        `singletrack.mpc.controller`. ``FeedForward`` gives open loop.
    x0 : array_like, shape (n_x,), or mapping state name -> float
        True initial state.
    t_final : float
        Length of the run, s (> 0). The plant grid has
        ``n_steps = floor(t_final/dt)`` steps (rounded to the nearest integer
        when within a relative 1e-9), the last sample at ``t0 + n_steps*dt``.
    dt : float
        Plant step, s (> 0); also the output sampling interval.
    control_period : float, optional
        Controller period, s; an integer multiple of ``dt`` (default ``dt``),
        else `ConfigError`.
    noise : MeasurementNoise, optional
        Measurement noise; None for exact measurements.
    seed : int
        Seed of ``numpy.random.Generator(PCG64(seed))`` for the noise.
    p : array_like, shape (n_p,), or mapping name -> float, optional
        Plant parameters (a mapping overrides entries of ``plant.p_default``).
    disturbance : Disturbance, optional
        Additive control and/or xdot disturbance; see `Disturbance`.
    actuator_limits : mapping control name -> (lo, hi), or "model", optional
        Commands are clipped to ``[lo, hi]`` before being applied; ``"model"``
        uses the plant's control bounds. Clip events are recorded.
    integrator : IntegratorOptions
        Plant discretization over one ``dt`` (default RK4, one substep).
    progress : bool
        Show a ``rich`` progress bar.
    stop_when : callable ``(t, x) -> str | None``, optional
        Checked at ``t0`` and after every plant step on the true state; a
        truthy return stops the run (that sample is kept) and is recorded as
        ``termination_detail``.
    t0 : float, keyword-only
        Initial time, s.
    u_init : array_like, shape (n_u,), keyword-only, optional
        Control assumed applied before ``t0``: the ``u_prev`` of the first
        `Measurement` and the control in outputs measured at ``t0``.
        Defaults to zeros.
    measurement_delay : float, keyword-only
        Sensor delay, s (>= 0, an integer multiple ``d`` of ``dt``; default 0).
        The `Measurement` at the control instant ``t_k`` carries the state
        ``x_{k-d}`` (plus that instant's noise draw) and the outputs
        ``h(x_{k-d}, u_{k-d-1})``; its ``t`` is ``t_{k-d}``. Before ``t0 + delay``
        the sensor delivers the initial sample (``x0``, outputs with
        ``u_init``). ``y.u_prev`` stays the control applied over the last step
        (the controller knows its own commands). The noise sequence is the same
        as without delay. ``0`` reproduces the undelayed run bit for bit.

    Returns
    -------
    xarray.Dataset
        See the module docstring for the layout.

    Raises
    ------
    ModelError
        ``x0``, ``p``, ``u_init`` or a returned control of the wrong shape;
        state/output name clash.
    ConfigError
        Non-positive or non-finite ``t_final``/``dt``/``control_period``,
        ``control_period`` not a multiple of ``dt``, unknown noise or limit
        names, a controller that does not implement `Controller`.

    Warns
    -----
    SimulationWarning
        When the run stops on a non-finite state, control or disturbance, or an
        integrator error, or when outputs are non-finite; the attributes
        ``termination``, ``termination_time`` and ``termination_detail`` say
        where and which variables.
    """
    wall0 = _time.perf_counter()
    if not isinstance(plant, Model):
        raise ConfigError(f"plant of type {type(plant).__name__}; accepted: singletrack.models.core.Model")
    if not isinstance(controller, Controller):
        raise ConfigError(
            f"controller of type {type(controller).__name__} does not implement Controller "
            "(reset(t0, x0) and step(t, y) -> (u, info))"
        )
    if not isinstance(integrator, IntegratorOptions):
        raise ConfigError(f"integrator of type {type(integrator).__name__}; accepted: IntegratorOptions")
    if noise is not None and not isinstance(noise, MeasurementNoise):
        raise ConfigError(f"noise of type {type(noise).__name__}; accepted: MeasurementNoise or None")
    if disturbance is not None and not isinstance(disturbance, Disturbance):
        raise ConfigError(
            f"disturbance of type {type(disturbance).__name__}; accepted: Disturbance(control=..., state=...) or None"
        )
    if stop_when is not None and not callable(stop_when):
        raise ConfigError(f"stop_when of type {type(stop_when).__name__}; accepted: callable (t, x) -> str | None")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed = {seed!r}; accepted: integer >= 0")
    seed = int(seed)
    t_final = _positive(t_final, "t_final")
    dt = _positive(dt, "dt")
    try:
        t0 = float(t0)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"t0 = {t0!r}; accepted: finite float") from exc
    if not math.isfinite(t0):
        raise ConfigError(f"t0 = {t0!r}; accepted: finite float")
    control_period = dt if control_period is None else _positive(control_period, "control_period")
    ratio = control_period / dt
    m = round(ratio)
    if m < 1 or abs(ratio - m) > _GRID_RTOL * max(1.0, ratio):
        raise ConfigError(
            f"control_period = {control_period!r} is not an integer multiple of dt = {dt!r} "
            f"(ratio {ratio!r}); accepted: k*dt with integer k >= 1"
        )
    q = t_final / dt
    n_steps = round(q) if abs(q - round(q)) <= _GRID_RTOL * max(1.0, q) else math.floor(q)
    if n_steps < 1:
        raise ConfigError(f"t_final = {t_final!r} is shorter than dt = {dt!r}; accepted: t_final >= dt")

    nx, nu = plant.nx, plant.nu
    x_names, u_names = plant.state_names, plant.control_names
    x0 = _state_vector(plant, x0)
    pv = _parameter_vector(plant, p)
    if u_init is None:
        u_prev = np.zeros(nu)
    else:
        u_prev = np.array(u_init, dtype=float).reshape(-1) if np.ndim(u_init) <= 1 else np.array(u_init, dtype=float)
        if u_prev.shape != (nu,):
            raise ModelError(f"u_init has shape {np.shape(u_init)}, expected ({nu},) for controls {list(u_names)}")
    if not _finite(u_prev):
        raise ConfigError(f"u_init = {u_prev.tolist()} contains NaN/inf; accepted: finite ({nu},) array")
    try:
        measurement_delay = float(measurement_delay)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"measurement_delay = {measurement_delay!r}; accepted: finite float >= 0 (s)") from exc
    if not (math.isfinite(measurement_delay) and measurement_delay >= 0.0):
        raise ConfigError(f"measurement_delay = {measurement_delay!r}; accepted: finite float >= 0 (s)")
    q_delay = measurement_delay / dt
    n_delay = round(q_delay)
    if abs(q_delay - n_delay) > _GRID_RTOL * max(1.0, q_delay):
        raise ConfigError(
            f"measurement_delay = {measurement_delay!r} is not an integer multiple of dt = {dt!r} "
            f"(ratio {q_delay!r}); accepted: k*dt with integer k >= 0"
        )
    u_prev.setflags(write=False)
    u_prev_plant = u_prev  # what the plant got (with a control disturbance); outputs are measured with it
    u_init_plant = u_prev  # the control "before t0", for outputs measured with a delay before t0 + delay
    limits = _limits(plant, actuator_limits)

    out_scalar = _scalar_output_names(plant)
    clash = sorted((set(x_names) | set(u_names)) & set(plant.output_names))
    if clash:
        raise ModelError(f"{plant.name}: outputs {clash} have the same names as states/controls; rename them")

    # Noise: indices into the state vector and into the scalar-output vector.
    spec = noise.as_dict() if noise is not None else {}
    unknown = sorted(set(spec) - set(x_names) - set(out_scalar))
    if unknown:
        raise ConfigError(
            f"noise: unknown variables {unknown}; accepted: states {list(x_names)} or scalar outputs {list(out_scalar)}"
        )
    noisy_x = [(i, n, spec[n]) for i, n in enumerate(x_names) if spec.get(n, 0.0) > 0]
    noisy_y = [(i, n, spec[n]) for i, n in enumerate(out_scalar) if spec.get(n, 0.0) > 0]
    n_ctrl_max = n_steps // m + 1
    rng = np.random.Generator(np.random.PCG64(seed))
    n_noisy = len(noisy_x) + len(noisy_y)
    # All draws up front (fixed order) so every controller sees the same sequence.
    draws = rng.standard_normal((n_ctrl_max, n_noisy)) if n_noisy else np.zeros((n_ctrl_max, 0))
    sig = np.array([s for _, _, s in noisy_x] + [s for _, _, s in noisy_y])
    draws *= sig
    ix_noisy = np.array([i for i, _, _ in noisy_x], dtype=int)
    iy_noisy = np.array([i for i, _, _ in noisy_y], dtype=int)

    # Numeric functions, built once.
    with_w = disturbance is not None and disturbance.state is not None
    with_du = disturbance is not None and disturbance.control is not None
    F = _plant_step(plant, dt, integrator, with_w)
    x_in, u_in, p_in, w_in = np.zeros(nx), np.zeros(nu), pv.copy(), np.zeros(nx)
    step_fn = _Buffered(F, [x_in, u_in, p_in] + ([w_in] if with_w else []))
    h_fun = _scalar_output_function(plant, out_scalar)
    hx_in, hu_in = np.zeros(nx), np.zeros(nu)
    h_eval = _Buffered(h_fun, [hx_in, hu_in, p_in]) if h_fun is not None else None

    # Storage.
    times = t0 + dt * np.arange(n_steps + 1)
    X = np.full((n_steps + 1, nx), np.nan)
    U = np.full((n_steps + 1, nu), np.nan)
    DU = np.zeros((n_steps + 1, nu)) if with_du else None
    W = np.zeros((n_steps + 1, nx)) if with_w else None
    CMD = np.full((n_ctrl_max, nu), np.nan)
    CLIP = np.zeros((n_ctrl_max, nu), dtype=bool)
    MEAS = np.full((n_ctrl_max, n_noisy), np.nan)
    CWALL = np.full(n_ctrl_max, np.nan)
    infos: list[dict] = []
    state_index = MappingProxyType({n: i for i, n in enumerate(x_names)})

    termination = Termination.COMPLETED
    term_time = float(times[-1])
    term_detail = ""
    last = 0  # index of the last kept sample
    n_ctrl = 0
    u_hold = np.full(nu, np.nan)

    def _warn(msg: str) -> None:
        warnings.warn(f"simulate({plant.name}): {msg}", SimulationWarning, stacklevel=3)

    X[0] = x0
    bar = None
    if progress:
        from rich.progress import Progress

        bar = Progress(transient=False)
        bar.start()
        task = bar.add_task(f"simulate {plant.name}", total=n_steps)
        bar_every = max(1, n_steps // 200)

    try:
        if not np.all(np.isfinite(x0)):
            termination = Termination.NAN_STATE
            term_time, term_detail = t0, ",".join(_nonfinite_names(x0, x_names))
            _warn(f"x0 is not finite in {term_detail}; nothing simulated")
        else:
            controller.reset(t0, x0.copy())
            if stop_when is not None:
                reason = stop_when(t0, x0.copy())
                if reason:
                    termination, term_time = Termination.STOP_WHEN, t0
                    term_detail = reason if isinstance(reason, str) else "stop_when returned True"
            k = 0
            while termination is Termination.COMPLETED and k < n_steps:
                xk = X[k]
                tk = float(times[k])
                if k % m == 0:
                    # ---- measure, call the controller, limit
                    j = n_ctrl
                    if n_delay:
                        kd = k - n_delay  # the sample the (delayed) sensor delivers now
                        x_meas = X[kd] if kd >= 0 else X[0]
                        if kd - 1 >= 0:
                            u_meas = U[kd - 1] + DU[kd - 1] if with_du else U[kd - 1]
                        else:
                            u_meas = u_init_plant
                        t_meas = float(times[max(kd, 0)])
                    else:
                        x_meas, u_meas, t_meas = xk, u_prev_plant, tk
                    xm = x_meas.copy()
                    if noisy_x:
                        xm[ix_noisy] += draws[j, : len(noisy_x)]
                    ym: dict[str, float] = {}
                    if h_eval is not None:
                        hx_in[:] = x_meas
                        hu_in[:] = u_meas
                        yv = h_eval().copy()
                        if noisy_y:
                            yv[iy_noisy] += draws[j, len(noisy_x):]
                        ym = dict(zip(out_scalar, yv.tolist()))
                        if noisy_y:
                            MEAS[j, len(noisy_x):] = yv[iy_noisy]
                    if noisy_x:
                        MEAS[j, : len(noisy_x)] = xm[ix_noisy]
                    y = Measurement(t_meas, xm, ym, u_prev, x_names, state_index)
                    c0 = _time.perf_counter()
                    result = controller.step(tk, y)
                    CWALL[j] = _time.perf_counter() - c0
                    if not (isinstance(result, tuple) and len(result) == 2 and isinstance(result[1], Mapping)):
                        raise ConfigError(
                            f"{type(controller).__name__}.step returned {type(result).__name__}; "
                            "accepted: tuple (u, info) with info a dict"
                        )
                    u_raw, info = result
                    try:
                        u_cmd = np.array(u_raw, dtype=float).reshape(-1)
                    except (TypeError, ValueError) as exc:
                        raise ModelError(f"{type(controller).__name__}.step returned non-numeric u = {u_raw!r}") from exc
                    if u_cmd.shape != (nu,):
                        raise ModelError(
                            f"{type(controller).__name__}.step returned u of shape {np.shape(u_raw)}, "
                            f"expected ({nu},) for controls {list(u_names)}"
                        )
                    CMD[j] = u_cmd
                    infos.append(dict(info))
                    n_ctrl += 1
                    if not _finite(u_cmd):
                        termination, term_time = Termination.NAN_CONTROL, tk
                        term_detail = ",".join(_nonfinite_names(u_cmd, u_names))
                        _warn(f"controller returned non-finite {term_detail} at t = {tk:g} s; stopped there")
                        break
                    if limits is not None:
                        u_new = np.clip(u_cmd, limits[0], limits[1])
                        CLIP[j] = u_new != u_cmd
                        u_hold = u_new
                    else:
                        u_hold = u_cmd
                # ---- plant step with the held control
                u_plant = u_hold
                if with_du:
                    du = np.array(disturbance.control(tk, xk.copy()), dtype=float).reshape(-1)
                    if du.shape != (nu,):
                        raise ModelError(f"Disturbance.control returned shape {du.shape}, expected ({nu},)")
                    if not _finite(du):
                        termination, term_time = Termination.NAN_DISTURBANCE, tk
                        term_detail = ",".join(_nonfinite_names(du, u_names))
                        _warn(f"control disturbance non-finite in {term_detail} at t = {tk:g} s; stopped there")
                        break
                    u_plant = u_hold + du
                if with_w:
                    wv = np.array(disturbance.state(tk, xk.copy()), dtype=float).reshape(-1)
                    if wv.shape != (nx,):
                        raise ModelError(f"Disturbance.state returned shape {wv.shape}, expected ({nx},)")
                    if not _finite(wv):
                        termination, term_time = Termination.NAN_DISTURBANCE, tk
                        term_detail = ",".join(_nonfinite_names(wv, x_names))
                        _warn(f"state disturbance non-finite in {term_detail} at t = {tk:g} s; stopped there")
                        break
                    W[k] = wv
                    w_in[:] = wv
                if with_du:
                    DU[k] = du
                U[k] = u_hold
                x_in[:] = xk
                u_in[:] = u_plant
                try:
                    xn = step_fn()
                except RuntimeError as exc:
                    termination, term_time = Termination.INTEGRATOR_ERROR, float(times[k + 1])
                    term_detail = str(exc).strip().splitlines()[-1][:300] if str(exc).strip() else type(exc).__name__
                    _warn(f"integrator failed on [{tk:g}, {times[k + 1]:g}] s: {term_detail}; stopped at t = {tk:g} s")
                    break
                if not _finite(xn):
                    termination, term_time = Termination.NAN_STATE, float(times[k + 1])
                    term_detail = ",".join(_nonfinite_names(xn, x_names))
                    _warn(
                        f"state became non-finite in {term_detail} at t = {times[k + 1]:g} s; "
                        f"kept the run up to t = {tk:g} s"
                    )
                    break
                X[k + 1] = xn
                u_prev = u_hold
                u_prev_plant = u_plant
                k += 1
                last = k
                if stop_when is not None:
                    reason = stop_when(float(times[k]), xn.copy())
                    if reason:
                        termination, term_time = Termination.STOP_WHEN, float(times[k])
                        term_detail = reason if isinstance(reason, str) else "stop_when returned True"
                if bar is not None and (k % bar_every == 0 or k == n_steps):
                    bar.update(task, completed=k)
    finally:
        if bar is not None:
            bar.stop()

    # A sample whose interval was never integrated (end of run, stop_when, NaN control) shows the held
    # control; after a failed step (NaN state, integrator error) it keeps the control that was tried.
    K = last
    if K > 0 and np.all(np.isnan(U[K])):
        U[K] = U[K - 1]
        if with_du:
            DU[K] = DU[K - 1]
        if with_w:
            W[K] = W[K - 1]
    X, U = X[: K + 1], U[: K + 1]
    t_kept = times[: K + 1]
    sim_wall = _time.perf_counter() - wall0

    # ---- outputs over the whole kept trajectory in one mapped call
    data: dict[str, tuple] = {}
    for i, v in enumerate(plant.x):
        data[v.name] = ("time", X[:, i], {"units": v.unit, "kind": "state", "long_name": v.description or v.name})
    for i, v in enumerate(plant.u):
        data[v.name] = ("time", U[:, i], {"units": v.unit, "kind": "control", "long_name": v.description or v.name})
    nonfinite_outputs: list[str] = []
    h = plant.output_function
    if h is not None:
        U_eff = U + DU[: K + 1] if with_du else U
        # A run that never applied a control from a finite state has no defined outputs (already reported).
        undefined = K == 0 and not (_finite(X[0]) and _finite(U_eff[0]))
        U_eval = np.nan_to_num(U_eff, nan=0.0, posinf=0.0, neginf=0.0) if undefined else U_eff
        X_eval = np.nan_to_num(X, nan=0.0, posinf=0.0, neginf=0.0) if undefined else X
        hm = h.map(K + 1)
        res = hm(x=X_eval.T, u=U_eval.T, p=np.tile(pv[:, None], (1, K + 1)))
        for name in plant.output_names:
            r, c = h.size_out(name)
            val = np.array(res[name], dtype=float).reshape(r, K + 1, c).transpose(1, 0, 2)  # (r, c*N) blocks -> (N, r, c)
            attrs = {"units": plant.output_units[name], "kind": "output", "long_name": name}
            if undefined:
                val = np.full_like(val, np.nan)
            elif not np.all(np.isfinite(val)):
                nonfinite_outputs.append(name)
            if r == 1 and c == 1:
                data[name] = ("time", val[:, 0, 0], attrs)
            elif c == 1 or r == 1:
                data[name] = (("time", f"{name}_index"), val.reshape(K + 1, r * c), attrs)
            else:
                data[name] = (("time", f"{name}_row", f"{name}_col"), val, attrs)
    if with_du:
        for i, v in enumerate(plant.u):
            data[f"dist_u_{v.name}"] = ("time", DU[: K + 1, i], {"units": v.unit, "kind": "disturbance"})
    if with_w:
        for i, v in enumerate(plant.x):
            data[f"dist_x_{v.name}"] = ("time", W[: K + 1, i], {"units": f"{v.unit}/s", "kind": "disturbance"})

    # ---- control-grid variables
    J = n_ctrl
    ctimes = times[::m][:J]  # bit-identical to the matching plant times
    for c, (_, name, s) in enumerate(noisy_x + noisy_y):
        unit = plant.x[name].unit if name in plant.x else plant.output_units[name]
        data[f"meas_{name}"] = ("control_time", MEAS[:J, c], {"units": unit, "kind": "measurement", "noise_std": s})
    for i, v in enumerate(plant.u):
        data[f"cmd_{v.name}"] = ("control_time", CMD[:J, i], {"units": v.unit, "kind": "command"})
        if limits is not None:
            data[f"clipped_{v.name}"] = ("control_time", CLIP[:J, i], {"kind": "clip"})
    data["controller_wall_time"] = ("control_time", CWALL[:J], {"units": "s", "kind": "wall_time"})
    info_arrays, info_skipped = _info_arrays(infos)
    for key, arr in info_arrays.items():
        data[f"info_{key}"] = ("control_time", arr, {"kind": "info"})

    clip_counts = {n: int(CLIP[:J, i].sum()) for i, n in enumerate(u_names)} if limits is not None else {}
    attrs = {
        "model": plant.name,
        "controller": type(controller).__name__,
        "t0": t0,
        "t_final": t_final,
        "dt": dt,
        "control_period": control_period,
        "n_steps": int(n_steps),
        "seed": seed,
        "measurement_delay": measurement_delay,
        "noise": json.dumps(spec, sort_keys=True),
        "parameters": json.dumps(dict(zip(plant.parameter_names, pv.tolist()))),
        "integrator": json.dumps(asdict(integrator)),
        "actuator_limits": json.dumps(
            {n: [float(limits[0][i]), float(limits[1][i])] for i, n in enumerate(u_names)} if limits is not None else {}
        ),
        "clip_counts": json.dumps(clip_counts),
        "termination": termination.value,
        "termination_time": float(term_time),
        "termination_detail": term_detail,
        "nonfinite_outputs": json.dumps(nonfinite_outputs),
        "info_skipped": json.dumps(info_skipped),
        "loop_wall_time": float(sim_wall),
        "steps_per_second": float(K / sim_wall) if sim_wall > 0 else 0.0,
    }
    ds = xr.Dataset(
        data_vars=data,
        coords={
            "time": ("time", t_kept, {"units": "s", "long_name": "time"}),
            "control_time": ("control_time", ctimes, {"units": "s", "long_name": "controller call time"}),
        },
        attrs=attrs,
    )
    ds.attrs["wall_time"] = float(_time.perf_counter() - wall0)
    if nonfinite_outputs:
        _warn(f"outputs {nonfinite_outputs} are non-finite somewhere on the trajectory")
    return ds
