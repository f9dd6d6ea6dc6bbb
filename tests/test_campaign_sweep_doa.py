"""Sweeps and chunked DOA sampling on the campaign engine (issue 17): validation, closed forms, the registry."""

import io
import json
import math

import numpy as np
import pytest

from singletrack.analysis.campaign import execute, load_records
from singletrack.analysis.campaign.doa import (
    DOA_SYSTEMS,
    DoaSystem,
    assemble_region,
    chunk_states,
    closed_loop_classifier,
    doa_cases,
    doa_chunk_case,
    register_doa_system,
)
from singletrack.analysis.campaign.summary import binomial_ci95
from singletrack.analysis.campaign.sweep import sweep_cases, sweep_values
from singletrack.cli import main
from singletrack.errors import ConfigError


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    yield c
    c.close()


# --------------------------------------------------------------------------- sweeps
@pytest.mark.parametrize("kind, parameter, values, fixed", [
    ("lap", "mu", [1.0], {}),                               # unknown kind
    ("topp", "h_b", [1.0], {}),                             # not a TOPP parameter
    ("topp", "mu", [0.0], {}),                              # mu must be > 0
    ("topp", "mu", [-1.0], {}),
    ("topp", "grid", [10.5], {}),                           # stages are integers
    ("topp", "grid", [1], {}),                              # at least 2 stages
    ("topp", "mu", [1.0], {"path": "oval"}),                # unknown path
    ("topp", "mu", [1.0], {"maneuver": "lane-change"}),     # a setting of the other kind
    ("ocp", "corridor", [-0.5], {}),                        # a negative corridor width
    ("ocp", "phi_max_deg", [95.0], {}),                     # lean limit beyond 90 deg
    ("ocp", "mu", [1.0], {}),                               # the OCP's friction is friction_scale
    ("ocp", "h_b", [-0.1], {}),                             # a negative CoG height
    ("ocp", "friction_scale", [0.0], {}),                   # friction scale must be > 0
    ("ocp", "friction_scale", [2.0], {}),                   # peaks 5.6 > MU_MAX = 5
    ("ocp", "corridor", [1.0], {"parameters": (("mass", 300.0),)}),  # not a parameter name
    ("ocp", "corridor", [1.0], {"parameters": (("m", -1.0),)}),      # a negative mass
    ("ocp", "h_b", [0.7], {"parameters": (("h_b", 0.5),)}),  # the swept parameter fixed as well
])
def test_sweep_cases_reject_bad_specs_before_running(kind, parameter, values, fixed):
    with pytest.raises(ConfigError):
        sweep_cases(kind, parameter, values, **fixed)


def test_sweep_values():
    assert sweep_values(value_range=(0.5, 2.0), samples=4) == [0.5, 1.0, 1.5, 2.0]
    assert sweep_values([3, 1]) == [3.0, 1.0]
    for kw in ({}, {"values": [1.0], "value_range": (0, 1), "samples": 2}, {"values": []},
               {"values": [1.0, 1.0]}, {"value_range": (2.0, 1.0), "samples": 3}, {"values": [math.nan]}):
        with pytest.raises(ConfigError):
            sweep_values(**kw)


@pytest.mark.parametrize("argv", [
    ["--kind", "topp", "--parameter", "mu", "--values", "1,2", "--range", "1,2", "--samples", "2"],
    ["--kind", "topp", "--parameter", "mu"],
    ["--kind", "topp", "--parameter", "corridor", "--values", "1"],
    ["--kind", "topp", "--parameter", "mu", "--values", "1", "-N", "20"],
    ["--kind", "ocp", "--parameter", "corridor", "--values", "1", "--grid", "20"],
    ["--kind", "topp", "--parameter", "mu", "--values", "1,x"],
    ["--kind", "ocp", "--parameter", "friction_scale", "--values", "1,0"],  # a friction scale <= 0
    ["--kind", "ocp", "--parameter", "h_b", "--values", "0.6,-0.6"],        # a negative CoG height
])
def test_sweep_cli_refuses_bad_combinations(argv, tmp_path, capsys):
    try:
        status = main(["campaign", "sweep", *argv, "--out", str(tmp_path / "s")])
    except SystemExit as exc:  # argparse's own refusals
        status = exc.code
    assert status == 2
    assert capsys.readouterr().err.strip()
    assert not (tmp_path / "s").exists()


