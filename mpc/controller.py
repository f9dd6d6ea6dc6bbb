"""The `Controller` protocol, the `Measurement` a controller receives, and open-loop controllers.

Every controller of the toolbox (NMPC, the dissertation's baselines, the
open-loop `FeedForward`) implements `Controller`:

* ``reset(t0, x0)`` starts it at time ``t0`` (s) from the true initial state
  ``x0`` (shape (n_x,)); a controller may ignore ``x0`` (an estimator would
  take it as its prior).
* ``step(t, y) -> (u, info)`` is called by `singletrack.mpc.simulation.simulate`
  once per control period with a `Measurement` ``y`` and returns the control
  ``u`` (shape (n_u,), units of ``model.u``) and an ``info`` dict. Optimizers
  report ``solve_time`` (s), ``status`` and ``iterations``; baselines may add
  flags such as clip events. Numeric scalars, bools and strings in ``info``
  are recorded by the simulator; anything else is ignored.

The simulator always passes a `Measurement`. It is a read-only mapping from
variable name to noisy value (states and scalar outputs) and also carries the
full noisy state vector ``y.x``, so ``numpy.asarray(y)`` gives that vector.
A controller written for plain state vectors (``step(t, x)``) therefore works
unchanged when it calls ``numpy.asarray(y)``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from singletrack._validate import one_of
from singletrack.errors import ConfigError, ModelError

__all__ = ["Controller", "Measurement", "FeedForward", "ConstantControl"]


@runtime_checkable
class Controller(Protocol):
    """What a closed-loop controller provides.

    Methods
    -------
    reset(t0, x0)
        Start at time ``t0`` (s) with true initial state ``x0``, shape (n_x,).
        Called once by the simulator before the first `step`.
    step(t, y)
        Compute the control at time ``t`` (s) from the measurement ``y``
        (a `Measurement`; see the module docstring). Returns ``(u, info)``,
        ``u`` of shape (n_u,) in the units of the model's controls and
        ``info`` a dict of diagnostics (for optimizers: ``solve_time`` in s,
        ``status``, ``iterations``).
    """

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Start the controller at ``t0`` (s) from state ``x0``, shape (n_x,)."""
        ...

    def step(self, t: float, y: Mapping[str, float] | np.ndarray) -> tuple[np.ndarray, dict]:
        """Control ``u`` of shape (n_u,) and an info dict for measurement ``y`` at time ``t`` (s)."""
        ...


class Measurement(Mapping):
    """What a controller sees at one control instant: noisy states and noisy outputs.

    A read-only mapping ``name -> float`` over every state and every scalar
    model output. Variables without a noise specification carry their true
    value.

    Attributes
    ----------
    t : float
        Sampling time, s.
    x : numpy.ndarray, shape (n_x,)
        Measured (noisy) state vector in model order (read-only view).
    outputs : Mapping[str, float]
        Measured (noisy) scalar outputs, e.g. accelerations in m/s^2.  An
        output ``h(x, u, p)`` is sampled as ``h(x_k, u_prev)``: the sensor
        reads just before the new control takes effect.
    u_prev : numpy.ndarray, shape (n_u,)
        Control applied over the previous plant step, after actuator limits
        and without any (unknown to the controller) control disturbance; at
        the first control instant, the simulator's ``u_init``.
    state_names : tuple of str
        Names of the entries of ``x``.

    Notes
    -----
    ``numpy.asarray(y)`` returns ``y.x``. Keys are state names first, then
    output names (the simulator rejects a model in which they clash).
    """

    __slots__ = ("t", "x", "outputs", "u_prev", "state_names", "_state_index")

    def __init__(
        self,
        t: float,
        x: np.ndarray,
        outputs: Mapping[str, float],
        u_prev: np.ndarray,
        state_names: Sequence[str],
        state_index: Mapping[str, int] | None = None,
    ) -> None:
        x = np.array(x, dtype=float).reshape(-1)
        x.setflags(write=False)
        u_prev = np.array(u_prev, dtype=float).reshape(-1)
        u_prev.setflags(write=False)
        self.t = float(t)
        self.x = x
        self.outputs = dict(outputs)
        self.u_prev = u_prev
        self.state_names = tuple(state_names)
        # The simulator passes one read-only index for the whole run (no per-step copy).
        self._state_index = state_index if state_index is not None else {
            n: i for i, n in enumerate(self.state_names)
        }

    def __getitem__(self, name: str) -> float:
        i = self._state_index.get(name)
        if i is not None:
            return float(self.x[i])
        try:
            return self.outputs[name]
        except KeyError:
            raise KeyError(
                f"Measurement has no variable {name!r}; states: {list(self.state_names)}, "
                f"outputs: {list(self.outputs)}"
            ) from None

    def __iter__(self) -> Iterator[str]:
        yield from self.state_names
        yield from self.outputs

    def __len__(self) -> int:
        return len(self.state_names) + len(self.outputs)

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        return self.x.astype(dtype) if dtype is not None else self.x.copy()

    def __repr__(self) -> str:
        return f"Measurement(t={self.t:g}, x={np.array2string(self.x, precision=4)}, outputs={list(self.outputs)})"


