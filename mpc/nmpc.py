"""Nonlinear MPC for trajectory tracking of the Ch.2 motorcycle (a `Controller`).

STATUS: EXPERIMENTAL, WORKS ON THE CIRCLE ONLY (issue 5 stays open).  Measured on a 40 m circle
at 12 m/s from a 0.5 m offset, plant `motorcycle(tire="piecewise")`, 50 Hz, N = 20, dt = 0.05 s
(``bench/nmpc.py``, ``tests/test_nmpc.py``): RTI (one SQP step, OSQP, Gauss-Newton Hessian)
converges to ~1 mm after 20 s with no fallback at a median 7.4 ms per step, worst 10.8 ms
(37% of the 20 ms period on the shared 2-core machine: real time, but not the issue's 10%
goal); with the exact Hessian an RTI step is ~16 ms.  The full Ipopt NLP also converges
(~1 mm) but takes a median ~155 ms per step (~12 iterations), i.e. not real time, and some
early solves hit max_iter (fallbacks, 4-7 observed).  Not yet done from issue 5: the eight
scenarios, contouring/path-following cost, slip-angle constraints, fatrop/hpipm, code
generation, the comparison and robustness study, the LQR/double-integrator test.

Changes that made it work, applied together (not isolated one by one): a roll/heading-aware
cost (roll to the reference's point-mass equilibrium ``atan(a_n/g)``, terminal roll and
roll-rate terms); the warm start shifted by the true elapsed time (the 20 ms control period
differs from dt = 50 ms, so shifting by a whole interval misaligned the guess); the fallback
plan taken from the last *successful* plan (re-shifting a fallback by less than dt froze the
control: observed); Ipopt max_iter 200 (50 was hit on most steps: observed).  The
normal-load constraints are off by default (``load_constraints``): with them an RTI step took
roughly 2x longer (one run on a loaded machine).

The prediction model is a `singletrack.models.motorcycle` (smooth tires for
gradient solvers); the horizon of N intervals of length dt is transcribed by
the OCP layer's interval schemes (`singletrack.ocp.transcription`), multiple
shooting with RK4 by default.  The NLP is built once with the measured state,
the reference over the horizon and the previous control as parameters; each
step warm-starts from the shifted previous solution.

Cost (per interval k, times dt)::

    w_pos |p_k - p_ref,k|^2 + w_speed (v_rx,k - |p_ref,k'|)^2 + w_heading (psi_k - psi_ref,k)^2
    + w_roll (phi_b,k - phi_ref,k)^2 + w_roll_rate dphi_b,k^2
    + sum_j w_u,j u_j,k^2 + sum_j w_du,j (u_j,k - u_j,k-1)^2

with ``psi_ref`` the reference's velocity direction and ``phi_ref = atan(a_n / g)`` the point-mass
equilibrium roll of its normal acceleration; terminal terms on position, roll error and roll rate
(the motorcycle is unstable in roll, time constant ~0.25 s, and the 1 s horizon is short).

Constraints: the model's state/control bounds, the steering and slip limits
of `NMPCLimits` (front tire brakes only, Remark 2.3), roll, and optionally
(``load_constraints``) nonnegative normal loads (no wheelie, no stoppie).  On solver failure the controller
applies the shifted previous plan, flags it and counts it; it never returns NaN.

Two solver modes:

* ``"nlp"``: the full NLP to convergence each step (``ipopt`` or ``fatrop``);
* ``"rti"``: real-time iteration, one SQP step per sample (``sqpmethod`` with
  a QP solver, ``qpoases`` or ``osqp``), warm-started from the shifted plan.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError
from singletrack.models.core import Model
from singletrack.ocp.paths import require_continuity
from singletrack.ocp.transcription import TranscriptionOptions, build_interval

NREF = 5  # reference rows: X, Y, speed, heading, equilibrium roll

__all__ = ["NMPCWeights", "NMPCLimits", "NMPCOptions", "NMPCTracking"]


@dataclass(frozen=True)
class NMPCWeights:
    """Cost weights (SI units of the penalized quantities)."""

    position: float = 10.0
    terminal_position: float = 50.0
    speed: float = 1.0
    heading: float = 10.0
    roll: float = 10.0
    roll_rate: float = 1.0
    terminal_roll: float = 50.0
    terminal_roll_rate: float = 5.0
    inputs: tuple[float, float, float] = (1.0, 10.0, 10.0)
    input_rates: tuple[float, float, float] = (10.0, 100.0, 100.0)


@dataclass(frozen=True)
class NMPCLimits:
    """Physical limits, identical to the EIC baseline's so the comparison is fair."""

    omega_sigma_max: float = 1.0
    sigma_max: float = 0.5
    lambda_front_max: float = 0.1
    lambda_rear_max: float = 0.1
    roll_max: float = math.radians(55.0)


