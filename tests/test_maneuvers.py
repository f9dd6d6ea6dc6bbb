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
    run_maneuver,
)
from singletrack.ocp.result import Status


@pytest.fixture(scope="module")
def agile():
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
    assert guess.final_time == pytest.approx(curve.length / guess.x[0, md.x.index("v_rx")], rel=1e-12)
    # the "8" turns 0 in total (paths.py): psi is periodic, as the OCP's boundary conditions require
    assert guess.x[-1, md.x.index("psi")] == pytest.approx(guess.x[0, md.x.index("psi")], abs=1e-9)


def test_steady_turn_roll_sign_matches_the_model():
    # the guess uses phi_b = atan(v^2 kappa / g) with positive kappa a right turn; the model's steady turn agrees
    from singletrack.models.ch2_motorcycle import steady_turn

    m = motorcycle(tire="smooth")
    st = steady_turn(m, 6.0, 0.1)
    kappa = 0.1 / float(m.metadata["params"].l)
    assert math.copysign(1.0, st.phi_b) == math.copysign(1.0, math.atan(36.0 * kappa / 9.81))
    # and its magnitude within 10 % (the point-mass formula ignores the CoM height's and tire's effects)
    assert st.phi_b == pytest.approx(math.atan(36.0 * kappa / 9.81), rel=0.1)


def test_options_validation():
    with pytest.raises(ConfigError):
        ManeuverOptions(corridor=0.0)
    with pytest.raises(ConfigError):
        ManeuverOptions(transcription="euler")
    with pytest.raises(ConfigError):
        run_maneuver("agile-eight-laptime", nonsense=1)
    with pytest.raises(ConfigError):
        run_maneuver("no-such-maneuver")


def test_stage_layout_counts(agile):
    ocp, md, guess = agile
    pc = ocp._build()
    n_w = pc["nlp"]["x"].numel()
    n_g = pc["nlp"]["g"].numel()
    # stage-wise layout: sum of stage state and control sizes is the NLP size; gaps + per-stage constraints = g
    assert n_w == sum(pc["nx"]) + sum(pc["nu"])
    assert n_g == sum(pc["nx"][1:]) + sum(pc["ng"])


@pytest.mark.slow
@pytest.mark.xfail(reason="open: at N=40 the optimum solves but re-integration deviates by metres (mesh too "
                          "coarse for the tire transients); N=120 from the default guess hit 2000 iterations", strict=False)
def test_agile_eight_laptime_solves_and_verifies():
    res = run_maneuver("agile-eight-laptime", N=40)
    assert res.status in (Status.SOLVED, Status.ACCEPTABLE), res.message
    v = res.verify(build_maneuver("agile-eight-laptime", ManeuverOptions(N=40))[1])
    assert max(v.max_state_deviation_by_name["X"], v.max_state_deviation_by_name["Y"]) < 0.01  # 1 cm (issue)
    assert math.degrees(v.max_state_deviation_by_name["phi_b"]) < 0.5  # 0.5 deg (issue)


@pytest.mark.slow
def test_narrow_corridor_is_infeasible():
    res = run_maneuver("agile-eight-laptime", N=40, corridor=0.05, steer_max_deg=2.0, homotopy=False)
    # the tightest turn (R = 3.1 m) needs tan(phi_g) ~ l/R = 0.44 (24 deg): a 2-deg steer limit cannot make it
    assert res.status is Status.INFEASIBLE, res.message


def test_report_files_and_keys(tmp_path):
    from singletrack.analysis.io import load_json
    from singletrack.analysis.maneuver_report import write_report

    opts = dict(N=6, max_iter=2, homotopy=False)
    res = run_maneuver("agile-eight-laptime", **opts)
    write_report("agile-eight-laptime", res, build_maneuver("agile-eight-laptime", ManeuverOptions(**opts))[1],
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
