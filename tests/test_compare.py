"""The controller-comparison harness (`singletrack.analysis.compare`): fast checks on short runs.

Outside truths used: Newton's law for the mass perturbation (same forces, 1.2x the
mass -> 1/1.2 the acceleration); the linear range of the tire laws for the
stiffness perturbation (force per unit load proportional to the stiffness); the
simulator's up-front noise draws for the delay (the same draw is added to the
sample taken one delay earlier).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import xarray as xr

from singletrack.analysis import compare
from singletrack.analysis.compare import (
    CONTROLLERS,
    NOMINAL,
    QUICK_ROBUSTNESS_CASES,
    ROBUSTNESS_CASES,
    TIRE_ALIAS,
    TIRE_STIFFNESS_PARAMETERS,
    CompareOptions,
    RobustnessCase,
    RunResult,
    ScenarioComparison,
    compare_scenario,
    input_rate_rms,
    run_case,
    run_compare,
    run_success,
    runner,
)
from singletrack.analysis.compare_report import _ROWS, comparison_table, robustness_table
from singletrack.analysis.metrics import METRIC_KEYS
from singletrack.errors import ConfigError
from singletrack.models import motorcycle
from singletrack.models.ch2_motorcycle import motorcycle_state
from singletrack.mpc.filtered import FilteredController
from singletrack.mpc.nmpc import NMPCOptions

# Relative round-off of a few floating-point operations on O(1)-O(1e4) numbers.
ROUNDOFF = 1e-12
# Short horizons: a few control periods, enough to exercise every code path in seconds.
T_SHORT = 0.2


def case(name: str) -> RobustnessCase:
    return next(c for c in ROBUSTNESS_CASES if c.name == name)


# --------------------------------------------------------------------------- the robustness set
def test_robustness_set_is_the_issue_list():
    names = [c.name for c in ROBUSTNESS_CASES]
    assert names == ["mass+20%", "mass-20%", "h_b+20%", "h_b-20%", "tires+20%", "tires-20%", "delay-20ms",
                     "noise-x3"]
    assert case("delay-20ms").measurement_delay == 0.02 and case("noise-x3").noise_scale == 3.0
    assert set(c.name for c in QUICK_ROBUSTNESS_CASES) <= set(names)


@pytest.mark.parametrize("tire", ["piecewise", "coupled"])
def test_parameter_perturbations_touch_exactly_their_parameters(tire):
    plant = motorcycle(tire=tire)
    p0 = plant.p_default
    names = list(plant.parameter_names)
    for c, targets, factor in ((case("mass+20%"), ["m"], 1.2), (case("h_b-20%"), ["h_b"], 0.8),
                               (case("tires+20%"), [n for n in TIRE_STIFFNESS_PARAMETERS if n in names], 1.2)):
        p = c.plant_parameters(plant)
        for i, n in enumerate(names):
            want = p0[i] * factor if n in targets else p0[i]
            assert p[i] == pytest.approx(want, rel=ROUNDOFF), (c.name, n)
    assert set(TIRE_STIFFNESS_PARAMETERS) & set(names) >= ({"k_0x", "k_0y"} if tire == "coupled" else
                                                             {"k_lambda", "k_gamma"})
    with pytest.raises(ConfigError, match="unknown plant parameter"):
        RobustnessCase("bad", (("not_a_parameter", 1.1),)).plant_parameters(plant)
    with pytest.raises(ConfigError):
        RobustnessCase("bad", (("m", -1.0),))


@pytest.mark.parametrize("tire", ["piecewise", "coupled"])
def test_mass_perturbation_obeys_newton(tire):
    """Coasting upright and straight, the only force is drag: dv_rx/dt = F_drag / m."""
    plant = motorcycle(tire=tire)
    x, u = motorcycle_state(v_rx=10.0), np.zeros(3)
    i = plant.x.index("v_rx")
    a0 = float(plant.f(x, u, plant.p_default)[i])
    a1 = float(plant.f(x, u, case("mass+20%").plant_parameters(plant))[i])
    assert a0 < 0
    assert a1 / a0 == pytest.approx(1 / 1.2, rel=ROUNDOFF)


@pytest.mark.parametrize("tire", ["piecewise", "coupled"])
def test_stiffness_perturbation_scales_force_per_load_in_the_linear_range(tire):
    """Below the peak slips every tire force per unit load is proportional to its stiffness (2.28)-(2.30), (2.61)."""
    plant = motorcycle(tire=tire)
    x = motorcycle_state(v_rx=10.0)
    x[plant.x.index("v_ry")] = -0.05  # 0.3 deg side slip, far below the 6 deg peak
    u = np.array([0.0, 0.01, 0.01])  # slip ratios 0.01, far below the 0.1 peak
    h = plant.output_function
    for c, factor in ((case("tires+20%"), 1.2), (case("tires-20%"), 0.8)):
        r0 = h(x=x, u=u, p=plant.p_default)
        r1 = h(x=x, u=u, p=c.plant_parameters(plant))
        for force, load in (("F_fx", "F_fz"), ("F_rx", "F_rz"), ("F_fy", "F_fz"), ("F_ry", "F_rz")):
            ratio = (float(r1[force]) / float(r1[load])) / (float(r0[force]) / float(r0[load]))
            assert ratio == pytest.approx(factor, rel=1e-10), (c.name, force)  # round-off of the load loop solve


def test_perturbed_run_simulates_the_perturbed_plant_and_leaves_the_controller_nominal():
    nominal = run_case("eight-tracking", "eic", NOMINAL, t_final=0.5)
    heavy = run_case("eight-tracking", "eic", case("mass+20%"), t_final=0.5)
    p_nom = json.loads(nominal.dataset.attrs["parameters"])
    p_heavy = json.loads(heavy.dataset.attrs["parameters"])
    assert p_heavy["m"] == pytest.approx(1.2 * p_nom["m"], rel=ROUNDOFF)
    assert {k: v for k, v in p_heavy.items() if k != "m"} == {k: v for k, v in p_nom.items() if k != "m"}
    # Same noise, same controller, different plant: the trajectories differ.
    assert np.max(np.abs(heavy.dataset["Y"].values - nominal.dataset["Y"].values)) > 1e-6


# --------------------------------------------------------------------------- the delay
def test_delay_case_delivers_the_state_of_20_ms_before_with_the_same_noise():
    nom = run_case("eight-tracking", "eic", NOMINAL, t_final=0.5).dataset
    dl = run_case("eight-tracking", "eic", case("delay-20ms"), t_final=0.5).dataset
    assert dl.attrs["measurement_delay"] == 0.02
    tc = dl["control_time"].values
    d = 0.02
    # meas = true state at max(t - d, 0) + the draw of that control instant; the draws do not depend on the run.
    true_delayed = dl["phi_b"].interp(time=np.maximum(tc - d, 0.0)).values
    draw_delayed = dl["meas_phi_b"].values - true_delayed
    draw_nominal = nom["meas_phi_b"].values - nom["phi_b"].sel(time=nom["control_time"].values).values
    np.testing.assert_allclose(draw_delayed, draw_nominal, atol=1e-12)  # t - d lies on the 5 ms grid: exact
    # And it is not the undelayed sample (the roll moves by more than round-off in 20 ms).
    undelayed = dl["meas_phi_b"].values - dl["phi_b"].sel(time=tc).values
    assert np.max(np.abs(undelayed - draw_nominal)) > 1e-6


# --------------------------------------------------------------------------- metrics and success
def test_input_rate_rms_of_ramps():
    t = np.arange(0.0, 1.0 + 1e-12, 0.02)
    ds = xr.Dataset({"omega_sigma": ("time", 0.5 * t), "lambda_fs": ("time", 0.01 * t),
                     "lambda_rs": ("time", np.zeros_like(t))},
                    coords={"time": t, "control_time": t})
    # Normalized rates 0.5/1 and 0.01/0.1 per second.
    assert input_rate_rms(ds) == pytest.approx(math.hypot(0.5, 0.1), rel=1e-9)  # round-off of diff/T


@pytest.mark.parametrize("metrics, ok, reason", [
    ({"termination": "completed", "max_roll_deg": 20.0, "max_position_error_m": 1.0}, True, "ok"),
    ({"termination": "completed", "max_roll_deg": 20.0, "max_position_error_m": 5.0}, False, "error 5.00 m"),
    ({"termination": "completed", "max_roll_deg": 20.0, "max_position_error_m": float("nan")}, False,
     "error undefined"),
    ({"termination": "stop_when", "t_end_s": 1.25, "max_roll_deg": 60.2, "max_position_error_m": 1.0}, False,
     "fell at 1.25 s"),
    ({"termination": "nan_state", "t_end_s": 2.0, "termination_detail": "X"}, False, "nan_state at 2.00 s (X)"),
    ({"termination": "exception", "t_end_s": 0.0}, False, "exception at 0.00 s"),
    ({"termination": "completed", "max_roll_deg": 20.0, "max_position_error_m": 1.0, "wheel_lift_time_s": 3.33},
     False, "wheel lift at 3.33 s"),
    ({"termination": "stop_when", "t_end_s": 3.55, "wheel_lift_time_s": 3.33}, False, "wheel lift at 3.33 s"),
])
def test_success_rule(metrics, ok, reason):
    assert run_success(metrics, error_limit_m=5.0, fall_roll_deg=60.0) == (ok, reason)


def test_success_rate_counts_cases():
    def rr(ok):
        return RunResult("eight-tracking", "eic", NOMINAL, {"success": ok}, None)

    comp = ScenarioComparison("eight-tracking", {}, {"eic": {"a": rr(True), "b": rr(False), "c": rr(True),
                                                             "d": rr(False)}, "nmpc": {}},
                              (), CompareOptions(), 0, True, 0.0)
    assert comp.success_rate("eic") == 0.5
    assert comp.success_rate("nmpc") is None


def test_a_controller_that_raises_is_a_failed_run(monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(runner, "_make_controller", broken)
    r = run_case("eight-path", "nmpc", NOMINAL, t_final=T_SHORT)
    assert r.dataset is None and r.metrics["termination"] == "exception"
    assert r.metrics["success"] is False and "RuntimeError" in r.metrics["success_reason"]
    assert set(METRIC_KEYS) <= set(r.metrics) and r.metrics["fallbacks"] is None


def test_report_table_covers_every_metric_key():
    keys = {k for k, _, _ in _ROWS}
    assert set(METRIC_KEYS) <= keys
    assert {"solve_time_median_s", "solve_time_max_s", "fallbacks", "input_rate_rms"} <= keys


# --------------------------------------------------------------------------- end to end (short)
def test_nmpc_entry_has_solver_statistics():
    # A short horizon keeps the NLP build (seconds at N = 40) out of the default suite's time.
    opts = CompareOptions(t_final=T_SHORT, nmpc=NMPCOptions(horizon=10))
    comp = compare_scenario("eight-tracking", controllers=("nmpc",), options=opts)
    m = comp.to_json()["nmpc"]
    assert set(METRIC_KEYS) <= set(m)
    for k in ("solve_time_median_s", "solve_time_max_s", "fallbacks"):
        assert k in m
    assert m["solve_time_median_s"] is not None and 0 < m["solve_time_median_s"] <= m["solve_time_max_s"]
    assert m["termination"] in ("completed", "stop_when")  # a fall is reported, not raised


def test_run_compare_writes_report_json_and_figures(tmp_path):
    lines = []
    opts = CompareOptions(t_final=T_SHORT, robustness_t_final=0.1)
    data = run_compare("eight-path", tmp_path, quick=True, controllers=("eic", "velocity-field"),
                       progress=lines.append, options=opts)
    n_runs = 2 * (1 + len(QUICK_ROBUSTNESS_CASES))
    assert len(lines) == n_runs and lines[-1].startswith(f"[{n_runs}/{n_runs}]")
    on_disk = json.loads((tmp_path / "comparison.json").read_text())
    assert set(on_disk) == {"eic", "velocity-field", "meta"}
    for name in ("eic", "velocity-field"):
        assert set(METRIC_KEYS) <= set(on_disk[name])
        rate = on_disk[name]["robustness_success_rate"]
        assert 0.0 <= rate <= 1.0
        assert set(on_disk[name]["robustness"]) == {c.name for c in QUICK_ROBUSTNESS_CASES}
    assert on_disk["meta"]["robustness_success_rates"] == {n: on_disk[n]["robustness_success_rate"]
                                                           for n in ("eic", "velocity-field")}
    assert on_disk["meta"]["t_final_s"] == T_SHORT and on_disk["meta"]["robustness_t_final_s"] == 0.1
    report = (tmp_path / "report.md").read_text()
    for fig in ("trajectory.png", "errors.png", "roll_steer_slips.png", "inputs.png", "step_times.png"):
        assert (tmp_path / fig).stat().st_size > 0 and f"]({fig})" in report
    assert "success rate" in report and data["eic"]["rms_position_error_m"] == on_disk["eic"]["rms_position_error_m"]


def test_bad_arguments_raise():
    with pytest.raises(ConfigError, match="scenario"):
        run_compare("general", "/nonexistent", progress=None)
    with pytest.raises(ConfigError, match="controllers"):
        run_compare("eight-path", "/nonexistent", controllers=("lqr",), progress=None)
    with pytest.raises(ConfigError, match="controller"):
        run_case("eight-path", "lqr")
    with pytest.raises(ConfigError):
        CompareOptions(t_final=-1.0)
    assert CONTROLLERS == ("nmpc", "eic", "velocity-field")
    assert TIRE_ALIAS == "tire_stiffness"


def test_tables_render_missing_values():
    table = comparison_table({"eic": {"success_reason": "fell at 1.00 s", "rms_position_error_m": None,
                                      "lap_time_s": float("nan")}})
    assert "| outcome | fell at 1.00 s |" in table and "| RMS position error [m] | — |" in table
    comp = ScenarioComparison("eight-path", {}, {}, (), CompareOptions(), 0, True, 0.0)
    assert "no robustness" in robustness_table(comp)


def test_cli_helpers_parse_and_run(tmp_path, capsys):
    import argparse

    from singletrack.cli.compare import add_arguments as add_compare_arguments
    from singletrack.cli.compare import run as compare_cli

    parser = argparse.ArgumentParser()
    add_compare_arguments(parser)
    args = parser.parse_args(["--scenario", "eight-path", "--quick", "--controllers", "eic", "--no-robustness",
                              "--t-final", str(T_SHORT), "--out", str(tmp_path)])
    assert compare_cli(args) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("eight-path: eic: ") and "report.md" in printed
    assert json.loads((tmp_path / "comparison.json").read_text())["eic"]["robustness_success_rate"] is None
    assert parser.parse_args([]).scenario == "all"


def test_nmpc_is_path_following_on_the_path_scenarios(monkeypatch):
    built = []

    class Fake:
        def __init__(self, model, reference, options):
            built.append((type(self).__name__, model.name, options.horizon))

        def reset(self, t0, x0):
            pass

        def step(self, t, y):
            pass

    monkeypatch.setattr(runner, "NMPCPathFollowing", type("NMPCPathFollowing", (Fake,), {}))
    monkeypatch.setattr(runner, "NMPCTracking", type("NMPCTracking", (Fake,), {}))
    o = CompareOptions()
    made = [runner._make_controller("nmpc", sc, motorcycle(tire="piecewise"), None, o)
            for sc in ("eight-tracking", "eight-path", "agile-eight")]
    assert [b[0] for b in built] == ["NMPCTracking", "NMPCPathFollowing", "NMPCPathFollowing"]
    # by default the NMPC sees the filtered state (CompareOptions.nmpc_filter), the baselines the raw one
    assert all(isinstance(c, FilteredController) and isinstance(c.controller, Fake) for c in made)
    assert isinstance(runner._make_controller("nmpc", "eight-tracking", motorcycle(tire="piecewise"), None,
                                               CompareOptions(nmpc_filter=False)), Fake)
    assert not compare.nmpc_is_path_following("eight-path", CompareOptions(nmpc_path_following=False))
    assert compare.quick_options().nmpc.horizon == compare.QUICK_NMPC_HORIZON  # the quick demo's shorter horizon


def test_wall_time_budget_stops_a_run_and_fails_it():
    # A budget far below one plant step's wall time: the run stops at its first step.
    r = run_case("eight-path", "eic", NOMINAL, t_final=T_SHORT, options=CompareOptions(max_run_wall_s=1e-9))
    assert r.metrics["termination"] == "stop_when" and r.metrics["t_end_s"] < T_SHORT
    assert r.metrics["success"] is False and r.metrics["success_reason"].startswith("wall-time budget exceeded")
    with pytest.raises(ConfigError, match="max_run_wall_s"):
        CompareOptions(max_run_wall_s=0.0)


def test_normal_load_stats_find_the_first_negative_load():
    """The first sample with min(F_fz, F_rz) < 0 is the wheel-lift time; none when loads stay positive."""
    t = np.arange(6) * 0.02
    ds = xr.Dataset({"F_fz": ("time", [900.0, 800.0, 10.0, -5.0, 30.0, 40.0]),
                     "F_rz": ("time", [1000.0, 1100.0, 1200.0, 1300.0, -1.0, 1.0])}, coords={"time": t})
    stats = compare.normal_load_stats(ds)
    assert stats["wheel_lift_time_s"] == pytest.approx(0.06) and stats["min_normal_load_N"] == -5.0
    ok = compare.normal_load_stats(ds.clip(min=1.0))
    assert ok["wheel_lift_time_s"] is None and ok["min_normal_load_N"] == 1.0