def _as_control(value, label: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{label} = {value!r} is not numeric; accepted: array of float") from exc
    if arr.ndim == 0:
        arr = arr.reshape(1)
    return arr


class ConstantControl:
    """Controller that always returns the same control.

    Parameters
    ----------
    u : array_like, shape (n_u,)
        The control, units of the model's controls.
    """

    def __init__(self, u) -> None:
        u = _as_control(u, "ConstantControl.u")
        if u.ndim != 1:
            raise ModelError(f"ConstantControl.u has shape {u.shape}; accepted: (n_u,)")
        u.setflags(write=False)
        self.u = u

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Nothing to reset."""

    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        """Return ``u`` (shape (n_u,)) and an empty info dict."""
        return self.u.copy(), {}

    def __repr__(self) -> str:
        return f"ConstantControl({self.u.tolist()})"


class FeedForward:
    """Open-loop controller: ``u(t)`` from a function or a table, ignoring the measurement.

    Parameters
    ----------
    source : callable or (t_grid, u_table)
        Either ``u_of_t(t) -> array`` of shape (n_u,) (t in s), or a tuple
        ``(t_grid, u_table)`` with ``t_grid`` strictly increasing, shape (M,)
        in s, and ``u_table`` of shape (M, n_u) (or (M,) for one control).
        With ``interpolation="zoh"`` the table may also have M-1 rows: one
        control per interval ``[t_grid[i], t_grid[i+1])``, as an OCP's
        piecewise-constant controls are stored.
    interpolation : {"zoh", "linear"}
        Table lookup: zero-order hold (``u(t) = u_table[i]`` for
        ``t_grid[i] <= t < t_grid[i+1]``) or linear interpolation. Ignored
        for a callable.

    Notes
    -----
    Outside ``[t_grid[0], t_grid[-1]]`` the first/last table value is held;
    ``info["extrapolated"]`` is True on such steps. A ZOH lookup treats times
    within ``1e-9 * max(1, |t|)`` of a grid point as on it, so a simulator
    time ``t0 + k*dt`` that lands on a grid point up to rounding picks that
    point's value.
    """

    def __init__(
        self,
        source: Callable[[float], np.ndarray] | tuple[Sequence[float], Sequence],
        interpolation: Literal["zoh", "linear"] = "zoh",
    ) -> None:
        one_of("FeedForward.interpolation", interpolation, ("zoh", "linear"))
        self.interpolation = interpolation
        self._fun: Callable[[float], np.ndarray] | None = None
        self.t_grid: np.ndarray | None = None
        self.u_table: np.ndarray | None = None
        if callable(source):
            self._fun = source
            return
        if not (isinstance(source, tuple) and len(source) == 2):
            raise ConfigError(
                f"FeedForward.source of type {type(source).__name__}; accepted: a callable u_of_t(t) "
                "or a tuple (t_grid, u_table)"
            )
        t_grid = np.asarray(source[0], dtype=float).reshape(-1)
        table = _as_control(source[1], "FeedForward u_table")
        if table.ndim == 1:
            table = table[:, None]
        if table.ndim != 2:
            raise ModelError(f"FeedForward u_table has shape {table.shape}; accepted: (M,) or (M, n_u)")
        if t_grid.size < 1 or not np.all(np.isfinite(t_grid)) or np.any(np.diff(t_grid) <= 0):
            raise ConfigError("FeedForward t_grid must be finite and strictly increasing")
        m = t_grid.size
        if table.shape[0] == m - 1 and interpolation == "zoh" and m >= 2:
            table = np.vstack([table, table[-1:]])  # interval table: last point holds the last interval
        if table.shape[0] != m:
            raise ModelError(
                f"FeedForward u_table has {table.shape[0]} rows for {m} grid times; accepted: {m} rows "
                f"(or {m - 1} interval rows with interpolation='zoh')"
            )
        if not np.all(np.isfinite(table)):
            raise ConfigError("FeedForward u_table contains NaN or inf")
        t_grid.setflags(write=False)
        table.setflags(write=False)
        self.t_grid, self.u_table = t_grid, table

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Nothing to reset: the schedule is a function of time only."""

    def __call__(self, t: float) -> np.ndarray:
        """Control at time ``t`` (s), shape (n_u,)."""
        return self.step(t, None)[0]

    def step(self, t: float, y=None) -> tuple[np.ndarray, dict]:
        """Control at time ``t`` (s), shape (n_u,); the measurement ``y`` is ignored."""
        if self._fun is not None:
            return _as_control(self._fun(t), "FeedForward u_of_t(t)").reshape(-1), {}
        tg, tab = self.t_grid, self.u_table
        extrapolated = bool(t < tg[0] or t > tg[-1])
        if self.interpolation == "zoh":
            tol = 1e-9 * max(1.0, abs(t))
            i = int(np.searchsorted(tg, t + tol, side="right")) - 1
            u = tab[min(max(i, 0), tg.size - 1)].copy()
        else:
            u = np.array([np.interp(t, tg, tab[:, j]) for j in range(tab.shape[1])])
        return u, {"extrapolated": extrapolated}

    def __repr__(self) -> str:
        if self._fun is not None:
            return f"FeedForward({getattr(self._fun, '__name__', 'u_of_t')})"
        return f"FeedForward(table of {self.t_grid.size} points, {self.interpolation})"
