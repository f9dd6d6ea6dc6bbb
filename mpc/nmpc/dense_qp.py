"""The RTI QP condensed inside ONE compiled CasADi function and solved by DAQP (issue 16, ``qpsol="daqp-condensed"``).

`singletrack.mpc.nmpc.condensing` condenses the sparse QP in numpy after the QP data are computed
(1.65 ms at N = 40).  Here the condensing is part of the QP-data function itself: from
``(w, p)`` one `casadi.Function` (MX, the stage blocks of
`MultipleShootingProblem._stage_blocks`, code-generated and compiled with
`singletrack.codegen.compile_function`) returns the dense QP in the N nu input steps ``du``

    min 1/2 du' Hc du + gc' du   s.t.  blower <= (du, Ac du) <= bupper

(``Ac``: the path rows and the finite state bounds of nodes 1..N; the first N nu bounds are the
input bounds, DAQP's simple bounds) and the affine map of the state steps ``d_S = MS du + mS``.

The recursions (Frison's thesis §3.3 forward condensing; the Hessian by a backward recursion):
the state steps ``dx_0 = x_meas - x_0``, ``dx_{k+1} = A_k dx_k + B_k du_k - c_k`` (``A_k = dF/dx``,
``B_k = dF/du``, ``c_k`` the gap) give ``MS_0 = 0``, ``MS_{k+1} = A_k MS_k + B_k E_k`` and
``m_{k+1} = A_k m_k - c_k``.  With the Gauss-Newton Hessian ``H`` stage-wise (node k's states couple
only with themselves, ``Q_k``, and with the inputs of the same stage, ``S_k``; inputs among
themselves arbitrarily, e.g. input rates), the lower block triangle of
``Hc = MS'H_SS MS + MS'H_SI + H_IS MS + H_II`` is, row block j, columns 0..j,

    L_j = B_j' W_{j+1}[:, :(j+1) nu] + [S_j' MS_j, 0] + H_II[j, :j+1],
    W_N = Q_N MS_N,   W_k = Q_k MS_k + A_k' W_{k+1}[:, :k nu]

(``W_k = sum_{i >= k} Phi(i, k)' Q_i MS_i`` restricted to the columns that row block k - 1 uses:
half the flops of the full recursion; exact structural sparsity of ``A_k``, ``B_k``, ``MS_k`` in
casadi's sparse products).  The gradient ``gc_j = B_j' z_{j+1} + h_{u_j}``,
``z_k = h_{x_k} + A_k' z_{k+1}`` with ``h = H m + g``.  Without the stage-wise structure the
Hessian is the plain product ``M'HM`` (same numbers, slower).

DAQP (Arnström, Bemporad, Axehill 2022: a dual active-set method for the dense QP) is called
directly through its Python workspace (`daqp.Model`: set up once, ``update`` with the new data
per step, which keeps the previous working set as the hot start), not through `casadi.conic`.

Measured (issue 16, eight-tracking, N = 40, nx 8, nu 3: nv 120, nc 158; process CPU, 2 cores
shared with 5 other jobs at load 17-22, OPENBLAS_NUM_THREADS=1;
``bench/nmpc.py --goal --rti-time 6 --repeats 2 --substeps 3``): the RTI step (QP data + QP) 3.61 and
4.10 ms against the old path's (``rti_v1``) 5.44 and 6.25 ms in the same repeats: 0.66x; QP data
with the condensing 2.68-3.02 ms (the sparse QP data 2.39-2.76 ms), DAQP with its least-distance
form 0.87-1.07 ms (OSQP 2.65-3.27 ms); the closed loop the same (rms 0.0658 m, 0 fallbacks).  What
it took: casadi's sparse product kernel on the dense (8, 120) blocks cost ~1.6 ms of condensing,
the same products as straight-line code (`_Products`, padded to nv columns) ~0.6 ms, and -O3
another 15% of the whole function; DAQP's own factorization of ``Hc`` and ``Ac R^-1`` was 1.35 of
its 1.44 ms, its iterations (2 median, 37 max) 0.09 ms, hence LAPACK's factor and DAQP on the
least-distance problem (0.34 ms for DAQP then).  The stage sensitivities (RK4, 4 substeps) remain
~2.4 ms of the 3.6: that is why the step is 0.66x and not 0.5x.

Issue 16's fifth session: with ``NMPCOptions.integrator="radau"`` (2 Radau IIA steps,
`singletrack.mpc.nmpc.collocation`) the stage sensitivities cost a third of RK4's.  Tried and
reverted: products that skip the column blocks known to be zero (``MS_k`` has k nonzero column
blocks; a map of k blocks per product, about half the multiply-adds): the same outputs to the bit,
but the compiled function took 1.60-1.70 against 1.37-1.53 ms (radau, eight-tracking, the same
150 recorded points, alternated in one process, load ~12): the 40 map lengths and the zero padding
cost more than the skipped flops.

Issue 16's sixth session: the *static* inputs (`_static_inputs`: no column in the dynamics' Jacobian,
no Hessian entry off their diagonal, e.g. the slacks of soft constraints) are split off: the
condensing and the Cholesky run on the other inputs only, the static ones have the diagonal block
``De`` and are DAQP's simple bounds.  The path follower on agile-eight (160 of N nu = 240 inputs
dynamic): Cholesky 0.55 -> 0.30 ms, triangular solve 2.14 -> 1.15 ms on recorded points; the same
steps as the sparse QP's (OSQP) to 2e-6.

A condensed Hessian that is not numerically positive definite (``dpotrf`` fails) or a DAQP failure
re-solves the same QP sparse with the problem's OSQP (``info["sparse_fallback"]``): on the
path-following NMPC on agile-eight with 4 RK4 substeps the predicted dynamics near 3 m/s are
unstable (RK4 outside its stability region for the lateral tire mode), the products of the stage
Jacobians reach ~1e30 over the horizon and ``Hc``'s eigenvalues span -4e11 .. 1e27 (16 failed
steps and a fall at 2.2 s without the fallback, seed 0); the sparse QP is well conditioned there
(eigenvalues of ``H`` 2e-3 .. 1.4e4).  With Radau (L-stable) the same run had no failed QP.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError

__all__ = ["DenseCondensedQP", "condensed_qp_function"]

#: DAQP's exit flags that are a solution (1 optimal, 2 soft-optimal: soft rows violated), daqp docs.
DAQP_SOLVED = (1, 2)
#: DAQP's "infinity": bounds beyond it are dropped (the python wrapper passes +-inf through as is).
DAQP_INF = 1e30


def _stagewise(Hs: ca.Sparsity, nx: int, nu: int, N: int) -> bool:
    """True if node k's states couple in ``H`` only with themselves and the inputs of stage k."""
    ns = nx + nu
    rows, cols = np.asarray(Hs.get_triplet()[0]), np.asarray(Hs.get_triplet()[1])
    st_r, st_c = rows % ns < nx, cols % ns < nx
    st_r |= rows >= N * ns
    st_c |= cols >= N * ns
    kr, kc = np.minimum(rows // ns, N), np.minimum(cols // ns, N)
    # a state row (col) may meet only entries of its own stage
    bad = (st_r | st_c) & (kr != kc)
    return not bool(np.any(bad))


class _Products:
    """``X @ Y`` or ``X' @ Y`` for an MX ``X`` of a small structurally sparse block and a dense
    ``(rows, nv)`` MX ``Y``, through one SX function per sparsity (cached): straight-line code of
    exactly the structural nonzeros' products on one ``(rows, nu)`` column block, mapped over the
    N blocks (code size independent of N: the whole horizon's straight-line code took gcc -O3 over
    600 s on the path-following NMPC's larger blocks)."""

    def __init__(self, nv: int, nu: int) -> None:
        self.nv, self.nu, self._fns = nv, nu, {}

    def __call__(self, X: ca.MX, Y: ca.MX, transpose: bool = False) -> ca.MX:
        sp = X.sparsity()
        key = (sp.serialize(), Y.size1(), transpose)
        if key not in self._fns:
            xs, ys = ca.SX.sym("x", sp), ca.SX.sym("y", Y.size1(), self.nu)
            f = ca.Function(f"cond_mul{len(self._fns)}", [xs, ys], [ca.mtimes(xs.T if transpose else xs, ys)])
            self._fns[key] = f.map(self.nv // self.nu, "serial")
        return self._fns[key](X, ca.densify(Y))


def _static_inputs(problem, Fu: ca.MX, H: ca.Sparsity) -> list[int]:
    """Input components that never enter the dynamics and meet only themselves in the Hessian.

    Component j is *static* when ``dF/du[:, j]`` is structurally zero in every stage and row
    ``k (nx + nu) + nx + j`` of ``H`` has no structural nonzero off its diagonal (no input-rate or
    state coupling): e.g. the slacks of soft constraints.  Its columns of the condensing matrices are
    zero and its block of the condensed Hessian is diagonal, so the condensing runs on the other
    (*dynamic*) inputs only and the Cholesky factor of the static block is its square root.
    """
    nx, nu, N = problem.nx, problem.nu, problem.N
    ns = nx + nu
    fu_cols = np.unique(np.asarray(Fu.sparsity().get_triplet()[1], dtype=int) % nu)
    rows, cols = (np.asarray(a, dtype=int) for a in H.get_triplet())
    off = rows != cols
    coupled = np.zeros(nu, dtype=bool)
    for idx in (rows[off], cols[off]):
        is_u = (idx < N * ns) & (idx % ns >= nx)
        coupled[np.unique(idx[is_u] % ns - nx)] = True
    static = [j for j in range(nu) if j not in fu_cols and not coupled[j]]
    return static if len(static) < nu else []


def condensed_qp_function(problem, Wm, Pmx, blocks, cost: ca.Function, stage_rows) -> tuple[ca.Function, dict]:
    """The MX function ``(w, p) -> (Hc, rhs, De, ge, AceT, blower, bupper, MS, mS, J)`` of the module docstring.

    The inputs are split into the dynamic ones (``du_d``, N nd) and the static ones (``du_e``, N ne;
    `_static_inputs`); the condensed variables are ordered ``(du_e, du_d)``, the Hessian is
    ``blockdiag(diag(De), Hc)``.

    Parameters
    ----------
    problem : MultipleShootingProblem
        Its dimensions, bounds (``lbw, ubw, lbg, ubg``) and ``stage_rows``.
    Wm, Pmx : casadi.MX
        The symbols ``w`` (nw,) and ``p`` of `MultipleShootingProblem._stage_blocks`.
    blocks : tuple
        ``(X, F, dF/dx, dF/du, gap, path rows)`` of `MultipleShootingProblem._stage_blocks`.
    cost : casadi.Function
        ``(w, p) -> (H, g, J)``: the Gauss-Newton Hessian (nw, nw), gradient (nw,) and cost.
    stage_rows : list of int
        Path rows per stage.

    Returns
    -------
    fn : casadi.Function
        Outputs, dense: ``Hc`` (nvd, nvd) the dynamic inputs' condensed Hessian (nvd = N nd),
        ``rhs`` (nvd, 1 + nvd + nc) = ``[gc_d, I, Ac_d']``, ``De``, ``ge`` (N ne,) the static block's
        diagonal and gradient, ``AceT`` (N ne, nc) the static inputs' columns of the constraint matrix
        transposed (its column-major buffer is the row-major ``Ac_e``), ``blower``, ``bupper``
        (nv + nc,) in the order ``(du_e, du_d, rows)``, ``MST`` (nvd, (N+1) nx) (``MS`` transposed
        likewise), ``mS`` ((N+1) nx,), ``J`` (cost at ``w``).
    layout : dict
        ``nv``, ``nvd``, ``ne`` (N ne), ``nc``, ``stagewise`` (which Hessian formula), ``S`` (state
        indices in ``w``), ``I`` (the input indices in ``w`` in the condensed order ``(du_e, du_d)``),
        ``static`` (the static input components).
    """
    nx, nu, N = problem.nx, problem.nu, problem.N
    ns, nv = nx + nu, N * nu
    _X, _Fn, Fx, Fu, gap, pc_out = blocks
    H, g, J = cost(Wm, Pmx)
    static = _static_inputs(problem, Fu, H.sparsity())
    dyn = [j for j in range(nu) if j not in static]
    nd, nvd, nve = len(dyn), N * len(dyn), N * len(static)
    S = np.concatenate([k * ns + np.arange(nx) for k in range(N)] + [N * ns + np.arange(nx)])
    Id = np.array([k * ns + nx + j for k in range(N) for j in dyn], dtype=int)
    Ie = np.array([k * ns + nx + j for k in range(N) for j in static], dtype=int)
    A = [Fx[:, k * nx:(k + 1) * nx] for k in range(N)]
    B = [Fu[:, [k * nu + j for j in dyn]] for k in range(N)]
    xs = [list(range(k * ns, k * ns + nx)) for k in range(N + 1)]
    us = [[k * ns + nx + j for j in dyn] for k in range(N)]
    x0 = Wm[:nx]
    # forward: MS_k padded to (nx, nvd) (zeros from column k nd on) and m_k; the products run as
    # straight-line compiled code (`_Products`), faster than casadi's sparse kernel on these dense blocks
    mul = _Products(nvd, nd)
    MS, m = [ca.MX(nx, nvd)], [Pmx[:nx] - x0]
    for k in range(N):
        Bk = ca.horzcat(ca.MX(nx, k * nd), B[k], ca.MX(nx, nvd - (k + 1) * nd))
        MS.append(mul(A[k], MS[k]) + Bk if k else ca.densify(Bk))
        m.append(ca.mtimes(A[k], m[k]) - gap[:, k])
    m_all = ca.MX(problem.nw, 1)
    m_all[S] = ca.vertcat(*m)
    h = ca.mtimes(H, m_all) + g  # gradient of the cost at d = m
    stagewise = _stagewise(H.sparsity(), nx, nu, N)
    Q = [H[xs[k], xs[k]] for k in range(N + 1)]
    Sk = [H[xs[k], us[k]] for k in range(N)]
    HII = H[Id.tolist(), Id.tolist()]
    if stagewise:
        W = mul(Q[N], MS[N])  # (nx, nvd)
        rows = [None] * N
        for j in range(N - 1, -1, -1):
            L = mul(B[j], W, True)  # (nd, nvd); its columns 0..j are row block j's lower part
            if j:
                L = L + mul(Sk[j], MS[j], True)
            rows[j] = ca.horzcat(L[:, : (j + 1) * nd], ca.MX(nd, nvd - (j + 1) * nd))
            if j:
                W = mul(Q[j], MS[j]) + mul(A[j], W, True)
        Lm = ca.vertcat(*rows) + ca.tril(HII)
        Hc = ca.tril(Lm) + ca.tril(Lm, False).T
    else:  # the plain product (any coupling of the nodes)
        M = ca.MX(problem.nw, nvd)
        M[Id.tolist(), :] = ca.MX.eye(nvd)
        M[S.tolist(), :] = ca.vertcat(*MS)
        Hc = ca.mtimes(M.T, ca.mtimes(H, M))
        Hc = 0.5 * (Hc + Hc.T)
    # gradient: z_N = h_{x_N}, z_k = h_{x_k} + A_k' z_{k+1}; gc_j = B_j' z_{j+1} + h_{u_j}
    z = h[xs[N]]
    gc = [None] * N
    for j in range(N - 1, -1, -1):
        gc[j] = ca.mtimes(B[j].T, z) + h[us[j]]
        z = h[xs[j]] + ca.mtimes(A[j].T, z)
    # constraints: path rows of stage k (lbg - G - Cx m_k <= Cx MS_k du + Cu du_k <= ubg - G - Cx m_k)
    arows, erows, lo, up = [], [], [], []
    r0 = nx
    for k in range(N):
        r0 += nx
        if stage_rows[k]:
            gk, Cx, Cu = pc_out[k]
            rk = stage_rows[k]
            row = ca.horzcat(ca.MX(rk, k * nd), Cu[:, dyn], ca.MX(rk, nvd - (k + 1) * nd))
            arows.append(mul(Cx, MS[k]) + row if k else row)
            ns_ = len(static)
            erows.append(ca.horzcat(ca.MX(rk, k * ns_), Cu[:, static], ca.MX(rk, nve - (k + 1) * ns_)))
            off = gk + ca.mtimes(Cx, m[k])
            lo.append(problem.lbg[r0:r0 + rk] - off)
            up.append(problem.ubg[r0:r0 + rk] - off)
            r0 += rk
    # finite state bounds of nodes 1..N: general rows MS_k[i]
    lbw, ubw = problem.lbw, problem.ubw
    for k in range(1, N + 1):
        idx = [i for i in range(nx) if np.isfinite(lbw[xs[k][i]]) or np.isfinite(ubw[xs[k][i]])]
        if not idx:
            continue
        arows.append(MS[k][idx, :])
        erows.append(ca.MX(len(idx), nve))
        wk = Wm[[xs[k][i] for i in idx]] + m[k][idx]
        lo.append(lbw[[xs[k][i] for i in idx]] - wk)
        up.append(ubw[[xs[k][i] for i in idx]] - wk)
    Ac = ca.vertcat(*arows) if arows else ca.MX(0, nvd)
    Ace = ca.vertcat(*erows) if erows else ca.MX(0, nve)
    nc = int(Ac.size1())
    # the right-hand sides of the LDP transformation (DenseCondensedQP.solve): [gc, I, Ac']
    rhs = ca.horzcat(ca.vertcat(*gc), ca.MX.eye(nvd), Ac.T)
    I = np.concatenate([Ie, Id]).astype(int)
    wI = Wm[I.tolist()]
    blower = ca.vertcat(lbw[I] - wI, *lo)
    bupper = ca.vertcat(ubw[I] - wI, *up)
    MSf = ca.vertcat(*MS)
    De = ca.diag(H[Ie.tolist(), Ie.tolist()]) if nve else ca.MX(0, 1)
    ge = h[Ie.tolist()] if nve else ca.MX(0, 1)
    fn = ca.Function("nmpc_condensed_qp", [Wm, Pmx],
                     [ca.densify(Hc), ca.densify(rhs), ca.densify(De), ca.densify(ge), ca.densify(Ace.T),
                      ca.densify(blower), ca.densify(bupper), ca.densify(MSf.T), ca.densify(ca.vertcat(*m)), J],
                     ["w", "p"], ["Hc", "rhs", "De", "ge", "AceT", "blower", "bupper", "MST", "mS", "J"])
    return fn, {"nv": nv, "nvd": nvd, "ne": nve, "nc": nc, "stagewise": stagewise, "S": S, "I": I,
                "static": static}


class DenseCondensedQP:
    """The condensed RTI QP of a `MultipleShootingProblem` (one compiled function) solved by DAQP.

    DAQP solves its QP through the least-distance problem of the Cholesky factor of the condensed
    Hessian ``blockdiag(diag(De), Hc)`` (variables ``(du_e, du_d)``, `condensed_qp_function`):
    ``Hc = R'R``, ``y = (sqrt(De) du_e, R du_d)``, ``min 1/2 |y|^2 + f'y`` with
    ``f = (ge / sqrt(De), R^-T gc_d)``, the static inputs' bounds as DAQP's simple bounds on
    ``y_e`` (scaled by ``sqrt(De)``), and the general rows ``[0, R^-1]`` (the dynamic inputs' bounds)
    and ``[Ac_e / sqrt(De), Ac_d R^-1]``.  DAQP's own factorization and the products ``Ac R^-1`` run
    in plain loops (1.35 ms of DAQP's 1.44 ms per hot-started call on the eight-tracking QPs, the
    iterations 0.09 ms); so the factor and the triangular solve are LAPACK's (``dpotrf``, ``dtrtrs``
    on all right-hand sides at once) and DAQP gets the least-distance problem with ``H = I`` (its
    diagonal-Hessian path: no factorization).

    Parameters
    ----------
    fn : casadi.Function
        `condensed_qp_function`'s function (compiled or not).
    layout : dict
        Its layout (``nv``, ``nvd``, ``ne``, ``nc``, ``S``, ``I``).
    nw : int
        Length of the sparse QP's variable ``d``.
    settings : dict, optional
        DAQP settings (`daqp.Model.settings`), e.g. ``primal_tol``.

    Attributes
    ----------
    nv, nc : int
        Variables (N nu) and general rows of the dense QP (path rows and state bounds).
    nvd, ne : int
        Dynamic (condensed, ``Hc``) and static (diagonal) variables, ``nvd + ne = nv``.
    """

    def __init__(self, fn: ca.Function, layout: dict, nw: int, settings: dict | None = None) -> None:
        try:
            import daqp
        except ImportError as exc:  # a dependency (pyproject.toml); a broken install says so
            raise ConfigError("qpsol = 'daqp-condensed' needs the daqp package; accepted: pip install daqp") from exc
        from scipy.linalg import lapack
        self._daqp, self._potrf, self._trtrs = daqp, lapack.dpotrf, lapack.dtrtrs
        self.fn = fn
        self.nv, self.nc, self.nw = layout["nv"], layout["nc"], nw
        self.nvd, self.ne = layout["nvd"], layout["ne"]
        self.S, self.I = layout["S"], layout["I"]
        self.stagewise = layout["stagewise"]
        self.settings = dict(settings or {})
        nv, nvd, ne, nc, nS = self.nv, self.nvd, self.ne, self.nc, self.S.size
        # casadi's column-major outputs: rhs (nvd, 1 + nvd + nc) is the C-order array (1 + nvd + nc, nvd)
        self.out = {"Hc": np.zeros((nvd, nvd)), "rhs": np.zeros((1 + nvd + nc, nvd)), "De": np.zeros(ne),
                    "ge": np.zeros(ne), "AceT": np.zeros((nc, ne)),
                    "blower": np.zeros(nv + nc), "bupper": np.zeros(nv + nc), "MST": np.zeros((nS, nvd)),
                    "mS": np.zeros(nS), "J": np.zeros(1)}
        self._eye = np.eye(nv)
        self._A = np.zeros((nvd + nc, nv))  # DAQP's general rows: [0, R^-1; Ac_e / sqrt(De), Ac_d R^-1]
        self._f = np.zeros(nv)
        self._buf, self._eval = fn.buffer()
        for i, name in enumerate(fn.name_out()):
            self._buf.set_res(i, memoryview(self.out[name].reshape(-1)))
        self.reset()

    def reset(self) -> None:
        """A new DAQP workspace: forget the working set (a new run must not hot-start from another one)."""
        self._model = None

    def data(self, w: np.ndarray, p: np.ndarray) -> None:
        """Evaluate the condensed QP at ``(w, p)`` into `out` (in place)."""
        self._w = np.ascontiguousarray(w, dtype=float)
        self._p = np.ascontiguousarray(p, dtype=float)
        self._buf.set_arg(0, memoryview(self._w))
        self._buf.set_arg(1, memoryview(self._p))
        self._eval()

    def solve(self) -> tuple[np.ndarray | None, dict]:
        """Solve the dense QP of the last `data` call; returns the sparse QP's step ``d`` (nw,) and stats.

        ``d`` is None when the Hessian is not positive definite or DAQP reports no solution (then
        the workspace is reset: no hot start from it).
        """
        o, ne, nvd = self.out, self.ne, self.nvd
        De = o["De"]
        if ne and not (np.all(De > 0.0) and np.all(np.isfinite(De))):
            self.reset()
            return None, {"return_status": "static block not positive definite", "success": False,
                          "iter_count": -1}
        R, info = self._potrf(o["Hc"], lower=0, clean=1)  # Hc = R'R, R upper
        if info != 0:
            self.reset()
            return None, {"return_status": f"dpotrf {info}", "success": False, "iter_count": -1}
        # R' X = [gc, I, Ac']: X' = [R^-T gc; R^-1; Ac R^-1] (in place on the F-order view)
        X, info = self._trtrs(R, o["rhs"].T, lower=0, trans=1, overwrite_b=1)
        if info != 0:
            self.reset()
            return None, {"return_status": f"dtrtrs {info}", "success": False, "iter_count": -1}
        Xt = X.T  # C-order (1 + nvd + nc, nvd)
        sD = np.sqrt(De)
        f, M = self._f, self._A
        f[:ne] = o["ge"] / sD
        f[ne:] = Xt[0]
        M[:, ne:] = Xt[1:]
        M[nvd:, :ne] = o["AceT"] / sD
        lo = np.maximum(o["blower"], -DAQP_INF)
        up = np.minimum(o["bupper"], DAQP_INF)
        lo[:ne] *= sD  # simple bounds on y_e = sqrt(De) du_e
        up[:ne] *= sD
        if self._model is None:
            self._model = self._daqp.Model()
            self._model.settings = {**self._model.settings, **self.settings}
            flag, _ = self._model.setup(self._eye, f, M, up, lo)
            if flag < 0:
                self._model = None
                return None, {"return_status": f"daqp setup {flag}", "success": False, "iter_count": -1}
        else:
            self._model.update(H=self._eye, f=f, A=M, bupper=up, blower=lo)
        y, _f, flag, info = self._model.solve()
        du = np.empty(self.nv)
        du[:ne] = y[:ne] / sD
        du[ne:], _ = self._trtrs(R, y[ne:], lower=0, trans=0)
        ok = flag in DAQP_SOLVED and bool(np.all(np.isfinite(du)))
        st = {"return_status": f"daqp {flag}", "success": ok, "iter_count": int(info.get("iterations", -1))}
        if not ok:
            self.reset()
            return None, st
        return self.step(du), st

    def step(self, du: np.ndarray) -> np.ndarray:
        """The sparse QP's step ``d`` (nw,) from the dense solution ``du`` (nv,, order ``(du_e, du_d)``):
        ``d_S = MS du_d + mS``."""
        d = np.empty(self.nw)
        d[self.S] = self.out["MST"] @ du[self.ne:] + self.out["mS"]  # MST's buffer is MS (nS, nvd) in C order
        d[self.I] = du
        return d

    def cost(self) -> float:
        """The cost ``J`` at the last `data` call's ``w``."""
        return float(self.out["J"][0])


def rti_step_dense(problem, w: np.ndarray, p: np.ndarray) -> tuple[np.ndarray | None, dict]:
    """`MultipleShootingProblem.rti_step` on the condensed QP (``problem.dense``); same returns."""
    dq = problem.dense
    t0, c0 = time.perf_counter(), time.process_time()
    dq.data(w, p)
    t1, c1 = time.perf_counter(), time.process_time()
    try:
        d, st = dq.solve()
    except (RuntimeError, ValueError) as exc:  # a solver crash is a failed step
        d, st = None, {"return_status": f"exception: {exc}", "success": False, "iter_count": -1}
        dq.reset()
    t2, c2 = time.perf_counter(), time.process_time()
    ok = d is not None
    info = {"status": st["return_status"], "success": ok, "cost": dq.cost(), "iterations": st["iter_count"],
            "qp_data_time": t1 - t0, "qp_time": t2 - t1, "qp_data_cpu": c1 - c0, "qp_cpu": c2 - c1,
            "sparse_fallback": False}
    if not ok and problem.qp is not None:
        # the condensed Hessian is not numerically positive definite (dpotrf) when the predicted
        # dynamics are unstable over the horizon (products of the stage Jacobians ~1e30, measured on
        # agile-eight with RK4 below ~3 m/s), or DAQP failed: the same QP, sparse, by the problem's
        # OSQP (flagged; its timings are added to this step's)
        w_new, sp = type(problem).rti_step(problem, w, p, qp=problem.qp)  # (the class method: not a wrapper)
        for k in ("qp_data_time", "qp_time", "qp_data_cpu", "qp_cpu"):
            sp[k] += info[k]
        sp["status"] = f"{info['status']}; sparse osqp: {sp['status']}"
        sp["sparse_fallback"] = True
        return w_new, sp
    return (w + d if ok else None), info