@dataclass(frozen=True)
class NMPCOptions:
    """Horizon, transcription and solver.

    Attributes
    ----------
    horizon : int
        Number of intervals N.
    dt : float
        Interval length, s (the prediction step; the control period may be shorter).
    mode : {"nlp", "rti"}
    solver : {"ipopt", "fatrop"}
        NLP solver of mode "nlp".
    qpsol : {"qpoases", "osqp"}
        QP solver of mode "rti".
    max_iter : int
        Iteration cap of mode "nlp".
    substeps : int
        RK4 steps per interval.
    load_constraints : bool
        Constrain the normal loads ``F_fz, F_rz >= 0`` (through the model's output function; costly).
    warm_start_duals : bool
        Pass the previous multipliers to Ipopt (``warm_start_init_point``); off by default.
    hessian : {"auto", "exact", "limited-memory", "gauss-newton"}
        Lagrangian Hessian of Ipopt / sqpmethod.  ``"gauss-newton"`` (RTI only) is ``2 J_r^T J_r`` of
        the least-squares cost residuals ``r`` (PSD, no second derivatives of the dynamics);
        ``"auto"`` is Gauss-Newton for ``"rti"`` and exact for ``"nlp"``.
    max_cpu_time : float
        Ipopt CPU-time limit per solve, s; 0 for none.  A solve that hits it is a failure (fallback).
    """

    horizon: int = 20
    dt: float = 0.05
    mode: Literal["nlp", "rti"] = "nlp"
    solver: Literal["ipopt", "fatrop"] = "ipopt"
    qpsol: Literal["qpoases", "osqp"] = "osqp"
    max_iter: int = 200
    substeps: int = 1
    load_constraints: bool = False
    warm_start_duals: bool = False
    hessian: Literal["auto", "exact", "limited-memory", "gauss-newton"] = "auto"
    max_cpu_time: float = 0.0
    weights: NMPCWeights = field(default_factory=NMPCWeights)
    limits: NMPCLimits = field(default_factory=NMPCLimits)

    def __post_init__(self) -> None:
        if int(self.horizon) != self.horizon or self.horizon < 2:
            raise ConfigError(f"NMPCOptions.horizon = {self.horizon!r}; accepted: integer >= 2")
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ConfigError(f"NMPCOptions.dt = {self.dt!r} s; accepted: finite > 0")
        if self.mode not in ("nlp", "rti"):
            raise ConfigError(f"NMPCOptions.mode = {self.mode!r}; accepted: 'nlp', 'rti'")
        if self.solver not in ("ipopt", "fatrop"):
            raise ConfigError(f"NMPCOptions.solver = {self.solver!r}; accepted: 'ipopt', 'fatrop'")
        if self.qpsol not in ("qpoases", "osqp"):
            raise ConfigError(f"NMPCOptions.qpsol = {self.qpsol!r}; accepted: 'qpoases', 'osqp'")
        if self.hessian not in ("auto", "exact", "limited-memory", "gauss-newton"):
            raise ConfigError(f"NMPCOptions.hessian = {self.hessian!r}; "
                              "accepted: 'auto', 'exact', 'limited-memory', 'gauss-newton' (mode 'rti' only)")
        if self.hessian == "gauss-newton" and self.mode != "rti":
            raise ConfigError("NMPCOptions.hessian = 'gauss-newton' needs mode = 'rti'; "
                              f"got mode = {self.mode!r}")
        if int(self.max_iter) != self.max_iter or self.max_iter < 1:
            raise ConfigError(f"NMPCOptions.max_iter = {self.max_iter!r}; accepted: integer >= 1")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ConfigError(f"NMPCOptions.substeps = {self.substeps!r}; accepted: integer >= 1")
        if not (self.max_cpu_time >= 0 and math.isfinite(self.max_cpu_time)):
            raise ConfigError(f"NMPCOptions.max_cpu_time = {self.max_cpu_time!r} s; accepted: finite >= 0 (0: none)")


    @property
    def resolved_hessian(self) -> str:
        """The Hessian actually used: ``"auto"`` resolved by the mode."""
        if self.hessian != "auto":
            return self.hessian
        return "gauss-newton" if self.mode == "rti" else "exact"


