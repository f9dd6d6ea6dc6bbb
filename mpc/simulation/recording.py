"""The record of a closed-loop run: preallocated arrays (`Trace`) and the xarray Dataset built from them.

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

Every variable has ``units`` and a readable ``long_name`` (CF-1.10); ``kind`` says which group.

Data variables on ``time``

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
  dicts) are not stored; their keys are listed in ``attrs["info_skipped"]``.
  Units: the controller's ``info_units`` mapping (optional attribute) if it
  names the key; else "1" for flags, counts and strings, "s" for keys ending
  in ``time``, and "unknown" otherwise;
* ``controller_wall_time`` (s): wall time of each ``controller.step`` call.

Global attributes (all NetCDF-safe: str, int, float)

``Conventions``, ``history``, ``singletrack_version``, ``command_line``
(`singletrack._provenance.provenance_attrs`), ``model``, ``controller``, ``t0``, ``t_final`` (requested), ``dt``,
``control_period``, ``n_steps`` (requested), ``seed``, ``measurement_delay`` (s), ``noise`` (JSON, std by
name in SI/rad), ``parameters`` (JSON name->value), ``integrator`` (JSON),
``actuator_limits`` (JSON name->[lo, hi] for every control), ``clip_counts`` (JSON name->count), ``termination``
(a `Termination` value), ``termination_time`` (s), ``termination_detail``
(offending variable names or the ``stop_when`` reason), the common result
fields of `singletrack.status`: ``status`` (a `SolveStatus` value: ``"solved"``,
``"stopped"``, ``"not_finite"`` or ``"solver_error"``), ``success`` (int 1/0:
NetCDF has no bool attribute), ``message`` (one sentence) and ``solve_time_s``
(s, the whole call, equal to ``wall_time``); ``nonfinite_outputs``
(JSON list), ``info_skipped`` (JSON list of info keys that were not scalars),
``loop_wall_time`` (s, set-up and time loop), ``steps_per_second`` (plant
steps over ``loop_wall_time``) and ``wall_time`` (s, the whole call).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from enum import Enum

import numpy as np
import xarray as xr

from singletrack._provenance import provenance_attrs
from singletrack.mpc.simulation.noise import NoiseDraws
from singletrack.mpc.simulation.spec import RunSpec
from singletrack.mpc.simulation.termination import Outcome, finite

__all__ = ["Trace", "build_dataset"]


class Trace:
    """Preallocated arrays of one run, filled by the loop (NaN where nothing happened).

    Parameters
    ----------
    spec : RunSpec
    n_noisy : int
        Number of noisy measured variables (columns of ``MEAS``).

    Attributes
    ----------
    times : numpy.ndarray, shape (n_steps+1,)
        Plant grid, s.
    X, U : numpy.ndarray, shapes (n_steps+1, n_x), (n_steps+1, n_u)
        True state; control applied over ``[t_k, t_{k+1})`` after limits.
    DU, W : numpy.ndarray or None
        Control and xdot disturbances held over each step (None without them).
    CMD, CLIP, MEAS, CWALL : numpy.ndarray
        Per controller call (at most ``spec.n_calls``): command before limits,
        clip flags, noisy measured values, wall time of ``step`` (s).
    infos : list of dict
        The controller's info dict of each call.
    n_calls : int
        Controller calls made.
    last : int
        Index of the last kept sample (steps integrated).
    """

    def __init__(self, spec: RunSpec, n_noisy: int) -> None:
        n, J, nx, nu = spec.n_steps, spec.n_calls, spec.plant.nx, spec.plant.nu
        self.times = spec.times
        self.X = np.full((n + 1, nx), np.nan)
        self.X[0] = spec.x0
        self.U = np.full((n + 1, nu), np.nan)
        self.DU = np.zeros((n + 1, nu)) if spec.with_du else None
        self.W = np.zeros((n + 1, nx)) if spec.with_w else None
        self.CMD = np.full((J, nu), np.nan)
        self.CLIP = np.zeros((J, nu), dtype=bool)
        self.MEAS = np.full((J, n_noisy), np.nan)
        self.CWALL = np.full(J, np.nan)
        self.infos: list[dict] = []
        self.n_calls = 0
        self.last = 0

    def close(self) -> int:
        """Fill the last sample's control and return K, the number of kept steps.

        A sample whose interval was never integrated (end of run, stop_when,
        NaN control) shows the held control; after a failed step (NaN state,
        integrator error) it keeps the control that was tried.
        """
        K = self.last
        if K > 0 and np.all(np.isnan(self.U[K])):
            for arr in (self.U, self.DU, self.W):
                if arr is not None:
                    arr[K] = arr[K - 1]
        return K


# --------------------------------------------------------------------------- info dicts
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


def info_arrays(infos: list[dict]) -> tuple[dict[str, np.ndarray], list[str]]:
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


# --------------------------------------------------------------------------- data variables
def _trajectory_vars(spec: RunSpec, trace: Trace, K: int) -> dict[str, tuple]:
    plant = spec.plant
    data: dict[str, tuple] = {}
    for i, v in enumerate(plant.x):
        data[v.name] = ("time", trace.X[: K + 1, i], {"units": v.unit, "kind": "state",
                                                      "long_name": v.description or f"state {v.name}"})
    for i, v in enumerate(plant.u):
        data[v.name] = ("time", trace.U[: K + 1, i], {"units": v.unit, "kind": "control",
                                                      "long_name": v.description or f"control {v.name} (applied)"})
    return data


def _output_vars(spec: RunSpec, trace: Trace, K: int) -> tuple[dict[str, tuple], list[str]]:
    """Every model output over the kept trajectory in one mapped call, and the names that are non-finite."""
    plant = spec.plant
    h = plant.output_function
    data: dict[str, tuple] = {}
    nonfinite: list[str] = []
    if h is None:
        return data, nonfinite
    X, U = trace.X[: K + 1], trace.U[: K + 1]
    U_eff = U + trace.DU[: K + 1] if trace.DU is not None else U
    # A run that never applied a control from a finite state has no defined outputs (already reported).
    undefined = K == 0 and not (finite(X[0]) and finite(U_eff[0]))
    U_eval = np.nan_to_num(U_eff, nan=0.0, posinf=0.0, neginf=0.0) if undefined else U_eff
    X_eval = np.nan_to_num(X, nan=0.0, posinf=0.0, neginf=0.0) if undefined else X
    res = h.map(K + 1)(x=X_eval.T, u=U_eval.T, p=np.tile(spec.p[:, None], (1, K + 1)))
    for name in plant.output_names:
        r, c = h.size_out(name)
        val = np.array(res[name], dtype=float).reshape(r, K + 1, c).transpose(1, 0, 2)  # (r, c*N) blocks -> (N, r, c)
        attrs = {"units": plant.output_units[name], "kind": "output", "long_name": f"model output {name}"}
        if undefined:
            val = np.full_like(val, np.nan)
        elif not np.all(np.isfinite(val)):
            nonfinite.append(name)
        if r == 1 and c == 1:
            data[name] = ("time", val[:, 0, 0], attrs)
        elif c == 1 or r == 1:
            data[name] = (("time", f"{name}_index"), val.reshape(K + 1, r * c), attrs)
        else:
            data[name] = (("time", f"{name}_row", f"{name}_col"), val, attrs)
    return data, nonfinite


def _disturbance_vars(spec: RunSpec, trace: Trace, K: int) -> dict[str, tuple]:
    data: dict[str, tuple] = {}
    if trace.DU is not None:
        for i, v in enumerate(spec.plant.u):
            data[f"dist_u_{v.name}"] = ("time", trace.DU[: K + 1, i], {
                "units": v.unit, "kind": "disturbance", "long_name": f"disturbance added to control {v.name}"})
    if trace.W is not None:
        for i, v in enumerate(spec.plant.x):
            data[f"dist_x_{v.name}"] = ("time", trace.W[: K + 1, i], {
                "units": f"{v.unit}/s", "kind": "disturbance", "long_name": f"disturbance added to d{v.name}/dt"})
    return data


def _control_grid_vars(spec: RunSpec, trace: Trace, draws: NoiseDraws) -> tuple[dict[str, tuple], list[str]]:
    """Variables on ``control_time`` and the info keys skipped as non-scalar."""
    plant, J = spec.plant, trace.n_calls
    data: dict[str, tuple] = {}
    for c, (_, name, s) in enumerate(draws.noisy):
        unit = plant.x[name].unit if name in plant.x else plant.output_units[name]
        data[f"meas_{name}"] = ("control_time", trace.MEAS[:J, c], {
            "units": unit, "kind": "measurement", "noise_std": s,
            "long_name": f"measured {name} (noise std {s:g} {unit})"})
    for i, v in enumerate(plant.u):
        data[f"cmd_{v.name}"] = ("control_time", trace.CMD[:J, i], {
            "units": v.unit, "kind": "command", "long_name": f"commanded {v.name} (before actuator limits)"})
        if spec.limits is not None:
            data[f"clipped_{v.name}"] = ("control_time", trace.CLIP[:J, i], {
                "units": "1", "kind": "clip", "long_name": f"command {v.name} clipped by its actuator limit (flag)"})
    data["controller_wall_time"] = ("control_time", trace.CWALL[:J], {
        "units": "s", "kind": "wall_time", "long_name": "wall time of the controller call"})
    arrays, skipped = info_arrays(trace.infos)
    declared = dict(getattr(spec.controller, "info_units", None) or {})
    for key, arr in arrays.items():
        data[f"info_{key}"] = ("control_time", arr, {"kind": "info", **_info_meta(key, arr, declared)})
    return data, skipped


def _info_meta(key: str, arr: np.ndarray, declared: dict) -> dict[str, str]:
    """``units`` and ``long_name`` of one controller info variable.

    The controller's ``info_units`` mapping wins; flags, counts and strings are
    dimensionless ("1"); a key ending in ``time`` is in s (the controllers'
    convention: ``solve_time``); any other float says its unit is undeclared.
    """
    name = f"controller info {key!r}"
    if key in declared:
        return {"units": str(declared[key]), "long_name": name}
    if arr.dtype.kind in "biuUS":
        return {"units": "1", "long_name": name + (" (flag)" if arr.dtype.kind == "b" else "")}
    if key.endswith("time"):
        return {"units": "s", "long_name": name}
    return {"units": "unknown", "long_name": name + " (unit not declared by the controller's info_units)"}


def _attributes(spec: RunSpec, trace: Trace, K: int, outcome: Outcome, draws: NoiseDraws,
                nonfinite_outputs: list[str], info_skipped: list[str], loop_wall_time: float) -> dict:
    plant, J, u_names = spec.plant, trace.n_calls, spec.plant.control_names
    bounds = spec.limit_bounds()
    limits = {n: [float(bounds[0][i]), float(bounds[1][i])] for i, n in enumerate(u_names)} if bounds else {}
    clip_counts = {n: int(trace.CLIP[:J, i].sum()) for i, n in enumerate(u_names)} if bounds else {}
    return {
        **provenance_attrs(),
        "model": plant.name,
        "controller": type(spec.controller).__name__,
        "t0": spec.t0,
        "t_final": spec.t_final,
        "dt": spec.dt,
        "control_period": spec.control_period,
        "n_steps": int(spec.n_steps),
        "seed": spec.seed,
        "measurement_delay": spec.measurement_delay,
        "noise": json.dumps(draws.spec, sort_keys=True),
        "parameters": json.dumps(dict(zip(plant.parameter_names, spec.p.tolist()))),
        "integrator": json.dumps(asdict(spec.integrator)),
        "actuator_limits": json.dumps(limits),
        "clip_counts": json.dumps(clip_counts),
        "termination": outcome.termination.value,
        "termination_time": float(outcome.time),
        "termination_detail": outcome.detail,
        "status": outcome.status.value,
        "success": int(outcome.success),
        "message": outcome.message,
        "nonfinite_outputs": json.dumps(nonfinite_outputs),
        "info_skipped": json.dumps(info_skipped),
        "loop_wall_time": float(loop_wall_time),
        "steps_per_second": float(K / loop_wall_time) if loop_wall_time > 0 else 0.0,
    }


def build_dataset(spec: RunSpec, trace: Trace, draws: NoiseDraws, outcome: Outcome,
                  loop_wall_time: float) -> tuple[xr.Dataset, list[str]]:
    """The Dataset of a finished run (layout in the module docstring).

    Parameters
    ----------
    spec : RunSpec
    trace : Trace
        Filled by the loop; its last control sample is completed here.
    draws : NoiseDraws
    outcome : Outcome
    loop_wall_time : float
        Wall time of set-up and time loop, s.

    Returns
    -------
    ds : xarray.Dataset
        Without ``wall_time`` and ``solve_time_s``, which the caller sets last.
    nonfinite_outputs : list of str
        Outputs that are NaN/inf somewhere on the trajectory.
    """
    K = trace.close()
    data = _trajectory_vars(spec, trace, K)
    outputs, nonfinite_outputs = _output_vars(spec, trace, K)
    data.update(outputs)
    data.update(_disturbance_vars(spec, trace, K))
    control_vars, info_skipped = _control_grid_vars(spec, trace, draws)
    data.update(control_vars)
    ctimes = trace.times[:: spec.m][: trace.n_calls]  # bit-identical to the matching plant times
    ds = xr.Dataset(
        data_vars=data,
        coords={
            "time": ("time", trace.times[: K + 1], {"units": "s", "long_name": "plant (simulation) time"}),
            "control_time": ("control_time", ctimes, {"units": "s", "long_name": "controller call time"}),
        },
        attrs=_attributes(spec, trace, K, outcome, draws, nonfinite_outputs, info_skipped, loop_wall_time),
    )
    return ds, nonfinite_outputs
