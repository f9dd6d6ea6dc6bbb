"""The `Model` abstraction: named states, controls, parameters and a CasADi right-hand side.

One `Model` object feeds the simulator, the OCP transcription, the NMPC, the
baselines and the analysis.  It holds

* ordered, named, unit-carrying variable sets for states ``x``, controls ``u``
  and parameters ``p`` (with bounds, and default values for ``p``);
* the dynamics ``f: casadi.Function (x, u, p) -> xdot``;
* named outputs (one ``casadi.Function`` with named outputs);
* an optional mirror map (left/right symmetry) ``x -> S_x x``, ``u -> S_u u``;
* discretizers (RK4 with substeps; CVODES/IDAS through ``casadi.integrator``).

Variables are reached by name: ``model.x["phi_b"]`` is a `Variable` with its
index, unit, bounds and CasADi symbol.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from singletrack._validate import integer, one_of, positive
from singletrack.errors import ConfigError, ModelError
from singletrack.models.variables import Mirror, Variable, VariableSet

__all__ = ["Variable", "VariableSet", "Mirror", "IntegratorOptions", "ModelInfo", "Model", "rk4"]


def rk4(f, x, h, substeps: int = 1):
    """Classical fourth-order Runge-Kutta over ``substeps`` equal steps of an autonomous ``xdot = f(x)``.

    Parameters
    ----------
    f : callable
        ``f(x) -> xdot``; close over controls and parameters held constant
        (``lambda z: model.f(z, u, p)``). Works on numbers, numpy arrays and
        CasADi SX/MX alike.
    x : array_like or casadi.SX or casadi.MX
        State at the start of the interval.
    h : float or casadi expression
        Interval length (s, or the model's independent variable).
    substeps : int
        Number of RK4 steps of length ``h / substeps``.

    Returns
    -------
    Same type as ``x``: the state at the end of the interval.
    """
    dt = h / substeps
    for _ in range(substeps):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@dataclass(frozen=True)
class ModelInfo:
    """Typed description of a model: where it comes from and what built it.

    Model modules subclass it with their own fields (the Ch.2 motorcycle's
    `singletrack.models.ch2_motorcycle.MotorcycleInfo` carries its tire
    options and the implicit load-transfer functions); a derived model (the
    spatial or the time-augmented form of another) keeps the info of the model
    it was built from in ``base``. Code asks ``model.info.find(MotorcycleInfo)``
    instead of testing dictionary keys.

    Attributes
    ----------
    params : object or None
        The parameter dataclass the model was built from (`singletrack.models.params`).
    equation : str
        The dissertation's equation numbers of the model.
    base : ModelInfo or None
        Info of the model this one was derived from.
    """

    params: object = None
    equation: str = ""
    base: ModelInfo | None = None

    def find(self, kind: type) -> ModelInfo | None:
        """This info or the nearest ``base`` that is an instance of ``kind``; None if there is none."""
        info: ModelInfo | None = self
        while info is not None:
            if isinstance(info, kind):
                return info
            info = info.base
        return None


@dataclass(frozen=True)
class IntegratorOptions:
    """How a model is discretized over one interval.

    Attributes
    ----------
    method : {"rk4", "cvodes", "idas"}
        Fixed-step RK4 (``substeps`` steps per interval) or a SUNDIALS integrator.
    substeps : int
        RK4 steps per interval.
    abstol, reltol : float
        SUNDIALS tolerances.
    max_num_steps : int
        SUNDIALS step limit per interval.
    """

    method: Literal["rk4", "cvodes", "idas"] = "rk4"
    substeps: int = 1
    abstol: float = 1e-10
    reltol: float = 1e-10
    max_num_steps: int = 100000

    def __post_init__(self) -> None:
        one_of("IntegratorOptions.method", self.method, ("rk4", "cvodes", "idas"))
        integer("IntegratorOptions.substeps", self.substeps, minimum=1)
        integer("IntegratorOptions.max_num_steps", self.max_num_steps, minimum=1)
        for name in ("abstol", "reltol"):
            positive(f"IntegratorOptions.{name}", getattr(self, name))


def _as_list(value, n: int, label: str, default):
    if value is None:
        return [default] * n
    if isinstance(value, Mapping):
        raise ConfigError(f"{label} must be a sequence in variable order, got a mapping")
    value = list(value)
    if len(value) != n:
        raise ModelError(f"{label} has {len(value)} entries, expected {n}")
    return value


class Model:
    """A continuous-time model ``xdot = f(x, u, p)`` with named variables and outputs.

    Build one with `Model.from_casadi`.

    Attributes
    ----------
    name : str
    x, u, p : VariableSet
        States (n_x), controls (n_u), parameters (n_p).
    f : casadi.Function
        ``f(x, u, p) -> xdot`` with shapes (n_x,1), (n_u,1), (n_p,1) -> (n_x,1).
    output_function : casadi.Function or None
        ``h(x, u, p) -> {name: value}`` with named outputs.
    output_units : dict
        Unit of each output.
    p_default : numpy.ndarray, shape (n_p,)
        Parameter values used when ``p`` is None.
    mirror : Mirror or None
    """

    def __init__(
        self,
        name: str,
        x: VariableSet,
        u: VariableSet,
        p: VariableSet,
        xdot: ca.SX,
        p_default: np.ndarray,
        outputs: Mapping[str, tuple[ca.SX, str]] | None = None,
        mirror: Mirror | None = None,
        info: ModelInfo | None = None,
    ) -> None:
        self.name = name
        self.x, self.u, self.p = x, u, p
        if xdot.shape != (len(x), 1):
            raise ModelError(f"{name}: xdot has shape {xdot.shape}, expected ({len(x)}, 1)")
        self.p_default = np.asarray(p_default, dtype=float).reshape(-1)
        if self.p_default.size != len(p):
            raise ModelError(f"{name}: p_default has {self.p_default.size} entries, expected {len(p)}")
        args = [x.sym, u.sym, p.sym]
        self.f = ca.Function(f"{name}_f", args, [xdot], ["x", "u", "p"], ["xdot"])
        self._xdot = xdot
        outputs = dict(outputs or {})
        self.output_units = {k: unit for k, (_, unit) in outputs.items()}
        self._output_exprs = {k: expr for k, (expr, _) in outputs.items()}
        if outputs:
            self.output_function = ca.Function(
                f"{name}_h", args, list(self._output_exprs.values()), ["x", "u", "p"], list(outputs)
            )
        else:
            self.output_function = None
        if mirror is not None and (len(mirror.state_sign) != len(x) or len(mirror.control_sign) != len(u)):
            raise ModelError(
                f"{name}: mirror has {len(mirror.state_sign)} state / {len(mirror.control_sign)} control signs, "
                f"expected {len(x)} / {len(u)}"
            )
        self.mirror = mirror
        if info is not None and not isinstance(info, ModelInfo):
            raise ModelError(f"{name}: info of type {type(info).__name__}; accepted: ModelInfo")
        self.info = info if info is not None else ModelInfo()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_casadi(
        cls,
        name: str,
        x: ca.SX,
        u: ca.SX,
        xdot: ca.SX,
        p: ca.SX | None = None,
        *,
        state_names: Sequence[str],
        control_names: Sequence[str],
        parameter_names: Sequence[str] | None = None,
        p_default: Sequence[float] | None = None,
        state_units: Sequence[str] | None = None,
        control_units: Sequence[str] | None = None,
        parameter_units: Sequence[str] | None = None,
        state_bounds: tuple[Sequence[float], Sequence[float]] | None = None,
        control_bounds: tuple[Sequence[float], Sequence[float]] | None = None,
        outputs: Mapping[str, tuple[ca.SX, str]] | None = None,
        mirror: Mirror | None = None,
        info: ModelInfo | None = None,
    ) -> Model:
        """Build a `Model` from CasADi SX symbols.

        Parameters
        ----------
        name : str
            Model name (used in CasADi function names; no spaces).
        x, u : casadi.SX, shape (n_x, 1), (n_u, 1)
            Purely symbolic state and control vectors.
        xdot : casadi.SX, shape (n_x, 1)
            Right-hand side in terms of ``x``, ``u``, ``p``.
        p : casadi.SX, shape (n_p, 1), optional
            Parameter vector; None for a model without parameters.
        state_names, control_names : sequence of str
            Names in vector order.
        parameter_names : sequence of str, optional
            Required when ``p`` is given.
        p_default : sequence of float, shape (n_p,), optional
            Values used when a call passes ``p=None``. Required when ``p`` is given.
        state_units, control_units, parameter_units : sequence of str, optional
            SI units; ``"1"`` when omitted.
        state_bounds, control_bounds : (lower, upper), optional
            Bounds in vector order.
        outputs : mapping name -> (expression, unit), optional
            Named outputs, expressions in ``x``, ``u``, ``p``.
        mirror : Mirror, optional
            Left/right symmetry of the model.
        info : ModelInfo, optional
            Typed description (parameter dataclass, equations, model options).

        Returns
        -------
        Model

        Examples
        --------
        >>> import casadi as ca
        >>> x = ca.SX.sym("x", 2); u = ca.SX.sym("u")
        >>> m = Model.from_casadi("oscillator", x, u, ca.vertcat(x[1], -x[0] + u),
        ...                       state_names=["q", "qdot"], control_names=["force"])
        >>> m.rhs([1.0, 0.0], [0.0]).tolist()
        [0.0, -1.0]
        """
        for label, s in (("x", x), ("u", u), ("xdot", xdot)):
            if not isinstance(s, ca.SX):
                raise ModelError(f"Model.from_casadi: '{label}' must be casadi.SX, got {type(s).__name__}")
        if not x.is_valid_input() or not u.is_valid_input():
            raise ModelError("Model.from_casadi: x and u must be purely symbolic (casadi.SX.sym)")
        if p is None:
            p = ca.SX(0, 1)
            parameter_names, p_default = [], []
        else:
            if not isinstance(p, ca.SX) or not p.is_valid_input():
                raise ModelError("Model.from_casadi: p must be a purely symbolic casadi.SX")
            if parameter_names is None or p_default is None:
                raise ModelError("Model.from_casadi: parameter_names and p_default are required with p")
        nx, nu = x.numel(), u.numel()
        sl, su = state_bounds if state_bounds is not None else (None, None)
        cl, cu = control_bounds if control_bounds is not None else (None, None)
        xs = VariableSet("state", x, state_names, state_units, _as_list(sl, nx, "state lower", -math.inf),
                         _as_list(su, nx, "state upper", math.inf))
        us = VariableSet("control", u, control_names, control_units, _as_list(cl, nu, "control lower", -math.inf),
                         _as_list(cu, nu, "control upper", math.inf))
        ps = VariableSet("parameter", p, parameter_names, parameter_units)
        free = set(ca.symvar(xdot)) - set(ca.symvar(ca.vertcat(x, u, p)))
        if free:
            raise ModelError(f"Model.from_casadi: xdot depends on unknown symbols {sorted(str(s) for s in free)}")
        return cls(name, xs, us, ps, xdot, np.asarray(p_default, dtype=float), outputs, mirror, info)

    # ------------------------------------------------------------------ names
    @property
    def state_names(self) -> tuple[str, ...]:
        return self.x.names

    @property
    def control_names(self) -> tuple[str, ...]:
        return self.u.names

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self.p.names

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(self.output_units)

    @property
    def nx(self) -> int:
        return len(self.x)

    @property
    def nu(self) -> int:
        return len(self.u)

    @property
    def n_p(self) -> int:
        return len(self.p)

    def parameters(self, **overrides: float) -> np.ndarray:
        """Default parameter vector with some entries replaced by name, shape (n_p,)."""
        p = self.p_default.copy()
        for k, v in overrides.items():
            p[self.p.index(k)] = float(v)
        return p

    def __repr__(self) -> str:
        return f"Model({self.name!r}, x={list(self.state_names)}, u={list(self.control_names)}, n_p={self.n_p})"

    # ------------------------------------------------------------------ numerics
    def _batch(self, value, n: int, label: str) -> tuple[np.ndarray, bool]:
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 1 and arr.shape[0] == n:
            return arr[None, :], False
        if arr.ndim == 2 and arr.shape[1] == n:
            return arr, True
        if arr.ndim == 0 and n == 1:
            return arr.reshape(1, 1), False
        raise ModelError(f"{self.name}: {label} has shape {arr.shape}, expected ({n},) or (N, {n})")

    def _args(self, x, u, p):
        xb, bx = self._batch(x, self.nx, "x")
        ub, bu = self._batch(u, self.nu, "u")
        pb, bp = self._batch(self.p_default if p is None else p, self.n_p, "p")
        sizes = {s.shape[0] for s in (xb, ub, pb)} - {1}
        if len(sizes) > 1:
            raise ModelError(f"{self.name}: batch sizes of x, u, p disagree: "
                             f"{xb.shape[0]}, {ub.shape[0]}, {pb.shape[0]}")
        return xb, ub, pb, (bx or bu or bp), (sizes.pop() if sizes else 1)

    def _first_nonfinite(self, arr: np.ndarray, names: Sequence[str], kind: str, batched: bool) -> None:
        bad = ~np.isfinite(arr)
        if not bad.any():
            return
        row, col = (int(i) for i in np.argwhere(bad)[0])
        where = f" (sample {row})" if batched else ""
        raise ModelError(
            f"{self.name}: {kind} {names[col]!r} = {float(arr[row, col])!r}{where}; accepted: finite float "
            f"({int(bad.sum())} non-finite entr{'y' if bad.sum() == 1 else 'ies'} in {kind})"
        )

    def check_finite(self, x=None, u=None, p=None) -> None:
        """Raise `ModelError` naming the first NaN/inf entry of ``x``, ``u`` or ``p``.

        Parameters
        ----------
        x : array_like, shape (n_x,) or (N, n_x), optional
        u : array_like, shape (n_u,) or (N, n_u), optional
        p : array_like, shape (n_p,) or (N, n_p), optional
            Each given argument is checked; None skips it.

        Raises
        ------
        ModelError
            ``"<model>: state 'phi' = nan (sample 3); accepted: finite float"``.
        """
        for value, vs, kind in ((x, self.x, "state"), (u, self.u, "control"), (p, self.p, "parameter")):
            if value is not None:
                arr, batched = self._batch(value, len(vs), {"state": "x", "control": "u", "parameter": "p"}[kind])
                self._first_nonfinite(arr, vs.names, kind, batched)

    def rhs(self, x, u, p=None, *, check_finite: bool = False) -> np.ndarray:
        """Evaluate ``f(x, u, p)`` numerically.

        Parameters
        ----------
        x : array_like, shape (n_x,) or (N, n_x)
        u : array_like, shape (n_u,) or (N, n_u)
        p : array_like, shape (n_p,) or (N, n_p), optional
            Defaults to `p_default`.
        check_finite : bool, default False
            Raise `ModelError` naming the variable and its value when an entry of
            ``x``, ``u`` or ``p`` is NaN/inf, or when ``f`` evaluates to NaN/inf at
            finite inputs (the derivative's name is given then). Off by default: the
            check costs a pass over every array, and solvers call ``rhs`` in loops.

        Returns
        -------
        numpy.ndarray, shape (n_x,) or (N, n_x)
        """
        xb, ub, pb, batched, n = self._args(x, u, p)
        if check_finite:
            self._check_inputs(xb, ub, pb, batched)
        fm = self.f if n == 1 else self.f.map(n)
        out = np.array(fm(xb.T, ub.T, pb.T)).T
        if check_finite:
            self._first_nonfinite(out, [f"d{nm}/dt" for nm in self.state_names], "derivative", batched)
        return out if batched else out[0]

    def _check_inputs(self, xb: np.ndarray, ub: np.ndarray, pb: np.ndarray, batched: bool) -> None:
        self._first_nonfinite(xb, self.state_names, "state", batched)
        self._first_nonfinite(ub, self.control_names, "control", batched)
        self._first_nonfinite(pb, self.parameter_names, "parameter", batched)

    def outputs(self, x, u, p=None, *, check_finite: bool = False) -> dict[str, np.ndarray]:
        """Evaluate every named output.

        Parameters
        ----------
        x, u, p : array_like
            As in `rhs`.
        check_finite : bool, default False
            Raise `ModelError` naming the variable and its value when an input entry
            is NaN/inf, or naming the output when one evaluates to NaN/inf.

        Returns
        -------
        dict of str -> numpy.ndarray
            Per output: shape (N,) for scalars, (N, r) for columns, (N, r, c)
            for matrices when the inputs are batched; the leading N dropped otherwise.
        """
        if self.output_function is None:
            return {}
        xb, ub, pb, batched, n = self._args(x, u, p)
        if check_finite:
            self._check_inputs(xb, ub, pb, batched)
        h = self.output_function if n == 1 else self.output_function.map(n)
        res = h(x=xb.T, u=ub.T, p=pb.T)
        out = {}
        for k in self.output_units:
            rows, cols = self.output_function.size_out(k)
            # map() concatenates the per-sample (rows, cols) results horizontally.
            val = np.array(res[k]).reshape(rows, n, cols).transpose(1, 0, 2)
            val = val[:, 0, 0] if rows == cols == 1 else (val[:, :, 0] if cols == 1 else val)
            out[k] = val if batched else val[0]
            if check_finite and not np.all(np.isfinite(val)):
                idx = tuple(int(i) for i in np.argwhere(~np.isfinite(val))[0])
                where = f" (sample {idx[0]})" if batched else ""
                raise ModelError(f"{self.name}: output {k!r} = {float(val[idx])!r}{where} at finite inputs; "
                                 f"accepted: finite float")
        return out

    def output(self, name: str, x, u, p=None, *, check_finite: bool = False):
        """Evaluate one named output (``check_finite`` as in `outputs`)."""
        if name not in self.output_units:
            raise ModelError(f"{self.name}: unknown output '{name}'; known: {list(self.output_units)}")
        return self.outputs(x, u, p, check_finite=check_finite)[name]

    # ------------------------------------------------------------------ discretization
    def discretize(self, dt: float, options: IntegratorOptions | None = None) -> ca.Function:
        """One-interval map ``F(x, u, p) -> x_next`` with the control held constant.

        Parameters
        ----------
        dt : float
            Interval length, s (> 0).
        options : IntegratorOptions, optional
            RK4 (default, one substep) or CVODES/IDAS.

        Returns
        -------
        casadi.Function
            ``F(x, u, p) -> x_next``; works on numeric and symbolic (MX) arguments.
        """
        options = options or IntegratorOptions()
        positive("discretize: dt", dt, unit="s")
        x, u, p = self.x.sym, self.u.sym, self.p.sym
        if options.method == "rk4":
            xk = rk4(lambda z: self.f(z, u, p), x, dt, options.substeps)
            return ca.Function(f"{self.name}_rk4", [x, u, p], [xk], ["x", "u", "p"], ["x_next"])
        up = ca.vertcat(u, p)
        dae = {"x": x, "p": up, "ode": self._xdot}
        opts = {"abstol": options.abstol, "reltol": options.reltol, "max_num_steps": options.max_num_steps}
        integ = ca.integrator(f"{self.name}_{options.method}", options.method, dae, 0.0, dt, opts)
        xs, us, ps = ca.MX.sym("x", self.nx), ca.MX.sym("u", self.nu), ca.MX.sym("p", self.n_p)
        xn = integ(x0=xs, p=ca.vertcat(us, ps))["xf"]
        return ca.Function(f"{self.name}_{options.method}_step", [xs, us, ps], [xn], ["x", "u", "p"], ["x_next"])

    def integrator(self, t_grid: Sequence[float], options: IntegratorOptions | None = None) -> ca.Function:
        """SUNDIALS integrator over a time grid with constant control.

        Returns ``casadi.integrator`` ``I(x0, p=[u; p]) -> xf`` with ``xf`` of shape (n_x, len(t_grid)).
        """
        options = options or IntegratorOptions(method="cvodes")
        method = "cvodes" if options.method == "rk4" else options.method
        dae = {"x": self.x.sym, "p": ca.vertcat(self.u.sym, self.p.sym), "ode": self._xdot}
        t_grid = [float(t) for t in t_grid]
        opts = {"abstol": options.abstol, "reltol": options.reltol, "max_num_steps": options.max_num_steps}
        return ca.integrator(f"{self.name}_grid", method, dae, t_grid[0], t_grid[1:], opts)
