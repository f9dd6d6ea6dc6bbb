"""`RecedingHorizonController`: the loop every NMPC of the toolbox runs, written once.

A receding-horizon controller keeps a plan ``w = (x_0, u_0, ..., x_N)`` of a
`MultipleShootingProblem` and, at each sample ``t``:

1. **shift**: re-grids the last successful plan to start at ``t`` (the warm start, and the
   fallback plan);
2. after `NMPCOptions.reinit_after` failed steps in a row, replaces it by a fresh plan (the stale
   one is no longer a useful linearization point);
3. **solve**: sets node 0 to the measured (or augmented) state and takes one RTI step
   (`NMPCOptions.mode` ``"rti"``) or solves the NLP (``"nlp"``);
4. **fallback**: on a failed step applies the shifted previous plan's first control, flags it
   (``info["fallback"]``) and counts it (``info["failures"]``); it never returns NaN;
5. **clip** the control to the actuator limits (`NMPCLimits.actuators`, by control name);
6. **info**: ``solve_time`` (s), ``iterations``, ``status``, ``success``, ``fallback``,
   ``failures``, ``cost`` (NaN without a solution), in mode "rti" the split of the step into
   ``qp_data_time`` and ``qp_time`` (wall, s) and ``qp_data_cpu``, ``qp_cpu`` (process CPU, s),
   ``overhead_time`` (the rest of the `step` call: shift, parameters, info; wall, s; and
   ``overhead_cpu`` in mode "rti"), with ``qpsol="daqp-condensed"`` ``sparse_fallback`` (the
   condensed QP failed and the sparse QP was solved instead), plus the subclass's entries.

At `reset` the first plan is built by the subclass and, in mode ``"rti"``, refined by up to
`NMPCOptions.init_iterations` Gauss-Newton steps (the initial-plan loop).

A subclass supplies only what differs: the dynamics of its (possibly augmented) state, its
bounds, its cost rows (`_stage_residuals`, `_terminal_residuals`; the input and input-rate rows
are added here) and constraint rows, its per-node reference block (``n_ref`` rows), how a fresh
plan is made, and how the measurement maps to node 0.  The general builder
`singletrack.mpc.nmpc.builder.NMPC` is the one direct subclass in the toolbox (it writes every hook
from an `NMPCProblem`); `NMPCTracking` and `NMPCPathFollowing` are instances of it, and
`MotorcycleNMPC` (the earlier motorcycle base with its hand-written cost hooks) stays for
controllers written against this base directly.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from singletrack._validate import instance_of
from singletrack.errors import ConfigError
from singletrack.models.core import Model
from singletrack.mpc.nmpc.options import NMPCOptions
from singletrack.mpc.nmpc.shooting import MultipleShootingProblem
from singletrack.ocp.transcription import TranscriptionOptions, build_interval

__all__ = ["RecedingHorizonController"]


class RecedingHorizonController:
    """Shift -> solve -> fallback -> clip -> info around a `MultipleShootingProblem` (a `Controller`).

    Parameters
    ----------
    model : Model
        Prediction model ``xdot = f(x, u, p)``.
    options : NMPCOptions, optional
    p : array_like, shape (n_p,), optional
        Prediction-model parameters; the model's defaults if omitted.

    Attributes
    ----------
    model, options, p
        As given (``p`` as a float array).
    nx, nu : int
        The model's state and control dimensions (the problem's may be larger: augmented states).
    problem : MultipleShootingProblem
    failures : int
        Failed steps (fallbacks) since the last `reset`.

    Notes
    -----
    Subclasses set the attributes their hooks need before calling ``super().__init__``, which
    builds the problem.  Hooks: `_dynamics`, `_dynamics_jacobian`, `_bounds`, `_stage_residuals`,
    `_terminal_residuals`, `_path_constraints`, `_fresh_plan`, `_problem_parameters`,
    `_finish_step`; optionally `_node0`, `_rti_step`, `_initial_control`, `_measured_state`.
    """

    #: Flags and limit of the QP data's C compile (`singletrack.codegen.CompileOptions`); None:
    #: `compile_function`'s defaults.  A subclass with a larger QP sets its own (`MultiStageNMPC`).
    compile_options = None

    #: Rows of the per-node block of the parameter vector ``q`` (references); ``q`` is that block
    #: for nodes 0..N, column by column, then the previous control (nu).
    n_ref: int = 0
    #: After a re-initialization, count failed steps from zero again (the next re-initialization
    #: after another `NMPCOptions.reinit_after` failures); False: re-initialize on every failed step
    #: until one succeeds.
    _reinit_resets_failures: bool = True

    def __init__(self, model: Model, options: NMPCOptions | None = None, p=None) -> None:
        who = type(self).__name__
        instance_of(f"{who}.model", model, Model, "singletrack Model")
        if options is not None:
            instance_of(f"{who}.options", options, NMPCOptions)
        self.model = model
        self.options = options or NMPCOptions()
        self.p = np.asarray(model.p_default if p is None else p, dtype=float)
        self.nx, self.nu = model.nx, model.nu
        self._ix = {n: i for i, n in enumerate(model.state_names)}
        self._u_lower, self._u_upper = self._actuator_bounds()
        self.problem = self._build_problem()
        self._w: np.ndarray | None = None
        self._t_plan = math.nan
        self._lam_g = None
        self._u_prev = np.zeros(self.nu)
        self.failures = 0
        self._fail_run = 0

    # ------------------------------------------------------------------ the problem
    #: Stage parameters of the problem (`MultipleShootingProblem.n_stage_p`): the last entries of ``q``
    #: passed to the dynamics and path constraints; 0: the model's parameters are constants.
    _n_stage_p: int = 0

    def _actuator_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Clip limits of the applied control, shape (nu,) each: `NMPCLimits.actuators` by control name."""
        actuators = self.options.limits.actuators
        return actuators.lower(self.model.control_names), actuators.upper(self.model.control_names)

    @property
    def _nq(self) -> int:
        """Length of ``q``: the reference block of nodes 0..N and the previous control."""
        return self.n_ref * (self.options.horizon + 1) + self.nu

    def _model_interval(self, x, u):
        """The model's state after one interval dt from ``(x, u)`` (SX): RK4 with `NMPCOptions.substeps`
        (Radau IIA with ``NMPCOptions.integrator="radau"``).

        The OCP layer's multiple-shooting interval scheme (`singletrack.ocp.transcription.build_interval`).
        """
        o, m = self.options, self.model
        if o.integrator == "radau":  # Radau IIA steps (`singletrack.mpc.nmpc.collocation`)
            from singletrack.mpc.nmpc.collocation import radau_functions
            step, _ = radau_functions(m.f, self.p, o.dt, o.substeps, o.collocation_stages, o.newton_iterations,
                                      name=f"nmpc_{m.name}_radau_model")
            return step(x, u)
        scheme = build_interval(TranscriptionOptions(method="multiple-shooting", integrator="rk4",
                                                     substeps=o.substeps), m.f, None, np.ones(m.nx))
        return scheme.step(x, u, ca.SX(0, 1), o.dt, ca.DM(self.p))[0]

    def _dynamics(self) -> ca.Function:
        """``F(x, u) -> x_next`` of the problem's state and control (SX)."""
        raise NotImplementedError

    def _dynamics_jacobian(self) -> ca.Function | None:
        """`_dynamics` with its Jacobians, ``(x, u) -> (x_next, A, B)``; None: AD of `_dynamics`."""
        return None

    def _bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(lbx, ubx, lbu, ubu)`` of the problem's state (nodes 1..N) and control."""
        raise NotImplementedError

    def _stage_residuals(self, k: int, x, u, ref) -> list:
        """Weighted cost rows of stage k (times sqrt(dt)) but the input rows, from node state ``x``,
        control ``u`` and the node's reference column ``ref`` (``n_ref``) (SX)."""
        raise NotImplementedError

    def _terminal_residuals(self, x, ref) -> list:
        """Weighted terminal cost rows at node N (SX)."""
        raise NotImplementedError

    def _path_constraints(self, k: int, xk, uk):
        """``(g, lb, ub)`` of stage k or None (`MultipleShootingProblem`'s ``path_constraints``)."""
        return None

    def _residuals(self, X, U, q):
        """The residual vector ``r`` (cost ``|r|^2``): the subclass's rows and, per stage, the inputs and their rates.

        ``sqrt(dt) W_u^(1/2) u_k`` and ``sqrt(dt) W_du^(1/2) (u_k - u_{k-1})`` with ``u_{-1}`` the
        previous applied control (the last nu entries of ``q``); only the model's nu controls are
        weighted here (augmented controls belong to the subclass's rows).
        """
        o, wt, nu, N = self.options, self.options.weights, self.nu, self.options.horizon
        ref = ca.reshape(q[: self.n_ref * (N + 1)], self.n_ref, N + 1)
        u_prev = q[self.n_ref * (N + 1):]
        Wu, Wdu = np.sqrt(np.array(wt.inputs)), np.sqrt(np.array(wt.input_rates))
        sq = math.sqrt(o.dt)  # stage terms integrate over dt
        res = []
        for k in range(N):
            u = U[k][:nu]
            du = u - (u_prev if k == 0 else U[k - 1][:nu])
            res += self._stage_residuals(k, X[k], U[k], ref[:, k])
            res += [sq * Wu * u, sq * Wdu * du]
        res += self._terminal_residuals(X[N], ref[:, N])
        return ca.vertcat(*res)

    def _build_problem(self) -> MultipleShootingProblem:
        o = self.options
        lbx, ubx, lbu, ubu = self._bounds()
        structured = o.mode == "rti" and o.qp_data == "structured"
        return MultipleShootingProblem(
            self._dynamics(), lbx.size, lbu.size, o.horizon, self._nq, self._residuals, self._path_constraints,
            lbx, ubx, lbu, ubu, mode=o.mode, solver=o.solver, qpsol=o.qpsol, max_iter=o.max_iter,
            regularization=o.regularization, qp_tolerance=o.qp_tolerance, max_cpu_time=o.max_cpu_time,
            hessian=o.resolved_hessian, qp_data=o.qp_data, codegen=o.codegen, hpipm_options=dict(o.hpipm_options),
            stage_jacobian=self._dynamics_jacobian() if structured else None, n_stage_p=self._n_stage_p,
            threads=o.threads if structured else 1, compile_options=self.compile_options)

    # ------------------------------------------------------------------ plans and parameters
    def _pack(self, node0: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """The parameter vector ``(x_meas, q)`` from node 0's state and the reference block ``(n_ref, N+1)``."""
        return np.concatenate([node0, ref.ravel(order="F"), self._u_prev])

    def _plan_from(self, Xs: np.ndarray, Us: np.ndarray, x: np.ndarray) -> np.ndarray:
        """A decision vector from states ``(N+1, n)`` and controls ``(N, m)``, within the bounds, node 0's
        model state set to ``x``."""
        pb = self.problem
        w = np.clip(pb.join(Xs, Us), pb.lbw, pb.ubw)
        w[: x.size] = x
        return w

    def _fresh_plan(self, t: float, x: np.ndarray, stale: np.ndarray | None = None) -> np.ndarray:
        """A plan made without the solver at time ``t`` from the model state ``x``.

        ``stale`` is None at `reset`, else the last plan shifted to ``t`` after
        `NMPCOptions.reinit_after` failures in a row.
        """
        raise NotImplementedError

    def _problem_parameters(self, t: float, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The problem's parameters ``(x_meas, q)`` at time ``t`` for measured state ``x`` and plan ``w``
        (whose node 0 is already the initial state)."""
        raise NotImplementedError

    def _node0(self, x: np.ndarray, w0: np.ndarray) -> np.ndarray:
        """Node 0 of the problem (its initial state) from the measured state and the shifted plan."""
        return x

    def _initial_control(self) -> np.ndarray:
        """The "previous control" of the first step's input-rate cost, shape (nu,)."""
        return np.zeros(self.nu)

    def _measured_state(self, y) -> np.ndarray:
        return np.asarray(y, dtype=float)

    def _rti_step(self, w: np.ndarray, p: np.ndarray) -> tuple[np.ndarray | None, dict]:
        """One RTI step (`MultipleShootingProblem.rti_step`); subclasses may add checks or a second QP solver."""
        return self.problem.rti_step(w, p)

    def _finish_step(self, t: float, x: np.ndarray, node0: np.ndarray, stats: dict) -> dict:
        """Record the step's controller state; return the subclass's entries of the step's info."""
        return {}

    # ------------------------------------------------------------------ the Controller protocol
    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Start at ``t0`` (s) from state ``x0`` (nx,): a fresh plan, converged in mode "rti"."""
        x0 = np.asarray(x0, dtype=float)
        self._u_prev = self._initial_control()
        self.problem.reset_warm_start()  # no QP warm start from another run
        self._w = self._converged_plan(t0, x0, self._fresh_plan(t0, x0))
        self._t_plan = float(t0)
        self._lam_g = None
        self.failures = 0
        self._fail_run = 0

    def _converged_plan(self, t0: float, x0: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The fresh plan ``w`` refined by up to `NMPCOptions.init_iterations` Gauss-Newton steps (mode "rti").

        One RTI step from the crude guess (states copied along the reference) is far from the optimum;
        the first controls would then be those of an unconverged plan.  Done once, at reset, with full
        steps (no globalization: from a poor guess they may wander before converging, observed on
        the circle at N = 10; the loop stops at the first failed QP and keeps the last iterate).
        """
        if self.options.mode != "rti":
            return w
        for _ in range(self.options.init_iterations):
            w_new, _st = self._rti_step(w, self._problem_parameters(t0, x0, w))
            if w_new is None:  # keep the last iterate; the closed loop continues from it
                break
            done = np.max(np.abs(w_new - w)) < 1e-8
            w = w_new
            if done:
                break
        return w

    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        """Control ``u`` (shape (nu,)) and info for measurement ``y`` (state vector or `Measurement`) at ``t`` (s)."""
        t_in, c_in = time.perf_counter(), time.process_time()
        x = self._measured_state(y)
        if self._w is None:
            self.reset(t, x)
        o, pb, nu = self.options, self.problem, self.nu
        w0 = pb.shift(self._w, max(float(t) - self._t_plan, 0.0), o.dt)  # warm start and fallback at t
        if self._fail_run >= o.reinit_after:  # the stale plan is no longer a useful linearization point
            w0 = self._fresh_plan(t, x, stale=w0)
            self._w, self._t_plan = w0, float(t)
            if self._reinit_resets_failures:
                self._fail_run = 0
        node0 = self._node0(x, w0)
        w_start = w0.copy()
        w_start[: node0.size] = node0
        pval = self._problem_parameters(t, x, w_start)
        t_start = time.perf_counter()
        if o.mode == "rti":
            w_new, st = self._rti_step(w_start, pval)
        else:
            w_new, st = pb.solve_nlp(w_start, pval, self._lam_g if o.warm_start_duals else None)
            self._lam_g = st.pop("lam_g", None)
        solve_time = time.perf_counter() - t_start
        ok = w_new is not None
        iu = node0.size  # u_0 follows x_0 in w
        if ok:
            self._w, self._t_plan, self._fail_run = w_new, float(t), 0
            u = w_new[iu: iu + nu].copy()
        else:  # the previous successful plan, shifted to time t (it stays the reference plan)
            self.failures += 1
            self._fail_run += 1
            u = w0[iu: iu + nu].copy()
        u = np.clip(u, self._u_lower, self._u_upper)
        if not np.all(np.isfinite(u)):
            u = self._u_prev.copy()
        self._u_prev = u.copy()
        info = {"solve_time": solve_time, "iterations": st["iterations"], "status": st["status"],
                "success": ok, "fallback": not ok, "failures": self.failures,
                "cost": st["cost"] if ok else float("nan")}
        info.update({k: st[k] for k in ("qp_data_time", "qp_time", "qp_data_cpu", "qp_cpu") if k in st})
        if o.mode == "rti" and o.qpsol == "daqp-condensed":  # the QP re-solved sparse (`dense_qp.rti_step_dense`)
            info["sparse_fallback"] = bool(st.get("sparse_fallback", False))
        info.update(self._finish_step(t, x, node0, st))
        # everything of this call but the QP data and the QP (shift, parameters, info), wall and CPU, s
        inner = st.get("qp_data_time", 0.0) + st.get("qp_time", 0.0) if o.mode == "rti" else solve_time
        inner_cpu = st.get("qp_data_cpu", 0.0) + st.get("qp_cpu", 0.0) if o.mode == "rti" else 0.0
        info["overhead_time"] = time.perf_counter() - t_in - inner
        if o.mode == "rti":
            info["overhead_cpu"] = time.process_time() - c_in - inner_cpu
        return u, info

    # ------------------------------------------------------------------ plan access
    def plan(self) -> tuple[np.ndarray, np.ndarray]:
        """The current plan: states ``(N+1, n)`` and controls ``(N, m)`` of the problem (augmented ones included)."""
        if self._w is None:
            raise ConfigError(f"{type(self).__name__}.plan: call reset() or step() first")
        return self.problem.split(self._w)

    def _plan(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Split a decision vector into states ``(N+1, n)`` and controls ``(N, m)``."""
        return self.problem.split(w)

    def _shift(self, w: np.ndarray, delay: float) -> np.ndarray:
        """`MultipleShootingProblem.shift` with this controller's dt."""
        return self.problem.shift(w, delay, self.options.dt)
