"""`singletrack.ocp.mesh_warm.doubled_start`: the coarse multipliers mapped onto the doubled mesh.

Problem with a closed form: the minimum-time double integrator 0 -> d at rest with |a| <= 1 and a
speed limit v <= v_max as a *path constraint* (rows of every interval).  On the speed-limited arc
(u = 0, v = v_max) the Hamiltonian ``1 + p_q v + p_v u + mu (v - v_max)`` vanishes with ``p_v = 0``,
so the path multiplier density is ``mu = -p_q = 1 / v_max``: the path rows' multipliers are ``h``
times a density (halved on the doubled mesh), the gap rows' are the costate (copied).  The mapped
start is compared with the fine mesh's own multipliers.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_ocp import RADAU, double_integrator

from singletrack.errors import ConfigError
from singletrack.ocp.mesh_warm import doubled_start
from singletrack.ocp.nlp_solve import ocp_pieces
from singletrack.ocp.ocp import OCP
from singletrack.status import SolveStatus as Status

D, V_MAX = 2.0, 0.8  # T* = D / V_MAX + V_MAX (accelerate, cruise, brake at |a| = 1)


def limited_di(N: int) -> OCP:
    ocp = OCP(double_integrator(), N, t_final=None, t_final_bounds=(0.5, 20.0), t_final_guess=3.0, transcription=RADAU)
    ocp.fix_initial(q=0.0, v=0.0)
    ocp.fix_final(q=D, v=0.0)
    ocp.add_path_constraint(lambda x, u, p: x["v"], -1.0, V_MAX, name="speed")
    ocp.minimize_final_time()
    return ocp


def test_doubled_start_multipliers_approximate_the_fine_ones():
    coarse, fine = limited_di(20), limited_di(40)
    a = coarse.solve("ipopt", {"tol": 1e-12}, verify=False)
    b = fine.solve("ipopt", {"tol": 1e-12}, verify=False)
    assert a.status is Status.SOLVED and b.status is Status.SOLVED, (a.message, b.message)
    # T* = d/v_max + v_max: the switching times fall inside intervals, so only O(h) close (measured 5.5e-4)
    assert b.t_final == pytest.approx(D / V_MAX + V_MAX, rel=2e-3)
    pcc, pcf = ocp_pieces(coarse), ocp_pieces(fine)
    start = doubled_start(a, pcc, fine, pcf)
    assert start.layout == pcf["layout"] and start.lam_g.shape == b.lam_g.shape and start.lam_x.shape == b.lam_x.shape
    path = np.zeros(b.lam_g.size, bool)  # the speed rows: every interval's rows after its gap and residual rows
    nxs, n_res, off = pcf["nxs"], pcf["scheme"].n_residual, 0
    for k in range(fine.N):
        n = nxs + pcf["ng"][k]
        path[off + nxs + n_res:off + n] = True
        off += n
    big = np.abs(b.lam_g[path]) > 0.1 * np.max(np.abs(b.lam_g[path]))  # the active arc
    assert big.sum() >= 10
    # the arc's multipliers are h x 1/v_max x (Radau weight): halved from the coarse mesh, they agree with the
    # fine ones to the O(h) shift of the arc's ends (measured: median ratio 1.03, 10-90 % 0.98-1.04);
    # unhalved they would be 2x
    ratio = start.lam_g[path][big] / b.lam_g[path][big]
    assert np.median(ratio) == pytest.approx(1.0, abs=0.1)
    gap = ~path
    assert np.median(np.abs(start.lam_g[gap] - b.lam_g[gap])) < 0.1 * np.max(np.abs(b.lam_g[gap]))
    # a warm start from it reaches the cold fine solve's optimum
    c = limited_di(40)
    ocp_pieces(c)
    r = c.solve("ipopt", {"tol": 1e-12, "mu_init": 1e-2}, doubled_start(a, pcc, c, ocp_pieces(c)), verify=False)
    assert r.status is Status.SOLVED and r.stats["warm_start"]
    assert r.t_final == pytest.approx(b.t_final, rel=1e-9)  # the same NLP to tol 1e-12 (convex in effect here)


def test_doubled_start_refuses_other_meshes():
    coarse, fine = limited_di(10), limited_di(30)
    a = coarse.solve("ipopt", {}, verify=False)
    with pytest.raises(ConfigError, match="2 x coarse"):
        doubled_start(a, ocp_pieces(coarse), fine, ocp_pieces(fine))
