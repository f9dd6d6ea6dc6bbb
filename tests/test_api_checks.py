"""API input checks of issue 18: Model.rhs/outputs check_finite, contact loads, TOPP bounds and the SOCP status."""

from __future__ import annotations

import re

import casadi as ca
import numpy as np
import pytest

from singletrack.analysis.topp_report import named_path
from singletrack.errors import ConfigError, ModelError
from singletrack.models.contact.beam_spring import beam_network
from singletrack.models.contact.pressure import fourier_michell, normal_pressure, patch_radii
from singletrack.models.contact.tangential import solve_tangential
from singletrack.models.core import Model
from singletrack.ocp.topp import (
    MAX_STAGES,
    MU_MAX,
    V_MAX,
    TOPPProblem,
    motorcycle_limits,
    point_mass_constraints,
    solve_topp,
)
from singletrack.status import SolveStatus


def _model() -> Model:
    """xdot = (x1, 1/x0 + u): finite inputs with x0 = 0 give an infinite derivative."""
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    p = ca.SX.sym("p", 1)
    return Model.from_casadi("toy", x, u, ca.vertcat(x[1], p[0] / x[0] + u[0]), p=p,
                             state_names=["q", "qdot"], control_names=["force"], parameter_names=["k"],
                             p_default=[1.0], outputs={"inv": (1.0 / x[0], "1/m")})


# --------------------------------------------------------------------------- Model.rhs / outputs
def test_rhs_unchecked_returns_nan_silently():
    m = _model()
    assert np.isnan(m.rhs([np.nan, 0.0], [0.0])).any()  # the default stays the fast, unchecked path


@pytest.mark.parametrize("x, u, p, match", [
    ([np.nan, 0.0], [0.0], None, r"state 'q' = nan"),
    ([1.0, np.inf], [0.0], None, r"state 'qdot' = inf"),
    ([1.0, 0.0], [-np.inf], None, r"control 'force' = -inf"),
    ([1.0, 0.0], [0.0], [np.nan], r"parameter 'k' = nan"),
])
def test_rhs_check_finite_names_variable_and_value(x, u, p, match):
    with pytest.raises(ModelError, match=match):
        _model().rhs(x, u, p, check_finite=True)
    with pytest.raises(ModelError, match=match):
        _model().outputs(x, u, p, check_finite=True)


def test_rhs_check_finite_batched_names_sample():
    X = np.ones((5, 2))
    X[3, 1] = np.nan
    with pytest.raises(ModelError, match=r"state 'qdot' = nan \(sample 3\)"):
        _model().rhs(X, np.zeros((5, 1)), check_finite=True)


def test_rhs_check_finite_nonfinite_result_names_derivative():
    with pytest.raises(ModelError, match=r"derivative 'dqdot/dt' = inf"):
        _model().rhs([0.0, 1.0], [0.0], check_finite=True)
    with pytest.raises(ModelError, match=r"output 'inv' = inf"):
        _model().output("inv", [0.0, 1.0], [0.0], check_finite=True)


def test_rhs_check_finite_passes_finite_values_unchanged():
    m = _model()
    X, U = np.array([[1.0, 2.0], [4.0, -1.0]]), np.array([[0.5], [0.0]])
    np.testing.assert_array_equal(m.rhs(X, U, check_finite=True), m.rhs(X, U))
    np.testing.assert_array_equal(m.rhs(X, U, check_finite=True), [[2.0, 1.5], [-1.0, 0.25]])  # (x1, 1/x0 + u)
    assert m.outputs(X[0], U[0], check_finite=True)["inv"] == 1.0


def test_check_finite_method():
    m = _model()
    m.check_finite(x=[1.0, 2.0], u=[0.0])
    with pytest.raises(ModelError, match=r"toy: control 'force' = nan"):
        m.check_finite(u=[np.nan])


# --------------------------------------------------------------------------- contact inputs
def test_solve_tangential_negative_load_names_index_and_value():
    C = np.eye(3) * 1e-6
    with pytest.raises(ModelError, match=r"fz\[1\] = -2\.5 N; accepted: finite >= 0 \(1 of 3 entries bad\)"):
        solve_tangential(C, [1.0, -2.5, 3.0], 0.5, Q=[0.1, 0.0])
    with pytest.raises(ModelError, match=r"fz\[2\] = nan N"):
        solve_tangential(C, [1.0, 2.0, np.nan], 0.5, Q=[0.1, 0.0])


