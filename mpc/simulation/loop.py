"""The closed loop: `simulate` a plant `Model` with a sample-and-hold `Controller`.

`simulate` integrates a plant ``xdot = f(x, u, p) [+ w(t, x)]`` on a fixed grid
``t_k = t0 + k*dt`` with the step map of `Model.discretize` (RK4 substeps by
default, CVODES/IDAS through `IntegratorOptions`). Every ``control_period``
(an integer multiple ``m`` of ``dt``) the controller receives a noisy
`Measurement` and returns a control that is clipped to the actuator limits and
held for the next ``m`` plant steps. The pieces: `RunSpec` checks the
arguments, `ClosedLoop` runs the steps into a `Trace`, `build_dataset` records
it (layout in `singletrack.mpc.simulation.recording`).
"""

from __future__ import annotations

import time as _time
import warnings
from collections.abc import Mapping
from contextlib import contextmanager
from types import MappingProxyType

import numpy as np
import xarray as xr

from singletrack.errors import ConfigError, ModelError
from singletrack.models.core import IntegratorOptions, Model
from singletrack.models.limits import ActuatorLimits
from singletrack.mpc.controller import Controller, Measurement
from singletrack.mpc.simulation.noise import Disturbance, MeasurementNoise, NoiseDraws, evaluate_disturbance
from singletrack.mpc.simulation.plant import Buffered, plant_step, scalar_output_function
from singletrack.mpc.simulation.recording import Trace, build_dataset
from singletrack.mpc.simulation.spec import RunSpec
from singletrack.mpc.simulation.termination import (
    Outcome,
    SimulationWarning,
    StopCondition,
    Termination,
    check_stop,
    finite,
)

__all__ = ["simulate", "ClosedLoop"]


