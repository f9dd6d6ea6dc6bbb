"""The general NMPC: any `Model`, an `NMPCProblem` by name, references and parameters at runtime (`NMPC`).

`NMPC` transcribes an `singletrack.mpc.nmpc.problem.NMPCProblem` for a
`singletrack.models.core.Model` by multiple shooting (`MultipleShootingProblem`: RK4 with
`NMPCOptions.substeps` per interval of `NMPCOptions.dt`, the same scheme as the OCP layer's,
`singletrack.ocp.transcription.build_interval`, and in mode "rti" its forward sensitivities,
`singletrack.codegen.rk4_sensitivities`) and runs it in the `RecedingHorizonController` loop
(shift -> solve -> fallback -> clip -> info): mode ``"rti"`` takes one Gauss-Newton QP per step
(`NMPCOptions.qpsol`: OSQP, HPIPM on the QP in OCP form, qpOASES, proxqp, qrqp), mode ``"nlp"``
solves the NLP (Ipopt or FATROP).

Runtime values, no rebuild: the references of every term (`NMPC.set_reference`), the model's
parameters (`NMPC.set_parameters`; they are stage parameters of the compiled functions) and the
measured state are parameters of the problem.  The problem's control is the model's control
followed by one slack per soft bound; the state is the model's.

Controller states and controls: a ``prediction`` model may extend ``model`` (the plant: what is
measured and what is applied) by states the controller carries in its plan (e.g. a path parameter)
and controls it does not apply (e.g. the path parameter's acceleration, slacks); its leading states
and controls are ``model``'s, by name.  Node 0 of the extra states comes from the shifted plan
(`_node0`).

`NMPCOptions.weights` and `NMPCOptions.limits` belong to the motorcycle NMPCs and are not read
here: the costs and bounds are the `NMPCProblem`'s.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from singletrack._validate import instance_of
from singletrack.codegen import rk4_sensitivities
from singletrack.errors import ConfigError
from singletrack.models.core import Model
from singletrack.mpc.nmpc.options import NMPCOptions
from singletrack.mpc.nmpc.problem import NMPCProblem, Variables
from singletrack.mpc.nmpc.receding import RecedingHorizonController
from singletrack.ocp.transcription import TranscriptionOptions, build_interval

__all__ = ["NMPC", "soft_bound_rows"]


def soft_bound_rows(v, bounds, slacks, g: list, lb: list, ub: list) -> None:
    """Append the rows of soft bounds ``lo - eps_j <= v[name] <= hi + eps_j`` to ``g``, ``lb``, ``ub``.

    Parameters
    ----------
    v : Variables
        The stage's named variables (states, inputs, outputs).
    bounds : iterable of (int, str, float, float)
        ``(j, name, lo, hi)``: slack index, variable name, bounds (an infinite side gives no row).
    slacks : casadi.SX, shape (n_soft,)
        The stage's slack variables ``eps`` (>= 0 by their own bounds).
    """
    for j, name, lo, hi in bounds:
        eps = slacks[j]
        if math.isfinite(hi):
            g.append(v[name] - eps)
            lb.append(-np.inf)
            ub.append(hi)
        if math.isfinite(lo):
            g.append(v[name] + eps)
            lb.append(lo)
            ub.append(np.inf)


class NMPC(RecedingHorizonController):
    """A receding-horizon NMPC of any `Model` from an `NMPCProblem` (a `Controller`).

    Parameters
    ----------
    model : Model
        Prediction model ``xdot = f(x, u, p)`` (SX-expandable).
    problem : NMPCProblem
        Cost terms, input rates and bounds by name; checked against ``model`` (`NMPCProblem.resolve`).
    options : NMPCOptions, optional
        Horizon N, dt (s), substeps, mode, solvers (`NMPCOptions`; its ``weights``/``limits`` unused).
    p : array_like, shape (n_p,), optional
        Initial model parameters (default ``model.p_default``); change them with `set_parameters`.
    prediction : Model, optional
        The prediction model if it extends ``model`` by controller states and controls (module
        docstring): same parameters, leading states and controls ``model``'s.  Default ``model``.
    fixed_parameters : bool
        Fold the model's parameters ``p`` into the functions as constants (`set_parameters` then
        raises): the arithmetic of a controller built for one parameter set (`NMPCTracking`,
        `NMPCPathFollowing`; the same QP data to the bit as their first implementation).

    Attributes
    ----------
    spec : ResolvedProblem
    problem : MultipleShootingProblem
        Decision vector ``(x_0, u_0, ..., x_N)`` with ``u_k = (model controls, slacks)``.

    Raises
    ------
    ConfigError
        On an unknown or misplaced name in ``problem`` (it names it), or bad options.

    Examples
    --------
    See README.md, section "A general NMPC".
    """

    def __init__(self, model: Model, problem: NMPCProblem, options: NMPCOptions | None = None, p=None,
                 prediction: Model | None = None, fixed_parameters: bool = False) -> None:
        instance_of("NMPC.model", model, Model, "singletrack Model")
        instance_of("NMPC.problem", problem, NMPCProblem)
        pred = model if prediction is None else prediction
        instance_of("NMPC.prediction", pred, Model, "singletrack Model")
        if (pred.state_names[: model.nx] != model.state_names or pred.control_names[: model.nu] != model.control_names
                or pred.parameter_names != model.parameter_names):
            raise ConfigError(f"NMPC.prediction {pred.name!r}: its leading states, controls and its parameters must "
                              f"be the model's ({list(model.state_names)}, {list(model.control_names)}, "
                              f"{list(model.parameter_names)})")
        self.prediction = pred
        self.spec = problem.resolve(pred)
        rated = [n for n, w in problem.input_rates if n not in model.control_names]
        if rated:
            raise ConfigError(f"NMPCProblem.input_rates: {rated[0]!r} is a controller control; accepted: the "
                              f"applied controls {list(model.control_names)}")
        self.n_ref = self.spec.n_ref
        if not isinstance(fixed_parameters, bool):
            raise ConfigError(f"NMPC.fixed_parameters = {fixed_parameters!r}; accepted: True, False")
        self._fixed = fixed_parameters
        self._n_stage_p = 0 if fixed_parameters else model.n_p
        self._ns = len(self.spec.soft)
        self._p_now = self._checked_parameters(model.p_default if p is None else p, model)
        N = (options or NMPCOptions()).horizon
        self._ref = np.zeros((self.n_ref, N + 1))
        super().__init__(model, options, p)

    # ------------------------------------------------------------------ runtime values
    def set_reference(self, references: dict | None = None, **named) -> None:
        """Set the references of cost terms by name (the others keep theirs; all start at 0).

        Parameters
        ----------
        references : mapping name -> array_like, optional
        **named : array_like
            A scalar term: a scalar (constant over the horizon) or shape ``(N+1,)`` (nodes 0..N); a
            term of m rows: shape ``(m,)`` or ``(N+1, m)``.  Stage terms read nodes 0..N-1, terminal
            terms node N.

        Raises
        ------
        ConfigError
            On a name without a cost term, or a value of another shape (the message gives the
            accepted shapes) or with a non-finite entry.
        """
        N = self.options.horizon
        for name, value in {**(references or {}), **named}.items():
            if name not in self.spec.ref_names:
                raise ConfigError(f"NMPC.set_reference: {name!r} has no cost term; accepted: "
                                  f"{list(self.spec.ref_names)}")
            rows, size = self.spec.ref_names[name]
            arr = np.asarray(value, dtype=float)
            shapes = self.spec.reference_shapes(name, N)
            if arr.shape not in shapes:
                raise ConfigError(f"NMPC.set_reference: reference {name!r} of shape {arr.shape}; accepted: "
                                  + " or ".join(str(s) for s in shapes))
            if not np.all(np.isfinite(arr)):
                raise ConfigError(f"NMPC.set_reference: reference {name!r} has non-finite entries")
            if arr.ndim == 2 or (size == 1 and arr.shape == (N + 1,)):
                self._ref[rows, :] = arr.reshape(N + 1, size).T
            else:
                self._ref[rows, :] = arr.reshape(size, 1)

    def reference(self, name: str) -> np.ndarray:
        """The current reference of ``name`` per node, shape ``(N+1, m)``."""
        if name not in self.spec.ref_names:
            raise ConfigError(f"NMPC.reference: {name!r} has no cost term; accepted: {list(self.spec.ref_names)}")
        return self._ref[self.spec.ref_names[name][0], :].T.copy()

    @staticmethod
    def _checked_parameters(p, model: Model) -> np.ndarray:
        arr = np.asarray(p, dtype=float)
        if arr.shape != (model.n_p,) or not np.all(np.isfinite(arr)):
            raise ConfigError(f"NMPC: parameters of shape {arr.shape}; accepted: finite values of shape "
                              f"({model.n_p},) for {list(model.parameter_names)}")
        return arr.copy()

    def set_parameters(self, p=None, **named: float) -> None:
        """Set the model's parameters for the following steps: a vector ``(n_p,)`` and/or values by name."""
        if self._fixed:
            raise ConfigError("NMPC.set_parameters: built with fixed_parameters=True (parameters folded into the "
                              "functions); accepted: build it with the new parameters")
        new = self._checked_parameters(self._p_now if p is None else p, self.model)
        for name, v in named.items():
            if name not in self.model.parameter_names:
                raise ConfigError(f"NMPC.set_parameters: unknown parameter {name!r}; accepted: "
                                  f"{list(self.model.parameter_names)}")
            new[self.model.parameter_names.index(name)] = float(v)
        self._p_now = self._checked_parameters(new, self.model)

    @property
    def parameters(self) -> np.ndarray:
        """The model's parameters in use, shape (n_p,)."""
        return self._p_now.copy()

    def parameter_vector(self, x0) -> np.ndarray:
        """The problem's parameter vector ``(x_0, q)`` for initial state ``x0`` (of the prediction model;
        the extra states 0 if only the model's are given) and the current values."""
        x0 = np.asarray(x0, dtype=float)
        if x0.shape == (self.nx,):
            x0 = np.concatenate([x0, np.zeros(self.prediction.nx - self.nx)])
        if x0.shape != (self.prediction.nx,):
            raise ConfigError(f"NMPC.parameter_vector: initial state of shape {x0.shape}; accepted: ({self.nx},) "
                              f"or ({self.prediction.nx},)")
        return self._pack(x0, self._ref)

    # ------------------------------------------------------------------ the problem (hooks)
    @property
    def _nq(self) -> int:
        return self.n_ref * (self.options.horizon + 1) + self.nu + self._n_stage_p

    def _pack(self, node0: np.ndarray, ref: np.ndarray) -> np.ndarray:
        return np.concatenate([node0, ref.ravel(order="F"), self._u_prev, self._p_now[: self._n_stage_p]])

    def _actuator_bounds(self):
        return self.spec.lbu[: self.nu].copy(), self.spec.ubu[: self.nu].copy()

    def _bounds(self):
        lbu = np.concatenate([self.spec.lbu, np.zeros(self._ns)])
        ubu = np.concatenate([self.spec.ubu, np.full(self._ns, np.inf)])
        return self.spec.lbx.copy(), self.spec.ubx.copy(), lbu, ubu

    def _dynamics(self) -> ca.Function:
        o, m = self.options, self.prediction
        if o.integrator == "radau":
            return self._radau()[0]
        x, u, p = ca.SX.sym("x", m.nx), ca.SX.sym("u", m.nu + self._ns), ca.SX.sym("p", m.n_p)
        scheme = build_interval(TranscriptionOptions(method="multiple-shooting", integrator="rk4",
                                                     substeps=o.substeps), m.f, None, np.ones(m.nx))
        xn = scheme.step(x, u[: m.nu], ca.SX(0, 1), o.dt, self._p_symbol(p))[0]
        return ca.Function("nmpc_F", [x, u, p] if self._n_stage_p else [x, u], [xn])

    def _p_symbol(self, p):
        """``p`` (SX), or the parameters as constants with ``fixed_parameters``."""
        return ca.DM(self._p_now) if self._fixed else p

    def _dynamics_jacobian(self) -> ca.Function:
        """`_dynamics` with its Jacobians by RK4 forward sensitivities (the slacks do not enter);
        with ``integrator="radau"`` the Radau map's (`_radau`)."""
        o, m = self.options, self.prediction
        if o.integrator == "radau":
            return self._radau()[1]
        x, u, p = ca.SX.sym("x", m.nx), ca.SX.sym("u", m.nu + self._ns), ca.SX.sym("p", m.n_p)
        f_aug = ca.Function(f"{m.name}_f_aug", [x, u, p], [m.f(x, u[: m.nu], p)])
        fixed = self._p_now if self._fixed or not m.n_p else None
        return rk4_sensitivities(f_aug, fixed, o.dt, o.substeps, name=f"nmpc_{m.name}_rk4_sens")

    def _radau(self) -> tuple[ca.Function, ca.Function]:
        """The Radau IIA interval map and the map with its Jacobians (`singletrack.mpc.nmpc.collocation`),
        built once: the same expression of ``x_next`` in both, slacks not entering."""
        if getattr(self, "_radau_fns", None) is None:
            from singletrack.mpc.nmpc.collocation import radau_functions
            o, m = self.options, self.prediction
            x, u, p = ca.SX.sym("x", m.nx), ca.SX.sym("u", m.nu + self._ns), ca.SX.sym("p", m.n_p)
            f_aug = ca.Function(f"{m.name}_f_aug", [x, u, p], [m.f(x, u[: m.nu], p)])
            fixed = self._p_now if self._fixed or not m.n_p else None
            step, jac = radau_functions(f_aug, fixed, o.dt, o.substeps, o.collocation_stages, o.newton_iterations,
                                        name=f"nmpc_{m.name}_radau")
            self._radau_fns = (step, jac)
        return self._radau_fns

    def _split_q(self, q):
        """``(reference block (n_ref, N+1), u_prev (nu), model parameters (n_p))`` of ``q`` (SX)."""
        N, nr, nu = self.options.horizon, self.n_ref, self.nu
        ref = ca.reshape(q[: nr * (N + 1)], nr, N + 1)
        return ref, q[nr * (N + 1): nr * (N + 1) + nu], self._p_symbol(q[nr * (N + 1) + nu:])

    def _residuals(self, X, U, q):
        o, nu, N, spec = self.options, self.nu, self.options.horizon, self.spec
        ref, u_prev, p = self._split_q(q)
        pred, npu = self.prediction, self.prediction.nu
        rows = self.spec.node_rows
        sq = math.sqrt(o.dt)  # stage terms integrate over dt
        rate = np.sqrt(spec.rates)
        rated = np.flatnonzero(spec.rates > 0)
        soft_w = np.sqrt([w for *_, w in spec.soft])
        res = []
        for k in range(N):
            v = Variables(pred, X[k], U[k][:npu], p, f"NMPC stage {k}", {n: ref[r, k] for n, r in rows.items()})
            for t in spec.stage:
                res.append(sq * t.sqrt_weight * (t.value(v, spec.problem) - ref[t.ref_rows, k]))
            if rated.size:
                du = U[k][:nu] - (u_prev if k == 0 else U[k - 1][:nu])
                res.append(sq * rate[rated] * du[rated.tolist()])
            if self._ns:
                res.append(sq * soft_w * U[k][npu:])
        v = Variables(pred, X[N], None, p, "NMPC terminal node", {n: ref[r, N] for n, r in rows.items()})
        for t in spec.terminal:
            res.append(t.sqrt_weight * (t.value(v, spec.problem) - ref[t.ref_rows, N]))
        return ca.vertcat(*res)

    def _path_constraints(self, k, xk, uk, ps=None):
        """Hard output bounds and soft bounds on stages 1..N-1 (node 0 is the measurement)."""
        spec, nu = self.spec, self.prediction.nu
        if k == 0 or not (spec.output_bounds or spec.soft or spec.constraints):
            return None
        v = Variables(self.prediction, xk, uk[:nu], self._p_symbol(ca.SX(0, 1) if ps is None else ps),
                      f"NMPC stage {k}")
        g, lb, ub = [], [], []
        for name, lo, hi in spec.output_bounds:
            g.append(v[name])
            lb.append(lo)
            ub.append(hi)
        soft_bound_rows(v, [(j, name, lo, hi) for j, (name, lo, hi, _w) in enumerate(spec.soft)], uk[nu:], g, lb, ub)
        for _name, fn, lo, hi in spec.constraints:
            g.append(ca.vec(ca.SX(fn(v))))
            lb += lo.tolist()
            ub += hi.tolist()
        return (ca.vertcat(*g), lb, ub) if g else None

    # ------------------------------------------------------------------ plans
    def _measured_state(self, y) -> np.ndarray:
        x = np.asarray(y, dtype=float)
        if x.shape != (self.nx,):
            raise ConfigError(f"NMPC: measured state of shape {x.shape}; accepted: shape ({self.nx},) "
                              f"for {list(self.model.state_names)}")
        return x

    def _initial_control(self) -> np.ndarray:
        """0 moved into the control bounds (the "previous control" of the first input-rate term)."""
        return np.clip(np.zeros(self.nu), self.spec.lbu, self.spec.ubu)

    def _fresh_plan(self, t, x, stale=None):
        """The measured state held on every node (controller states 0), the previous control on every
        stage (controller controls and slacks 0)."""
        N, pred = self.options.horizon, self.prediction
        Us = np.tile(np.concatenate([self._u_prev, np.zeros(pred.nu - self.nu + self._ns)]), (N, 1))
        return self._plan_from(np.tile(np.concatenate([x, np.zeros(pred.nx - self.nx)]), (N + 1, 1)), Us, x)

    def _node0(self, x, w0):
        """The measured state and the controller states of the shifted plan ``w0``."""
        return np.concatenate([x, w0[self.nx: self.prediction.nx]])

    def _problem_parameters(self, t, x, w):
        return self._pack(w[: self.prediction.nx], self._ref)
