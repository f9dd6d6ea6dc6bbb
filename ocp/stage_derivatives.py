"""Exact NLP derivatives assembled from per-stage SX derivatives (Ipopt's ``grad_f``, ``jac_g``, ``hess_lag``).

CasADi's own derivatives of the mapped MX NLP (`singletrack.ocp.stages`) are
directional: the Jacobian and the Lagrangian Hessian are recovered from
as many forward(-over-reverse) sweeps of the whole map as the colouring
needs (about the width of a stage, ~70 here), each sweep evaluating the
stage function's derivative in every interval.  Measured on agile-eight
(spatial, N = 50) that made one Hessian 0.5 s, slower than the expanded
NLP.  Here every stage instead gets its symbolic sparse Jacobian
``dg_k/dv_k`` and the upper triangle of its Lagrangian Hessian
``d2(sigma q_k + lam_k' g_k)/dv_k^2`` as small SX functions
(``v_k = [w_k, s_{k+1}]``, contiguous in the NLP vector); they are mapped
over the stages and their nonzeros scattered (a constant 0/1 sparse matrix,
summing the overlapping ``s_{k+1}`` blocks of neighbouring stages) into the
NLP's sparse matrices.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from singletrack.codegen import compile_function

__all__ = ["Piece", "assemble_derivatives", "derivative_expressions", "MAP_PARALLELIZATION"]

#: `casadi.Function.map` parallelization of the per-stage derivative maps: "serial" (default) or
#: "thread" (``MAP_THREADS`` threads; bench/ocp_scale.py's ``stages-t`` case measures it)
MAP_PARALLELIZATION = "serial"
MAP_THREADS = 2
#: common-subexpression elimination of the per-stage derivative functions (see `_derivative_functions`)
CSE = True


class Piece:
    """One block of the NLP: an SX function of a contiguous-or-listed slice of w.

    Parameters
    ----------
    fun : casadi.Function
        ``(v, *data) -> (g, q)``: rows (n_g,1) and cost (1,1) of the piece.
    cols : numpy.ndarray, shape (count, n_v)
        Global indices of each instance's ``v`` in the NLP vector.
    rows : numpy.ndarray, shape (count, n_g)
        Global row indices of each instance's ``g``.
    data : list of casadi.DM, each (·, count)
        Per-instance data inputs (mapped), e.g. the mesh fraction.
    const : list of casadi.DM
        Inputs shared by every instance (e.g. the parameters).
    """

    def __init__(self, fun, cols, rows, data=(), const=()):
        self.fun, self.cols, self.rows = fun, np.asarray(cols, int), np.asarray(rows, int)
        self.data, self.const = list(data), list(const)
        self.count = self.cols.shape[0]


def _derivative_functions(piece: Piece):
    f = piece.fun
    v = ca.SX.sym("v", f.size1_in(0))
    extra = [ca.SX.sym(f"d{i}", f.sparsity_in(i + 1)) for i in range(f.n_in() - 1)]
    g, q = f(v, *extra)
    lam, sig = ca.SX.sym("lam", g.numel()), ca.SX.sym("sigma")
    J = ca.jacobian(g, v)
    gq = ca.densify(ca.gradient(q, v))
    H = ca.triu(ca.hessian(sig * q + ca.dot(lam, g), v)[0])
    # cse: common-subexpression elimination of the SX graphs; measured on agile-eight's Radau-3 stage (one
    # interval of the motorcycle): Hessian 284621 -> 200351 instructions, 2.67 -> 1.70 ms per call, for ~3 s
    # of build per distinct stage function (two per OCP: the mapped one and the last)
    jf = ca.Function(f.name() + "_jac", [v, *extra], [J], {"cse": CSE})
    gf = ca.Function(f.name() + "_grad", [v, *extra], [gq], {"cse": CSE})
    hf = ca.Function(f.name() + "_hess", [v, *extra, sig, lam], [H], {"cse": CSE})
    # the cost alone: grad_f's f from the whole stage function evaluated every row (measured 0.044 s of 0.55 s
    # per iteration at N = 100 for a Mayer-only lap, where this is a constant)
    qf = ca.Function(f.name() + "_q", [v, *extra], [q], {"cse": CSE})
    return jf, gf, hf, qf


def _call(fun, piece, args_v, args_tail):
    if piece.count == 1:
        return fun(args_v[:, 0], *[d[:, 0] if d.size2() == piece.count else d for d in piece.data],
                   *piece.const, *[a[:, 0] if a.size2() == 1 else a for a in args_tail])
    if MAP_PARALLELIZATION == "thread":
        return fun.map(piece.count, "thread", MAP_THREADS)(args_v, *piece.data, *piece.const, *args_tail)
    return fun.map(piece.count, "serial")(args_v, *piece.data, *piece.const, *args_tail)


def _scatter(triplets_r, triplets_c, nr, nc, values):
    """Sum the nonzero ``values`` (MX (n,1)) at (r, c) into an MX sparse matrix."""
    r, c = np.concatenate(triplets_r), np.concatenate(triplets_c)
    key = c.astype(np.int64) * nr + r
    ukey, where = np.unique(key, return_inverse=True)
    ur, uc = (ukey % nr).astype(int), (ukey // nr).astype(int)
    sp = ca.Sparsity.triplet(nr, nc, ur.tolist(), uc.tolist())
    A = ca.DM(ca.Sparsity.triplet(ukey.size, key.size, where.tolist(), list(range(key.size))), 1.0)
    return ca.MX(sp, ca.mtimes(A, values))


def derivative_expressions(x: ca.MX, n_g: int, pieces: list[Piece], compile=False, p: ca.MX | None = None) -> dict:
    """The NLP's cost, rows and exact derivatives as MX expressions of the pieces' per-stage SX derivatives.

    Parameters as `assemble_derivatives`; ``compile`` may also be a callable ``fn -> Function or None``
    (a compiler other than `compile_function`, e.g. one that records the shared objects to link:
    `singletrack.ocp.fatrop_oracle`).  With a compiler, the pieces' own functions (rows and cost) are
    compiled too.

    Returns
    -------
    dict
        ``x``, ``p``, ``lam_f`` (1,1), ``lam_g`` (n_g,1) (MX symbols) and ``f`` (1,1), ``g`` (n_g,1),
        ``grad`` (n_w,1), ``jac`` (n_g,n_w), ``hess`` (n_w,n_w, upper triangle of the Lagrangian
        Hessian ``lam_f f + lam_g' g``).
    """
    n_w = x.numel()
    p = ca.MX.sym("p", 0, 1) if p is None else p
    comp = (lambda fn: compile_function(fn) or fn) if compile is True else compile
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_g)
    f_total, g_parts, g_rows = 0, [], []
    jr, jc, jv, hr, hc, hv, gr, gv = [], [], [], [], [], [], [], []
    for pc in pieces:
        jf, gf, hf, qf = _derivative_functions(pc)
        fun = pc.fun
        if comp:
            jf, gf, hf = (comp(fn) or fn for fn in (jf, gf, hf))
            if compile is not True:  # the rows and the cost too (Ipopt's compile=True keeps its nlp_f/nlp_g)
                fun, qf = (comp(fn) or fn for fn in (fun, qf))
        V = ca.horzcat(*[x[list(cols)] for cols in pc.cols]) if pc.count < 4 else \
            ca.reshape(x[pc.cols.reshape(-1).tolist()], pc.cols.shape[1], pc.count)
        L = ca.reshape(lam_g[pc.rows.reshape(-1).tolist()], pc.rows.shape[1], pc.count) if pc.rows.size \
            else ca.MX(0, pc.count)
        g, _ = _call(fun, pc, V, [])
        f_total = f_total + ca.sum2(_call(qf, pc, V, []))
        g_parts.append(ca.vec(g))
        g_rows.append(pc.rows.reshape(-1))
        # Jacobian: block k's nonzeros, in their column-major order, at rows[k][r], cols[k][c]
        J = _call(jf, pc, V, [])
        ri, ci = jf.sparsity_out(0).get_triplet()
        ri, ci = np.array(ri, int), np.array(ci, int)
        for k in range(pc.count):
            jr.append(pc.rows[k][ri])
            jc.append(pc.cols[k][ci])
        jv.append(ca.vec(J.nz[:]) if J.nnz() else ca.MX(0, 1))  # vec: .nz of a 1-row MX is a row
        G = _call(gf, pc, V, [])
        gr.append(pc.cols.reshape(-1))
        gv.append(ca.vec(G))
        H = _call(hf, pc, V, [lam_f, L])
        ri, ci = hf.sparsity_out(0).get_triplet()
        ri, ci = np.array(ri, int), np.array(ci, int)
        for k in range(pc.count):
            a, b = pc.cols[k][ri], pc.cols[k][ci]
            hr.append(np.minimum(a, b))  # upper triangle in global indices (cols are increasing per piece)
            hc.append(np.maximum(a, b))
        hv.append(ca.vec(H.nz[:]) if H.nnz() else ca.MX(0, 1))
    jac = _scatter(jr, jc, n_g, n_w, ca.vertcat(*jv))
    hess = _scatter(hr, hc, n_w, n_w, ca.vertcat(*hv))
    grad = ca.densify(_scatter(gr, [np.zeros(r.size, int) for r in gr], n_w, 1, ca.vertcat(*gv)))
    g_all = ca.densify(_scatter(g_rows, [np.zeros(r.size, int) for r in g_rows], n_g, 1, ca.vertcat(*g_parts)))
    return dict(x=x, p=p, lam_f=lam_f, lam_g=lam_g, f=f_total, g=g_all, grad=grad, jac=jac, hess=hess)


def assemble_derivatives(x: ca.MX, n_g: int, pieces: list[Piece], compile: bool = False, p: ca.MX | None = None
                         ) -> dict:
    """Ipopt's ``grad_f``, ``jac_g`` and ``hess_lag`` Functions of the NLP made of ``pieces``.

    ``x`` is the NLP variable (n_w,1); ``f = sum of the pieces' q``, ``g[rows] = piece g``.
    Signatures as CasADi's nlpsol expects: ``grad_f(x, p) -> (f, grad)``,
    ``jac_g(x, p) -> (g, jac)``, ``hess_lag(x, p, lam_f, lam_g) -> triu(hess)``.
    With ``compile`` the per-stage functions are C code (`singletrack.codegen.compile_function`,
    cached on disk; CasADi's virtual machine where no compiler works).  ``p`` is the NLP's
    parameter symbol (MX, (n_par, 1)) when the pieces' data depend on it (default: none).
    """
    e = derivative_expressions(x, n_g, pieces, bool(compile), p)
    x, p, lam_f, lam_g = e["x"], e["p"], e["lam_f"], e["lam_g"]
    return {
        "grad_f": ca.Function("nlp_grad_f", [x, p], [e["f"], e["grad"]], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("nlp_jac_g", [x, p], [e["g"], e["jac"]], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [e["hess"]],
                                ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]),
    }
