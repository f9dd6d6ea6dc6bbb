"""Maneuver OCPs of the Ch.2 motorcycle: formulation checks (fast) and full solves (slow, bench/ocp.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.models.ch2_motorcycle import motorcycle
from singletrack.ocp.maneuvers import (
    ManeuverOptions,
    augmented_model,
    build_maneuver,
    maneuver_curve,
    maneuver_model,
    run_maneuver,
)
from singletrack.status import SolveStatus as Status


@pytest.fixture(scope="module")
def agile():
    """The time formulation (tau a state, foot-point equality e_t = 0 as the first path constraint)."""
    return build_maneuver("agile-eight-laptime", ManeuverOptions(N=8, formulation="time"))


@pytest.fixture(scope="module")
def agile_spatial():
    return build_maneuver("agile-eight-laptime", ManeuverOptions(N=8))


def test_augmented_model_keeps_dynamics_and_adds_tau():
    base = motorcycle(tire="smooth")
    md = augmented_model(base)
    x = np.array([1.0, 2.0, 0.3, 0.2, 0.1, 8.0, 0.05, 0.04])
    u = np.array([0.1, 0.01, -0.02])
    xa, ua = np.append(x, 3.0), np.append(u, 0.7)
    # the same CasADi expressions evaluated twice: agreement to rounding
    np.testing.assert_allclose(md.rhs(xa, ua)[:8], base.rhs(x, u), rtol=1e-12, atol=1e-12)
    assert md.rhs(xa, ua)[8] == pytest.approx(0.7, abs=1e-15)
    assert md.output("F_fz", xa, ua) == pytest.approx(base.output("F_fz", x, u), rel=1e-12)


def test_kinematic_guess_lies_on_the_curve(agile):
    ocp, md, guess = agile
    curve = maneuver_curve("agile-eight-laptime")
    # the guess's positions are the curve's own points: every path constraint's geometric part is zero
    (f_geo, lo, hi) = (ocp._path[0].fun, ocp._path[0].lower, ocp._path[0].upper)
    for k in range(0, guess.t.size, 37):
        val = np.array(f_geo(guess.x[k], guess.u[k], md.p_default)).ravel()
        # tau(s) of the parametric path is a Newton solution (1e-12) of the arc-length table (~1e-10 m)
        np.testing.assert_allclose(val, 0.0, atol=1e-6)
    assert guess.t_final == pytest.approx(curve.length / guess.x[0, md.x.index("v_rx")], rel=1e-12)
    # the "8" turns 0 in total (paths.py): psi is periodic, as the OCP's boundary conditions require
    assert guess.x[-1, md.x.index("psi")] == pytest.approx(guess.x[0, md.x.index("psi")], abs=1e-9)


def test_steady_turn_roll_sign_matches_the_model():
    # the guess uses phi_b = atan(v^2 kappa / g) with positive kappa a right turn; the model's steady turn agrees
    from singletrack.models.ch2_motorcycle import steady_turn

    m = motorcycle(tire="smooth")
    st = steady_turn(m, 6.0, 0.1)
    kappa = 0.1 / float(m.info.params.l)
    assert math.copysign(1.0, st.phi_b) == math.copysign(1.0, math.atan(36.0 * kappa / 9.81))
    # and its magnitude within 10 % (the point-mass formula ignores the CoM height's and tire's effects)
    assert st.phi_b == pytest.approx(math.atan(36.0 * kappa / 9.81), rel=0.1)


def test_load_loop_margin_matches_the_longitudinal_loop_in_closed_form():
    # Upright (phi_b = 0), straight (sigma = 0), no side slip: only the longitudinal row of the loop couples,
    # F_x = -(F_z / F_nom) f(lambda) and F_fz = F_static - (h_b / l) m a_Bx, so
    # det(M + J_F G) / det(M) = 1 - (h_b / l) (f(lambda_fs) - f(lambda_rs)) / F_nom   (eq. 2.31).
    from singletrack.models import tires
    from singletrack.ocp.contact_limits import load_loop_margin_function

    base = motorcycle(tire="smooth")
    D = load_loop_margin_function(base)
    P = dict(zip(base.parameter_names, base.p_default))
    x = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0])
    for lam_f, lam_r in ((0.0, 0.0), (0.03, 0.0), (0.0, -0.05), (0.02, -0.04)):
        f = [tires.smooth_piecewise_linear_force(lam, P["k_lambda"], P["lambda_sm"], P["lambda_max"], P["alpha_x"],
                                                  1000.0) for lam in (lam_f, lam_r)]
        expected = 1.0 - P["h_b"] / P["l"] * (f[0] - f[1]) / P["F_z_nominal"]
        got = float(D(x, np.array([0.0, lam_f, lam_r]), np.asarray(base.p_default)))
        # the same closed form evaluated two ways: agreement to rounding of a 3x3 determinant
        assert got == pytest.approx(expected, abs=1e-9)
    # front braking against rear traction near the peaks drives the loop through its singularity (D < 0)
    assert float(D(x, np.array([0.0, 0.06, -0.06]), np.asarray(base.p_default))) < 0


def test_options_validation():
    with pytest.raises(ConfigError):
        ManeuverOptions(corridor=0.0)
    with pytest.raises(ConfigError):
        ManeuverOptions(transcription="euler")
    with pytest.raises(ConfigError):
        run_maneuver("agile-eight-laptime", nonsense=1)
    with pytest.raises(ConfigError):
        run_maneuver("no-such-maneuver")


@pytest.mark.parametrize("formulation", ["time", "spatial"])
def test_stage_layout_counts(formulation):
    ocp, md, guess = build_maneuver("agile-eight-laptime", ManeuverOptions(N=8, formulation=formulation))
    pc = ocp._build()
    n_w = pc["nlp"]["x"].numel()
    n_g = pc["nlp"]["g"].numel()
    # stage-wise layout: sum of stage state and control sizes is the NLP size; gaps + per-stage constraints = g
    assert n_w == sum(pc["nx"]) + sum(pc["nu"])
    assert n_g == sum(pc["nx"][1:]) + sum(pc["ng"])


def test_spatial_guess_is_the_kinematic_lap_in_curvilinear_coordinates(agile, agile_spatial):
    _, md, guess = agile
    ocp, sm, sg = agile_spatial
    zi = sm.x.index
    # the kinematic lap lies on the curve with the curve's heading: e_n = 0 (the foot point is tau itself, the
    # arc-length table's Newton solution ~1e-10 m) and e_psi = 0 (headings of the same tangent, rounding)
    np.testing.assert_allclose(sg.x[:, zi("e_n")], 0.0, atol=1e-6)
    np.testing.assert_allclose(sg.x[:, zi("e_psi")], 0.0, atol=1e-6)
    # independent variable tau, state t: the time-domain guess's own samples, reordered
    np.testing.assert_allclose(sg.t, guess.x[:, md.x.index("tau")], rtol=0, atol=1e-15)
    np.testing.assert_allclose(sg.x[:, zi("t")], guess.t - guess.t[0], rtol=0, atol=1e-15)
    assert sg.t_final == pytest.approx(8.0, abs=1e-12)  # the period of (2.67)


def test_lap_tire_constraints_bound_the_coupled_laws_stable_range(agile_spatial):
    # the lateral rows are lambda_eq / lambda_gm(lambda_s) with (2.62)'s lambda_gm = (a_3 |lambda_s| + 1) lambda_gm0
    from singletrack.ocp.contact_limits import tire_and_steer_rows

    base = motorcycle(tire="coupled_smooth")
    rows, lo, hi = tire_and_steer_rows(base, ManeuverOptions())
    x = np.array([0.0, 0.0, 0.0, 0.3, 0.0, 8.0, 0.2, 0.05])
    u = np.array([0.0, 0.02, -0.04])
    o = base.outputs(x[None, :], u[None, :], base.p_default)
    P = dict(zip(base.parameter_names, base.p_default))
    import casadi as ca

    oc = {k: ca.DM(float(np.ravel(v)[0])) for k, v in o.items()}
    got = np.array(ca.evalf(rows(oc, ca.DM(x), ca.DM(u), ca.DM(base.p_default)))).ravel()
    peak = lambda ls: (P["a_3"] * abs(ls) + 1) * P["lambda_gm0"]  # noqa: E731
    # smooth |.| (sharpness 1000) differs from |.| by < log(2)/1000 at these slips: relative error < 1e-3 / 0.3
    assert got[3] == pytest.approx(float(np.ravel(o["lambda_feq"])[0]) / peak(0.02), rel=3e-3)
    assert got[4] == pytest.approx(float(np.ravel(o["lambda_req"])[0]) / peak(-0.04), rel=3e-3)
    assert (lo[3], hi[3]) == (-ManeuverOptions().slip_margin, ManeuverOptions().slip_margin)
    # the longitudinal stable range is the coupled law's lambda_sm0 (2.61), as control bounds
    ocp, sm, _ = agile_spatial
    iu = sm.u.index
    assert ocp.u_hi[iu("lambda_fs")] == pytest.approx(0.9 * P["lambda_sm0"], rel=1e-12)
    assert ocp.u_lo[iu("lambda_fs")] == 0.0  # rear-only traction (Remark 2.3): the front only brakes


@pytest.fixture(scope="module")
def agile_optimum():
    """Default agile-eight-laptime (spatial, N = 40 from the kinematic guess, refined until verified)."""
    return run_maneuver("agile-eight-laptime")


@pytest.fixture(scope="module")
def agile_nmpc_lap():
    """One lap of the path-following NMPC on the coupled-tire plant (the feedback baseline on (2.67), ~10-60 s)."""
    from singletrack.analysis.maneuver_report import nmpc_lap

    lap = nmpc_lap("agile-eight-laptime")
    assert lap.termination == "laps done" and lap.lap_time_s is not None
    return lap


@pytest.mark.slow
def test_agile_eight_laptime_solves_and_verifies(agile_optimum):
    res = agile_optimum
    assert res.status in (Status.SOLVED, Status.ACCEPTABLE), res.message
    md = maneuver_model("agile-eight-laptime")
    v = res.verify(md)  # CVODES in time, on the Cartesian model: independent of the spatial transcription
    assert max(v.max_state_deviation_by_name["X"], v.max_state_deviation_by_name["Y"]) < 0.01  # 1 cm (issue)
    assert math.degrees(v.max_state_deviation_by_name["phi_b"]) < 0.5  # 0.5 deg (issue)
    # the refinement history ends with the mesh it returns, and records why it stopped
    hist = res.stats["mesh_history"]
    assert hist[-1]["N"] == res.N and hist[-1]["verify_position_m"] < 0.01
    # every node's load-transfer loop stays on the physical side of its singularity (the margin constraint)
    from singletrack.ocp.maneuvers import SPATIAL_HEADING_ERROR_MAX, build_maneuver, load_loop_margin_function
    from singletrack.ocp.spatial import from_cartesian

    D = load_loop_margin_function(motorcycle(tire="coupled_smooth"))
    d_min = min(float(D(res.x[k, :8], res.u[k, :3], res.p)) for k in range(res.N))
    assert d_min >= ManeuverOptions().load_loop_margin - 1e-6  # Ipopt's constraint tolerance (1e-8) with slack
    # the heading-error bound of the curvilinear map is a validity bound, not active at the optimum
    sm = build_maneuver("agile-eight-laptime", ManeuverOptions(N=8))[1]
    z = from_cartesian(sm, res.x[:, :8], res.state("tau"), res.t)
    assert np.max(np.abs(z[:, sm.x.index("e_psi")])) < SPATIAL_HEADING_ERROR_MAX - 0.2
    # a flying lap: the motorcycle states repeat (the periodic conditions, to Ipopt's tolerance)
    for n in ("phi_b", "dphi_b", "v_rx", "v_ry", "sigma"):
        assert res.state(n)[-1] == pytest.approx(res.state(n)[0], abs=1e-6)


@pytest.mark.slow
def test_agile_eight_optimum_is_not_slower_than_the_nmpc_lap(agile_optimum, agile_nmpc_lap):
    # the issue: an optimum slower than a feedback controller on the same curve means a bug.  The NMPC's plant has
    # the coupled law (2.61)-(2.62), the OCP its smooth form; the NMPC lap is not flying (it starts at speed on
    # the reference's steady turn), a weaker condition than periodicity only for the OCP.
    assert agile_optimum.t_final <= agile_nmpc_lap.lap_time_s


@pytest.mark.slow
def test_eight_laptime_beats_the_velocity_field_baseline():
    res = run_maneuver("eight-laptime")
    assert res.status in (Status.SOLVED, Status.ACCEPTABLE), res.message
    hist = res.stats["mesh_history"][-1]
    assert hist["verify_position_m"] < 0.01 and hist["verify_roll_deg"] < 0.5  # the criteria
    # the velocity-field baseline on the same curve (simulated here, ~20 s; 40.06 s in
    # bench/results/ch2_scenarios.json): an optimum slower than a feedback controller would be a bug (issue)
    from singletrack.analysis.maneuver_report import baseline_lap

    base = baseline_lap("eight-laptime")
    assert base["termination"] == "completed" and base["lap_time_s"] is not None
    assert res.t_final <= base["lap_time_s"]


@pytest.mark.slow
def test_narrow_corridor_is_infeasible():
    res = run_maneuver("agile-eight-laptime", N=40, corridor=0.05, steer_max_deg=2.0)
    # the tightest turn (R = 3.1 m) needs tan(phi_g) ~ l/R = 0.44 (24 deg): a 2-deg steer limit cannot make it
    assert res.status is Status.INFEASIBLE, res.message
    # a readable message that names the limits, not only the solver's code
    assert "corridor of +-0.05 m" in res.message and "2 deg" in res.message


def test_report_files_and_keys(tmp_path):
    from singletrack.analysis.io import load_json
    from singletrack.analysis.maneuver_report import write_report

    opts = dict(N=6, max_iter=2)
    res = run_maneuver("agile-eight-laptime", **opts)
    write_report("agile-eight-laptime", res, maneuver_model("agile-eight-laptime", ManeuverOptions(**opts)),
                 tmp_path, ManeuverOptions(**opts))
    # two iterations cannot converge: the failure is a status, and the report is still written
    assert res.status is Status.MAX_ITERATIONS
    summary = load_json(tmp_path / "result.json")
    for key in ("status", "final_time_s", "lap_time_s", "baseline_time_s", "verify_max_position_error_m",
                "verify_max_roll_error_deg", "solve_time_s", "wall_time_s", "iterations", "mesh_intervals",
                "solver", "cost", "max_verify_deviation"):
        assert key in summary
    assert summary["status"] == "max_iterations" and summary["mesh_intervals"] == 6
    assert (tmp_path / "solution.nc").exists() and (tmp_path / "path.png").exists()


def _synthetic_lap(md, ref, dt=0.02):
    """A trajectory exactly on the curve with a known, non-uniform tau(t), and smooth other states."""
    import xarray as xr

    period = float(ref.period)
    t = np.arange(0.0, 9.0 + dt / 2, dt)
    tau = -0.1 + 0.95 * t + 0.05 * np.sin(t)  # tau' = 0.95 + 0.05 cos t > 0; crosses 0 and 8 inside
    dtau = 0.95 + 0.05 * np.cos(t)
    pos = np.asarray(ref.evaluate(tau, 0), float)[0]
    data = {}
    for i, n in enumerate(md.state_names[:-1]):
        data[n] = ("time", 0.1 * (i + 1) * np.sin(0.7 * t + i))
    data["X"], data["Y"] = ("time", pos[:, 0]), ("time", pos[:, 1])
    for i, n in enumerate(md.control_names[:-1]):
        data[n] = ("time", 0.01 * (i + 1) * np.cos(1.3 * t + i))
    ds = xr.Dataset(data, coords={"time": t, "control_time": t[:-1]})
    assert tau[0] < 0 < period < tau[-2]
    return ds, t, tau, dtau


def test_trajectory_guess_maps_the_simulated_states_onto_the_ocp(agile):
    from singletrack.analysis.maneuver_report import trajectory_guess
    from singletrack.analysis.scenarios import scenario_reference

    ocp, md, _ = agile
    ref = scenario_reference("agile-eight")
    ds, t, tau, dtau = _synthetic_lap(md, ref)
    g = trajectory_guess(ds, md, ref)
    ix = md.x.index
    # the lap's cut times: where the known tau(t) passes 0 and the period (root finding on the closed form)
    from scipy.optimize import brentq

    f = lambda s, c: -0.1 + 0.95 * s + 0.05 * np.sin(s) - c  # noqa: E731
    t_a, t_b = brentq(f, 0.0, 1.0, args=(0.0,), xtol=1e-14), brentq(f, 7.0, 9.0, args=(8.0,), xtol=1e-14)
    # the cuts interpolate tau linearly between 20 ms samples: error <= dt^2 max|tau''| / 8 / min tau' ~ 3e-6 s
    assert g.t_final == pytest.approx(t_b - t_a, abs=1e-5)
    assert g.x[0, ix("tau")] == 0.0 and g.x[-1, ix("tau")] == pytest.approx(float(ref.period), abs=1e-15)
    # inner samples: the projection recovers the known tau (Newton to ~1e-10 on an exact curve point)
    inner = slice(1, -1)
    t_abs = g.t[inner] + t_a  # guess times are from the first cut
    np.testing.assert_allclose(np.interp(t_abs, t, tau), g.x[inner, ix("tau")], atol=1e-5)  # cut-time error x tau'
    k = np.searchsorted(t, t_abs - 1e-9)  # the inner samples are simulation samples
    np.testing.assert_allclose(g.x[inner, ix("tau")], tau[k], atol=1e-8)
    for n in md.state_names[:-1]:
        np.testing.assert_allclose(g.x[inner, ix(n)], ds[n].values[k], rtol=0, atol=1e-12)  # copied, not computed
    for n in md.control_names[:-1]:
        np.testing.assert_allclose(g.u[inner, md.u.index(n)], ds[n].values[k], rtol=0, atol=1e-12)
    # nu = dtau/dt by central differences: error dt^2 max|tau'''| / 6 ~ 4e-6, ends one-sided dt max|tau''| / 2 ~ 5e-4
    np.testing.assert_allclose(g.u[2:-2, md.u.index("nu")], dtau[k][1:-1], atol=1e-5)
    # at the OCP's mesh nodes the guess is the simulated trajectory interpolated at those times
    frac = np.linspace(0.0, 1.0, 41)
    xs, _ = g.at(frac)
    for n in ("X", "Y", "phi_b", "v_rx"):
        # linear interpolation of the same samples; the first and last intervals end at the interpolated cuts
        np.testing.assert_allclose(xs[1:-1, ix(n)], np.interp(t_a + frac[1:-1] * g.t_final, t, ds[n].values),
                                   atol=1e-4)
    # every guess point lies on the curve at its tau: the OCP's e_t = 0 (and e_n = 0) hold
    f_geo = ocp._path[0].fun
    for j in range(1, g.t.size - 1, 23):
        np.testing.assert_allclose(np.array(f_geo(g.x[j], g.u[j], md.p_default)).ravel(), 0.0, atol=1e-7)


def test_trajectory_guess_rejects_a_partial_lap(agile):
    from singletrack.analysis.maneuver_report import trajectory_guess
    from singletrack.analysis.scenarios import scenario_reference

    _, md, _ = agile
    ref = scenario_reference("agile-eight")
    ds, t, _, _ = _synthetic_lap(md, ref)
    with pytest.raises(ConfigError, match="covers tau"):
        trajectory_guess(ds.isel(time=slice(0, 200), control_time=slice(0, 199)), md, ref)


def test_maneuver_cli_accepts_the_nmpc_guess():
    import argparse

    from singletrack.analysis.maneuver_report import GUESSES
    from singletrack.cli.maneuver import add_arguments as add_maneuver_arguments

    ap = argparse.ArgumentParser()
    add_maneuver_arguments(ap)
    a = ap.parse_args(["agile-eight-laptime", "--guess", "nmpc", "--nmpc-slip-max", "0.03", "--guess-noise", "none"])
    assert (a.guess, a.nmpc_slip_max, a.guess_noise) == ("nmpc", 0.03, "none")
    assert ap.parse_args(["lane-change"]).guess == ManeuverOptions.guess and set(GUESSES) >= {"kinematic", "topp"}


@pytest.mark.slow
def test_agile_eight_from_the_nmpc_lap_is_not_slower_than_the_nmpc(agile_nmpc_lap):
    from singletrack.analysis.maneuver_report import trajectory_guess
    from singletrack.analysis.scenarios import scenario_reference
    from singletrack.ocp.maneuvers import verification_errors

    lap = agile_nmpc_lap
    md = maneuver_model("agile-eight-laptime", ManeuverOptions())
    guess = trajectory_guess(lap.dataset, md, scenario_reference("agile-eight"))
    res = run_maneuver("agile-eight-laptime", initial_guess=guess)
    assert res.success, res.message
    pos, roll = verification_errors(res, md)
    assert pos < 0.01 and roll < 0.5  # the verification criteria (1 cm, 0.5 deg)
    # the issue: an optimum slower than a feedback controller on the same curve means a bug
    assert res.t_final <= lap.lap_time_s
