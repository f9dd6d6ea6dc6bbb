"""The OCP's NLP from one stage function mapped over the mesh intervals.

`build_staged` assembles the same NLP as the legacy builder
(`singletrack.ocp.ocp.OCP._build`: the stage-wise layout, the same rows in
the same order, the same scaling), but from one CasADi Function per
interval instead of one MX call per row:

``stage(w_k, s_{k+1}, dt_k, p) -> (g_k, quad_k)``
    ``w_k = [S_k, U_k, Z_k]`` the scaled variables of stage k (states, free
    final time copy, ``x_0`` copy | controls, helper states), ``s_{k+1}``
    the scaled state block of stage k+1, ``dt_k`` the interval's fraction
    of the horizon (``h_k = T dt_k``), ``p`` the model parameters.  ``g_k``
    holds the gap-closing rows, the scheme's residuals and the path rows
    of the interval (its nodes, collocation points and end, see `OCP`),
    ``quad_k`` the interval's Lagrange quadrature.

The stage function is built in SX (a small graph: one interval), except
for CVODES multiple shooting, whose integrator call only exists in MX.
It is mapped (`casadi.Function.map`) over the intervals ``0..N-2``; the last
interval has its own function (its end node carries every path row, not
only those depending on u).  The NLP is then an MX graph of two calls, the
stage-0 link of the ``x_0`` copy and the boundary rows, so the solver's
derivative functions (Jacobian, Lagrangian Hessian) are maps of the stage
function's derivatives: building costs O(1) small SX graphs instead of one
O(N) graph, and the whole NLP is never expanded.
"""

from __future__ import annotations

import hashlib

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError
from singletrack.ocp.stage_derivatives import Piece, assemble_derivatives
from singletrack.ocp.transcription import build_interval
from singletrack.ocp.views import cb

__all__ = ["build_staged", "check_bounds", "interval_scheme", "variable_bounds"]


def interval_scheme(ocp):
    """The interval scheme of ``ocp`` with ``p`` = ``[model parameters; OCP parameters q]`` (q may be empty).

    The Lagrange integrand is the callback Function ``(x, u, p, q)``; the
    model's ``f`` reads the first ``n_p`` rows only.
    """
    md = ocp.model
    n_p, n_q = md.n_p, ocp.params.n_q
    f, L = md.f, None
    x, u, pq = ca.SX.sym("x", md.nx), ca.SX.sym("u", md.nu), ca.SX.sym("pq", n_p + n_q)
    if n_q:
        f = ca.Function("f_pq", [x, u, pq], [md.f(x, u, pq[:n_p])])
    if ocp._lagrange is not None:
        L = ca.Function("L_pq", [x, u, pq], [cb(ocp._lagrange, x, u, pq[:n_p], pq[n_p:])])
    return build_interval(ocp.transcription, f, L, ocp.x_scale)


def _check_bounds(what: str, names, lo: np.ndarray, hi: np.ndarray) -> None:
    bad = np.flatnonzero(~(lo <= hi))
    if bad.size:
        i = int(bad[0])
        raise ConfigError(f"OCP bounds: {what} {names[i]!r} has lower {float(lo[i])!r} > upper {float(hi[i])!r}; "
                          "accepted: lower <= upper (check set_state_bounds / fix_initial / fix_final)")


def check_bounds(ocp) -> None:
    """ConfigError naming the first state or control whose lower bound exceeds its upper bound (or is NaN)."""
    xn, un = ocp.model.state_names, ocp.model.control_names
    for what, lo, hi, names in (("state", ocp.x_lo, ocp.x_hi, xn), ("initial state", ocp.x0_lo, ocp.x0_hi, xn),
                                ("final state", ocp.xf_lo, ocp.xf_hi, xn), ("control", ocp.u_lo, ocp.u_hi, un)):
        _check_bounds(what, names, lo, hi)


