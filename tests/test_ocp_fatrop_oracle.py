"""FATROP on the stage NLP's per-stage derivatives (`singletrack.ocp.fatrop_oracle`).

The library's functions are checked against CasADi's own automatic differentiation of the MX NLP
(an independent derivative: directional sweeps of the mapped graph), and FATROP through the library
against Ipopt and against closed forms.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from test_ocp import RADAU, brachistochrone, cycloid_time, periodic_min_time_di

from singletrack.ocp.fatrop_oracle import ORACLE_FUNCTIONS, oracle_functions
from singletrack.ocp.ocp import OCP, InitialGuess
from singletrack.ocp.solvers import solver_available
from singletrack.status import SolveStatus as Status


def brach_ocp(N: int) -> tuple[OCP, InitialGuess]:
    ocp = OCP(brachistochrone(), N, t_final=None, t_final_bounds=(0.05, 5.0), t_final_guess=1.0, transcription=RADAU)
    ocp.fix_initial(x=0.0, y=0.0, v=0.0)
    ocp.fix_final(x=2.0, y=1.0)
    ocp.minimize_final_time()
    guess = InitialGuess(np.linspace(0, 1, 11), np.column_stack([np.linspace(0, 2.0, 11), np.linspace(0, 1.0, 11),
                                                                 np.linspace(0, 4, 11)]), np.full((11, 1), 1.0))
    return ocp, guess


@pytest.mark.parametrize("make", ["brach", "periodic"])
def test_oracle_functions_equal_casadi_ad_of_the_nlp(make):
    ocp = brach_ocp(12)[0] if make == "brach" else periodic_min_time_di(9, RADAU)
    ocp.solve("ipopt", {"max_iter": 0}, verify=False)  # builds the pieces
    pc = ocp._solvers[("pieces", "stages", False)]
    fns, objects = oracle_functions(pc["stage_pieces"], compiler=False)  # SX stages, no compiler
    assert [f.name() for f in fns] == list(ORACLE_FUNCTIONS) and objects == []
    nlp = pc["nlp"]
    x, lf, lg = nlp["x"], ca.MX.sym("lf"), ca.MX.sym("lg", nlp["g"].numel())
    lag = lf * nlp["f"] + ca.dot(lg, nlp["g"])
    ref = ca.Function("ref", [x, lf, lg], [nlp["f"], nlp["g"], ca.jacobian(nlp["g"], x), ca.gradient(nlp["f"], x),
                                           ca.hessian(lag, x)[0], ca.gradient(lag, x)])
    rng = np.random.default_rng(1)
    w = rng.uniform(0.2, 1.5, x.numel())  # away from v = 0, where the brachistochrone's ODE is smooth anyway
    lam = rng.standard_normal(nlp["g"].numel())
    f, g, J, gf, H, gl = (np.array(v) for v in ref(w, 0.7, lam))
    p = ca.DM(0, 1)
    by = dict(zip(ORACLE_FUNCTIONS, fns))
    f1, g1 = (np.array(v) for v in by["nlp"](w, p))
    _, J1 = (np.array(v) for v in by["nlp_jac_g"](w, p))
    gl1, H1 = (np.array(v) for v in by["nlp_hess_l"](w, p, 0.7, lam))
    # the same arithmetic up to association order: 1e-12 relative to the entries' scale
    for a, b in ((f1, f), (g1, g), (J1, J), (np.array(by["nlp_grad_f"](w, p)), gf), (H1, H), (gl1, gl)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, float(np.max(np.abs(b)))))
    assert by["nlp_hess_l"].sparsity_out(1).is_symmetric()  # FATROP asserts a full symmetric Hessian


@pytest.mark.skipif(not solver_available("fatrop"), reason="this CasADi build has no fatrop plugin")
def test_fatrop_through_the_oracle_matches_ipopt_and_the_cycloid():
    ocp, guess = brach_ocp(60)
    a = ocp.solve("ipopt", {"tol": 1e-12}, initial_guess=guess, verify=False)
    b = ocp.solve("fatrop", {"tol": 1e-10}, initial_guess=guess, compile=True, verify=False, warm_start=False)
    oracle = ocp._solvers.get(("fatrop_oracle", "stages"))
    if oracle is None:
        pytest.skip("no C compiler: FATROP fell back to the MX NLP")
    assert oracle.is_a("External")  # FATROP ran on the library, not on CasADi's derivatives of the MX NLP
    assert a.status is Status.SOLVED and b.status is Status.SOLVED, (a.message, b.message)
    assert b.stats["N"] == 60
    # same NLP and optimum: 1e-9 relative, both stop at tol <= 1e-10 on an O(1) cost
    assert b.t_final == pytest.approx(a.t_final, rel=1e-9)
    # and the closed form: T_60 - T* = 3.6e-5 relative (tests/test_ocp.py), so 1e-4
    assert b.t_final == pytest.approx(cycloid_time(2.0, 1.0), rel=1e-4)
    assert b.t_final >= cycloid_time(2.0, 1.0) - 1e-9  # a restriction of the continuous problem


@pytest.mark.skipif(not solver_available("fatrop"), reason="this CasADi build has no fatrop plugin")
def test_fatrop_oracle_periodic_free_time():
    # the T_k and c_k copies (stage states) and the boundary rows (last stage) through the library
    a = periodic_min_time_di(20, RADAU).solve("ipopt", {"tol": 1e-10}, verify=False)
    b = periodic_min_time_di(20, RADAU).solve("fatrop", {"tol": 1e-10}, compile=True, verify=False)
    assert a.status is Status.SOLVED and b.status is Status.SOLVED, (a.message, b.message)
    assert b.t_final == pytest.approx(a.t_final, rel=1e-9)  # tests/test_ocp.py: the same optimum, T = 1 s
    assert math.isfinite(b.cost)
