"""Is the equality Jacobian of the agile-eight lap rank-deficient on fine meshes?  (issue 15, Ipopt's stall from N = 400)

agile-eight-laptime, spatial, default `ManeuverOptions`, at the kinematic
guess (clipped to the bounds, as `OCP.solve` starts): the Jacobian of the
equality rows with respect to the free variables (Ipopt removes the fixed ones),
``J_e``, from the compiled stage derivatives.  ``J_e J_e^T`` is factored by
SuperLU (COLAMD); a rank deficiency shows as pivots many decades below the
largest.  Also printed: the Jacobian's entries that are structurally present but
numerically zero or tiny (they enter MUMPS' matching-based scaling).

Usage::

    python bench/ocp_jacobian_rank.py [N ...]      (default 100 200 400)
"""

from __future__ import annotations

import json
import os
import sys


def main(argv: list[str]) -> list[dict]:
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    import numpy as np
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla

    from singletrack.ocp.maneuvers import ManeuverOptions, build_maneuver
    from singletrack.ocp.nlp_solve import ocp_pieces

    rows = []
    for N in map(int, argv or ["100", "200", "400"]):
        ocp, _, guess = build_maneuver("agile-eight-laptime", ManeuverOptions(N=N))
        pc = ocp_pieces(ocp, "stages", True)
        w0 = np.clip(ocp._guess_vector(pc, guess) / pc["wscale"], pc["lbw"], pc["ubw"])
        _, J = pc["derivatives"]["jac_g"](w0, [])
        J = sp.csc_matrix(J.sparse())
        eq, free = np.asarray(pc["lbg"] == pc["ubg"]), pc["lbw"] < pc["ubw"]
        Je = J[eq][:, free].tocsc()
        d = np.abs(sla.splu((Je @ Je.T).tocsc(), permc_spec="COLAMD").U.diagonal())
        a = np.abs(Je.data)
        rows.append(dict(N=N, shape=list(Je.shape), pivot_min=float(d.min()), pivot_max=float(d.max()),
                         pivots_below_1e_10_max=int((d < 1e-10 * d.max()).sum()), nnz=int(a.size),
                         stored_zeros=int((a == 0).sum()), below_1e_12=int(((a > 0) & (a < 1e-12)).sum()),
                         smallest_nonzero=float(a[a > 0].min())))
        print(json.dumps(rows[-1]), flush=True)
    return rows


if __name__ == "__main__":
    main(sys.argv[1:])
