"""Nonlinear MPC for trajectory tracking of the Ch.2 motorcycle (a `Controller`).

The prediction model is a `singletrack.models.motorcycle` (smooth tires for gradient solvers);
the horizon of N intervals of length dt is transcribed by multiple shooting with the OCP layer's
interval scheme (`singletrack.ocp.transcription.build_interval`, RK4), stage-wise ordered
``x0, u0, x1, u1, ..., xN`` with the gap-closing constraints first in each stage.  The measured
state, the reference over the horizon and the previous control are parameters; each step
warm-starts from the previous plan shifted by the true elapsed time.

Cost: a sum of squares ``J = |r(w, p)|^2`` of weighted residuals (Gauss-Newton structure), per
interval k (times dt)::

    w_pos |p_k - p_ref,k|^2 + w_speed (v_rx,k - |p_ref,k'|)^2 + w_heading (psi_k - psi_ref,k)^2
    + w_roll (phi_b,k - phi_ref,k)^2 + w_roll_rate dphi_b,k^2
    + sum_j w_u,j u_j,k^2 + sum_j w_du,j (u_j,k - u_j,k-1)^2

with ``psi_ref`` the reference's velocity direction and ``phi_ref = atan(a_n / g)`` the
point-mass equilibrium roll of its normal acceleration; terminal terms on position, heading,
roll and roll rate (the motorcycle is unstable in roll, eigenvalue ~ +3.6 1/s).

Constraints: the model's bounds, steering ``|sigma| <= sigma_max``, roll ``|phi_b| <= roll_max``,
steering rate and slip ratios as inputs (front brakes only, rear traction, Remark 2.3), and the
camber-equivalent lateral slips ``|lambda_feq|, |lambda_req| <= lateral_slip_max`` (the outputs
of the tire law (2.29)-(2.30), kept in the linear range of the tire); optionally nonnegative
normal loads.  The state constraints start at node 1 (node 0 is the measurement).

Solvers (`NMPCOptions.mode`):

* ``"rti"``: real-time iteration, one Gauss-Newton SQP step per sample: the QP
  ``min 1/2 d'(2 J_r'J_r + 2 mu I) d + 2 r'J_r d`` subject to the linearized constraints is built
  by one CasADi function and solved by a `casadi.conic` (OSQP by default, warm-started with the
  previous multipliers; qrqp, qpOASES); the full step is taken.  A QP that does not report
  success, or returns a non-finite step, is a failed step.  The QP data come from ONE stage
  function (RK4 with its forward sensitivities, `singletrack.mpc.codegen.rk4_sensitivities`)
  mapped over the N stages and compiled to C (`NMPCOptions.qp_data`, `NMPCOptions.codegen`).
* ``"nlp"``: the full NLP to convergence each step (Ipopt or FATROP).

On a failed step the controller applies the previous successful plan shifted to the current time,
flags it (``info["fallback"]``) and counts it; it never returns NaN.  After
``NMPCOptions.reinit_after`` failures in a row the plan is re-initialized from the reference.

Why the first version fell on the Ch.2 eights (issue 5; bench/nmpc_scenarios.py)
-----------------------------------------------------------------------------
Measured with the earlier ``sqpmethod`` RTI (N = 20, OSQP inside sqpmethod, no slip constraints)
on ``eight-tracking`` (no noise): the plan degenerated within 0.5 s (steering at its bound on every
node, roll rates of 60 rad/s, v_ry ~ 1e7 m/s on the last nodes: full Gauss-Newton steps into the
saturated range of the tires), then OSQP raised "KKT matrix is not quasidefinite" on every step
from t = 0.54 s, the stale fallback plan was applied open loop and the motorcycle fell at 1.1 s.
The full Ipopt NLP did no better (max_iter on every step from t = 0.06 s).  Root cause: the
prediction integrator.  The lateral tire mode is stiff at low speed (eigenvalue about -730/v_rx
1/s, -146 at 5 m/s) and one RK4 step of dt = 0.05 s is unstable for it (spectral radius of the
discrete map 75 at 5 m/s instead of the exact 1.2); at the circle's 12 m/s (-42 1/s) it is stable,
which is why only the circle worked.  With 4 RK4 substeps (`NMPCOptions.substeps`) the same
eight-tracking run completes (bench/nmpc_scenarios.py).  Also added: lateral-slip constraints
(the plan stays in the range where the smooth and the piecewise tires agree), a
Levenberg-Marquardt term on the Gauss-Newton Hessian, a 2 s horizon (N = 40), a terminal heading
term, the QP status check (a QP that does not report success is a failed step) and the converged
initial plan (`NMPCOptions.init_iterations`).  Cost of the fix: an RTI step was then ~50-100 ms at
N = 40 (the QP data, evaluated in CasADi's virtual machine, dominate; code generation of the
monolithic QP-data function produced 127 MB of C and was abandoned): not real time at 50 Hz.

Making the RTI step fast (bench/nmpc.py, all variants in one process)
--------------------------------------------------------------------
The monolithic QP-data function (the whole horizon as one SX graph, 4.9 million VM instructions at
N = 40) took 24-76 ms depending on the machine's load.  The structured evaluation writes the
dynamics as ONE stage function: the interval's RK4 map with its Jacobians by forward sensitivity
propagation through ``f_j(x, u) -> (f, df/dx, df/du)`` (3153 SX instructions; the model Jacobian is
sparse), chained in MX so that the body of ``f_j`` exists once; it is mapped over the N stages, as
is each group of identical path-constraint functions, and the banded constraint Jacobian is
assembled from the blocks (same numbers to rounding, tests/test_nmpc.py).  In the VM this alone
halves the QP-data time; compiled to C (~5 s of gcc -O1 once, cached) it is 37x faster than the
monolithic VM evaluation (paired replay in bench/nmpc.py, ~1.1-2 ms).  The QP (OSQP, 448 variables,
406 constraints) then dominates the step: warm-starting its multipliers and rho = 1 cut its CPU time
from ~3.1 to ~1.7 ms (median over 179 recorded eight-tracking QPs).  HPIPM, with the previous input
carried as a state to make the input-rate cost stage-wise, took 4.1 ms on the same QPs (CasADi
interface), so OSQP stays.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError
from singletrack.mpc.codegen import rk4_sensitivities
from singletrack.models.ch2_motorcycle import motorcycle_info
from singletrack.models.core import Model
from singletrack.ocp.paths import require_continuity
from singletrack.ocp.transcription import TranscriptionOptions, build_interval

NREF = 5  # reference rows: X, Y, speed, heading, equilibrium roll

__all__ = ["NMPCWeights", "NMPCLimits", "NMPCOptions", "NMPCTracking", "MultipleShootingProblem"]


@dataclass(frozen=True)
class NMPCWeights:
    """Cost weights (SI units of the penalized quantities; stage terms are integrated over dt)."""

    position: float = 10.0
    terminal_position: float = 50.0
    speed: float = 1.0
    heading: float = 10.0
    terminal_heading: float = 10.0
    roll: float = 10.0
    roll_rate: float = 1.0
    terminal_roll: float = 50.0
    terminal_roll_rate: float = 5.0
    inputs: tuple[float, float, float] = (1.0, 10.0, 10.0)
    input_rates: tuple[float, float, float] = (10.0, 100.0, 100.0)


@dataclass(frozen=True)
class NMPCLimits:
    """Physical limits; the input limits are the EIC baseline's so the comparison is fair.

    Attributes
    ----------
    omega_sigma_max : float
        Steering-rate limit, 1/s.
    sigma_max : float
        Steering limit (sigma = tan of the kinematic steer angle), 1.
    lambda_front_max, lambda_rear_max : float
        Slip-ratio limits (front brakes only, rear both ways; Remark 2.3), 1.
    roll_max : float
        Roll limit of the plan, rad.
    lateral_slip_max : float
        Limit of the camber-equivalent lateral slips ``lambda_feq``, ``lambda_req`` (outputs of
        (2.29)-(2.30)), 1; default 0.09, inside the linear range ``tan(lambda_gm) = 0.105`` of
        Table 2.1.  ``inf`` disables the constraint.
    """

    omega_sigma_max: float = 1.0
    sigma_max: float = 0.5
    lambda_front_max: float = 0.1
    lambda_rear_max: float = 0.1
    roll_max: float = math.radians(55.0)
    lateral_slip_max: float = 0.09

    def __post_init__(self) -> None:
        for name in ("omega_sigma_max", "sigma_max", "lambda_front_max", "lambda_rear_max", "roll_max",
                     "lateral_slip_max"):
            v = getattr(self, name)
            if not v > 0:
                raise ConfigError(f"NMPCLimits.{name} = {v!r}; accepted: > 0")

    @property
    def u_lower(self) -> np.ndarray:
        """Lower input bounds ``(omega_sigma, lambda_fs, lambda_rs)``, shape (3,)."""
        return np.array([-self.omega_sigma_max, 0.0, -self.lambda_rear_max])

    @property
    def u_upper(self) -> np.ndarray:
        """Upper input bounds, shape (3,)."""
        return np.array([self.omega_sigma_max, self.lambda_front_max, self.lambda_rear_max])


@dataclass(frozen=True)
class NMPCOptions:
    """Horizon, transcription and solver.

    Attributes
    ----------
    horizon : int
        Number of intervals N (40: a 2 s horizon at dt = 0.05 s, eight roll time constants).
    dt : float
        Interval length, s (the prediction step; the control period may be shorter).
    mode : {"nlp", "rti"}
    solver : {"ipopt", "fatrop"}
        NLP solver of mode "nlp".
    qpsol : {"osqp", "qrqp", "qpoases"}
        QP solver of mode "rti" (a `casadi.conic` plugin).
    max_iter : int
        Iteration cap of mode "nlp".
    substeps : int
        RK4 steps per interval.  The lateral tire mode is stiff at low speed (eigenvalue about
        ``-730/v_rx`` 1/s: -146 at 5 m/s, -42 at 12 m/s), and RK4 is stable only for
        ``|lambda| h < 2.78``; with one step of 0.05 s the prediction diverges below ~13 m/s
        (``|eig(A_d)| = 75`` at 5 m/s, where the exact value is 1.2).  The default 4 (h = 12.5 ms)
        is stable above ~3.3 m/s.
    load_constraints : bool
        Constrain the normal loads ``F_fz, F_rz >= 0`` (through the model's output function).
    slip_constraints : bool
        Constrain the lateral slips (`NMPCLimits.lateral_slip_max`).
    warm_start_duals : bool
        Pass the previous multipliers to Ipopt (``warm_start_init_point``); off by default.
    hessian : {"auto", "exact", "limited-memory", "gauss-newton"}
        Lagrangian Hessian.  Mode "rti" always uses Gauss-Newton ``2 J_r'J_r`` (PSD; "auto" or
        "gauss-newton"); mode "nlp" accepts "auto" (= "exact") or "limited-memory".
    regularization : float
        Levenberg-Marquardt term ``mu`` added as ``2 mu I`` to the RTI Hessian (damps the step of
        variables without a cost term), 1/(unit of w)^2.  0 gives the plain Gauss-Newton step.
    reinit_after : int
        Failed steps in a row after which the plan is re-initialized from the reference.
    init_iterations : int
        Gauss-Newton iterations on the first problem at `reset` (mode "rti"), to start from a
        converged plan.
    qp_tolerance : float
        OSQP's eps_abs = eps_rel (an RTI step needs no more accuracy than its linearization).
    max_cpu_time : float
        Ipopt CPU-time limit per solve, s; 0 for none.  A solve that hits it is a failure (fallback).
    qp_data : {"structured", "monolithic"}
        How mode "rti" evaluates the QP data: "structured" (default) maps ONE stage function (the
        interval's RK4 map with its Jacobians by forward sensitivity propagation,
        `singletrack.mpc.codegen.rk4_sensitivities`) over the N stages and assembles the banded
        constraint Jacobian from its blocks; "monolithic" differentiates the whole-horizon SX graph
        at once (the first implementation, kept as the reference: same numbers to rounding).
    codegen : bool
        Compile the structured QP data to C with the machine's C compiler (cached,
        `singletrack.mpc.codegen.compile_function`; gcc -O1 ~5 s at N = 40 the first time); without a compiler the
        QP data run in CasADi's virtual machine.  Ignored for ``qp_data="monolithic"``.
    weights : NMPCWeights
    limits : NMPCLimits
    """

    horizon: int = 40
    dt: float = 0.05
    mode: Literal["nlp", "rti"] = "rti"
    solver: Literal["ipopt", "fatrop"] = "ipopt"
    qpsol: Literal["osqp", "qrqp", "qpoases"] = "osqp"
    max_iter: int = 200
    substeps: int = 4
    load_constraints: bool = False
    slip_constraints: bool = True
    warm_start_duals: bool = False
    hessian: Literal["auto", "exact", "limited-memory", "gauss-newton"] = "auto"
    regularization: float = 1e-3
    reinit_after: int = 5
    init_iterations: int = 30
    max_cpu_time: float = 0.0
    qp_tolerance: float = 1e-4
    qp_data: Literal["structured", "monolithic"] = "structured"
    codegen: bool = True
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
        if self.qpsol not in ("osqp", "qrqp", "qpoases"):
            raise ConfigError(f"NMPCOptions.qpsol = {self.qpsol!r}; accepted: 'osqp', 'qrqp', 'qpoases'")
        if self.hessian not in ("auto", "exact", "limited-memory", "gauss-newton"):
            raise ConfigError(f"NMPCOptions.hessian = {self.hessian!r}; "
                              "accepted: 'auto', 'exact', 'limited-memory', 'gauss-newton' (mode 'rti' only)")
        if self.hessian == "gauss-newton" and self.mode != "rti":
            raise ConfigError("NMPCOptions.hessian = 'gauss-newton' needs mode = 'rti'; "
                              f"got mode = {self.mode!r}")
        if self.mode == "rti" and self.hessian in ("exact", "limited-memory"):
            raise ConfigError(f"NMPCOptions.hessian = {self.hessian!r} with mode 'rti'; "
                              "accepted: 'auto', 'gauss-newton' (the RTI QP is Gauss-Newton)")
        if int(self.max_iter) != self.max_iter or self.max_iter < 1:
            raise ConfigError(f"NMPCOptions.max_iter = {self.max_iter!r}; accepted: integer >= 1")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ConfigError(f"NMPCOptions.substeps = {self.substeps!r}; accepted: integer >= 1")
        if not (self.regularization >= 0 and math.isfinite(self.regularization)):
            raise ConfigError(f"NMPCOptions.regularization = {self.regularization!r}; accepted: finite >= 0")
        if int(self.init_iterations) != self.init_iterations or self.init_iterations < 0:
            raise ConfigError(f"NMPCOptions.init_iterations = {self.init_iterations!r}; accepted: integer >= 0")
        if not (self.qp_tolerance > 0 and math.isfinite(self.qp_tolerance)):
            raise ConfigError(f"NMPCOptions.qp_tolerance = {self.qp_tolerance!r}; accepted: finite > 0")
        if int(self.reinit_after) != self.reinit_after or self.reinit_after < 1:
            raise ConfigError(f"NMPCOptions.reinit_after = {self.reinit_after!r}; accepted: integer >= 1")
        if self.qp_data not in ("structured", "monolithic"):
            raise ConfigError(f"NMPCOptions.qp_data = {self.qp_data!r}; accepted: 'structured', 'monolithic'")
        if not isinstance(self.codegen, bool):
            raise ConfigError(f"NMPCOptions.codegen = {self.codegen!r}; accepted: True, False")
        if not (self.max_cpu_time >= 0 and math.isfinite(self.max_cpu_time)):
            raise ConfigError(f"NMPCOptions.max_cpu_time = {self.max_cpu_time!r} s; accepted: finite >= 0 (0: none)")

    @property
    def resolved_hessian(self) -> str:
        """The Hessian actually used: ``"auto"`` resolved by the mode."""
        if self.hessian != "auto":
            return self.hessian
        return "gauss-newton" if self.mode == "rti" else "exact"


class MultipleShootingProblem:
    """A least-squares multiple-shooting OCP with its RTI (Gauss-Newton QP) and full-NLP solvers.

    Decision vector ``w = (x_0, u_0, x_1, u_1, ..., x_N)``, shape ``(N (nx + nu) + nx,)``; the
    parameter vector ``p = (x_meas, q)`` with ``x_meas`` the initial state (``x_0 = x_meas`` is the
    first equality) and ``q`` any further parameters.  Constraints ``g`` are, per stage, the gap
    ``x_{k+1} - F(x_k, u_k)`` first, then the path constraints of the stage.

    Parameters
    ----------
    step : casadi.Function
        ``F(x, u) -> x_next`` (SX-expandable), the discretized dynamics of one interval.
    nx, nu, N : int
    nq : int
        Length of the extra parameter vector ``q``.
    residuals : callable
        ``residuals(X, U, q) -> SX`` the weighted residual vector ``r`` (cost ``|r|^2``), with
        ``X`` a list of N+1 state and ``U`` of N control SX symbols, ``q`` an SX vector.
    path_constraints : callable, optional
        ``path_constraints(k, x_k, u_k) -> (g, lb, ub)`` or None, for k = 0..N-1.
    lbx, ubx : array_like, shape (nx,)
        State bounds on nodes 1..N (node 0 is free: it equals the measurement).
    lbu, ubu : array_like, shape (nu,)
    mode, solver, qpsol, max_iter, regularization, qp_tolerance, max_cpu_time, hessian :
        As in `NMPCOptions`.
    qp_data : {"structured", "monolithic"}
        Evaluation of the RTI QP data (`NMPCOptions.qp_data`); both give the same numbers to rounding.
    stage_jacobian : casadi.Function, optional
        ``(x, u) -> (F(x, u), dF/dx, dF/du)``, shapes (nx,1), (nx,nx), (nx,nu): ``step`` with its
        Jacobians, e.g. `singletrack.mpc.codegen.rk4_sensitivities` (small code, about half the
        flops of AD of the expanded RK4); default: AD of ``step``.  It must be the same map as
        ``step`` (used by mode "rti" with ``qp_data="structured"`` only; ``step`` defines the NLP).
    codegen : bool
        Compile the structured QP data to C (`singletrack.mpc.codegen.compile_function`); falls
        back to CasADi's VM without a compiler.  Attribute ``codegen`` tells which one runs.
    """

    def __init__(self, step: ca.Function, nx: int, nu: int, N: int, nq: int, residuals, path_constraints=None,
                 lbx=None, ubx=None, lbu=None, ubu=None, *, mode: str = "rti", solver: str = "ipopt",
                 qpsol: str = "osqp", max_iter: int = 200, regularization: float = 0.0, qp_tolerance: float = 1e-6,
                 max_cpu_time: float = 0.0, hessian: str = "auto", qp_data: str = "structured",
                 stage_jacobian: ca.Function | None = None, codegen: bool = False) -> None:
        if qp_data not in ("structured", "monolithic"):
            raise ConfigError(f"MultipleShootingProblem: qp_data = {qp_data!r}; accepted: 'structured', 'monolithic'")
        self.nx, self.nu, self.N, self.mode = nx, nu, N, mode
        structured = mode == "rti" and qp_data == "structured"
        self.qp_data_mode = qp_data if mode == "rti" else "monolithic"
        inf = np.full(nx, np.inf)
        lbx = -inf if lbx is None else np.asarray(lbx, float)
        ubx = inf if ubx is None else np.asarray(ubx, float)
        lbu = np.full(nu, -np.inf) if lbu is None else np.asarray(lbu, float)
        ubu = np.full(nu, np.inf) if ubu is None else np.asarray(ubu, float)
        X = [ca.SX.sym(f"x_{k}", nx) for k in range(N + 1)]
        U = [ca.SX.sym(f"u_{k}", nu) for k in range(N)]
        xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", nu)  # one stage's symbols (structured QP data)
        xm, q = ca.SX.sym("x_meas", nx), ca.SX.sym("q", nq)
        w, lbw, ubw, g, lbg, ubg = [], [], [], [], [], []
        stage_pc = []  # structured: (k, g_k(xs, us)) of the stages with path constraints
        for k in range(N):
            w += [X[k], U[k]]
            lbw += [-inf if k == 0 else lbx, lbu]
            ubw += [inf if k == 0 else ubx, ubu]
            if k == 0:
                g.append(X[0] - xm)
                lbg.append(np.zeros(nx))
                ubg.append(np.zeros(nx))
            if not structured:  # the whole horizon as one SX graph (NLP, monolithic QP data)
                g.append(X[k + 1] - step(X[k], U[k]))
            lbg.append(np.zeros(nx))
            ubg.append(np.zeros(nx))
            if path_constraints is not None:
                pc = path_constraints(k, xs, us) if structured else path_constraints(k, X[k], U[k])
                if pc is not None:
                    if structured:
                        stage_pc.append((k, pc[0]))
                    else:
                        g.append(pc[0])
                    lbg.append(np.asarray(pc[1], float).ravel())
                    ubg.append(np.asarray(pc[2], float).ravel())
        w.append(X[N])
        lbw.append(lbx)
        ubw.append(ubx)
        W, Pm = ca.vertcat(*w), ca.vertcat(xm, q)
        R = residuals(X, U, q)
        self.lbw, self.ubw = np.concatenate(lbw), np.concatenate(ubw)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.nw, self.ng = int(W.numel()), int(self.lbg.size)
        self.cost = ca.Function("nmpc_cost", [W, Pm], [ca.sumsqr(R)])
        self.codegen = False  # True once the QP data run as compiled C
        self._qp_duals, self._warm_duals = None, False
        if mode == "rti":
            if structured:
                fast = self._structured_qp_data(step, stage_jacobian, stage_pc, xs, us, W, Pm, R, regularization)
                self.qp_data = fast
                if codegen:
                    from singletrack.mpc.codegen import compile_function
                    compiled = compile_function(fast)
                    if compiled is not None:
                        self.qp_data, self.codegen = compiled, True
                Asp = fast.sparsity_out(2)
                Hs = fast.sparsity_out(0)
            else:
                G = ca.vertcat(*g)
                Jr, Jg = ca.jacobian(R, W), ca.jacobian(G, W)
                H = 2 * ca.mtimes(Jr.T, Jr) + 2 * regularization * ca.SX.eye(self.nw)
                grad = 2 * ca.mtimes(Jr.T, R)
                self.qp_data = ca.Function("nmpc_qp_data", [W, Pm], [H, grad, Jg, G, ca.sumsqr(R)],
                                           ["w", "p"], ["H", "g", "A", "G", "J"])
                Hs, Asp = H.sparsity(), Jg.sparsity()
            self._warm_duals = qpsol == "osqp"
            if qpsol == "osqp":  # polishing: the active set is then solved exactly
                # rho 1 (OSQP's default 0.1) and the previous multipliers as warm start: median OSQP time
                # 1.2-1.7 ms instead of 4-7 ms on 20 recorded eight-tracking QPs, same solutions to 3e-11
                qopts = {"osqp": {"verbose": False, "eps_abs": qp_tolerance, "eps_rel": qp_tolerance, "polish": True,
                                  "max_iter": 4000, "rho": 1.0},
                         "warm_start_primal": True, "warm_start_dual": True, "error_on_fail": False}
            elif qpsol == "qpoases":
                qopts = {"printLevel": "none", "error_on_fail": False, "sparse": True}
            else:
                qopts = {"print_iter": False, "print_header": False, "error_on_fail": False}
            self.qp = ca.conic("nmpc_qp", qpsol, {"h": Hs, "a": Asp}, qopts)
        else:
            G = ca.vertcat(*g)
            nlp = {"x": W, "f": ca.sumsqr(R), "g": G, "p": Pm}
            opts = {"print_time": False}
            if solver == "ipopt":
                opts["ipopt"] = {"print_level": 0, "max_iter": max_iter, "sb": "yes", "tol": 1e-6, "mu_init": 1e-3,
                                 "hessian_approximation": "limited-memory" if hessian == "limited-memory"
                                 else "exact"}
                if max_cpu_time > 0:
                    opts["ipopt"]["max_cpu_time"] = max_cpu_time
            else:
                opts.update({"structure_detection": "auto", "fatrop": {"print_level": 0, "max_iter": max_iter}})
            self.nlp = ca.nlpsol("nmpc_nlp", solver, nlp, opts)

    def _structured_qp_data(self, step, stage_jacobian, stage_pc, xs, us, W, Pm, R, regularization) -> ca.Function:
        """The RTI QP data ``(w, p) -> (H, g, A, G, J)`` from one mapped stage function.

        Same outputs as the monolithic function (the full-horizon SX graph differentiated at once),
        but the dynamics enter through ONE stage function ``(x, u) -> (F, dF/dx, dF/du)`` evaluated
        on all N stages by ``Function.map`` (its body exists once, so its C code is small), each
        group of identical path-constraint functions likewise, and the least-squares part (residual
        Jacobian, ``H = 2 J_r'J_r + 2 mu I``, ``g = 2 J_r'r``) through one SX function.  The
        constraint Jacobian is assembled from the stage blocks (rows: ``x_0 - x_meas``, then per
        stage the gap ``x_{k+1} - F`` with blocks ``[-dF/dx, -dF/du, I]``, then the path constraints).
        """
        nx, nu, N, nw = self.nx, self.nu, self.N, self.nw
        if stage_jacobian is None:  # AD of the user's step (expanded: larger code than rk4_sensitivities)
            xn = step(xs, us)
            stage_jacobian = ca.Function("ms_stage", [xs, us], [xn, ca.jacobian(xn, xs), ca.jacobian(xn, us)],
                                         {"cse": True})
        if (stage_jacobian.n_in() != 2 or stage_jacobian.n_out() != 3 or stage_jacobian.size_in(0) != (nx, 1)
                or stage_jacobian.size_in(1) != (nu, 1) or stage_jacobian.size_out(1) != (nx, nx)
                or stage_jacobian.size_out(2) != (nx, nu)):
            raise ConfigError("MultipleShootingProblem: stage_jacobian must map (x (nx,1), u (nu,1)) to "
                              "(x_next (nx,1), dx_next/dx (nx,nx), dx_next/du (nx,nu))")
        Jr = ca.jacobian(R, W)
        H = 2 * ca.mtimes(Jr.T, Jr) + 2 * regularization * ca.SX.eye(nw)
        cost = ca.Function("ms_cost", [W, Pm], [H, 2 * ca.mtimes(Jr.T, R), ca.sumsqr(R)], {"cse": True})
        groups: dict[str, tuple[ca.Function, list[int]]] = {}
        for k, gk in stage_pc:
            fk = ca.Function("ms_path", [xs, us], [gk, ca.jacobian(gk, xs), ca.jacobian(gk, us)], {"cse": True})
            groups.setdefault(fk.serialize(), (fk, []))[1].append(k)
        Wm, Pmx = ca.MX.sym("w", nw), ca.MX.sym("p", Pm.numel())
        body = ca.reshape(Wm[: N * (nx + nu)], nx + nu, N)
        Xm, Um, XN = body[:nx, :], body[nx:, :], Wm[N * (nx + nu):]
        Fn, Fx, Fu = stage_jacobian.map(N, "serial")(Xm, Um)
        gap = ca.horzcat(Xm[:, 1:], XN) - Fn
        pc_out = {}
        for gi, (fk, ks) in enumerate(groups.values()):
            if len(ks) == 1:
                pc_out[ks[0]] = fk(Xm[:, ks[0]], Um[:, ks[0]])
                continue
            Gp, Cx, Cu = fk.map(len(ks), "serial")(Xm[:, ks], Um[:, ks])
            for i, k in enumerate(ks):
                pc_out[k] = (Gp[:, i], Cx[:, i * nx:(i + 1) * nx], Cu[:, i * nu:(i + 1) * nu])
        grows = [Wm[:nx] - Pmx[:nx]]
        arows = [ca.horzcat(ca.MX.eye(nx), ca.MX(nx, nw - nx))]
        for k in range(N):
            off = k * (nx + nu)
            grows.append(gap[:, k])
            arows.append(ca.horzcat(ca.MX(nx, off), -Fx[:, k * nx:(k + 1) * nx], -Fu[:, k * nu:(k + 1) * nu],
                                    ca.MX.eye(nx), ca.MX(nx, nw - off - 2 * nx - nu)))
            if k in pc_out:
                gk, Cx, Cu = pc_out[k]
                r = gk.size1()
                grows.append(gk)
                arows.append(ca.horzcat(ca.MX(r, off), Cx, Cu, ca.MX(r, nw - off - nx - nu)))
        Hc, grad, J = cost(Wm, Pmx)
        return ca.Function("nmpc_qp_data_structured", [Wm, Pmx], [Hc, grad, ca.vertcat(*arows), ca.vertcat(*grows), J],
                           ["w", "p"], ["H", "g", "A", "G", "J"])

    def rti_step(self, w: np.ndarray, p: np.ndarray) -> tuple[np.ndarray | None, dict]:
        """One Gauss-Newton SQP step from ``w`` (full step).

        Returns
        -------
        w_new : numpy.ndarray, shape (nw,), or None
            ``w + d``; None if the QP failed or its step is not finite.
        stats : dict
            ``status`` (the QP's return status), ``success``, ``cost`` (at ``w``, before the step),
            ``iterations`` (QP iterations when reported).
        """
        H, grad, A, G, J = self.qp_data(w, p)
        Gv = np.array(G).ravel()
        args = dict(h=H, g=grad, a=A, lba=self.lbg - Gv, uba=self.ubg - Gv, lbx=self.lbw - w, ubx=self.ubw - w)
        if self._qp_duals is not None:  # the previous QP's multipliers (OSQP: warm_start_dual)
            args["lam_a0"], args["lam_x0"] = self._qp_duals
        try:
            sol = self.qp(**args)
            st = self.qp.stats()
            status = str(st.get("return_status", ""))
            d = np.array(sol["x"]).ravel()
            ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(d)))
        except RuntimeError as exc:  # a QP crash is a failed step, not an exception to the loop
            st, status, ok, d = {}, f"exception: {exc}", False, None
        self._qp_duals = (sol["lam_a"], sol["lam_x"]) if ok and self._warm_duals else None
        iters = st.get("iter_count", st.get("n_iter", -1))
        info = {"status": status, "success": ok, "cost": float(J), "iterations": int(iters if iters is not None else -1)}
        return (w + d if ok else None), info

    def solve_nlp(self, w: np.ndarray, p: np.ndarray, lam_g=None) -> tuple[np.ndarray | None, dict]:
        """The full NLP from ``w``; returns the solution (None on failure) and stats as `rti_step`."""
        args = dict(x0=np.clip(w, self.lbw, self.ubw), p=p, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg,
                    ubg=self.ubg)
        if lam_g is not None:
            args["lam_g0"] = lam_g
        try:
            sol = self.nlp(**args)
            st = self.nlp.stats()
            status = str(st.get("return_status", ""))
            x = np.array(sol["x"]).ravel()
            ok = bool(np.all(np.isfinite(x))) and (bool(st.get("success", False))
                                                    or status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"))
        except RuntimeError as exc:
            st, status, ok, x, sol = {}, f"exception: {exc}", False, None, None
        info = {"status": status, "success": ok, "cost": float(sol["f"]) if ok else float("nan"),
                "iterations": int(st.get("iter_count", -1)),
                "lam_g": np.array(sol["lam_g"]).ravel() if ok else None}
        return (x if ok else None), info

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States ``(N+1, nx)`` and controls ``(N, nu)`` of a decision vector."""
        nx, nu, N = self.nx, self.nu, self.N
        body = w[: N * (nx + nu)].reshape(N, nx + nu)
        return np.vstack([body[:, :nx], w[None, N * (nx + nu):]]), body[:, nx:].copy()

    def join(self, Xs: np.ndarray, Us: np.ndarray) -> np.ndarray:
        """Inverse of `split`."""
        return np.concatenate([np.hstack([Xs[:-1], Us]).ravel(), Xs[-1]])

    def shift(self, w: np.ndarray, delay: float, dt: float) -> np.ndarray:
        """The plan ``w`` (made at time 0) re-gridded to start ``delay`` s later.

        States are interpolated linearly on the node grid, controls (piecewise constant) taken from
        the interval containing each new node; past the horizon the last node and control are held.
        ``delay`` need not be a multiple of dt (control period != dt).
        """
        Xs, Us = self.split(w)
        grid = dt * np.arange(self.N + 1)
        tn = np.minimum(grid + delay, grid[-1])
        Xn = np.column_stack([np.interp(tn, grid, Xs[:, j]) for j in range(Xs.shape[1])])
        idx = np.minimum(np.floor((grid[:-1] + delay) / dt + 1e-9).astype(int), self.N - 1)
        return self.join(Xn, Us[idx])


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
        motorcycle_info(model, "NMPCTracking")
        require_continuity(reference, 1, "NMPCTracking")
        self.model, self.reference = model, reference
        self.options = o = options or NMPCOptions()
        self.p = np.asarray(model.p_default if p is None else p, dtype=float)
        self._ix = {n: i for i, n in enumerate(model.state_names)}
        self._g = float(self.p[model.p.index("g")])  # m/s^2
        self.problem = self._build_problem()
        self._w = None
        self._u_prev = np.zeros(model.nu)
        self.failures = 0
        self._fail_run = 0

    # -- problem construction (NMPCPathFollowing overrides the reference-specific parts) --
    @property
    def _nq(self) -> int:
        return NREF * (self.options.horizon + 1) + self.model.nu

    def _dynamics(self) -> ca.Function:
        o, m = self.options, self.model
        scheme = build_interval(TranscriptionOptions(method="multiple-shooting", integrator="rk4",
                                                     substeps=o.substeps), m.f, None, np.ones(m.nx))
        x, u = ca.SX.sym("x", m.nx), ca.SX.sym("u", m.nu)
        return ca.Function("F", [x, u], [scheme.step(x, u, ca.SX(0, 1), o.dt, ca.DM(self.p))[0]])

    def _dynamics_jacobian(self) -> ca.Function | None:
        """`_dynamics` with its Jacobians, ``(x, u) -> (x_next, A, B)``, by RK4 forward sensitivities.

        None where a subclass overrides `_dynamics` (its map is then differentiated by AD).
        """
        if type(self)._dynamics is not NMPCTracking._dynamics:
            return None
        o, m = self.options, self.model
        return rk4_sensitivities(m.f, self.p, o.dt, o.substeps, name="nmpc_rk4_sens")

    def _state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        m, ix, lim = self.model, self._ix, self.options.limits
        lo, hi = m.x.lower.copy(), m.x.upper.copy()
        lo[ix["sigma"]], hi[ix["sigma"]] = -lim.sigma_max, lim.sigma_max
        lo[ix["phi_b"]], hi[ix["phi_b"]] = -lim.roll_max, lim.roll_max
        return lo, hi

    def _path_constraints(self, k, xk, uk):
        o = self.options
        if k == 0 or not (o.slip_constraints or o.load_constraints):
            return None  # node 0 is the measurement: constraining it could make the QP infeasible
        out = self.model.output_function(x=xk, u=uk, p=ca.DM(self.p))
        g, lb, ub = [], [], []
        if o.slip_constraints and math.isfinite(o.limits.lateral_slip_max):
            s = o.limits.lateral_slip_max
            g += [out["lambda_feq"], out["lambda_req"]]
            lb += [-s, -s]
            ub += [s, s]
        if o.load_constraints:
            g += [out["F_fz"], out["F_rz"]]
            lb += [0.0, 0.0]
            ub += [np.inf, np.inf]
        return (ca.vertcat(*g), lb, ub) if g else None

    def _residuals(self, X, U, q):
        o, ix, wt, nu, N = self.options, self._ix, self.options.weights, self.model.nu, self.options.horizon
        ref = ca.reshape(q[: NREF * (N + 1)], NREF, N + 1)
        u_prev = q[NREF * (N + 1):]
        Wu, Wdu = np.sqrt(np.array(wt.inputs)), np.sqrt(np.array(wt.input_rates))
        sq = math.sqrt(o.dt)  # stage terms integrate over dt
        res = []
        for k in range(N):
            x = X[k]
            du = U[k] - (u_prev if k == 0 else U[k - 1])
            res += [sq * math.sqrt(wt.position) * (x[[ix["X"], ix["Y"]]] - ref[0:2, k]),
                    sq * math.sqrt(wt.speed) * (x[ix["v_rx"]] - ref[2, k]),
                    sq * math.sqrt(wt.heading) * (x[ix["psi"]] - ref[3, k]),
                    sq * math.sqrt(wt.roll) * (x[ix["phi_b"]] - ref[4, k]),
                    sq * math.sqrt(wt.roll_rate) * x[ix["dphi_b"]],
                    sq * Wu * U[k], sq * Wdu * du]
        x = X[N]
        res += [math.sqrt(wt.terminal_position) * (x[[ix["X"], ix["Y"]]] - ref[0:2, N]),
                math.sqrt(wt.terminal_heading) * (x[ix["psi"]] - ref[3, N]),
                math.sqrt(wt.terminal_roll) * (x[ix["phi_b"]] - ref[4, N]),
                math.sqrt(wt.terminal_roll_rate) * x[ix["dphi_b"]]]
        return ca.vertcat(*res)

    def _build_problem(self) -> MultipleShootingProblem:
        o, m, lim = self.options, self.model, self.options.limits
        lo, hi = self._state_bounds()
        return MultipleShootingProblem(
            self._dynamics(), m.nx, m.nu, o.horizon, self._nq, self._residuals, self._path_constraints,
            lo, hi, lim.u_lower, lim.u_upper, mode=o.mode, solver=o.solver, qpsol=o.qpsol, max_iter=o.max_iter,
            regularization=o.regularization, qp_tolerance=o.qp_tolerance, max_cpu_time=o.max_cpu_time,
            hessian=o.resolved_hessian, qp_data=o.qp_data, codegen=o.codegen,
            stage_jacobian=self._dynamics_jacobian() if o.mode == "rti" and o.qp_data == "structured" else None)

    # -- reference and guesses --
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

    def _parameters(self, t: float, x: np.ndarray) -> np.ndarray:
        ref = self._reference(t, float(x[self._ix["psi"]]))
        self._ref_now = ref[:, 0]
        return np.concatenate([x, ref.ravel(order="F"), self._u_prev])

    def _initial_guess(self, t0: float, x0: np.ndarray) -> np.ndarray:
        """The measured state carried along the reference: position, heading and roll from the reference.

        (A rollout with the control held would fall over: the motorcycle is unstable in roll.)
        """
        o, ix = self.options, self._ix
        ref = self._reference(t0, float(x0[ix["psi"]]))
        Xs = np.tile(x0, (o.horizon + 1, 1))
        Xs[:, ix["X"]], Xs[:, ix["Y"]], Xs[:, ix["psi"]], Xs[:, ix["phi_b"]] = ref[0], ref[1], ref[3], ref[4]
        Xs[:, ix["v_rx"]] = np.maximum(ref[2], 0.5)
        Xs[0] = x0
        w = self.problem.join(Xs, np.tile(self._u_prev, (o.horizon, 1)))
        w = np.clip(w, self.problem.lbw, self.problem.ubw)
        w[: x0.size] = x0
        return w

    # -- the Controller protocol --
    def reset(self, t0: float, x0: np.ndarray) -> None:
        x0 = np.asarray(x0, dtype=float)
        self._u_prev = np.zeros(self.model.nu)
        self._u_prev[2] = -0.001  # light traction holds the speed against drag
        self.problem._qp_duals = None  # no QP warm start from another run
        self._w = self._converged_plan(t0, x0)
        self._t_plan = float(t0)
        self._lam_g = None
        self.failures = 0
        self._fail_run = 0

    def _converged_plan(self, t0: float, x0: np.ndarray) -> np.ndarray:
        """The reference-based guess refined by up to `NMPCOptions.init_iterations` Gauss-Newton steps.

        One RTI step from the crude guess (states copied along the reference) is far from the optimum;
        the first controls would then be those of an unconverged plan.  Done once, at reset, with full
        steps (no globalization: from a poor guess they may wander before converging, observed on
        the circle at N = 10; the loop stops at the first failed QP).
        """
        w = self._initial_guess(t0, x0)
        if self.options.mode != "rti":
            return w
        pval = self._parameters(t0, x0)
        for _ in range(self.options.init_iterations):
            w_new, _st = self.problem.rti_step(w, pval)
            if w_new is None:  # keep the last iterate; the closed loop continues from it
                break
            done = np.max(np.abs(w_new - w)) < 1e-8
            w = w_new
            if done:
                break
        return w

    def _measured_state(self, y) -> np.ndarray:
        return np.asarray(y, dtype=float)

    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        x = self._measured_state(y)
        if self._w is None:
            self.reset(t, x)
        o, pb = self.options, self.problem
        nx, nu = pb.nx, self.model.nu
        if self._fail_run >= o.reinit_after:  # the stale plan is no longer a useful linearization point
            keep = self._u_prev.copy()
            self._w, self._t_plan = self._initial_guess(t, x), float(t)
            self._u_prev = keep
        delay = max(float(t) - self._t_plan, 0.0)
        w0 = pb.shift(self._w, delay, o.dt)  # warm start (and fallback plan) aligned to time t
        pval = self._parameters(t, x)
        w_start = w0.copy()
        w_start[:nx] = x
        t0 = time.perf_counter()
        if o.mode == "rti":
            w_new, st = pb.rti_step(w_start, pval)
        else:
            w_new, st = pb.solve_nlp(w_start, pval, self._lam_g if o.warm_start_duals else None)
            self._lam_g = st.pop("lam_g", None)
        solve_time = time.perf_counter() - t0
        ok = w_new is not None
        if ok:
            self._w, self._t_plan, self._fail_run = w_new, float(t), 0
            u = w_new[nx:nx + nu].copy()
        else:  # the previous successful plan, shifted to time t (it stays the reference plan)
            self.failures += 1
            self._fail_run += 1
            u = w0[nx:nx + nu].copy()
        lim = o.limits
        u = np.clip(u, lim.u_lower, lim.u_upper)
        if not np.all(np.isfinite(u)):
            u = self._u_prev.copy()
        self._u_prev = u.copy()
        info = {"solve_time": solve_time, "iterations": st["iterations"], "status": st["status"],
                "success": ok, "fallback": not ok, "failures": self.failures,
                "cost": st["cost"] if ok else float("nan")}
        info.update(self._info_extra(x))
        return u[: self.model.nu] if u.size > self.model.nu else u, info

    def _info_extra(self, x: np.ndarray) -> dict:
        ref = self._ref_now
        return {"X_ref": float(ref[0]), "Y_ref": float(ref[1]),
                "position_error": float(math.hypot(x[self._ix["X"]] - ref[0], x[self._ix["Y"]] - ref[1]))}

    def _plan(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Split a decision vector into states ``(N+1, nx)`` and controls ``(N, nu)``."""
        return self.problem.split(w)

    def _shift(self, w: np.ndarray, delay: float) -> np.ndarray:
        """`MultipleShootingProblem.shift` with this controller's dt."""
        return self.problem.shift(w, delay, self.options.dt)