class ClosedLoop:
    """One run of the closed loop, from a `RunSpec` into a `Trace`.

    The numeric functions (plant step, scalar outputs) are built once here and
    evaluated in place on the input arrays ``x_in``, ``u_in``, ``p_in``, ``w_in``.
    `run` alternates, at plant step ``k``: a controller call when ``k % m == 0``
    (`control`), then one plant step with the held control (`advance`).

    Parameters
    ----------
    spec : RunSpec
    """

    def __init__(self, spec: RunSpec) -> None:
        self.spec = spec
        plant = spec.plant
        nx, nu = plant.nx, plant.nu
        self.x_names, self.u_names = plant.state_names, plant.control_names
        self.draws = NoiseDraws.draw(spec.noise, self.x_names, spec.outputs, spec.n_calls, spec.seed)
        self.trace = Trace(spec, len(self.draws.noisy))
        self.n_x_noisy = len(self.draws.states)
        self.ix_noisy, self.iy_noisy = self.draws.state_index, self.draws.output_index
        self.bounds = spec.limit_bounds()
        self.disturbed = spec.with_du or spec.with_w
        self.x_in, self.u_in, self.p_in, self.w_in = np.zeros(nx), np.zeros(nu), spec.p.copy(), np.zeros(nx)
        F = plant_step(plant, spec.dt, spec.integrator, spec.with_w)
        self.step_fn = Buffered(F, [self.x_in, self.u_in, self.p_in] + ([self.w_in] if spec.with_w else []))
        h_fun = scalar_output_function(plant, spec.outputs)
        self.hx_in, self.hu_in = np.zeros(nx), np.zeros(nu)
        self.h_eval = Buffered(h_fun, [self.hx_in, self.hu_in, self.p_in]) if h_fun is not None else None
        self.state_index = MappingProxyType({n: i for i, n in enumerate(self.x_names)})
        self.u_hold = np.full(nu, np.nan)  # the control held over the current step
        self.u_prev = spec.u_init  # the controller's last applied control (y.u_prev)
        self.u_prev_plant = spec.u_init  # what the plant got (with a control disturbance); outputs use it

    # ------------------------------------------------------------------ the run
    def run(self) -> Outcome:
        """Run to ``n_steps`` or to the first stop; return how it ended."""
        spec, trace = self.spec, self.trace
        x0 = trace.X[0]
        if not finite(x0):
            return Outcome.nonfinite(Termination.NAN_STATE, spec.t0, x0, self.x_names,
                                     "x0 is not finite in {detail}; nothing simulated")
        spec.controller.reset(spec.t0, x0.copy())
        outcome = check_stop(spec.stop_when, spec.t0, x0)
        # Locals: this loop runs once per plant step, where attribute look-ups are a measurable cost.
        control, advance, stop_when, times, X = self.control, self.advance, spec.stop_when, trace.times, trace.X
        m, n_steps = spec.m, spec.n_steps
        with _progress(spec) as tick:
            k = 0
            while outcome is None and k < n_steps:
                if k % m == 0:
                    outcome = control(k)
                    if outcome is not None:
                        break
                outcome = advance(k)
                if outcome is not None:
                    break
                k += 1
                trace.last = k
                if stop_when is not None:
                    outcome = check_stop(stop_when, float(times[k]), X[k])
                if tick is not None:
                    tick(k)
        return outcome or Outcome.completed(float(times[-1]))

    # ------------------------------------------------------------------ the controller call
    def measure(self, k: int, j: int) -> Measurement:
        """The `Measurement` of controller call ``j`` at plant step ``k`` (noise, delay); records the noisy values."""
        spec, trace = self.spec, self.trace
        n_delay = spec.n_delay
        if n_delay:
            kd = k - n_delay  # the sample the (delayed) sensor delivers now
            x_meas = trace.X[kd] if kd >= 0 else trace.X[0]
            if kd - 1 >= 0:
                u_meas = trace.U[kd - 1] + trace.DU[kd - 1] if trace.DU is not None else trace.U[kd - 1]
            else:
                u_meas = spec.u_init
            t_meas = float(trace.times[max(kd, 0)])
        else:
            x_meas, u_meas, t_meas = trace.X[k], self.u_prev_plant, float(trace.times[k])
        nxn = self.n_x_noisy
        xm = x_meas.copy()
        if nxn:
            xm[self.ix_noisy] += self.draws.draws[j, :nxn]
        ym: dict[str, float] = {}
        if self.h_eval is not None:
            self.hx_in[:] = x_meas
            self.hu_in[:] = u_meas
            yv = self.h_eval().copy()
            if self.draws.outputs:
                yv[self.iy_noisy] += self.draws.draws[j, nxn:]
                trace.MEAS[j, nxn:] = yv[self.iy_noisy]
            ym = dict(zip(spec.outputs, yv.tolist()))
        if nxn:
            trace.MEAS[j, :nxn] = xm[self.ix_noisy]
        return Measurement(t_meas, xm, ym, self.u_prev, self.x_names, self.state_index)

    def command(self, tk: float, y: Measurement) -> tuple[np.ndarray, dict]:
        """Call ``controller.step(tk, y)``; its control as a float vector (n_u,) and its info dict.

        Raises
        ------
        ConfigError
            ``step`` did not return ``(u, info)`` with a dict ``info``.
        ModelError
            ``u`` is not numeric or not of shape (n_u,).
        """
        controller, j = self.spec.controller, self.trace.n_calls
        c0 = _time.perf_counter()
        result = controller.step(tk, y)
        self.trace.CWALL[j] = _time.perf_counter() - c0
        name = type(controller).__name__
        if not (isinstance(result, tuple) and len(result) == 2 and isinstance(result[1], Mapping)):
            raise ConfigError(f"{name}.step returned {type(result).__name__}; "
                              "accepted: tuple (u, info) with info a dict")
        u_raw, info = result
        try:
            u_cmd = np.array(u_raw, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{name}.step returned non-numeric u = {u_raw!r}") from exc
        if u_cmd.shape != (len(self.u_names),):
            raise ModelError(f"{name}.step returned u of shape {np.shape(u_raw)}, "
                             f"expected ({len(self.u_names)},) for controls {list(self.u_names)}")
        return u_cmd, info

    def control(self, k: int) -> Outcome | None:
        """Measure, call the controller, limit: the control held from step ``k`` on; an `Outcome` on NaN."""
        trace = self.trace
        j, tk = trace.n_calls, float(trace.times[k])
        u_cmd, info = self.command(tk, self.measure(k, j))
        trace.CMD[j] = u_cmd
        trace.infos.append(dict(info))
        trace.n_calls += 1
        if not finite(u_cmd):
            return Outcome.nonfinite(Termination.NAN_CONTROL, tk, u_cmd, self.u_names,
                                     f"controller returned non-finite {{detail}} at t = {tk:g} s; stopped there")
        if self.bounds is not None:
            u_new = np.clip(u_cmd, self.bounds[0], self.bounds[1])
            trace.CLIP[j] = u_new != u_cmd
            self.u_hold = u_new
        else:
            self.u_hold = u_cmd
        return None

    # ------------------------------------------------------------------ the plant step
    def disturb(self, k: int, tk: float, xk: np.ndarray) -> tuple[np.ndarray, Outcome | None]:
        """The control the plant gets over step ``k`` (held control + control disturbance); sets ``w_in``."""
        spec, trace = self.spec, self.trace
        u_plant = self.u_hold
        if spec.with_du:
            du, outcome = evaluate_disturbance(spec.disturbance.control, "control", tk, xk, self.u_names)
            if outcome is not None:
                return u_plant, outcome
            u_plant = self.u_hold + du
        if spec.with_w:
            wv, outcome = evaluate_disturbance(spec.disturbance.state, "state", tk, xk, self.x_names)
            if outcome is not None:
                return u_plant, outcome
            trace.W[k] = wv
            self.w_in[:] = wv
        if spec.with_du:
            trace.DU[k] = du
        return u_plant, None

    def advance(self, k: int) -> Outcome | None:
        """One plant step ``[t_k, t_{k+1}]`` with the held control; an `Outcome` if it cannot be kept."""
        trace = self.trace
        xk, tk = trace.X[k], float(trace.times[k])
        if self.disturbed:
            u_plant, outcome = self.disturb(k, tk, xk)
            if outcome is not None:
                return outcome
        else:
            u_plant = self.u_hold
        trace.U[k] = self.u_hold
        self.x_in[:] = xk
        self.u_in[:] = u_plant
        t1 = float(trace.times[k + 1])
        try:
            xn = self.step_fn()
        except RuntimeError as exc:
            text = str(exc).strip()
            detail = text.splitlines()[-1][:300] if text else type(exc).__name__
            return Outcome(Termination.INTEGRATOR_ERROR, t1, detail,
                           f"integrator failed on [{tk:g}, {t1:g}] s: {detail}; stopped at t = {tk:g} s")
        if not finite(xn):
            return Outcome.nonfinite(Termination.NAN_STATE, t1, xn, self.x_names,
                                     f"state became non-finite in {{detail}} at t = {t1:g} s; "
                                     f"kept the run up to t = {tk:g} s")
        trace.X[k + 1] = xn
        self.u_prev = self.u_hold
        self.u_prev_plant = u_plant
        return None


@contextmanager
def _progress(spec: RunSpec):
    """A ``tick(k)`` that updates a ``rich`` progress bar when ``spec.progress``, else None."""
    if not spec.progress:
        yield None
        return
    from rich.progress import Progress

    bar = Progress(transient=False)
    bar.start()
    task = bar.add_task(f"simulate {spec.plant.name}", total=spec.n_steps)
    every = max(1, spec.n_steps // 200)

    def tick(k: int) -> None:
        if k % every == 0 or k == spec.n_steps:
            bar.update(task, completed=k)

    try:
        yield tick
    finally:
        bar.stop()


# --------------------------------------------------------------------------- simulate
def simulate(
    plant: Model,
    controller: Controller,
    x0,
    t_final: float,
    dt: float,
    *,
    control_period: float | None = None,
    noise: MeasurementNoise | None = None,
    seed: int = 0,
    p=None,
    disturbance: Disturbance | None = None,
    actuator_limits: ActuatorLimits | Mapping[str, tuple[float, float]] | str | None = None,
    integrator: IntegratorOptions = IntegratorOptions(),  # noqa: B008 (frozen, so a shared default is safe)
    progress: bool = False,
    stop_when: StopCondition | None = None,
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
    control_period : float, keyword-only, optional
        Controller period, s; an integer multiple of ``dt`` (default ``dt``),
        else `ConfigError`. Every argument after ``dt`` is keyword-only.
    noise : MeasurementNoise, optional
        Measurement noise; None for exact measurements.
    seed : int
        Seed of ``numpy.random.Generator(PCG64(seed))`` for the noise.
    p : array_like, shape (n_p,), or mapping name -> float, optional
        Plant parameters (a mapping overrides entries of ``plant.p_default``).
    disturbance : Disturbance, optional
        Additive control and/or xdot disturbance; see `Disturbance`.
    actuator_limits : ActuatorLimits, mapping control name -> (lo, hi), or "model", optional
        Commands are clipped to ``[lo, hi]`` (the controls' units) before being
        applied; ``"model"`` uses the plant's control bounds. Clip events are recorded.
    integrator : IntegratorOptions
        Plant discretization over one ``dt`` (default RK4, one substep).
    progress : bool
        Show a ``rich`` progress bar.
    stop_when : callable ``(t, x) -> str | None``, optional
        Checked at ``t0`` and after every plant step on the true state; a
        truthy return stops the run (that sample is kept) and is recorded as
        ``termination_detail``. `roll_limit` makes the usual one.
    t0 : float
        Initial time, s.
    u_init : array_like, shape (n_u,), optional
        Control assumed applied before ``t0``: the ``u_prev`` of the first
        `Measurement` and the control in outputs measured at ``t0``.
        Defaults to zeros.
    measurement_delay : float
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
        See `singletrack.mpc.simulation.recording` for the layout. Its
        attributes carry the common result fields ``status``, ``success``
        (1/0), ``message`` and ``solve_time_s`` beside ``termination``.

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
    spec = RunSpec.build(plant, controller, x0, t_final, dt, control_period=control_period, noise=noise, seed=seed,
                         p=p, disturbance=disturbance, actuator_limits=actuator_limits, integrator=integrator,
                         progress=progress, stop_when=stop_when, t0=t0, u_init=u_init,
                         measurement_delay=measurement_delay)
    loop = ClosedLoop(spec)
    outcome = loop.run()
    if outcome.warns:
        warnings.warn(f"simulate({plant.name}): {outcome.message}", SimulationWarning, stacklevel=2)
    ds, nonfinite_outputs = build_dataset(spec, loop.trace, loop.draws, outcome, _time.perf_counter() - wall0)
    ds.attrs["wall_time"] = ds.attrs["solve_time_s"] = float(_time.perf_counter() - wall0)
    if nonfinite_outputs:
        warnings.warn(f"simulate({plant.name}): outputs {nonfinite_outputs} are non-finite somewhere on the "
                      "trajectory", SimulationWarning, stacklevel=2)
    return ds