def variable_bounds(ocp, nT: int, nc: int, nz: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scaled bounds (lbw, ubw) and scales of the NLP variables, in the stage-wise order; cheap (numbers only).

    Raises
    ------
    ConfigError
        Naming the variable whose lower bound exceeds its upper bound.
    """
    N, nx = ocp.N, ocp.model.nx
    check_bounds(ocp)
    T_lo, T_hi = (ocp.T_bounds if ocp.free_time else (ocp.t_final, ocp.t_final))
    sx = np.concatenate([ocp.x_scale, np.ones(nT), ocp.x_scale[:nc]])
    zscale = np.tile(ocp.x_scale, nz // nx) if nz else np.zeros(0)

    def sblock(xl, xh):
        return (np.concatenate([xl, [T_lo] * nT, [-np.inf] * nc]), np.concatenate([xh, [T_hi] * nT, [np.inf] * nc]))

    mid_lo = np.concatenate([sblock(ocp.x_lo, ocp.x_hi)[0], ocp.u_lo, np.tile(ocp.x_lo, nz // nx)])
    mid_hi = np.concatenate([sblock(ocp.x_lo, ocp.x_hi)[1], ocp.u_hi, np.tile(ocp.x_hi, nz // nx)])
    wsc = np.concatenate([sx, ocp.u_scale, zscale])
    lbw, ubw = np.tile(mid_lo, N), np.tile(mid_hi, N)
    lbw[:len(sx)], ubw[:len(sx)] = sblock(ocp.x0_lo, ocp.x0_hi)
    lo_N, hi_N = sblock(ocp.xf_lo, ocp.xf_hi)
    lbw, ubw = np.concatenate([lbw, lo_N]), np.concatenate([ubw, hi_N])
    wscale = np.concatenate([np.tile(wsc, N), sx])
    return lbw / wscale, ubw / wscale, wscale


def _stage_function(ocp, scheme, dims, u_rows, last: bool) -> tuple[ca.Function, np.ndarray, np.ndarray]:
    """The stage function of one interval and its row bounds (lo, hi), shapes (n_g,)."""
    md = ocp.model
    nx, nu = md.nx, md.nu
    nxs, nT, nc, nz = dims["nxs"], dims["nT"], dims["nc"], dims["nz"]
    Sym = ca.SX if scheme.step.is_a("SXFunction") else ca.MX
    nw = nxs + nu + nz
    w, sn, dt, p = Sym.sym("w", nw), Sym.sym("s_next", nxs), Sym.sym("dt"), Sym.sym("p", md.n_p + ocp.params.n_q)
    pm, q = p[:md.n_p], p[md.n_p:]
    sx, zscale = dims["sx"], dims["zscale"]
    S = w[:nxs] * ca.DM(sx)
    U = w[nxs:nxs + nu] * ca.DM(ocp.u_scale)
    Z = w[nxs + nu:] * ca.DM(zscale) if nz else Sym(0, 1)
    Sn = sn * ca.DM(sx)
    X, Xn = S[:nx], Sn[:nx]
    T = S[nx] if nT else ca.DM(ocp.t_final)
    x_end, res, quad = scheme.step(X, U, Z, T * dt, p)
    inv = ca.DM(1.0 / ocp.x_scale)
    rows = [(Xn - x_end) * inv]
    lo, hi = [np.zeros(nxs)], [np.zeros(nxs)]
    if nT:
        rows.append(Sn[nx] - S[nx])
    if nc:
        rows.append((Sn[nx + nT:] - S[nx + nT:]) * inv)
    if scheme.n_residual:
        rows.append(res)
        lo.append(np.zeros(scheme.n_residual))
        hi.append(np.zeros(scheme.n_residual))
    pts = scheme.points(X, Z)
    if last:
        pts = ca.horzcat(pts, x_end)
    for c, ru in zip(ocp._path, u_rows):
        for j in range(pts.size2()):
            rows.append(cb(c.fun, pts[:, j], U, pm, q) / ca.DM(c.scale))
            lo.append(c.lower / c.scale)
            hi.append(c.upper / c.scale)
        if not last and ru.size:
            rows.append(cb(c.fun, x_end, U, pm, q)[ru.tolist()] / ca.DM(c.scale[ru]))
            lo.append((c.lower / c.scale)[ru])
            hi.append((c.upper / c.scale)[ru])
    g = ca.vertcat(*rows)
    fun = ca.Function("ocp_stage_last" if last else "ocp_stage", [w, sn, dt, p], [g, quad],
                      ["w", "s_next", "dt", "p"], ["g", "quad"], {"cse": Sym is ca.SX})
    return fun, np.concatenate(lo), np.concatenate(hi)


def build_staged(ocp, fractions: np.ndarray | None = None, compile: bool = False) -> dict:
    """Assemble ``ocp``'s NLP from mapped stage functions.

    Parameters
    ----------
    ocp : singletrack.ocp.ocp.OCP
    fractions : numpy.ndarray, shape (N,), optional
        Interval lengths as fractions of the horizon (default uniform ``1/N``).
    compile : bool
        Compile the per-stage derivative functions to C (`singletrack.ocp.stage_derivatives`).

    Returns
    -------
    dict
        The pieces `OCP.solve` uses (the same keys as the legacy builder):
        ``nlp`` (MX), variable and row bounds, scales, FATROP's stage sizes
        ``nx``/``nu``/``ng``, the scheme and the block sizes.
    """
    md, N, nx, nu = ocp.model, ocp.N, ocp.model.nx, ocp.model.nu
    scheme = interval_scheme(ocp)
    nz = scheme.n_helper
    nT = 1 if ocp.free_time else 0
    couple = bool(ocp._boundary or ocp._mayer) and ocp._couples()
    nc = nx if couple else 0
    nxs = nx + nT + nc
    nw = nxs + nu + nz
    sx = np.concatenate([ocp.x_scale, np.ones(nT), ocp.x_scale[:nc]])
    zscale = np.tile(ocp.x_scale, nz // nx) if nz else np.zeros(0)
    dims = dict(nxs=nxs, nT=nT, nc=nc, nz=nz, sx=sx, zscale=zscale)
    u_rows = [ocp._control_rows(c) for c in ocp._path]
    if fractions is None:
        fractions = np.full(N, 1.0 / N) if ocp.uniform else ocp.fractions
    dt = np.asarray(fractions, float)

    # variables, bounds and scales in the stage-wise order x0, u0, z0, x1, ...
    lbw, ubw, wscale = variable_bounds(ocp, nT, nc, nz)

    w = ca.MX.sym("w", N * nw + nxs)
    par = ca.MX.sym("par", ocp.params.n_nlp)
    n_q = ocp.params.n_q
    Pfull = ca.vertcat(ca.repmat(ca.DM(ocp.p), 1, N), ocp.params.stage_columns(par)) if n_q else None
    W = ca.reshape(w[:N * nw], nw, N)
    S_N = w[N * nw:]
    S_next = ca.horzcat(W[:nxs, 1:], S_N) if N > 1 else S_N
    P = ca.DM(ocp.p) if Pfull is None else Pfull  # (n_p, 1) broadcast, or (n_p + n_q, N) per interval
    Pk = (lambda ks: P) if Pfull is None else (lambda ks: P[:, ks])
    gen, glo, ghi = _stage_function(ocp, scheme, dims, u_rows, last=False)
    fin, flo, fhi = _stage_function(ocp, scheme, dims, u_rows, last=True)
    cols, cost = [], 0
    if N > 1:
        G, Q = gen.map(N - 1, "serial")(W[:, :N - 1], S_next[:, :N - 1], ca.DM(dt[:N - 1]).T, Pk(list(range(N - 1))))
        cols.append(ca.vec(G))
        cost = ca.sum2(Q)
    g_last, q_last = fin(W[:, N - 1], S_N, dt[N - 1], Pk(N - 1))
    cols.append(g_last)
    cost = cost + q_last
    g = ca.vertcat(*cols)
    lbg = [np.tile(glo, N - 1), flo]
    ubg = [np.tile(ghi, N - 1), fhi]
    if nc:  # stage 0 links the x_0 copy: its rows follow the gap and the residuals, as in the legacy order
        cut = nxs + scheme.n_residual
        link = W[nx + nT:nxs, 0] - W[:nx, 0]
        g = ca.vertcat(g[:cut], link, g[cut:])
        lbg.insert(0, np.zeros(0))
        lb, ub = np.concatenate(lbg), np.concatenate(ubg)
        lbg = [lb[:cut], np.zeros(nx), lb[cut:]]
        ubg = [ub[:cut], np.zeros(nx), ub[cut:]]
    S_N_phys = S_N * ca.DM(sx)
    X_N = S_N_phys[:nx]
    T_N = S_N_phys[nx] if nT else ca.DM(ocp.t_final)
    x0_ref = S_N_phys[nx + nT:] if nc else w[:nx] * ca.DM(ocp.x_scale)
    bnd = []
    p_end = (ca.DM(ocp.p), ca.DM(0, 1)) if Pfull is None else (ca.DM(ocp.p), Pfull[md.n_p:, N - 1])
    for c in ocp._boundary:
        bnd.append(cb(c.fun, x0_ref, X_N, T_N, *p_end) / ca.DM(c.scale))
        lbg.append(c.lower / c.scale)
        ubg.append(c.upper / c.scale)
    if bnd:
        g = ca.vertcat(g, *bnd)
    if ocp._mayer is not None:
        cost = cost + cb(ocp._mayer, x0_ref, X_N, T_N, *p_end)
    n_bnd = int(sum(b.numel() for b in bnd))
    derivatives = stage_pieces = None
    if gen.is_a("SXFunction"):
        stage_pieces = _pieces(ocp, P, gen, fin, glo.size, flo.size, dt, dims, n_bnd, nw, scheme.n_residual)
        derivatives = assemble_derivatives(w, g.numel(), stage_pieces, compile,
                                           p=par if ocp.params.n_nlp else None)
    ng_gen, ng_fin = glo.size - nxs, flo.size - nxs
    ng_list = [ng_gen] * (N - 1) + [ng_fin] + [n_bnd]
    if nc:
        ng_list[0] += nx
    nx_list = [nxs] * (N + 1)
    nu_list = [nu + nz] * N + [0]
    nlp = {"x": w, "f": cost, "g": g}
    if ocp.params.n_nlp:
        nlp["p"] = par
    pieces = dict(
        nlp=nlp,
        lbw=lbw, ubw=ubw, wscale=wscale, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg),
        nx=nx_list, nu=nu_list, ng=ng_list, scheme=scheme, nxs=nxs, nT=nT, nc=nc, nz=nz,
        derivatives=derivatives,
        # the per-stage pieces of the derivatives (`stage_derivatives.Piece`), for other assemblies (FATROP's)
        stage_pieces=None if stage_pieces is None else dict(x=w, n_g=g.numel(), pieces=stage_pieces,
                                                            p=par if ocp.params.n_nlp else None),
    )
    pieces["layout"] = hashlib.sha1(repr((N, ocp.transcription, nx_list, nu_list, ng_list,
                                          md.name)).encode()).hexdigest()[:16]
    return pieces


def _pieces(ocp, P, gen, fin, n_gen, n_fin, dt, dims, n_bnd, nw, n_res) -> list[Piece]:
    """The NLP as per-stage SX pieces (`stage_derivatives.Piece`): the mapped stage, the last stage, the ends.

    ``P`` is the model parameters (DM, (n_p, 1)) or, with OCP parameters, every
    interval's ``[p; q]`` (MX of ``par``, (n_p + n_q, N)), passed as mapped data.
    """
    md, N, nx = ocp.model, ocp.N, ocp.model.nx
    nxs, nT, nc = dims["nxs"], dims["nT"], dims["nc"]
    per = P.size2() > 1 or ocp.params.n_q > 0
    v, dts, ps = ca.SX.sym("v", nw + nxs), ca.SX.sym("dt"), ca.SX.sym("p", P.size1())
    rows, off, link = [], 0, np.zeros(0, int)
    for k in range(N):
        idx = np.arange(n_gen if k < N - 1 else n_fin)
        if k == 0 and nc:  # the x_0-copy link rows sit after stage 0's gap and residual rows
            cut = nxs + n_res
            rows.append(off + np.where(idx < cut, idx, idx + nx))
            link = off + cut + np.arange(nx)
            off += idx.size + nx
        else:
            rows.append(off + idx)
            off += idx.size
    cols = np.arange(nw + nxs)
    pieces = []
    for fun, ks, count in ((gen, range(N - 1), N - 1), (fin, [N - 1], 1)):
        if count == 0:
            continue
        fv = ca.Function(fun.name() + "_v", [v, dts, ps], list(fun(v[:nw], v[nw:], dts, ps)))
        data = [ca.DM(dt[list(ks)]).T] + ([P[:, list(ks)]] if per else [])
        pieces.append(Piece(fv, np.array([k * nw + cols for k in ks]), np.array([rows[k] for k in ks]),
                            data=data, const=[] if per else [P]))
    if nc or n_bnd or ocp._mayer is not None:
        e = ca.SX.sym("e", 2 * nxs)
        sx = ca.DM(dims["sx"])
        s0, sN = e[:nxs] * sx, e[nxs:] * sx
        X_N, T_N = sN[:nx], (sN[nx] if nT else ca.DM(ocp.t_final))
        x0_ref = sN[nx + nT:] if nc else s0[:nx]
        ge = [e[nx + nT:nxs] - e[:nx]] if nc else []
        pe = ps[:md.n_p], ps[md.n_p:]
        ge += [cb(c.fun, x0_ref, X_N, T_N, *pe) / ca.DM(c.scale) for c in ocp._boundary]
        qe = cb(ocp._mayer, x0_ref, X_N, T_N, *pe) if ocp._mayer is not None else ca.SX(0)
        fe = ca.Function("ocp_ends", [e, ps], [ca.vertcat(*ge) if ge else ca.SX(0, 1), qe])
        ecols = np.concatenate([np.arange(nxs), N * nw + np.arange(nxs)])
        erows = np.concatenate([link, off + np.arange(n_bnd)]).astype(int)
        pieces.append(Piece(fe, ecols[None, :], erows[None, :], const=[P[:, N - 1] if per else P]))
    return pieces
