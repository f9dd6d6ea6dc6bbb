"""The least-squares multiple-shooting OCP of the NMPC and its two solvers (RTI and full NLP).

`MultipleShootingProblem` takes any discretized dynamics ``F(x, u)``, a weighted residual vector
(cost ``J = |r(w, p)|^2``, Gauss-Newton structure), optional per-stage path constraints and box
bounds, and transcribes the horizon of N intervals stage-wise ordered ``x0, u0, x1, u1, ..., xN``
with the gap-closing constraints first in each stage.  The measured state and any further
parameters (references, the previous control) are parameters of the problem.

``qpsol="daqp-condensed"``: the QP condensed onto the inputs by the compiled QP-data function
itself and solved by DAQP (`singletrack.mpc.nmpc.dense_qp`); ``rti_step`` then never builds the
sparse QP (unless another ``qp`` is passed).

Solvers (``mode``):

* ``"rti"``: real-time iteration, one Gauss-Newton SQP step per sample: the QP
  ``min 1/2 d'(2 J_r'J_r + 2 mu I) d + 2 r'J_r d`` subject to the linearized constraints is built
  by one CasADi function and solved by a `casadi.conic` (OSQP by default, warm-started with the
  previous multipliers; qrqp, qpOASES, proxqp; HPIPM on the same QP in OCP form,
  `singletrack.mpc.nmpc.riccati`); the full step is taken.  A QP that does not report
  success, or returns a non-finite step, is a failed step.  The QP data come from ONE stage
  function (RK4 with its forward sensitivities, `singletrack.codegen.rk4_sensitivities`)
  mapped over the N stages and compiled to C (``qp_data``, ``codegen``).
* ``"nlp"``: the full NLP to convergence each step (Ipopt or FATROP).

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
from ~3.1 to ~1.7 ms (median over 179 recorded eight-tracking QPs).

HPIPM with the stage structure given (issue 16, ``qpsol="hpipm"``, `singletrack.mpc.nmpc.riccati`):
the QP in OCP form (previous control lifted into the state, nx = 8 + 3 from stage 1 on, nu = 3,
N = 40, 2 slip rows per stage) through `casadi.conic` with N, nx, nu, ng.  Re-measured
(bench/nmpc.py, one process, 2 loaded cores, paired replay of the same 100 eight-tracking points):
QP CPU median 6.2 ms against OSQP's 4.0 ms (OSQP 1.5x faster), same QP data (4.2 ms CPU); HPIPM
takes 11-14 interior-point iterations at ~0.3 ms each plus ~1.2 ms per call (measured with
iter_max 1..100 on one QP), and casadi's interface hands every free variable to HPIPM as a box of
+-1e8.  Its ``warm_start`` did not cut the iterations (11), "balance"/"robust" modes cost more,
residual tolerances 1e-4 cut the iterations to 9 but move the steps by 3e-4.  Converged RTI plans
agree with OSQP's to 4.6e-6 (HPIPM stops at residuals 1e-6), closed loops are the same (rms
error equal to 4 digits, 0 fallbacks).  On the path-following NMPC (agile-eight, seed 0) HPIPM
returned status 2 at t = 1.98 s on a QP that OSQP had solved (0 failures in 4 s), and the backup
proxqp called it infeasible: a fallback.  casadi's HPIPM interface offers no partial condensing.
So OSQP stays the default and HPIPM is a choice.

Re-measured in issue 16's second session (casadi 3.8.2, `bench/nmpc_hpipm.py`: the same 60
eight-tracking QPs, process CPU per QP, load 13-16 on 2 cores; two runs): OSQP 2.4-2.6 ms, HPIPM
with the structure given 3.6-5.0 ms (11 iterations; steps 3e-5 from OSQP's), ``warm_start`` 3.4-4.8
ms (still 11), ``speed_abs`` 2.0-2.8 ms (6 iterations, but steps 1.5e-2 off), one iteration alone
1.15-1.4 ms: about 1 ms per call is fixed (the interface's copies into HPIPM's stage structures)
and 0.25-0.36 ms per iteration.  The stage sensitivities are already exactly sparse (dF/dx 41 of 64
structural nonzeros, the constraint Jacobian 3160 structural against 3082 numerically nonzero), and
mapping them on two threads (``threads=2``) cost more CPU (QP data 3.0 against 2.65 ms) for the same
wall time on the loaded machine (code generated for a map runs serially, so the pieces are compiled
one by one and the map runs in the VM).

Issue 16's third session (process CPU, 2 shared cores, OPENBLAS_NUM_THREADS=1; 109 recorded
eight-tracking QPs replayed in order, `bench/nmpc_qp_replay.py`, two repeats): OSQP through casadi
2.01-2.04 ms, the osqp package set up once and ``update``-d per QP 1.99-2.04 ms (so casadi does not
re-setup; the numeric re-factorization with new P, A is inherent), without polish 1.41-1.43 ms but
3.4e-4 from the exact step (with polish 3.0e-5), without polish at eps 1e-5 1.99-2.02 ms
(50 iterations), adaptive_rho_interval 25 unchanged: no OSQP setting pays.  Condensing
(``qpsol="qpoases-condensed"``, `singletrack.mpc.nmpc.condensing`): 3.10-3.13 ms (condensing
1.64-1.68 ms in numpy, qpOASES hot start ~1.4 ms at 2 iterations), DAQP on the same dense QP
3.50-3.56 ms; exact steps (3e-10).  The QP-data function compiled with -O3 -march=native: 1.57 ms
against 1.91 ms at -O1.  The step is QP data ~1.9 + QP ~2.0 + overhead ~0.45 ms; the QP data and
overhead alone are ~60% of today's step, so no QP solver reaches the 0.5x goal.

Issue 16's fourth session (``qpsol="daqp-condensed"``, `singletrack.mpc.nmpc.dense_qp`: the
condensing inside the compiled QP-data function, DAQP on the least-distance form; ``bench/nmpc.py
--goal``, process CPU, load 17-22 on 2 cores): the RTI step 0.66x the old path's (3.6-4.1 against
5.4-6.3 ms), same closed loop.  Fewer RK4 substeps: 2 are unstable on eight-tracking (97 fallbacks
in 100 steps; one interval's error in the roll rate 0.24 rad/s against 3.1e-4 with 4); 3 give the
same closed loop (rms 0.0658 m, 0 fallbacks) at 0.59-0.62x, but a 30x larger one-interval error
(9.4e-3 rad/s in the roll rate), so they are not "equal accuracy" and 4 stay the default.

Issue 16's fifth session (process CPU, OPENBLAS_NUM_THREADS=1, 2 cores at load 12-16):
``NMPCOptions.integrator="radau"`` (`singletrack.mpc.nmpc.collocation`: 2 Radau IIA steps of 2
stages, one Newton iteration after a linearly implicit predictor, IFT sensitivities, the Newton
systems by elimination on their structural nonzeros) has the one-interval error of 4 RK4 substeps
(against 64: roll rate 2.6e-4 vs 3.1e-4 rad/s, v_ry 2.0e-4 vs 2.4e-4 m/s; positions 2.3e-6 vs
6.1e-7 m) and its mapped 40-stage sensitivities take 0.60 ms against RK4's 1.82 ms (compiled -O3,
same process); casadi's dense SX ``solve`` instead of the sparse elimination: 1.43 ms.  The closed
loop on eight-tracking is the same (rms 0.0658 m, 0 fallbacks) and ``bench/nmpc.py --goal``
gives the RTI step (QP data + QP) at 0.44 / 0.55 / 0.53x the old path's (``rti_v1``) in three
repeats at load 12-14, 0.505 / 0.509 / 0.534x in another run at load 6-11 (2.1-2.6 ms; DAQP with
RK4: 0.68-0.76x): at the 0.5x goal's edge, not below it in every repeat.  On every `singletrack
compare` scenario (nominal) the closed loop is today's (rms 0.0203 / 0.0125 / 0.0715 m, 0 fallbacks;
bench/nmpc_compare.py), and with Radau the robustness set passes 8/8, 8/8, 6/8 as today's.
The path follower on agile-eight gains less (0.80-0.83x of OSQP's step):
its condensed QP has N nu = 240 variables, and the dense QP (Cholesky, LDP transform, DAQP) takes
3.6 ms there.  Tried and not kept: RK4 with each substep's
Jacobian by casadi's AD on exact sparsity, chained (1.72 against 1.64-1.80 ms: the same); the
Radau map from the explicit guess ``K = f(x)`` (0.91 ms before the sparse elimination, but
sensitivities 2.4x further from the fine ones); one 3-stage step (error 2.1e-3 rad/s, not equal
accuracy); the stage map on 2 threads (``map(N, "thread", 2)`` of the compiled stage: CPU
+5-20 %, wall -30-50 % on the loaded machine, so it does not serve a CPU goal).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from singletrack._validate import one_of
from singletrack.errors import ConfigError

__all__ = ["MultipleShootingProblem"]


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
        Jacobians, e.g. `singletrack.codegen.rk4_sensitivities` (small code, about half the
        flops of AD of the expanded RK4); default: AD of ``step``.  It must be the same map as
        ``step`` (used by mode "rti" with ``qp_data="structured"`` only; ``step`` defines the NLP).
    codegen : bool
        Compile the structured QP data to C (`singletrack.codegen.compile_function`); falls
        back to CasADi's VM without a compiler.  Attribute ``codegen`` tells which one runs.
    compile_options : singletrack.codegen.CompileOptions, optional
        Flags and wall-time limit of that compile (default: `compile_function`'s), e.g. the
        scenario tree's longer limit (`singletrack.mpc.nmpc.multistage.MULTISTAGE_COMPILE`).
    n_stage_p : int
        Stage parameters: the last ``n_stage_p`` entries of ``q`` (e.g. the model's parameters as
        runtime values) are passed to ``step``, ``stage_jacobian`` and ``path_constraints`` as one
        more argument, ``step(x, u, p_s)``, ``path_constraints(k, x_k, u_k, p_s)``; 0 (default):
        the two-argument forms.
    threads : int
        Threads of the mapped stage functions in the structured QP data (``Function.map(N, "thread",
        threads)``); 1: serial.  Code generated for a map runs serially, so with ``threads > 1`` the
        stage function, the path-constraint functions and the least-squares part are compiled one by
        one and the map around them runs in CasADi's virtual machine on ``threads`` threads.
    """

    def __init__(self, step: ca.Function, nx: int, nu: int, N: int, nq: int, residuals, path_constraints=None,
                 lbx=None, ubx=None, lbu=None, ubu=None, *, mode: str = "rti", solver: str = "ipopt",
                 qpsol: str = "osqp", max_iter: int = 200, regularization: float = 0.0, qp_tolerance: float = 1e-6,
                 max_cpu_time: float = 0.0, hessian: str = "auto", qp_data: str = "structured",
                 stage_jacobian: ca.Function | None = None, codegen: bool = False,
                 hpipm_options: dict | None = None, n_stage_p: int = 0, threads: int = 1,
                 compile_options=None) -> None:
        one_of("MultipleShootingProblem.qp_data", qp_data, ("structured", "monolithic"))
        if not 0 <= n_stage_p <= nq:
            raise ConfigError(f"MultipleShootingProblem.n_stage_p = {n_stage_p!r}; accepted: 0..nq = {nq}")
        self.nx, self.nu, self.N, self.mode = nx, nu, N, mode
        self.n_stage_p = int(n_stage_p)
        if not (isinstance(threads, int) and threads >= 1):
            raise ConfigError(f"MultipleShootingProblem.threads = {threads!r}; accepted: an integer >= 1")
        if qpsol in ("qpoases-condensed", "daqp-condensed") and mode == "rti" and qp_data != "structured":
            raise ConfigError(f"MultipleShootingProblem: qpsol = {qpsol!r} needs qp_data = 'structured'; "
                              f"got qp_data = {qp_data!r}")
        if threads > 1 and qpsol == "hpipm":
            raise ConfigError("MultipleShootingProblem: threads > 1 with qpsol = 'hpipm'; accepted: threads = 1 "
                              "(the lifted QP data are compiled whole)")
        self.threads = threads
        self._piecewise = codegen and threads > 1  # compile the pieces, thread the map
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
        # the stage parameters: the symbol of one stage's functions, and their slice of q
        self._ps = [ca.SX.sym("p_s", n_stage_p)] if n_stage_p else []
        qs = [q[nq - n_stage_p:]] if n_stage_p else []
        w, lbw, ubw, g, lbg, ubg = [], [], [], [], [], []
        stage_rows = [0] * N  # path-constraint rows per stage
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
                g.append(X[k + 1] - step(X[k], U[k], *qs))
            lbg.append(np.zeros(nx))
            ubg.append(np.zeros(nx))
            if path_constraints is not None:
                pc = (path_constraints(k, xs, us, *self._ps) if structured
                      else path_constraints(k, X[k], U[k], *qs))
                if pc is not None:
                    stage_rows[k] = int(pc[0].numel())
                    if structured:
                        stage_pc.append((k, pc[0]))
                    else:
                        g.append(pc[0])
                    lbg.append(np.asarray(pc[1], float).ravel())
                    ubg.append(np.asarray(pc[2], float).ravel())
        self.stage_rows = stage_rows
        w.append(X[N])
        lbw.append(lbx)
        ubw.append(ubx)
        W, Pm = ca.vertcat(*w), ca.vertcat(xm, q)
        R = residuals(X, U, q)
        self.lbw, self.ubw = np.concatenate(lbw), np.concatenate(ubw)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.nw, self.ng = int(W.numel()), int(self.lbg.size)
        self._np = int(Pm.numel())
        self.cost = ca.Function("nmpc_cost", [W, Pm], [ca.sumsqr(R)])
        self.codegen = False  # True once the QP data run as compiled C
        self._qp_duals, self._warm_duals = None, False
        self.lifted = None  # the QP in OCP form (qpsol 'hpipm')
        self.condensed = None  # the QP condensed onto the inputs (qpsol 'qpoases-condensed')
        self.dense = None  # the condensed QP from one compiled function, DAQP (qpsol 'daqp-condensed')
        if mode == "rti":
            if qpsol == "hpipm":
                if not structured:
                    raise ConfigError("MultipleShootingProblem: qpsol = 'hpipm' needs qp_data = 'structured'; "
                                      f"got qp_data = {qp_data!r}")
                self.lifted = self._lifted_qp(stage_jacobian or self._ad_stage(step, xs, us, self._ps), stage_pc,
                                              xs, us, W, Pm, R, regularization, stage_rows, hpipm_options)
                if codegen:
                    self.codegen = self.lifted.compile()
            if structured:
                fast = self._structured_qp_data(step, stage_jacobian, stage_pc, xs, us, W, Pm, R, regularization)
                self.qp_data = fast
                if self._piecewise:
                    self.codegen = self._pieces_compiled
                elif codegen and self.lifted is None:  # with HPIPM this is the backup QP's data only
                    from singletrack.codegen import compile_function
                    compiled = compile_function(fast, options=compile_options)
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
            elif qpsol == "proxqp":  # sparse backend (the QP is 1% dense); eps as OSQP's
                qopts = {"proxqp": {"max_iter": 1000, "eps_abs": qp_tolerance, "backend": "sparse"},
                         "error_on_fail": False}
            else:
                qopts = {"print_iter": False, "print_header": False, "error_on_fail": False}
            if self.lifted is not None:
                self.qp = self.lifted.solver
            elif qpsol == "daqp-condensed":  # self.qp: OSQP on the sparse QP (for rti_step(qp=), backups)
                self.dense = self._dense_qp(stage_jacobian or self._ad_stage(step, xs, us, self._ps), stage_pc,
                                            xs, us, W, Pm, R, regularization, stage_rows, codegen)
                self.qp = ca.conic("nmpc_qp", "osqp", {"h": Hs, "a": Asp},
                                   {"osqp": {"verbose": False, "eps_abs": qp_tolerance, "eps_rel": qp_tolerance,
                                             "polish": True, "max_iter": 4000, "rho": 1.0}, "error_on_fail": False})
            elif qpsol == "qpoases-condensed":  # self.qp: the sparse qpOASES on the same QP (for rti_step(qp=))
                from singletrack.mpc.nmpc.condensing import CondensedQP
                self.condensed = CondensedQP(self, stage_rows)
                self.qp = ca.conic("nmpc_qp", "qpoases", {"h": Hs, "a": Asp},
                                   {"printLevel": "none", "error_on_fail": False, "sparse": True})
            else:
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
            stage_jacobian = self._ad_stage(step, xs, us, self._ps)
        self._check_stage_jacobian(stage_jacobian)
        Wm, Pmx, blocks = self._stage_blocks(stage_jacobian, stage_pc, xs, us)
        Xm, Fn, Fx, Fu, gap, pc_out = blocks
        Jr = ca.jacobian(R, W)
        H = 2 * ca.mtimes(Jr.T, Jr) + 2 * regularization * ca.SX.eye(nw)
        cost = self._piece(ca.Function("ms_cost", [W, Pm], [H, 2 * ca.mtimes(Jr.T, R), ca.sumsqr(R)], {"cse": True}))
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

    @staticmethod
    def _ad_stage(step, xs, us, ps=()) -> ca.Function:
        """``(x, u[, p_s]) -> (F, dF/dx, dF/du)`` by AD of ``step``."""
        xn = step(xs, us, *ps)
        return ca.Function("ms_stage", [xs, us, *ps], [xn, ca.jacobian(xn, xs), ca.jacobian(xn, us)], {"cse": True})

    def _lifted_qp(self, stage_jacobian, stage_pc, xs, us, W, Pm, R, regularization, stage_rows, hpipm_options):
        """The RTI QP in OCP form for HPIPM (`singletrack.mpc.nmpc.riccati.LiftedQP`)."""
        from singletrack.mpc.nmpc.riccati import LiftedQP
        self._check_stage_jacobian(stage_jacobian)
        Wm, Pmx, blocks = self._stage_blocks(stage_jacobian, stage_pc, xs, us)
        return LiftedQP(self, Wm, Pmx, blocks, W, Pm, R, regularization, stage_rows, hpipm_options)

    def _dense_qp(self, stage_jacobian, stage_pc, xs, us, W, Pm, R, regularization, stage_rows, codegen):
        """The condensed QP from one (compiled) function, DAQP (`singletrack.mpc.nmpc.dense_qp`)."""
        from singletrack.mpc.nmpc.dense_qp import DenseCondensedQP, condensed_qp_function
        self._check_stage_jacobian(stage_jacobian)
        Wm, Pmx, blocks = self._stage_blocks(stage_jacobian, stage_pc, xs, us)
        Jr = ca.jacobian(R, W)
        H = 2 * ca.mtimes(Jr.T, Jr) + 2 * regularization * ca.SX.eye(self.nw)
        cost = ca.Function("ms_cost", [W, Pm], [H, 2 * ca.mtimes(Jr.T, R), ca.sumsqr(R)], {"cse": True})
        fn, layout = condensed_qp_function(self, Wm, Pmx, blocks, cost, stage_rows)
        self.dense_codegen = False
        if codegen:
            from singletrack.codegen import compile_function
            # -O3 (portable; no -march): on this straight-line block code 15% less CPU than -O1 (4.42 ->
            # 3.77 ms, -O2 3.90, -O3 -march=native 3.47; one run at load 17 on 2 cores, N = 40)
            compiled = compile_function(fn, ("-O3",))
            if compiled is not None:
                fn, self.dense_codegen = compiled, True
        return DenseCondensedQP(fn, layout, self.nw)

    def _check_stage_jacobian(self, stage_jacobian) -> None:
        nx, nu = self.nx, self.nu
        if (stage_jacobian.n_in() != 2 + len(self._ps) or stage_jacobian.n_out() != 3
                or stage_jacobian.size_in(0) != (nx, 1)
                or stage_jacobian.size_in(1) != (nu, 1) or stage_jacobian.size_out(1) != (nx, nx)
                or stage_jacobian.size_out(2) != (nx, nu)):
            raise ConfigError("MultipleShootingProblem: stage_jacobian must map (x (nx,1), u (nu,1)[, p_s]) to "
                              "(x_next (nx,1), dx_next/dx (nx,nx), dx_next/du (nx,nu))")

    def _stage_blocks(self, stage_jacobian, stage_pc, xs, us):
        """MX symbols ``w``, ``p`` and the mapped stage blocks ``(X, F, dF/dx, dF/du, gap, path rows)``."""
        nx, nu, N, nw = self.nx, self.nu, self.N, self.nw
        groups: dict[str, tuple[ca.Function, list[int]]] = {}
        for k, gk in stage_pc:
            fk = ca.Function("ms_path", [xs, us, *self._ps], [gk, ca.jacobian(gk, xs), ca.jacobian(gk, us)],
                             {"cse": True})
            groups.setdefault(fk.serialize(), (fk, []))[1].append(k)
        Wm, Pmx = ca.MX.sym("w", nw), ca.MX.sym("p", self._np)
        body = ca.reshape(Wm[: N * (nx + nu)], nx + nu, N)
        Xm, Um, XN = body[:nx, :], body[nx:, :], Wm[N * (nx + nu):]
        # the stage parameters, the same on every stage (a mapped function repeats an unmapped input)
        ps = [Pmx[self._np - self.n_stage_p:]] if self.n_stage_p else []
        if self.threads > 1:
            Fn, Fx, Fu = self._piece(stage_jacobian).map(N, "thread", self.threads)(Xm, Um, *ps)
        else:
            Fn, Fx, Fu = stage_jacobian.map(N, "serial")(Xm, Um, *ps)
        gap = ca.horzcat(Xm[:, 1:], XN) - Fn
        pc_out = {}
        for fk, ks in groups.values():
            fk = self._piece(fk)
            if len(ks) == 1:
                pc_out[ks[0]] = fk(Xm[:, ks[0]], Um[:, ks[0]], *ps)
                continue
            Gp, Cx, Cu = fk.map(len(ks), "serial")(Xm[:, ks], Um[:, ks], *ps)
            for i, k in enumerate(ks):
                pc_out[k] = (Gp[:, i], Cx[:, i * nx:(i + 1) * nx], Cu[:, i * nu:(i + 1) * nu])
        return Wm, Pmx, (Xm, Fn, Fx, Fu, gap, pc_out)

    def _piece(self, fn: ca.Function) -> ca.Function:
        """``fn`` compiled to C when the QP data are compiled piece by piece (``threads > 1``), else ``fn``."""
        if not getattr(self, "_piecewise", False):
            return fn
        from singletrack.codegen import compile_function
        compiled = compile_function(fn)
        self._pieces_compiled = getattr(self, "_pieces_compiled", True) and compiled is not None
        return fn if compiled is None else compiled

    def reset_warm_start(self) -> None:
        """Forget the previous QP's multipliers (a new run must not warm-start from another one)."""
        self._qp_duals = None
        if self.condensed is not None:
            self.condensed.reset()
        if self.dense is not None:
            self.dense.reset()

    def rti_step(self, w: np.ndarray, p: np.ndarray, qp: ca.Function | None = None) -> tuple[np.ndarray | None, dict]:
        """One Gauss-Newton SQP step from ``w`` (full step).

        Parameters
        ----------
        w : numpy.ndarray, shape (nw,)
            Linearization point.
        p : numpy.ndarray, shape (nx + nq,)
            Parameters ``(x_meas, q)``.
        qp : casadi.Function, optional
            Another `casadi.conic` on the same QP structure (``qp_data``'s sparsities) to solve the
            QP with; default the problem's own ``qp``.

        Returns
        -------
        w_new : numpy.ndarray, shape (nw,), or None
            ``w + d``; None if the QP failed or its step is not finite.
        stats : dict
            ``status`` (the QP's return status), ``success``, ``cost`` (at ``w``, before the step),
            ``iterations`` (QP iterations when reported), and the wall and process-CPU times of the
            QP data evaluation and of the QP solve (``qp_data_time``, ``qp_time``, ``qp_data_cpu``,
            ``qp_cpu``; s).
        """
        if self.dense is not None and qp is None:  # the condensed QP from one function, DAQP
            from singletrack.mpc.nmpc.dense_qp import rti_step_dense
            return rti_step_dense(self, w, p)
        t0, c0 = time.perf_counter(), time.process_time()
        lifted = self.lifted if qp is None else None
        if lifted is not None:  # HPIPM on the QP in OCP form; the step of the original variables is d[lift]
            H, grad, A, G, J = lifted.data(w, p)
            Gv = np.array(G).ravel()
            lbx, ubx, lba, uba = lifted.bounds(w, p, Gv)
            args = dict(h=H, g=grad, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        else:
            H, grad, A, G, J = self.qp_data(w, p)
            Gv = np.array(G).ravel()
            args = dict(h=H, g=grad, a=A, lba=self.lbg - Gv, uba=self.ubg - Gv, lbx=self.lbw - w, ubx=self.ubw - w)
        t1, c1 = time.perf_counter(), time.process_time()
        # the previous QP's multipliers (OSQP: warm_start_dual; never into another QP's form)
        if self._qp_duals is not None and (self.lifted is None or qp is None):
            args["lam_a0"], args["lam_x0"] = self._qp_duals
        condensed = self.condensed if qp is None else None
        qp = self.qp if qp is None else qp
        try:
            if condensed is not None:  # the dense QP in the inputs (qpOASES hot-started); d of the sparse QP
                d, st = condensed.solve(H, grad, A, G, w)
                sol = None
            else:
                sol = qp(**args)
                st = qp.stats()
            status = str(st.get("return_status", ""))
            d = np.array(sol["x"]).ravel() if sol is not None else d
            if lifted is not None:
                d = d[lifted.lift]
            ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(d)))
        except RuntimeError as exc:  # a QP crash is a failed step, not an exception to the loop
            st, status, ok, d = {}, f"exception: {exc}", False, None
        if self.lifted is None or qp is self.qp:
            self._qp_duals = (sol["lam_a"], sol["lam_x"]) if ok and self._warm_duals else None
        t2, c2 = time.perf_counter(), time.process_time()
        iters = st.get("iter_count", st.get("n_iter", -1))
        info = {"status": status, "success": ok, "cost": float(J),
                "iterations": int(iters if iters is not None else -1),
                "qp_data_time": t1 - t0, "qp_time": t2 - t1, "qp_data_cpu": c1 - c0, "qp_cpu": c2 - c1}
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
        N = self.N
        if getattr(self, "_node_index", None) is None:  # positions of node k's states and stage k's controls in w
            ns = self.nx + self.nu
            self._node_index = np.vstack([k * ns + np.arange(self.nx) for k in range(N + 1)])
            self._stage_index = np.vstack([k * ns + self.nx + np.arange(self.nu) for k in range(N)])
        S, C = self._node_index, self._stage_index
        grid = dt * np.arange(N + 1)
        tn = np.minimum(grid + delay, grid[-1])
        # np.interp's arithmetic (interval t_j <= t < t_j+1, f_j + (f_j+1 - f_j) / (t_j+1 - t_j) (t - t_j),
        # f_N at the last node) on all states at once: the same numbers to the bit, without a call per state
        j = np.minimum(np.searchsorted(grid, tn, side="right") - 1, N - 1)
        X0 = w[S[j]]
        Xn = (w[S[j + 1]] - X0) / (grid[j + 1] - grid[j])[:, None] * (tn - grid[j])[:, None] + X0
        Xn[tn >= grid[-1]] = w[S[N]]
        idx = np.minimum(np.floor((grid[:-1] + delay) / dt + 1e-9).astype(int), N - 1)
        out = np.empty_like(w)
        out[S] = Xn
        out[C] = w[C[idx]]
        return out


