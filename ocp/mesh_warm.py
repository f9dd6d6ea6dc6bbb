"""A primal-dual start on a mesh of twice the intervals from a solution on the coarser mesh.

The stage NLP (`singletrack.ocp.stages`) orders its rows per interval (the
gap-closing rows, the scheme's residuals, the path rows) and its variables
per stage (``S_k, U_k, Z_k``), so a uniform doubling maps fine interval
``j`` onto coarse interval ``j // 2``.  The multipliers are copied with the
scaling of their continuous limit (h the interval length):

* gap-closing and collocation-residual rows: the costate at the interval
  (residuals ``sum_r C_rj X_r - h f(X_j)`` with ``C`` on [0, 1]: their
  multipliers are the Radau weights times the costate, independent of h),
  copied;
* path rows and the bounds of interior nodes, controls and helper states:
  a multiplier density times the quadrature weight, proportional to h,
  halved;
* the bounds of the first and last node (the boundary conditions) and the
  boundary rows: copied.

The primal start is the coarse trajectory interpolated onto the fine mesh
(`OCP._guess_vector`).  The result is an `OCPResult` carrying the fine
layout, which `OCP.solve` takes as a warm start (Ipopt
``warm_start_init_point``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from singletrack.errors import ConfigError
from singletrack.ocp.result import OCPResult

__all__ = ["doubled_start"]


def _row_blocks(pc: dict, N: int, n_res: int) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Row indices of each interval's block (link rows excluded), the x_0-copy link rows, the boundary rows."""
    nxs, nc = pc["nxs"], pc["nc"]
    ng = list(pc["ng"])
    blocks, off, link = [], 0, np.zeros(0, int)
    for k in range(N):
        n = nxs + ng[k]
        idx = off + np.arange(n)
        if k == 0 and nc:
            cut = nxs + n_res
            link = idx[cut:cut + nc]
            idx = np.concatenate([idx[:cut], idx[cut + nc:]])
        blocks.append(idx)
        off += n
    return blocks, link, off + np.arange(ng[N])


def doubled_start(coarse: OCPResult, coarse_pc: dict, fine_ocp, fine_pc: dict) -> OCPResult:
    """``coarse`` (N intervals) as a primal-dual start of ``fine_ocp`` (2N uniform intervals).

    Parameters
    ----------
    coarse : OCPResult
        A solution of the coarse OCP with its multipliers (``lam_x``, ``lam_g``).
    coarse_pc, fine_pc : dict
        The stage-NLP pieces of the two OCPs (`singletrack.ocp.nlp_solve.ocp_pieces`).
    fine_ocp : singletrack.ocp.ocp.OCP
        The same problem on twice the intervals.

    Returns
    -------
    OCPResult
        ``coarse`` with ``w``, ``lam_x``, ``lam_g`` and ``layout`` of the fine NLP.
    """
    N = len(coarse_pc["nx"]) - 1
    Nf = fine_ocp.N
    if Nf != 2 * N or coarse.lam_x is None or coarse.lam_g is None:
        raise ConfigError(f"doubled_start: fine N = {Nf}, coarse N = {N} with multipliers "
                          f"{coarse.lam_g is not None}; accepted: fine N = 2 x coarse N and a solved coarse result")
    if not fine_ocp.uniform:
        raise ConfigError("doubled_start: the fine OCP has a non-uniform mesh; accepted: uniform intervals")
    n_res = coarse_pc["scheme"].n_residual
    nxs = coarse_pc["nxs"]
    nw = nxs + coarse_pc["nu"][0]  # a stage's variables: S_k and (U_k, Z_k), FATROP's "controls"
    # primal: the coarse trajectory interpolated
    w = fine_ocp._guess_vector(fine_pc, coarse)
    # bound multipliers, per stage block [S_k, U_k, Z_k]
    lx = np.asarray(coarse.lam_x, float)
    lxf = np.zeros(fine_pc["wscale"].size)
    for j in range(Nf):
        src = lx[(j // 2) * nw:(j // 2 + 1) * nw].copy()
        if j > 0:
            src[:nxs] *= 0.5  # an interior node's bounds
        src[nxs:] *= 0.5  # controls and helper states
        lxf[j * nw:(j + 1) * nw] = src
    lxf[Nf * nw:] = lx[N * nw:]  # the last node: boundary conditions
    # constraint multipliers, per interval block
    lg = np.asarray(coarse.lam_g, float)
    cb, clink, cbnd = _row_blocks(coarse_pc, N, n_res)
    fb, flink, fbnd = _row_blocks(fine_pc, Nf, n_res)
    lgf = np.zeros(fine_pc["lbg"].size)
    for j in range(Nf):
        k = j // 2
        if j < Nf - 1 and k == N - 1:  # a mid-horizon fine interval from the coarse last one: its neighbour's rows
            k = max(N - 2, 0)
        src = lg[cb[k]].copy()
        if src.size != fb[j].size:
            raise ConfigError(f"doubled_start: interval {j} has {fb[j].size} rows, coarse {k} has {src.size}")
        src[nxs + n_res:] *= 0.5  # path rows
        lgf[fb[j]] = src
    lgf[flink] = lg[clink]
    lgf[fbnd] = lg[cbnd]
    return replace(coarse, w=w, lam_x=lxf, lam_g=lgf, layout=fine_pc["layout"])