def test_topp_sweep_lap_time_scales_as_one_over_sqrt_mu(cluster, tmp_path):
    # Point mass on a friction circle |a| <= mu g, rest to rest: v(s)^2 scales with mu exactly, so
    # T(mu) sqrt(mu) is constant (the reachability pass is exact arithmetic on b = v^2; measured equal
    # to 1e-15, the bound 1e-9 leaves room for rounding in the bisections and nothing else).
    out = tmp_path / "sweep"
    status = main(["campaign", "sweep", "--kind", "topp", "--parameter", "mu", "--range", "0.5,2", "--samples", "4",
                   "--grid", "200", "--scheduler", cluster.scheduler_address, "--no-progress", "--out", str(out)])
    assert status == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["cases_total"] == s["cases_done"] == 4 and s["cases_failed"] == 0 and s["case_ids_duplicated"] == []
    assert s["success_rate"]["topp"] == {"successes": 4, "n": 4, "rate": 1.0, "ci95": binomial_ci95(4, 4)}
    pts = s["sweep"]["points"]
    assert [p["value"] for p in pts] == [0.5, 1.0, 1.5, 2.0]
    scaled = [p["lap_time_s"] * math.sqrt(p["value"]) for p in pts]
    assert max(scaled) - min(scaled) <= 1e-9 * scaled[0]
    df = load_records(out)
    assert (df["params.grid"] == 200).all()


@pytest.mark.slow
def test_ocp_sweep_wider_corridor_is_not_slower(cluster, tmp_path):
    # A wider corridor relaxes a constraint of the same OCP: its optimum can only be as fast or faster.
    out = tmp_path / "ocp"
    assert main(["campaign", "sweep", "--kind", "ocp", "--parameter", "corridor", "--values", "0.5,1.5",
                 "--maneuver", "lane-change", "-N", "20", "--scheduler", cluster.scheduler_address,
                 "--no-progress", "--out", str(out)]) == 0
    pts = json.loads((out / "summary.json").read_text())["sweep"]["points"]
    assert all(p["success"] for p in pts)
    assert pts[1]["lap_time_s"] <= pts[0]["lap_time_s"] * (1 + 1e-6)  # Ipopt's tol 1e-8 on a ~2.5 s lap


def test_friction_scale_multiplies_both_laws_peaks():
    from singletrack.models.tires.sets import law_peaks
    from singletrack.ocp.maneuvers import ManeuverOptions
    from singletrack.ocp.maneuvers.models import maneuver_params

    p0, t0 = maneuver_params(ManeuverOptions())
    p1, t1 = maneuver_params(ManeuverOptions(parameters=(("friction_scale", 0.5), ("h_b", 0.7))))
    for a, b in zip(law_peaks(p0) + law_peaks(p0, t0), law_peaks(p1) + law_peaks(p1, t1)):
        assert b == pytest.approx(0.5 * a, rel=1e-15)  # k lambda / F_z with k halved: one rounding
    assert (p1.h_b, p1.lambda_sm, t1.lambda_sm0, p1.m) == (0.7, p0.lambda_sm, t0.lambda_sm0, p0.m)


def test_ocp_sweep_model_parameters_obey_mass_scaling(cluster, tmp_path):
    # Dimensional analysis: multiplying the mass, the inertias, the drag coefficient, F_z_nominal and
    # (friction_scale) the tire force gains by the same c multiplies every force and every inertia by c,
    # so the equations of motion (2.16), (2.34) and every constraint are unchanged: the same lane change.
    # The campaign runs c = 3 (the swept friction scale plus fixed overrides); the reference c = 1 runs
    # in this process.  Both NLPs have the same optimum; Ipopt stops within tol 1e-8 of it (scaled KKT),
    # so 1e-6 relative bounds the difference (measured: T equal to the last bit, the speed to 3e-16).
    from singletrack.analysis.campaign.sweep import ocp_case, run_sweep

    c = 3.0
    base = {"m": 274.2, "I_xx": 25.0, "I_yy": 70.0, "I_zz": 60.0, "J_s": 0.5, "C_d": 0.18, "F_z_nominal": 1600.0}
    fixed = {"maneuver": "lane-change", "N": 20}
    r = run_sweep("ocp", "friction_scale", [c], tmp_path / "s", scheduler=cluster.scheduler_address,
                  parameters=tuple((k, c * v) for k, v in base.items()), **fixed)
    assert r.summary["cases_done"] == 1 and r.summary["cases_failed"] == 0
    scaled = load_records(tmp_path / "s").iloc[0]
    assert scaled["params.parameters"] == [[k, c * v] for k, v in base.items()]
    ref = ocp_case(sweep_cases("ocp", "friction_scale", [1.0], **fixed)[0].params, 0)
    assert ref["success"] and scaled["metrics.success"]
    assert scaled["metrics.lap_time_s"] == pytest.approx(ref["lap_time_s"], rel=1e-6)
    assert scaled["metrics.entry_speed_m_s"] == pytest.approx(ref["entry_speed_m_s"], rel=1e-6)
    # not equal because the overrides were dropped: the model the case builds carries them
    from singletrack.analysis.campaign.sweep import _maneuver_options
    from singletrack.ocp.maneuvers import maneuver_model

    md = maneuver_model("lane-change", _maneuver_options(scaled.filter(like="params.").rename(
        lambda k: k.removeprefix("params.")).to_dict()))
    P = dict(zip(md.parameter_names, md.p_default))
    assert all(P[k] == c * v for k, v in base.items()) and P["k_0x"] == c * 30000.0 and P["h_b"] == 0.62