@pytest.fixture(scope="module")
def patch():
    Fz = 267.0
    Lx, Ly = patch_radii(69e3, Fz)
    return Lx, Ly, normal_pressure(Lx, Ly, Fz, fourier_michell(Lx, 0.128, h=0.0035))


@pytest.mark.parametrize("Fz", [-267.0, 0.0, np.nan, np.inf])
def test_beam_network_refuses_nonpositive_total_load(patch, Fz):
    Lx, Ly, pn = patch
    with pytest.raises(ConfigError, match=r"Fz = .* N; accepted: finite > 0"):
        beam_network(Lx, Ly, pn, Fz=Fz)


def test_beam_network_refuses_negative_pressure(patch):
    Lx, Ly, _ = patch
    with pytest.raises(ModelError, match=r"pressure\[0\] = -1\.0 Pa"):
        beam_network(Lx, Ly, lambda x, y: -np.ones_like(x), Fz=267.0)


def test_normal_pressure_refuses_negative_load(patch):
    Lx, Ly, _ = patch
    with pytest.raises(ConfigError, match=r"F_z = -267\.0 N"):
        normal_pressure(Lx, Ly, -267.0, fourier_michell(Lx, 0.128, h=0.0035))


# --------------------------------------------------------------------------- TOPP
@pytest.mark.parametrize("start, end", [(30.0, 0.0), (150.0, 0.0)])
def test_socp_infeasible_start_like_other_methods(start, end):
    problem = TOPPProblem(named_path("eight"), 200, point_mass_constraints(1.0), start, end)
    profs = {m: solve_topp(problem, m) for m in ("reachability", "toppra", "socp")}
    assert {p.status for p in profs.values()} == {SolveStatus.INFEASIBLE}
    assert {p.infeasible_index for p in profs.values()} == {0}


def test_socp_unbounded_status_is_checked_by_reachability():
    # Clarabel returns "unbounded" (a numerical dual certificate: the objective is >= 0) for an end speed
    # far above the maximum-velocity curve; the reachability analysis decides infeasibility instead.
    problem = TOPPProblem(named_path("general"), 1000, point_mass_constraints(1.0), 0.0, V_MAX)
    ref = solve_topp(problem, "reachability")
    prof = solve_topp(problem, "socp")
    assert ref.status is SolveStatus.INFEASIBLE
    assert prof.status is SolveStatus.INFEASIBLE and prof.infeasible_index == ref.infeasible_index


@pytest.mark.parametrize("mu", [MU_MAX * 1.01, 1e300])
def test_topp_mu_bounded(mu):
    with pytest.raises(ConfigError, match=rf"mu = {re.escape(repr(mu))} .*accepted: a peak friction coefficient <= {MU_MAX:g}"):
        point_mass_constraints(mu)


def test_topp_mu_scale_bounded_by_tire_peak():
    # Table 2.1's mu_x = 2.594: mu_scale 2 gives a peak of 5.19 > MU_MAX
    with pytest.raises(ConfigError, match=r"mu_scale = 2\.0 gives tire peaks mu_x = 5\.18"):
        motorcycle_limits(mu_scale=2.0, rho=1.0)
    assert motorcycle_limits(mu_scale=1.9, rho=1.0).mu_x == pytest.approx(1.9 * 2.594, rel=1e-3)


def test_topp_at_mu_max_has_physical_lap_time():
    prof = solve_topp(TOPPProblem(named_path("eight"), 200, point_mass_constraints(MU_MAX), 0.0, 0.0))
    assert prof.success and prof.lap_time > 1.0  # 0 s was the symptom of mu = 1e300


@pytest.mark.parametrize("name", ["start_speed", "end_speed"])
@pytest.mark.parametrize("v", [V_MAX * 1.001, 1e300])
def test_topp_speed_bounded(name, v):
    kw = {"start_speed": 0.0, "end_speed": 0.0, name: v}
    with pytest.raises(ConfigError, match=rf"{name} = {re.escape(repr(v))} m/s; accepted: \[0, 200\] m/s"):
        TOPPProblem(named_path("eight"), 50, point_mass_constraints(1.0), **kw)


def test_topp_grid_bounded():
    with pytest.raises(ConfigError, match=rf"accepted: integer in \[2, {MAX_STAGES}\]"):
        TOPPProblem(named_path("eight"), 99999999999, point_mass_constraints(1.0))