class NMPCTracking:
    """NMPC trajectory tracking (a `Controller`).

    Parameters
    ----------
    model : Model
        Prediction model, `singletrack.models.motorcycle(tire="smooth")` or another motorcycle.
    reference : trajectory
        C^1 (or smoother) reference with ``evaluate(t, order)`` -> ``(order+1, 2)`` (``singletrack.ocp.paths``).
    options : NMPCOptions, optional
    p : array_like, optional
        Prediction-model parameters.
    """

    def __init__(self, model: Model, reference, options: NMPCOptions | None = None, p=None) -> None:
        if "implicit" not in model.metadata:
            raise ConfigError(f"NMPCTracking: model {model.name!r} is not a motorcycle() model")
        require_continuity(reference, 1, "NMPCTracking")
        self.model, self.reference = model, reference
        self.options = o = options or NMPCOptions()
        self.p = np.asarray(model.p_default if p is None else p, dtype=float)
        nx, nu, N = model.nx, model.nu, o.horizon
        ix = {n: i for i, n in enumerate(model.state_names)}
        self._ix = ix
        self._g = float(self.p[model.p.index("g")])  # m/s^2
        scheme = build_interval(TranscriptionOptions(method="multiple-shooting", integrator="rk4",
                                                     substeps=o.substeps), model.f, None, np.ones(nx))
        x0 = ca.MX.sym("x0", nx)
        ref = ca.MX.sym("ref", NREF, N + 1)  # X, Y, speed, heading, roll at the nodes
        u_prev = ca.MX.sym("u_prev", nu)
        P = ca.DM(self.p)
        w, lbw, ubw, g, lbg, ubg = [], [], [], [], [], []
        X = [ca.MX.sym(f"x_{k}", nx) for k in range(N + 1)]
        U = [ca.MX.sym(f"u_{k}", nu) for k in range(N)]
        lim = o.limits
        x_lo, x_hi = model.x.lower.copy(), model.x.upper.copy()
        x_lo[ix["sigma"]], x_hi[ix["sigma"]] = -lim.sigma_max, lim.sigma_max
        x_lo[ix["phi_b"]], x_hi[ix["phi_b"]] = -lim.roll_max, lim.roll_max
        u_lo = np.array([-lim.omega_sigma_max, 0.0, -lim.lambda_rear_max])
        u_hi = np.array([lim.omega_sigma_max, lim.lambda_front_max, lim.lambda_rear_max])
        wt = o.weights
        Wu, Wdu = np.array(wt.inputs), np.array(wt.input_rates)
        res = []
        loads = model.output_function
        # Stage-wise layout x0, u0, x1, u1, ...; gap-closing constraints first in each stage.
        for k in range(N):
            w += [X[k], U[k]]
            if k == 0:
                lbw += [-np.inf * np.ones(nx), u_lo]
                ubw += [np.inf * np.ones(nx), u_hi]
                g.append(X[0] - x0)
                lbg.append(np.zeros(nx))
                ubg.append(np.zeros(nx))
            else:
                lbw += [x_lo, u_lo]
                ubw += [x_hi, u_hi]
            x_end = scheme.step(X[k], U[k], ca.DM(0, 1), o.dt, P)[0]
            g.append(X[k + 1] - x_end)
            lbg.append(np.zeros(nx))
            ubg.append(np.zeros(nx))
            if o.load_constraints:
                out = loads(x=X[k], u=U[k], p=P)
                g.append(ca.vertcat(out["F_fz"], out["F_rz"]))
                lbg.append(np.zeros(2))
                ubg.append(np.full(2, np.inf))
            e = X[k][[ix["X"], ix["Y"]]] - ref[0:2, k]
            du = U[k] - (u_prev if k == 0 else U[k - 1])
            sq = math.sqrt(o.dt)  # J = sum of squares of weighted residuals (Gauss-Newton structure)
            res += [sq * math.sqrt(wt.position) * e, sq * math.sqrt(wt.speed) * (X[k][ix["v_rx"]] - ref[2, k]),
                    sq * math.sqrt(wt.heading) * (X[k][ix["psi"]] - ref[3, k]),
                    sq * math.sqrt(wt.roll) * (X[k][ix["phi_b"]] - ref[4, k]),
                    sq * math.sqrt(wt.roll_rate) * X[k][ix["dphi_b"]],
                    sq * np.sqrt(Wu) * U[k], sq * np.sqrt(Wdu) * du]
        w.append(X[N])
        lbw.append(x_lo)
        ubw.append(x_hi)
        res += [math.sqrt(wt.terminal_position) * (X[N][[ix["X"], ix["Y"]]] - ref[0:2, N]),
                math.sqrt(wt.terminal_roll) * (X[N][ix["phi_b"]] - ref[4, N]),
                math.sqrt(wt.terminal_roll_rate) * X[N][ix["dphi_b"]]]
        r = ca.vertcat(*res)
        J = ca.sumsqr(r)
        nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g), "p": ca.vertcat(x0, ca.vec(ref), u_prev)}
        gn_hess = None
        if o.resolved_hessian == "gauss-newton":  # H = 2 lam_f J_r^T J_r: PSD, no second derivatives of the dynamics
            lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", nlp["g"].numel())
            Jr = ca.jacobian(r, nlp["x"])
            H = 2 * lam_f * ca.mtimes(Jr.T, Jr)
            gn_hess = ca.Function("nlp_hess_l", [nlp["x"], nlp["p"], lam_f, lam_g], [H],
                                  ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]).expand()
        self._lbw, self._ubw = np.concatenate(lbw), np.concatenate(ubw)
        self._lbg, self._ubg = np.concatenate(lbg), np.concatenate(ubg)
        if o.mode == "nlp":
            opts = {"print_time": False, "expand": True}
            if o.solver == "ipopt":
                opts["ipopt"] = {"print_level": 0, "max_iter": o.max_iter, "sb": "yes", "tol": 1e-6,
                                 "warm_start_init_point": "yes" if o.warm_start_duals else "no",
                                 "mu_init": 1e-3,
                                 "hessian_approximation": o.resolved_hessian}
                if o.max_cpu_time > 0:
                    opts["ipopt"]["max_cpu_time"] = o.max_cpu_time
            else:
                opts.update({"structure_detection": "auto", "fatrop": {"print_level": 0, "max_iter": o.max_iter}})
            self._solver = ca.nlpsol("nmpc", o.solver, nlp, opts)
        else:
            if o.qpsol == "qpoases":
                qp_opts = {"printLevel": "none", "error_on_fail": False}
            else:  # OSQP needs a convex QP: the exact Lagrangian Hessian is regularized (convexify_strategy)
                qp_opts = {"osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "polish": True,
                                    "max_iter": 4000}, "warm_start_primal": True, "error_on_fail": False}
            sqp = {"expand": True, "qpsol": o.qpsol, "qpsol_options": qp_opts, "max_iter": 1, "print_time": False,
                   "print_header": False, "print_iteration": False, "print_status": False,
                   "error_on_fail": False,
                   "hessian_approximation": "limited-memory" if o.resolved_hessian == "limited-memory" else "exact"}
            if gn_hess is not None:
                sqp["hess_lag"] = gn_hess
            elif o.qpsol == "osqp":
                sqp["convexify_strategy"] = "regularize"
            self._solver = ca.nlpsol("nmpc_rti", "sqpmethod", nlp, sqp)
        self._nw = int(nlp["x"].numel())
        self._stride = nx + nu
        self._w = None
        self._lam_g = None
        self._u_prev = np.zeros(nu)
        self.failures = 0

    def _reference(self, t: float, psi: float) -> np.ndarray:
        """Reference rows over the horizon, shape ``(NREF, N+1)``: X, Y (m), speed (m/s), heading (rad), roll (rad).

        The heading is unwrapped to the branch nearest the measured ``psi``; the roll is the
        point-mass equilibrium ``atan(a_n / g)`` of the reference's normal acceleration ``a_n``
        (positive to the left, like ``phi_b``; cf. (2.54) with the frame terms dropped), used
        only as a cost target.
        """
        o = self.options
        ts = t + o.dt * np.arange(o.horizon + 1)
        d = np.asarray(self.reference.evaluate(ts, 2), dtype=float)  # (3, N+1, 2)
        vel, acc = d[1], d[2]
        speed = np.hypot(vel[:, 0], vel[:, 1])
        heading = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
        heading += 2 * np.pi * np.round((psi - heading[0]) / (2 * np.pi))
        a_n = (vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]) / np.maximum(speed, 1e-6)
        roll = np.arctan(a_n / self._g)
        return np.vstack([d[0, :, 0], d[0, :, 1], speed, heading, roll])

    def _initial_guess(self, t0: float, x0: np.ndarray) -> np.ndarray:
        """The measured state carried along the reference: position, heading and roll from the reference.

        (A rollout with the control held would fall over: the motorcycle is unstable in roll.)
        """
        o, ix = self.options, self._ix
        ref = self._reference(t0, float(x0[ix["psi"]]))
        w = []
        for k in range(o.horizon + 1):
            x = x0.copy()
            x[ix["X"]], x[ix["Y"]], x[ix["psi"]], x[ix["phi_b"]] = ref[0, k], ref[1, k], ref[3, k], ref[4, k]
            w += [x] if k == o.horizon else [x, self._u_prev]
        return np.concatenate(w)

    def reset(self, t0: float, x0: np.ndarray) -> None:
        x0 = np.asarray(x0, dtype=float)
        self._u_prev = np.zeros(self.model.nu)
        self._u_prev[2] = -0.001  # light traction holds the speed against drag
        self._w = np.clip(self._initial_guess(t0, x0), self._lbw, self._ubw)
        self._w[: x0.size] = x0
        self._t_plan = float(t0)
        self._lam_g = None
        self.failures = 0

    def _plan(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Split a decision vector into states ``(N+1, nx)`` and controls ``(N, nu)``."""
        nx, nu, N = self.model.nx, self.model.nu, self.options.horizon
        body = w[: N * self._stride].reshape(N, self._stride)
        return np.vstack([body[:, :nx], w[None, N * self._stride:]]), body[:, nx:nx + nu].copy()

    def _shift(self, w: np.ndarray, delay: float) -> np.ndarray:
        """The plan ``w`` (made at time 0) re-gridded to start ``delay`` s later.

        States are interpolated linearly on the node grid, controls (piecewise constant)
        taken from the interval containing each new node; past the horizon the last node
        and control are held.  ``delay`` need not be a multiple of dt (control period != dt).
        """
        o = self.options
        Xs, Us = self._plan(w)
        grid = o.dt * np.arange(o.horizon + 1)
        tn = np.minimum(grid + delay, grid[-1])
        Xn = np.column_stack([np.interp(tn, grid, Xs[:, j]) for j in range(Xs.shape[1])])
        idx = np.minimum(np.floor((grid[:-1] + delay) / o.dt + 1e-9).astype(int), o.horizon - 1)
        Un = Us[idx]
        return np.concatenate([np.hstack([Xn[:-1], Un]).ravel(), Xn[-1]])

    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        x = np.asarray(y, dtype=float)
        if self._w is None:
            self.reset(t, x)
        nx, nu, o = self.model.nx, self.model.nu, self.options
        delay = max(float(t) - self._t_plan, 0.0)
        w0 = self._shift(self._w, delay)  # warm start (and fallback plan) aligned to time t
        ref = self._reference(t, float(x[self._ix["psi"]]))
        pval = np.concatenate([x, ref.ravel(order="F"), self._u_prev])
        w0_solve = w0.copy()
        w0_solve[:nx] = x
        args = dict(x0=np.clip(w0_solve, self._lbw, self._ubw), p=pval, lbx=self._lbw, ubx=self._ubw,
                    lbg=self._lbg, ubg=self._ubg)
        if self._lam_g is not None and o.warm_start_duals:
            args["lam_g0"] = self._lam_g
        t0 = time.perf_counter()
        try:
            sol = self._solver(**args)
            stats = self._solver.stats()
            status = str(stats.get("return_status", ""))
            finite = bool(np.all(np.isfinite(np.array(sol["x"]))))
            if self.options.mode == "rti":  # one SQP step: success means a finite, applied step
                ok = finite
            else:
                ok = finite and (bool(stats.get("success", False))
                                 or status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"))
        except RuntimeError as exc:  # a solver crash is a failed step, not an exception to the loop
            sol, stats, ok, status = None, {}, False, f"exception: {exc}"
        solve_time = time.perf_counter() - t0
        if ok:
            self._w = np.array(sol["x"]).ravel()
            self._lam_g = np.array(sol["lam_g"]).ravel()
            self._t_plan = float(t)
            cost = float(sol["f"])
            u = self._w[nx:nx + nu].copy()
        else:  # the previous successful plan, shifted to time t (it stays the reference plan)
            self.failures += 1
            self._lam_g = None
            cost = float("nan")
            u = w0[nx:nx + nu].copy()
        lim = self.options.limits
        u = np.clip(u, [-lim.omega_sigma_max, 0.0, -lim.lambda_rear_max],
                    [lim.omega_sigma_max, lim.lambda_front_max, lim.lambda_rear_max])
        if not np.all(np.isfinite(u)):
            u = self._u_prev.copy()
        self._u_prev = u.copy()
        info = {"solve_time": solve_time, "iterations": int(stats.get("iter_count", -1)), "status": status,
                "success": ok, "fallback": not ok, "failures": self.failures, "cost": cost,
                "X_ref": float(ref[0, 0]), "Y_ref": float(ref[1, 0]),
                "position_error": float(math.hypot(x[self._ix["X"]] - ref[0, 0], x[self._ix["Y"]] - ref[1, 0]))}
        return u, info
