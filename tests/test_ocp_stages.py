"""The mapped stage-function NLP (`singletrack.ocp.stages`) is the legacy builder's NLP.

Outside truth: the legacy builder (`OCP._build`, one MX call per row) is an
independent assembly of the same NLP; both are evaluated at a random point
(cost, rows, their Jacobian) and must agree to rounding, with the same
bounds and FATROP stage sizes.  Then both solve the same problems to the
same optimum.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from test_ocp import min_time_di, periodic_min_time_di

from singletrack.ocp.maneuvers import ManeuverOptions, build_maneuver
from singletrack.ocp.stages import build_staged
from singletrack.ocp.transcription import TranscriptionOptions


def _compare(ocp, seed=0):
    old, new = ocp._build(), build_staged(ocp)
    for key in ("lbw", "ubw", "wscale", "lbg", "ubg"):
        np.testing.assert_array_equal(old[key], new[key], err_msg=key)
    for key in ("nx", "nu", "ng", "layout"):
        assert old[key] == new[key], key
    rng = np.random.default_rng(seed)
    n = old["nlp"]["x"].numel()
    w = rng.uniform(0.5, 1.5, n)
    vals = []
    for pc in (old, new):
        x = pc["nlp"]["x"]
        f = ca.Function("fg", [x], [pc["nlp"]["f"], pc["nlp"]["g"], ca.jacobian(pc["nlp"]["g"], x)])
        vals.append([np.array(ca.densify(v)) for v in f(w)])
    for a, b, what in zip(vals[0], vals[1], ("f", "g", "jac_g")):
        # the same expressions in a different association order: agreement to rounding (1e-12 relative)
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * max(1.0, np.max(np.abs(a))), err_msg=what)


@pytest.mark.parametrize("transcription", [TranscriptionOptions(), TranscriptionOptions(method="hermite-simpson"),
                                           TranscriptionOptions(method="multiple-shooting", substeps=2)])
def test_stage_nlp_equals_legacy_nlp_double_integrator(transcription):
    ocp = min_time_di(1.3, 7, transcription)
    ocp.add_path_constraint(lambda x, u, p: ca.vertcat(x[1] + u[0], x[0] * x[1]), [-2.0, -3.0], [2.0, 3.0])
    _compare(ocp)


def test_stage_nlp_equals_legacy_nlp_with_periodic_coupling_and_one_interval():
    for N in (1, 2, 5):
        ocp = periodic_min_time_di(N, TranscriptionOptions())
        ocp.add_path_constraint(lambda x, u, p: x[1] + u[0], -2.0, 2.0)
        _compare(ocp, seed=N)


@pytest.mark.parametrize("formulation", ["time", "spatial"])
def test_stage_nlp_equals_legacy_nlp_agile_eight(formulation):
    ocp, _, _ = build_maneuver("agile-eight-laptime", ManeuverOptions(N=4, formulation=formulation))
    _compare(ocp)


def test_both_builders_reach_the_same_optimum():
    ocp = min_time_di(1.3, 20, TranscriptionOptions())
    a = ocp.solve("ipopt", {"tol": 1e-12}, builder="expanded")
    b = ocp.solve("ipopt", {"tol": 1e-12})
    assert a.success and b.success
    # the same NLP solved to tol 1e-12 from the same start: the optima agree to 1e-9
    assert b.t_final == pytest.approx(a.t_final, rel=1e-9)
    np.testing.assert_allclose(b.x, a.x, atol=1e-8)


def _check_derivatives(ocp, seed=0):
    pc = build_staged(ocp)
    d = pc["derivatives"]
    x, f, g = pc["nlp"]["x"], pc["nlp"]["f"], pc["nlp"]["g"]
    lam_f, lam_g = ca.MX.sym("lf"), ca.MX.sym("lg", g.numel())
    ref = ca.Function("ref", [x, lam_f, lam_g], [f, ca.gradient(f, x), g, ca.jacobian(g, x),
                                                 ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), x)[0])])
    rng = np.random.default_rng(seed)
    w, lf, lg = rng.uniform(0.5, 1.5, x.numel()), 0.7, rng.normal(size=g.numel())
    fr, gfr, gr, jr, hr = (np.array(ca.densify(v)) for v in ref(w, lf, lg))
    f1, gf1 = (np.array(ca.densify(v)) for v in d["grad_f"](w, []))
    g1, j1 = (np.array(ca.densify(v)) for v in d["jac_g"](w, []))
    h1 = np.array(ca.densify(d["hess_lag"](w, [], lf, lg)))
    # two differentiations of the same expressions (per-stage SX against CasADi's AD of the MX NLP): rounding
    for a, b, what in ((fr, f1, "f"), (gfr, gf1, "grad_f"), (gr, g1, "g"), (jr, j1, "jac_g"), (hr, h1, "hess")):
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-10 * max(1.0, np.max(np.abs(a))), err_msg=what)


@pytest.mark.parametrize("N", [1, 2, 5])
def test_stage_derivatives_equal_casadi_ad_periodic(N):
    ocp = periodic_min_time_di(N, TranscriptionOptions())
    ocp.add_path_constraint(lambda x, u, p: x[1] * u[0] + x[0] ** 2, -2.0, 2.0)
    _check_derivatives(ocp, seed=N)


def test_stage_derivatives_equal_casadi_ad_agile_eight():
    ocp, _, _ = build_maneuver("agile-eight-laptime", ManeuverOptions(N=4))
    _check_derivatives(ocp)


@pytest.mark.parametrize("method", ["radau", "hermite-simpson"])
def test_rate_residual_is_the_difference_residual_over_h(method):
    # TranscriptionOptions.residual = "rate": the collocation rows divided by h, nothing else changes
    diff = min_time_di(1.3, 5, TranscriptionOptions(method=method))
    rate = min_time_di(1.3, 5, TranscriptionOptions(method=method, residual="rate"))
    a, b = build_staged(diff), build_staged(rate)
    w = np.random.default_rng(3).uniform(0.5, 1.5, a["nlp"]["x"].numel())
    ga, gb = (np.array(ca.Function("g", [pc["nlp"]["x"]], [pc["nlp"]["g"]])(w)).ravel() for pc in (a, b))
    nx, nxs, nres = diff.model.nx, a["nxs"], a["scheme"].n_residual
    nw = nxs + diff.model.nu + a["nz"]
    stage = nxs + a["ng"][0]  # rows per interval: the gap, then the residuals (no path rows here)
    for k in range(5):
        h = w[k * nw + nx] * a["wscale"][k * nw + nx] / 5  # h_k = T_k / N, T_k the stage's copy of T
        r = slice(k * stage + nxs, k * stage + nxs + nres)
        # the same expression divided by h: rounding only
        np.testing.assert_allclose(gb[r], ga[r] / h, rtol=1e-12, atol=1e-12)
        gap = slice(k * stage, k * stage + nxs)
        np.testing.assert_array_equal(gb[gap], ga[gap])


def test_rate_residual_reaches_the_same_optimum():
    a = min_time_di(1.3, 20, TranscriptionOptions()).solve("ipopt", {"tol": 1e-12})
    b = min_time_di(1.3, 20, TranscriptionOptions(residual="rate")).solve("ipopt", {"tol": 1e-12})
    assert a.success and b.success
    assert b.transcription == "radau3-rate"
    # the same NLP feasible set and cost, solved to tol 1e-12: the optima agree to 1e-9 (closed form 2 sqrt(1.3))
    assert b.t_final == pytest.approx(a.t_final, rel=1e-9)
    assert b.t_final == pytest.approx(2 * np.sqrt(1.3), rel=1e-6)
    np.testing.assert_allclose(b.x, a.x, atol=1e-7)
