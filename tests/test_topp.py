"""Time-optimal path parameterization (singletrack.ocp.topp): references, properties, failures."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from singletrack.errors import ConfigError
from singletrack.models.params import load_params
from singletrack.ocp import paths
from singletrack.ocp.topp import PolygonOptions, TOPPProblem, solve_topp
from singletrack.ocp.topp.constraints import (
    FrictionEllipse,
    FrictionPolygon,
    G,
    LeanLimit,
    LongitudinalLimits,
    PowerLimit,
    SpeedLimit,
    motorcycle_limits,
    point_mass_constraints,
)
from singletrack.status import SolveStatus as TOPPStatus


@pytest.fixture(scope="module")
def eight():
    return paths.eight_2_66().path()


@pytest.fixture(scope="module")
def moto():
    # rho = 1: the point-mass roll balance of (2.54); the model-measured rho is tested separately
    return motorcycle_limits(rho=1.0)


def _rel(x, y):
    return abs(x - y) / abs(y)


def test_reachability_matches_socp_on_eight_2_66(eight):
    pr = TOPPProblem(eight, 1000, point_mass_constraints(1.0))
    ours = solve_topp(pr, "reachability")
    ref = solve_topp(pr, "socp")
    assert ours.success and ref.success
    # acceptance of issue 8 (the measured gap is ~1e-6: the greedy stalls one stage at each MVC apex)
    assert _rel(ours.lap_time, ref.lap_time) < 1e-4
    # speeds agree pointwise to the same order (1e-2 m/s is 1e-3 of the ~20 m/s speeds)
    assert np.max(np.abs(ours.v - ref.v)) < 1e-2


@pytest.mark.parametrize("kind", ["circumscribed", "inscribed"])
def test_toppra_matches_reachability_with_the_same_polygon(eight, kind):
    pr = TOPPProblem(eight, 1000, (FrictionPolygon(G, G, 16, kind),))
    ours = solve_topp(pr, "reachability")
    peer = solve_topp(pr, "toppra")
    assert ours.success and peer.success
    # acceptance: same discretization, same LP per stage; toppra's seidel LP is exact to ~1e-10
    assert _rel(ours.lap_time, peer.lap_time) < 1e-6
    # the adapter's ellipse -> K-gon replacement is the same polygon
    pe = solve_topp(TOPPProblem(eight, 1000, point_mass_constraints(1.0)), "toppra", polygon=PolygonOptions(16, kind))
    assert _rel(pe.lap_time, peer.lap_time) < 1e-12  # identical input data, deterministic solver


def test_polygons_bracket_the_exact_ellipse(eight):
    pr = TOPPProblem(eight, 400, point_mass_constraints(1.0))
    exact = solve_topp(pr).lap_time
    outer = solve_topp(pr, "toppra", polygon=PolygonOptions(16, "circumscribed")).lap_time
    inner = solve_topp(pr, "toppra", polygon=PolygonOptions(16, "inscribed")).lap_time
    # a larger feasible set is faster; the 16-gon radii differ by 1/cos(pi/16) = 1.0196
    assert outer < exact < inner
    assert inner / outer < 1.0 / math.cos(math.pi / 16) ** 0.5 + 1e-9  # lap time scales as (friction)^-1/2


@pytest.mark.parametrize("method", ["reachability", "socp"])
def test_no_constraint_violated_at_grid_points(eight, moto, method):
    cons = moto.constraints + (SpeedLimit(lambda s: 18.0 + 3.0 * np.sin(s / 20.0)),)
    pr = TOPPProblem(eight, 600, cons)
    r = solve_topp(pr, method)
    assert r.success
    # reachability: closed-form roots, violations are roundoff (1e-12); socp: Clarabel tolerance 1e-10 scaled (1e-7)
    tol = 1e-12 if method == "reachability" else 1e-7
    assert np.all(r.residual < tol), dict(zip(r.constraint_names, r.residual))
    binds = dict(zip(r.constraint_names, r.active.any(axis=1)))
    assert binds["tire_ellipse"] and binds["load_transfer"] and binds["speed"]  # all bind somewhere on this path
    assert r.b[0] == 0.0 and r.b[-1] == 0.0  # rest to rest, exactly
    # the recurrence b_{i+1} = b_i + 2 ds a_i holds (1e-9 relative: socp's equality tolerance)
    d = np.diff(pr.s)
    assert np.allclose(r.b[1:], r.b[:-1] + 2 * d * r.a[:-1], rtol=0, atol=1e-9 * r.b.max())


def test_power_limit_residual_and_activity(eight, moto):
    cons = moto.constraints + (PowerLimit(15e3, moto.mass, moto.drag),)
    r = solve_topp(TOPPProblem(eight, 600, cons))
    assert r.success and np.all(r.residual < 1e-12)  # roundoff only
    j = r.constraint_names.index("power")
    assert r.active[j].any()
    # m (a + c b) v <= P where active, to roundoff (checked directly, not through the residual code)
    p = moto.mass * (r.a + moto.drag * r.b) * r.v
    assert p[:-1].max() <= 15e3 * (1 + 1e-9)


_TIGHTEN = {
    "mu": lambda k, m: (FrictionEllipse(k * m.a_x_traction, k * m.a_y_max, k * m.a_x_braking, m.drag, "tire_ellipse"),
                        LongitudinalLimits(m.a_wheelie, m.a_stoppie, name="load_transfer"),
                        LeanLimit(m.phi_max, m.g, m.rho)),
    "wheelie": lambda k, m: m.constraints[:1] + (LongitudinalLimits(k * m.a_wheelie, m.a_stoppie,
                                                                    name="load_transfer"),) + m.constraints[2:],
    "stoppie": lambda k, m: m.constraints[:1] + (LongitudinalLimits(m.a_wheelie, k * m.a_stoppie,
                                                                    name="load_transfer"),) + m.constraints[2:],
    "lean": lambda k, m: m.constraints[:2] + (LeanLimit(math.atan(k * math.tan(m.phi_max)), m.g, m.rho),),
    "speed": lambda k, m: m.constraints + (SpeedLimit(20.0 * k),),
    "power": lambda k, m: m.constraints + (PowerLimit(20e3 * k, m.mass, m.drag),),
}


@settings(max_examples=12, deadline=None)
@given(which=st.sampled_from(sorted(_TIGHTEN)), k1=st.floats(0.5, 1.0), k2=st.floats(0.5, 1.0))
def test_lap_time_monotone_under_tightening(eight, moto, which, k1, k2):
    lo, hi = sorted((k1, k2))
    t_tight = solve_topp(TOPPProblem(eight, 300, _TIGHTEN[which](lo, moto))).lap_time
    t_loose = solve_topp(TOPPProblem(eight, 300, _TIGHTEN[which](hi, moto))).lap_time
    assert t_tight >= t_loose * (1 - 1e-12)  # a smaller feasible set cannot be faster (roundoff margin)


@pytest.mark.parametrize("radius,mu,ay_ratio", [(20.0, 1.0, 1.0), (55.0, 0.7, 1.0), (30.0, 1.2, 0.6)])
def test_circle_gives_analytic_speed(radius, mu, ay_ratio):
    path = paths.CirclePath(radius)
    cons = (FrictionEllipse(mu * G, ay_ratio * mu * G),)
    r = solve_topp(TOPPProblem(path, 200, cons, periodic=True))
    v = math.sqrt(ay_ratio * mu * G * radius)  # steady cornering: kappa v^2 = a_y_max
    assert r.success
    assert np.allclose(r.v, v, rtol=1e-12, atol=0)  # exact: the cap 1/r is hit in closed form
    assert _rel(r.lap_time, 2 * math.pi * radius / v) < 1e-12


def test_circle_periodic_socp_agrees():
    path = paths.CirclePath(25.0)
    r = solve_topp(TOPPProblem(path, 100, point_mass_constraints(1.0), periodic=True), "socp")
    assert r.success and _rel(r.lap_time, 2 * math.pi * 25.0 / math.sqrt(G * 25.0)) < 1e-6  # interior-point accuracy


def test_flying_lap_reachability_matches_socp(eight):
    pr = TOPPProblem(eight, 500, point_mass_constraints(1.0), periodic=True)
    ours, ref = solve_topp(pr), solve_topp(pr, "socp")
    assert ours.success and ref.success and ours.v[0] == ours.v[-1]
    assert _rel(ours.lap_time, ref.lap_time) < 1e-4  # same acceptance as rest to rest


def _max_braking_first_violation(path, s, mu, v0):
    """Independent re-implementation: explicit max braking on the friction circle until v exceeds sqrt(mu g/|kappa|)."""
    kappa = np.abs(path.curvature(s))
    b = v0 * v0
    for i in range(len(s)):
        cap = mu * G / kappa[i] if kappa[i] > 0 else np.inf
        if b > cap * (1 + 1e-9):
            return i
        if i + 1 < len(s):
            b = max(b - 2 * (s[i + 1] - s[i]) * mu * G * math.sqrt(max(0.0, 1 - (b / cap) ** 2)), 0.0)
    return len(s) - 1


@pytest.mark.parametrize("v0", [23.0, 30.0])
def test_infeasible_start_speed_reports_first_grid_point(eight, v0):
    pr = TOPPProblem(eight, 500, point_mass_constraints(1.0), start_speed=v0)
    expected = _max_braking_first_violation(eight, pr.s, 1.0, v0)
    for method in ("reachability", "socp", "toppra"):
        r = solve_topp(pr, method)
        assert r.status is TOPPStatus.INFEASIBLE, method
        assert r.infeasible_index == expected, method
    if v0 == 23.0:
        assert expected > 0  # below the MVC at s = 0, lost later: the index is not trivially 0


def test_unreachable_end_speed_is_infeasible_at_the_end():
    line = paths.ClothoidSplinePath([paths.Straight(100.0)], transition_length=1.0)
    pr = TOPPProblem(line, 200, (FrictionEllipse(5.0, 5.0),), end_speed=40.0)
    r = solve_topp(pr)
    # sqrt(2 a L) = sqrt(1000) = 31.6 m/s < 40 m/s
    assert r.status is TOPPStatus.INFEASIBLE and r.infeasible_index == 200
    ok = solve_topp(TOPPProblem(line, 200, (FrictionEllipse(5.0, 5.0),), end_speed=30.0))
    assert ok.success and abs(ok.v[-1] - 30.0) < 1e-9
    # straight line, constant a: v = sqrt(2 a s) accelerating, then braking to 30: analytic lap time
    s_x = (30.0**2 + 2 * 5.0 * 100.0) / (4 * 5.0)  # switching point: sqrt(10 s) = sqrt(900 + 10 (100 - s))
    v_x = math.sqrt(2 * 5.0 * s_x)
    t = v_x / 5.0 + (v_x - 30.0) / 5.0
    assert _rel(ok.lap_time, t) < 1e-9  # piecewise-constant a is exact on a line


def test_profile_is_a_speed_profile(eight):
    r = solve_topp(TOPPProblem(eight, 300, point_mass_constraints(1.0)))
    assert isinstance(r, paths.SpeedProfile)
    assert np.allclose(r.speed(r.s), r.v, rtol=1e-12, atol=1e-12)
    mid = 0.5 * (r.s[10] + r.s[11])
    assert abs(r.speed(mid) ** 2 - (r.b[10] + 2 * r.a[10] * (mid - r.s[10]))) < 1e-9  # b linear in s per stage


def test_bad_input_raises_config_error(eight):
    line = paths.ClothoidSplinePath([paths.Straight(50.0)], transition_length=1.0)
    with pytest.raises(ConfigError):
        TOPPProblem(line, 100, point_mass_constraints(1.0), periodic=True)
    with pytest.raises(ConfigError):
        solve_topp(TOPPProblem(eight, 100, point_mass_constraints(1.0)), "magic")
    with pytest.raises(ConfigError):
        solve_topp(TOPPProblem(eight, 100, (PowerLimit(1e4, 200.0), FrictionEllipse(5.0, 5.0))), "socp")
    with pytest.raises(ConfigError):
        TOPPProblem(eight, 100, point_mass_constraints(1.0), start_speed=-1.0)
    with pytest.raises(ConfigError):
        FrictionPolygon(5.0, 5.0, sides=7)
    with pytest.raises(ConfigError):
        TOPPProblem(eight, 100, (FrictionEllipse(-1.0, 5.0),))


def test_motorcycle_limits_from_table_2_1():
    p = load_params("motorcycle")
    lim = motorcycle_limits(rho=1.0)
    # (2.31): front load vanishes at the wheelie limit, rear load at the stoppie limit
    assert abs(p.m * p.g * p.l_b / p.l - p.h_b * p.m * lim.a_wheelie / p.l) < 1e-9
    assert abs(p.m * p.g * (p.l - p.l_b) / p.l + p.h_b * p.m * lim.a_stoppie / p.l) < 1e-9
    # peak of the scaled piecewise law (2.28) at the nominal load: F = k x_m
    assert abs(lim.mu_x * p.F_z_nominal - 41504.0 * 0.1) < 1e-6
    assert abs(lim.mu_y * p.F_z_nominal - 23968.0 * math.tan(math.radians(6.0))) < 1e-6
    # rear-only traction: l < mu_x h_b, so the rear never saturates before the wheelie
    assert lim.a_x_traction >= lim.a_wheelie


def test_steady_turn_ratio_from_the_model():
    lim = motorcycle_limits()
    # the rigid frame and tire terms of the derived model change tan(phi) g / a_y by a few percent at most
    assert 0.95 < lim.rho < 1.05
    assert abs(math.tan(lim.phi_max) - lim.rho * lim.mu_y) < 1e-12


def test_topp_cli_writes_profile_figures_and_result(tmp_path):
    import argparse
    import json

    from singletrack.analysis.io import load_dataset
    from singletrack.cli.topp import add_arguments as add_topp_arguments
    from singletrack.cli.topp import run as topp_cli

    parser = add_topp_arguments(argparse.ArgumentParser())
    args = parser.parse_args(["--path", "agile-eight", "--grid", "200", "--out", str(tmp_path)])
    assert topp_cli(args) == 0
    res = json.loads((tmp_path / "result.json").read_text())
    assert {"lap_time_s", "method", "grid", "solve_time_s", "status"} <= set(res)
    assert res["status"] == "optimal" and res["grid"] == 200 and res["method"] == "reachability"
    ds = load_dataset(tmp_path / "profile.nc")
    assert abs(float(ds["t"][-1]) - res["lap_time_s"]) < 1e-12  # the file holds the reported profile
    assert all((tmp_path / f).stat().st_size > 0 for f in ("speed.png", "gg.png", "active.png"))
    bad = parser.parse_args(["--path", "eight", "--grid", "200", "--start-speed", "30", "--out", str(tmp_path / "x")])
    assert topp_cli(bad) == 1  # infeasible: reported, not raised
    assert json.loads((tmp_path / "x" / "result.json").read_text())["infeasible_index"] == 0


def test_asymmetric_polygon_brackets_its_ellipse(eight):
    # braking semi-axis larger than traction (Remark 2.3: braking on both wheels, traction on the rear)
    ell = FrictionEllipse(4.0, 9.0, 8.0)
    exact = solve_topp(TOPPProblem(eight, 400, (ell,))).lap_time
    outer = solve_topp(TOPPProblem(eight, 400, (ell.polygon(16, "circumscribed"),))).lap_time
    inner = solve_topp(TOPPProblem(eight, 400, (ell.polygon(16, "inscribed"),))).lap_time
    assert outer < exact < inner  # outer set contains the ellipse, which contains the inner set
    r = solve_topp(TOPPProblem(eight, 400, (ell,)), "toppra", polygon=PolygonOptions(16, "circumscribed"))
    assert _rel(r.lap_time, outer) < 1e-6  # toppra on the same polygon (seidel LP accuracy)


def test_flying_lap_profile_drives_a_path_trajectory(eight):
    r = solve_topp(TOPPProblem(eight, 300, point_mass_constraints(1.0), periodic=True))
    tr = paths.PathTrajectory(eight, r)
    # PathTrajectory integrates dt = ds / v(s) by Gauss-Legendre on its own panels: an independent lap time
    assert _rel(tr.period, r.lap_time) < 1e-12
