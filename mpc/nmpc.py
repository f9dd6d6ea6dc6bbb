"""Nonlinear MPC for trajectory tracking of the Ch.2 motorcycle (a `Controller`).

STATUS: EXPERIMENTAL, NOT YET WORKING (issue 5 is open).  On a 40 m circle at 12 m/s from a
0.5 m offset the closed loop falls at t = 1.1 s, and one Ipopt solve takes ~0.6 s (N = 20,
expanded SX): the cost needs roll-aware shaping and the NLP a cheaper load constraint.  It is
committed as the scaffold the NMPC issue builds on; nothing else imports it.

The prediction model is a `singletrack.models.motorcycle` (smooth tires for
gradient solvers); the horizon of N intervals of length dt is transcribed by
the OCP layer's interval schemes (`singletrack.ocp.transcription`), multiple
shooting with RK4 by default.  The NLP is built once with the measured state,
the reference over the horizon and the previous control as parameters; each
step warm-starts from the shifted previous solution.

Cost (per interval k, and a terminal term on the position)::

    w_pos |p_k - p_ref,k|^2 + w_speed (v_rx,k - |p_ref,k'|)^2 + w_roll_rate dphi_b,k^2
    + sum_j w_u,j u_j,k^2 + sum_j w_du,j (u_j,k - u_j,k-1)^2

Constraints: the model's state/control bounds, the steering and slip limits
of `NMPCLimits` (front tire brakes only, Remark 2.3), roll, and nonnegative
normal loads (no wheelie, no stoppie).  On solver failure the controller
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

__all__ = ["NMPCWeights", "NMPCLimits", "NMPCOptions", "NMPCTracking"]


@dataclass(frozen=True)
class NMPCWeights:
    """Cost weights (SI units of the penalized quantities)."""

    position: float = 10.0
    terminal_position: float = 50.0
    speed: float = 1.0
    roll_rate: float = 0.1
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
    """

    horizon: int = 20
    dt: float = 0.05
    mode: Literal["nlp", "rti"] = "nlp"
    solver: Literal["ipopt", "fatrop"] = "ipopt"
    qpsol: Literal["qpoases", "osqp"] = "qpoases"
    max_iter: int = 50
    substeps: int = 1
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
        scheme = build_interval(TranscriptionOptions(method="multiple-shooting", integrator="rk4",
                                                     substeps=o.substeps), model.f, None, np.ones(nx))
        x0 = ca.MX.sym("x0", nx)
        ref = ca.MX.sym("ref", 3, N + 1)  # X, Y, speed at the nodes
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
        J = 0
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
            out = loads(x=X[k], u=U[k], p=P)
            g.append(ca.vertcat(out["F_fz"], out["F_rz"]))
            lbg.append(np.zeros(2))
            ubg.append(np.full(2, np.inf))
            e = X[k][[ix["X"], ix["Y"]]] - ref[0:2, k]
            du = U[k] - (u_prev if k == 0 else U[k - 1])
            J += (wt.position * ca.sumsqr(e) + wt.speed * (X[k][ix["v_rx"]] - ref[2, k]) ** 2
                  + wt.roll_rate * X[k][ix["dphi_b"]] ** 2
                  + ca.sum1(Wu * U[k] ** 2) + ca.sum1(Wdu * du**2)) * o.dt
        w.append(X[N])
        lbw.append(x_lo)
        ubw.append(x_hi)
        J += wt.terminal_position * ca.sumsqr(X[N][[ix["X"], ix["Y"]]] - ref[0:2, N])
        nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g), "p": ca.vertcat(x0, ca.vec(ref), u_prev)}
        self._lbw, self._ubw = np.concatenate(lbw), np.concatenate(ubw)
        self._lbg, self._ubg = np.concatenate(lbg), np.concatenate(ubg)
        if o.mode == "nlp":
            opts = {"print_time": False, "expand": True}
            if o.solver == "ipopt":
                opts["ipopt"] = {"print_level": 0, "max_iter": o.max_iter, "sb": "yes", "tol": 1e-6,
                                 "warm_start_init_point": "yes", "mu_init": 1e-3}
            else:
                opts.update({"structure_detection": "auto", "fatrop": {"print_level": 0, "max_iter": o.max_iter}})
            self._solver = ca.nlpsol("nmpc", o.solver, nlp, opts)
        else:
            qp_opts = {"printLevel": "none"} if o.qpsol == "qpoases" else {"osqp": {"verbose": False}}
            self._solver = ca.nlpsol("nmpc_rti", "sqpmethod", nlp, {
                "expand": True, "qpsol": o.qpsol, "qpsol_options": qp_opts, "max_iter": 1, "print_time": False,
                "print_header": False, "print_iteration": False, "print_status": False,
                "error_on_fail": False, "hessian_approximation": "exact"})
        self._nw = int(nlp["x"].numel())
        self._stride = nx + nu
        self._w = None
        self._lam_g = None
        self._u_prev = np.zeros(nu)
        self.failures = 0

    def _reference(self, t: float) -> np.ndarray:
        o = self.options
        ts = t + o.dt * np.arange(o.horizon + 1)
        d = np.asarray(self.reference.evaluate(ts, 1), dtype=float)  # (2, N+1, 2)
        return np.vstack([d[0, :, 0], d[0, :, 1], np.hypot(d[1, :, 0], d[1, :, 1])])

    def _initial_guess(self, t0: float, x0: np.ndarray) -> np.ndarray:
        """The measured state carried along the reference: position and heading from the reference, the rest held.

        (A rollout with the control held would fall over: the motorcycle is unstable in roll.)
        """
        o, ix = self.options, self._ix
        ts = t0 + o.dt * np.arange(o.horizon + 1)
        d = np.asarray(self.reference.evaluate(ts, 1), dtype=float)
        heading = np.unwrap(np.arctan2(d[1, :, 1], d[1, :, 0]))
        heading += 2 * np.pi * np.round((x0[ix["psi"]] - heading[0]) / (2 * np.pi))
        w = []
        for k in range(o.horizon + 1):
            x = x0.copy()
            x[ix["X"]], x[ix["Y"]], x[ix["psi"]] = d[0, k, 0], d[0, k, 1], heading[k]
            w += [x] if k == o.horizon else [x, self._u_prev]
        return np.concatenate(w)

    def reset(self, t0: float, x0: np.ndarray) -> None:
        x0 = np.asarray(x0, dtype=float)
        self._u_prev = np.zeros(self.model.nu)
        self._u_prev[2] = -0.001  # light traction holds the speed against drag
        self._w = np.clip(self._initial_guess(t0, x0), self._lbw, self._ubw)
        self._w[: x0.size] = x0
        self._lam_g = None
        self.failures = 0

    def _shift(self, w: np.ndarray) -> np.ndarray:
        s = self._stride
        shifted = np.concatenate([w[s:], w[-s:]])
        return shifted[: self._nw]

    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        x = np.asarray(y, dtype=float)
        if self._w is None:
            self.reset(t, x)
        ref = self._reference(t)
        pval = np.concatenate([x, ref.ravel(order="F"), self._u_prev])
        w0 = self._w.copy()
        w0[: x.size] = x
        args = dict(x0=w0, p=pval, lbx=self._lbw, ubx=self._ubw, lbg=self._lbg, ubg=self._ubg)
        if self._lam_g is not None:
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
        nx, nu = self.model.nx, self.model.nu
        if ok:
            wsol = np.array(sol["x"]).ravel()
            self._lam_g = np.array(sol["lam_g"]).ravel()
            u = wsol[nx:nx + nu].copy()
            self._w = self._shift(wsol)
            cost = float(sol["f"])
        else:
            self.failures += 1
            u = self._w[nx:nx + nu].copy()  # the shifted previous plan
            self._w = self._shift(self._w)
            cost = float("nan")
        lim = self.options.limits
        u = np.clip(u, [-lim.omega_sigma_max, 0.0, -lim.lambda_rear_max],
                    [lim.omega_sigma_max, lim.lambda_front_max, lim.lambda_rear_max])
        if not np.all(np.isfinite(u)):
            u = self._u_prev.copy()
        self._u_prev = u.copy()
        info = {"solve_time": solve_time, "iterations": int(stats.get("iter_count", -1)), "status": status,
                "success": ok, "failures": self.failures, "cost": cost,
                "X_ref": float(ref[0, 0]), "Y_ref": float(ref[1, 0]),
                "position_error": float(math.hypot(x[self._ix["X"]] - ref[0, 0], x[self._ix["Y"]] - ref[1, 0]))}
        return u, info