# --------------------------------------------------------------------------- DOA
def test_doa_cases_validate_and_chunk():
    cases = doa_cases("van-der-pol", 1000, 3, chunk=300)
    assert [c.params["n"] for c in cases] == [300, 300, 300, 100]
    assert [c.case_id for c in cases] == [f"van-der-pol/{i:04d}" for i in range(4)]
    for kw in ({"system": "pendulum"}, {"samples": 0}, {"chunk": 0}, {"t_final": -1.0}, {"t_final": 0.01, "dt": 0.1},
               {"seed": -1}):
        args = {"system": "van-der-pol", "samples": 10, "seed": 0, **kw}
        with pytest.raises(ConfigError):
            doa_cases(args.pop("system"), args.pop("samples"), args.pop("seed"), **args)


def test_doa_chunks_reassemble_the_one_batch_result_and_contain_the_true_area(cluster, tmp_path):
    from singletrack.analysis.doa.systems import van_der_pol, van_der_pol_true_area

    out = tmp_path / "doa"
    assert main(["campaign", "doa", "--system", "van-der-pol", "--samples", "2000", "--chunk", "450", "--seed", "1",
                 "--scheduler", cluster.scheduler_address, "--no-progress", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["cases_total"] == s["cases_done"] == 5 and s["case_ids_duplicated"] == []
    # the same 2000 states in one batch, in this process: the same converged flags, sample for sample
    system = van_der_pol()
    cases = doa_cases("van-der-pol", 2000, 1, chunk=450)
    X0 = np.concatenate([chunk_states(system.box, 1, c.params["chunk"], c.params["n"]) for c in cases])
    p = cases[0].params
    _, ok = closed_loop_classifier(system, X0, p["t_final"], p["dt"], p["tol"])
    region = assemble_region(out)
    assert region.statistics["n_samples"] == 2000 and region.statistics["n_converged"] == int(ok.sum())
    assert s["success_rate"]["van-der-pol"]["successes"] == int(ok.sum())
    np.testing.assert_array_equal(region.contains(X0), ok)
    # outside truth: the area inside the limit cycle (integrated apart) lies in the exact 95 % interval
    lo, hi = s["region"]["area_ci95"]
    assert lo <= van_der_pol_true_area() <= hi
    assert json.loads((out / "region.json").read_text())["statistics"]["chunks"] == 5


def test_doa_registry_takes_new_systems():
    class Line:  # xdot = -a x on [-1, 1]: every state converges; a chunk counts them exactly
        state_names = ("x",)
        box = (np.array([-1.0]), np.array([1.0]))

    def classify(system, X0, t_final, dt, tol):
        XT = X0 * math.exp(-t_final)
        return XT, np.abs(XT[:, 0]) <= tol

    name = "test-line"
    try:
        register_doa_system(DoaSystem(name, Line, classify, t_final=5.0, dt=0.1, tol=0.01))
        with pytest.raises(ConfigError):
            register_doa_system(DoaSystem(name, Line, classify, t_final=5.0, dt=0.1, tol=0.01))
        cases = doa_cases(name, 50, 0, chunk=20)
        rec = execute(doa_chunk_case, cases[0])
        assert rec.status == "done" and rec.metrics["n"] == 20
        # |x0| e^-5 <= 0.01 <=> |x0| <= 0.01 e^5 = 1.48: every state of the box converges
        assert rec.metrics["converged"] == 20
        data = np.load(io.BytesIO(rec.artifacts["samples.npz"]))
        np.testing.assert_allclose(data["XT"], data["X0"] * math.exp(-5.0))
    finally:
        DOA_SYSTEMS.pop(name, None)


def test_motorcycle_closed_loop_doa_is_registered_and_runs_in_chunks(cluster, tmp_path):
    from singletrack.analysis.doa.closed_loop import doa_case

    entry = DOA_SYSTEMS["motorcycle-eic"]
    system = entry.build()
    # physics, not the controller: upright running is an equilibrium of plant and EIC (no noise), so the
    # roll stays exactly 0; rolling outward at 240 deg/s from 59.9 deg passes the 60 deg fall limit
    # within 0.5 ms, faster than any roll torque can reverse it
    XT, ok = entry.classify(system, np.array([[0.0, 0.0], [59.9, 240.0]]), 1.0, entry.dt, entry.tol)
    assert ok.tolist() == [True, False] and XT[0, 0] == 0.0 and XT[0, 1] == 0.0
    out = tmp_path / "doa"
    assert main(["campaign", "doa", "--system", "motorcycle-eic", "--samples", "3", "--chunk", "2", "--seed", "5",
                 "--t-final", "2.0", "--scheduler", cluster.scheduler_address, "--no-progress",
                 "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["cases_total"] == s["cases_done"] == 2 and s["cases_failed"] == 0
    assert s["settings"]["controller"] == "eic" and s["settings"]["speed_m_s"] == 12.0
    # each chunk's flags and final rolls are doa_case's own on the chunk's states, run here in-process
    # (the same arithmetic in another process: equal to rounding)
    X0 = np.concatenate([chunk_states(system.box, 5, i, n) for i, n in enumerate((2, 1))])
    want = [doa_case({"controller": "eic", "speed": 12.0, "phi0_deg": a, "dphi0_deg_s": b, "t_final": 2.0})
            for a, b in X0]
    from singletrack.analysis.campaign.store import STORE_NAME, RecordStore

    with RecordStore(out / STORE_NAME) as store:
        got = [np.load(io.BytesIO(store.artifact(f"motorcycle-eic/{i:04d}", "samples.npz"))) for i in range(2)]
    assert np.array_equal(np.concatenate([g["X0"] for g in got]), X0)
    assert np.concatenate([g["converged"] for g in got]).tolist() == [w["success"] for w in want]
    assert np.allclose(np.concatenate([g["XT"][:, 0] for g in got]), [w["final_roll_deg"] for w in want],
                       rtol=0, atol=1e-9)
    assert np.allclose(np.concatenate([g["XT"][:, 1] for g in got]), [w["final_roll_rate_deg_s"] for w in want],
                       rtol=0, atol=1e-9)
    assert s["success_rate"]["motorcycle-eic"]["successes"] == sum(w["success"] for w in want)
    region = json.loads((out / "region.json").read_text())
    assert region["statistics"]["n_samples"] == 3 and region["statistics"]["state_names"] == ["phi_b", "dphi_b"]
    # the speed is checked against the model's valid range before anything runs
    assert main(["campaign", "doa", "--system", "motorcycle-eic", "--samples", "1", "--speed", "200",
                 "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def test_cli_copies_match_the_library():
    from singletrack.analysis.campaign.sweep import SWEEP_PARAMETERS
    from singletrack.analysis.topp_report import PATHS
    from singletrack.cli import campaign as cli_campaign
    from singletrack.ocp.maneuvers import MANEUVERS

    assert cli_campaign.SWEEP_PARAMETERS == SWEEP_PARAMETERS
    assert cli_campaign.TOPP_PATHS == PATHS and cli_campaign.MANEUVERS == MANEUVERS
    assert cli_campaign.DOA_SYSTEMS == tuple(DOA_SYSTEMS)
    from singletrack.analysis.compare import CONTROLLERS
    from singletrack.analysis.compare.cases import KNOWN_CONTROLLERS

    assert cli_campaign.CONTROLLERS == CONTROLLERS and cli_campaign.KNOWN_CONTROLLERS == KNOWN_CONTROLLERS


def test_robustness_campaign_accepts_the_multistage_nmpc():
    """``nmpc-multistage`` (issue 19) is a campaign controller by name; the cases pair it per sample."""
    from singletrack.analysis.campaign.robustness import robustness_cases

    cases = robustness_cases("eight-tracking", ("nmpc", "nmpc-multistage"), 2, 0, 1.0)
    assert [c.params["controller"] for c in cases] == ["nmpc", "nmpc-multistage"] * 2
    with pytest.raises(ConfigError, match="nmpc-multistage"):  # the accepted list names it
        robustness_cases("eight-tracking", ("pid",), 2, 0, 1.0)
