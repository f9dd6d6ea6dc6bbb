"""The pieces of `run_maneuver`'s local-error refinement: `set_mesh`, and per-interval errors in tolerance units.

Outside truth: the LQ model of `test_ocp` is linear, ``x' = A x + B u``, so
each interval's exact flow under its constant control is a matrix
exponential; the transcription's local error at each interval's end is
computed from it here, independently of CVODES.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from test_ocp import lq_model

from singletrack.errors import ConfigError
from singletrack.ocp.mesh import set_mesh
from singletrack.ocp.ocp import OCP
from singletrack.ocp.transcription import TranscriptionOptions
from singletrack.ocp.verification import VerifyOptions, check_result

A = np.array([[0.0, 1.0], [-2.0, -0.3]])
B = np.array([[0.0], [1.0]])
RK4_1 = TranscriptionOptions(method="multiple-shooting", substeps=1)  # real local error, O(h^5)


def lq(N, mesh=None):
    ocp = OCP(lq_model(), N, t_final=2.0, transcription=RK4_1, mesh=mesh)
    ocp.fix_initial(a=1.0, b=0.0)
    ocp.set_lagrange(lambda x, u, p: x[0] ** 2 + 0.5 * x[1] ** 2 + 0.1 * u[0] ** 2)
    return ocp


def exact_local_error(res) -> np.ndarray:
    """|exact flow from x_k under u_k - x_{k+1}| per interval and state, shape (N, 2) (matrix exponential)."""
    out = []
    for k in range(res.N):
        h = float(res.t[k + 1] - res.t[k])
        M = np.zeros((3, 3))
        M[:2, :2], M[:2, 2:] = A, B
        E = scipy.linalg.expm(M * h)  # [[e^{Ah}, int_0^h e^{As} ds B], [0, 1]]
        x_end = E[:2, :2] @ res.x[k] + E[:2, 2] * float(res.u[k, 0])
        out.append(np.abs(x_end - res.x[k + 1]))
    return np.array(out)


def test_set_mesh_equals_the_constructor_mesh_and_validates():
    mesh = np.array([0.05, 0.05, 0.1, 0.1, 0.2, 0.5])
    a = lq(6, mesh=mesh).solve("ipopt", {"tol": 1e-12}, verify=False)
    ocp = lq(6)
    ocp.solve("ipopt", {"tol": 1e-12}, verify=False)  # a solver built on the uniform mesh ...
    set_mesh(ocp, mesh)  # ... is dropped: the next solve is on the new mesh
    b = ocp.solve("ipopt", {"tol": 1e-12}, verify=False)
    np.testing.assert_allclose(b.t, a.t, rtol=0, atol=1e-15)
    assert b.cost == pytest.approx(a.cost, rel=1e-10)  # the same NLP (Ipopt's tol 1e-12, 2 conditioning digits)
    with pytest.raises(ConfigError, match="sum to"):
        set_mesh(ocp, mesh * 1.01)
    with pytest.raises(ConfigError, match="N = 6"):
        set_mesh(ocp, mesh[:5] / mesh[:5].sum())


def test_interval_scale_gives_each_intervals_error_in_tolerance_units():
    res = lq(8).solve("ipopt", {"tol": 1e-12}, verify=False)
    exact = exact_local_error(res)
    assert exact[:, 0].min() > 1e-7  # RK4's error, far above CVODES' 1e-10 and expm's rounding
    tol_a = 1e-5  # a tolerance on state a only; b left out
    plain = check_result(res, lq_model(), np.ones(1), VerifyOptions())
    scaled = check_result(res, lq_model(), np.ones(1), VerifyOptions(), interval_scale=[tol_a, math.inf])
    # CVODES at rtol = atol = 1e-10: its error control is local, the error at an interval's end is up to ~50x
    # that (measured 2.1e-9 absolute here); 5e-9 absolute is 5e-4 in units of tol_a, against errors of 0.5-3
    np.testing.assert_allclose(scaled["verification"].interval_deviation, exact[:, 0] / tol_a, rtol=0,
                               atol=5e-9 / tol_a)
    # verified and max_state_deviation stay in the result's own scale (here 1): unchanged by interval_scale
    assert scaled["verified"] == plain["verified"]
    assert scaled["verification"].max_state_deviation == pytest.approx(plain["verification"].max_state_deviation,
                                                                       rel=1e-12)
    assert plain["verification"].max_state_deviation == pytest.approx(exact.max(), abs=5e-9)  # CVODES, as above
    with pytest.raises(ConfigError, match="interval_scale"):
        check_result(res, lq_model(), np.ones(1), VerifyOptions(), interval_scale=[1.0])
