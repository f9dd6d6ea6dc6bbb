"""The RTI QP in the stage-wise (OCP) form of a Riccati solver: HPIPM through `casadi.conic`.

A structure-exploiting QP solver (HPIPM's Riccati-based interior point) needs the QP in OCP form:
the variables ordered by stage, ``z_k = (x_k, u_k)``, the constraints ``[gap_0, lincon_0, gap_1,
lincon_1, ...]`` with ``gap_k: x_{k+1} = A_k x_k + B_k u_k + b_k``, and a Hessian that is
block-diagonal by stage.  The least-squares cost of `MultipleShootingProblem` is not: its input-rate
rows ``W_du^(1/2) (u_k - u_{k-1})`` couple stage k with the control of stage k-1.  The standard
remedy (acados does the same) is a lifted state ``v_k = u_{k-1}`` with the dynamics ``v_{k+1} =
u_k``: the rows that reach back to ``u_{k-1}`` read ``v_k`` instead and the cost becomes stage-wise.

`LiftedQP` builds, from the same mapped stage blocks as the structured QP data, the lifted QP
``min 1/2 d'H d + g'd`` over ``d = (dx_0, du_0, dx_1, dv_1, du_1, ..., dx_N, dv_N)``
(``nx_0 = nx``, ``nx_k = nx + nu`` for k >= 1) with ``H = 2 J'J + 2 mu I_orig`` (``J`` the residual
Jacobian with each row's back-reaching columns moved onto ``v``; the Levenberg-Marquardt term on
the original variables only, so that on the feasible set ``v_k = u_{k-1}`` the lifted QP IS the
original QP: the same minimizer, tests/test_nmpc_riccati.py).  The initial condition ``x_0 = x_meas``
becomes a box bound (lower = upper), as in acados.  The step of the original variables is read back
from the lifted one (``d[lift]``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError

__all__ = ["LiftedQP", "HPIPM_DEFAULTS"]

#: HPIPM's options (casadi's ``hpipm`` dict): "speed" mode; residual tolerances 1e-6 (HPIPM's own
#: defaults are tighter; on the eight-tracking QPs 1e-6 took the same 14 iterations and gave steps
#: equal to an active-set solution to 3e-12, 1e-4 took 9 iterations but steps off by 3e-4);
#: iteration cap 100 (only bounds a bad QP).
HPIPM_DEFAULTS = {"mode": "speed", "iter_max": 100, "res_g_max": 1e-6, "res_b_max": 1e-6, "res_d_max": 1e-6,
                  "res_m_max": 1e-6}


class LiftedQP:
    """The RTI QP of a `MultipleShootingProblem` in OCP form, and its HPIPM solver.

    Parameters
    ----------
    problem : MultipleShootingProblem
        The problem (its dimensions, bounds, constraint rows); the lifted QP has the same minimizer.
    Wm, Pmx : casadi.MX
        The MX symbols of ``w`` (nw,) and ``p`` the stage blocks were built on.
    blocks : tuple
        ``(X, F, dF/dx, dF/du, gap, path rows)`` from ``MultipleShootingProblem._stage_blocks``.
    W, Pm, R : casadi.SX
        The SX decision vector, parameters and residual vector (cost ``|R|^2``).
    regularization : float
        ``mu`` of ``2 mu I`` (on the original variables).
    stage_rows : list of int, length N
        Path-constraint rows of each stage.
    hpipm_options : dict, optional
        Entries of casadi's ``hpipm`` option dict over `HPIPM_DEFAULTS`.

    Raises
    ------
    ConfigError
        If a residual row couples stages other than through the previous control (no OCP form).
    """

    def __init__(self, problem, Wm, Pmx, blocks, W, Pm, R, regularization: float, stage_rows: list[int],
                 hpipm_options: dict | None = None) -> None:
        nx, nu, N, nw = problem.nx, problem.nu, problem.N, problem.nw
        self.nx, self.nu, self.N = nx, nu, N
        width = [nx + nu] + [nx + 2 * nu] * (N - 1) + [nx + nu]  # stage widths, node N: (x_N, v_N)
        off = np.concatenate([[0], np.cumsum(width)]).astype(int)
        self.nwl = int(off[-1])
        # original index -> lifted position; lifted position -> original index of its value (v_k <- u_{k-1})
        lift = np.empty(nw, dtype=int)
        src = np.empty(self.nwl, dtype=int)
        is_v = np.zeros(self.nwl, dtype=bool)
        for k in range(N + 1):
            o, base = off[k], k * (nx + nu)
            lift[base: base + nx] = o + np.arange(nx)
            src[o: o + nx] = base + np.arange(nx)
            if k >= 1:
                src[o + nx: o + nx + nu] = base - nu + np.arange(nu)  # v_k = u_{k-1}
                is_v[o + nx: o + nx + nu] = True
            if k < N:
                ou = o + nx + (nu if k >= 1 else 0)
                lift[base + nx: base + nx + nu] = ou + np.arange(nu)
                src[ou: ou + nu] = base + nx + np.arange(nu)
        self.lift, self.src, self.is_v = lift, src, is_v
        # --- the cost: each residual row's columns at stage k-1's control moved onto v_k
        Jr = ca.jacobian(R, W)
        rows, cols = (np.asarray(a, dtype=int) for a in Jr.sparsity().get_triplet())
        nz = Jr.nonzeros()
        stage = np.minimum(cols // (nx + nu), N)
        is_u = (cols < N * (nx + nu)) & (cols % (nx + nu) >= nx)
        kmax = np.zeros(R.numel(), dtype=int)
        np.maximum.at(kmax, rows, stage)
        back = stage == kmax[rows] - 1
        bad = (stage < kmax[rows] - 1) | (back & ~is_u)
        if np.any(bad):
            raise ConfigError("qpsol = 'hpipm': residual row "
                              f"{int(rows[np.argmax(bad)])} couples stages other than through the previous "
                              "control; accepted: rows of one stage, or of stage k and u_{k-1}")
        newcols = lift[cols]
        vcol = off[np.maximum(kmax[rows], 1)] + nx + (cols % (nx + nu) - nx)
        newcols[back] = vcol[back]
        order = np.lexsort((rows, newcols))
        spJ = ca.Sparsity.triplet(R.numel(), self.nwl, rows[order].tolist(), newcols[order].tolist())
        Jl = ca.SX(spJ, ca.vertcat(*[nz[i] for i in order]))
        reg = ca.SX(ca.DM(np.where(is_v, 0.0, 2.0 * regularization)))
        H = 2 * ca.mtimes(Jl.T, Jl) + ca.diag(reg)
        cost = ca.Function("ms_cost_lifted", [W, Pm], [H, 2 * ca.mtimes(Jl.T, R), ca.sumsqr(R)], {"cse": True})
        # --- the constraints, stage by stage: gap (x, v) = F - x_{k+1}, u_k - v_{k+1}; then path rows
        Xm, Fn, Fx, Fu, gap, pc_out = blocks
        grows, arows, lbg, ubg = [], [], [], []
        orig_row = nx  # the original rows: x_0 - x_meas (nx), then per stage the gap and the path rows
        for k in range(N):
            o, o1 = int(off[k]), int(off[k + 1])
            pad_v = [ca.MX(nx, nu)] if k >= 1 else []
            grows += [-gap[:, k], ca.MX(nu, 1)]
            arows.append(ca.horzcat(ca.MX(nx, o), Fx[:, k * nx:(k + 1) * nx], *pad_v, Fu[:, k * nu:(k + 1) * nu],
                                    -ca.MX.eye(nx), ca.MX(nx, self.nwl - o1 - nx)))
            arows.append(ca.horzcat(ca.MX(nu, o1 - nu), ca.MX.eye(nu), ca.MX(nu, nx), -ca.MX.eye(nu),
                                    ca.MX(nu, self.nwl - o1 - nx - nu)))
            lbg += [np.zeros(nx + nu)]
            ubg += [np.zeros(nx + nu)]
            orig_row += nx
            if k in pc_out:
                gk, Cx, Cu = pc_out[k]
                r = gk.size1()
                pad_v = [ca.MX(r, nu)] if k >= 1 else []
                grows.append(gk)
                arows.append(ca.horzcat(ca.MX(r, o), Cx, *pad_v, Cu, ca.MX(r, self.nwl - o1)))
                lbg.append(problem.lbg[orig_row: orig_row + r])
                ubg.append(problem.ubg[orig_row: orig_row + r])
                orig_row += r
        Hc, grad, J = cost(Wm, Pmx)
        self.data = ca.Function("nmpc_qp_data_lifted", [Wm, Pmx], [Hc, grad, ca.vertcat(*arows), ca.vertcat(*grows), J],
                                ["w", "p"], ["H", "g", "A", "G", "J"])
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        lbw, ubw = problem.lbw[src].copy(), problem.ubw[src].copy()
        lbw[is_v], ubw[is_v] = -np.inf, np.inf
        self.lbw, self.ubw = lbw, ubw
        self.structure = {"N": N, "nx": [nx] + [nx + nu] * N, "nu": [nu] * N + [0], "ng": list(stage_rows) + [0]}
        self.hpipm_options = {**HPIPM_DEFAULTS, **(hpipm_options or {})}
        sp = {"h": self.data.sparsity_out(0), "a": self.data.sparsity_out(2)}
        self.solver = ca.conic("nmpc_qp_hpipm", "hpipm", sp,
                               {**self.structure, "hpipm": self.hpipm_options, "error_on_fail": False})

    def compile(self) -> bool:
        """Compile the lifted QP data to C (`singletrack.codegen.compile_function`); True if it runs compiled."""
        from singletrack.codegen import compile_function
        compiled = compile_function(self.data)
        if compiled is not None:
            self.data = compiled
        return compiled is not None

    def bounds(self, w: np.ndarray, p: np.ndarray, G: np.ndarray):
        """``(lbx, ubx, lba, uba)`` of the lifted QP at the original point ``w`` (x_0 fixed to ``p[:nx]``)."""
        wl = w[self.src]
        lbx, ubx = self.lbw - wl, self.ubw - wl
        lbx[: self.nx] = ubx[: self.nx] = p[: self.nx] - w[: self.nx]
        return lbx, ubx, self.lbg - G, self.ubg - G
