"""Path constraints that depend on the control hold at each interval's end with that interval's control."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from singletrack.models.core import Model
from singletrack.ocp.ocp import OCP
from singletrack.ocp.transcription import TranscriptionOptions


def _integrator_model() -> Model:
    x, u = ca.SX.sym("x"), ca.SX.sym("u")
    return Model.from_casadi("integrator", x, u, u, state_names=["x"], control_names=["u"],
                             control_bounds=([-10.0], [10.0]))


@pytest.mark.parametrize("method", ["radau", "hermite-simpson", "multiple-shooting"])
def test_control_dependent_constraint_binds_at_the_interval_end(method):
    # x' = u, x(0) = 0, max x(1) s.t. x + u <= 1.  x grows, so on each interval (u_k constant) the constraint
    # binds at the interval's end: u_k = 1 - x_{k+1}.  Every scheme here integrates x' = u_k exactly, so
    # x_{k+1} = x_k + h u_k, hence x_{k+1} = (x_k + h) / (1 + h) and x(1) = 1 - (1 + h)^-N in closed form.
    N = 10
    ocp = OCP(_integrator_model(), N, t_final=1.0, transcription=TranscriptionOptions(method=method))
    ocp.fix_initial(x=0.0)
    ocp.add_path_constraint(lambda x, u, p: x[0] + u[0], -np.inf, 1.0, name="x_plus_u")
    ocp.set_mayer(lambda x0, xT, T: -xT[0])
    res = ocp.solve("ipopt", {"tol": 1e-12})
    assert res.success, res.message
    h = 1.0 / N
    # Ipopt at tol 1e-12 on a linear program in disguise: agreement to 1e-8
    assert res.x[-1, 0] == pytest.approx(1.0 - (1.0 + h) ** -N, abs=1e-8)
    ends = res.x[1:, 0] + res.u[:, 0]
    assert np.max(ends) <= 1.0 + 1e-8


def test_state_only_rows_are_not_repeated():
    # a state-only row at the interval end would duplicate the next node's row (LICQ); only u-rows are added
    N = 6
    ocp = OCP(_integrator_model(), N, t_final=1.0)
    ocp.add_path_constraint(lambda x, u, p: ca.vertcat(x[0], x[0] + u[0]), [-5.0, -5.0], [5.0, 5.0])
    pc = ocp._build()
    d = 3  # Radau degree: the node and d - 1 inner points per interval, plus the last node
    per_interval = 2 * d + 1  # both rows at the d points, the u-row again at the interval's end
    n_path = N * per_interval - 1 + 2  # the last interval holds its end already (both rows), not repeated
    n_gap_res = N * (1 + d)  # gap-closing and d collocation residuals per interval
    assert pc["nlp"]["g"].numel() == n_gap_res + n_path
