"""The plant's numeric functions for the closed loop, built once per run.

* `plant_step`: the step map ``F(x, u, p[, w]) -> x_next`` over one plant step
  ``dt`` (`Model.discretize`), with an optional additive ``xdot`` disturbance ``w``;
* `scalar_output_function`: the scalar outputs ``h(x, u, p)`` that a sensor
  measures, stacked in one vector;
* `Buffered`: their evaluation in place on numpy arrays (the casadi buffer API),
  which is what makes a Python time loop cheap.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from singletrack.errors import ModelError
from singletrack.models.core import IntegratorOptions, Model

__all__ = ["Buffered", "plant_step", "scalar_output_function", "scalar_output_names"]


class Buffered:
    """Low-overhead numeric evaluation of a dense casadi.Function via its buffer API.

    ``Function.__call__`` costs ~50 us of Python/DM conversion per call; the
    buffer evaluates in-place on numpy arrays for ~0.2 us of overhead.

    Parameters
    ----------
    fun : casadi.Function
        Dense inputs and a dense first output.
    args : list of numpy.ndarray
        One float array per input, shape ``(fun.nnz_in(i),)``; the caller
        writes the arguments into them before each call.

    Attributes
    ----------
    res : numpy.ndarray, shape (fun.nnz_out(0),)
        The first output, overwritten by each call (copy it to keep it).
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


def plant_step(model: Model, dt: float, options: IntegratorOptions, with_w: bool) -> ca.Function:
    """``F(x, u, p[, w]) -> x_next`` over one step ``dt`` (s); with ``w`` an additive xdot held over the step.

    Parameters
    ----------
    model : Model
        The plant ``xdot = f(x, u, p)``.
    dt : float
        Step, s.
    options : IntegratorOptions
        Discretization (RK4 substeps, CVODES, IDAS).
    with_w : bool
        Add the input ``w`` (shape (n_x,), state unit per s) to ``xdot``.
    """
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


def scalar_output_names(model: Model) -> tuple[str, ...]:
    """Names of the model's scalar (1x1) outputs, in model order: the ones a sensor can measure."""
    h = model.output_function
    if h is None:
        return ()
    return tuple(n for n in model.output_names if h.size_out(n) == (1, 1))


def scalar_output_function(model: Model, names: tuple[str, ...]) -> ca.Function | None:
    """``(x, u, p) -> vertcat(h_names)`` (shape (len(names),)), or None without names."""
    if not names:
        return None
    h = model.output_function
    xs, us, ps = ca.MX.sym("x", model.nx), ca.MX.sym("u", model.nu), ca.MX.sym("p", model.n_p)
    res = h(x=xs, u=us, p=ps)
    return ca.Function(f"{model.name}_h_scalar", [xs, us, ps], [ca.vertcat(*[res[n] for n in names])])
