"""The command-line interface: outputs written, bad arguments reported in one line with status 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from singletrack.analysis.io import load_dataset
from singletrack.cli import main


def test_simulate_writes_data_figures_and_summary(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["simulate", "--steer-step", "0.05", "--t-final", "6", "--out", str(out)]) == 0
    for name in ("simulation.nc", "trajectory.png", "states.png", "tires.png", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    ds = load_dataset(out / "simulation.nc")
    assert ds["phi_b"].attrs["units"] == "rad"
    # The stabilized entry settles on the steady turn computed independently by Newton's method:
    # the LQR has a time constant < 0.5 s, so 4 s after the ramp the residual error is ~1e-6 deg.
    assert summary["termination"] == "completed"
    assert summary["final_roll_deg"] == pytest.approx(summary["steady_turn_roll_deg"], abs=1e-3)
    assert "wrote" in capsys.readouterr().out


def test_open_loop_steer_step_capsizes_and_is_reported(tmp_path):
    out = tmp_path / "open"
    assert main(["simulate", "--no-stabilize", "--t-final", "6", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["termination"] == "stop_when" and summary["t_final_s"] < 6
    assert abs(summary["final_roll_deg"]) > 60


@pytest.mark.parametrize("argv, fragment", [
    (["simulate", "--steer-step", "abc"], "--steer-step"),
    (["simulate", "--speed", "-3"], "--speed"),
    (["simulate", "--steer-step", "0.9"], "sigma_step"),
    (["simulate", "--dt", "0.003", "--control-period", "0.02"], "multiple"),
    (["simulate", "--model", "car"], "--model"),
    (["params", "nope"], "nope"),
    (["frobnicate"], "frobnicate"),
    (["compare", "--scenario", "moon"], "--scenario"),
    (["estimate", "--bias-model", "maybe"], "--bias-model"),
])
def test_bad_arguments_give_one_line_and_status_2(argv, fragment, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc_info:
        code = main(argv + (["--out", str(tmp_path)] if argv[0] == "simulate" else []))
        raise SystemExit(code)
    assert exc_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_module_entry_point_reports_without_traceback():
    proc = subprocess.run([sys.executable, "-m", "singletrack", "simulate", "--t-final", "0"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "--t-final" in proc.stderr


def test_every_command_has_help(capsys):
    for argv in (["--help"], ["simulate", "--help"], ["params", "--help"], ["whipple", "--help"],
                 ["compare", "--help"], ["estimate", "--help"]):
        with pytest.raises(SystemExit) as exc_info:
            main(argv)
        assert exc_info.value.code == 0
        assert "usage" in capsys.readouterr().out


def test_params_and_whipple_commands(tmp_path, capsys):
    assert main(["params", "motorcycle"]) == 0
    assert "Table 2.1" in capsys.readouterr().out
    assert main(["whipple", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    # Meijaard et al. 2007, Table 2 / section 6: v_w = 4.29238253634111, v_c = 6.02426201538837 m/s.
    assert summary["weave_speed_m_s"] == pytest.approx(4.29238253634111, abs=1e-10)
    assert summary["capsize_speed_m_s"] == pytest.approx(6.02426201538837, abs=1e-10)
    assert (tmp_path / "eigenvalues.png").stat().st_size > 0


def test_topp_command_writes_result_with_stable_keys(tmp_path, capsys):
    assert main(["topp", "--path", "eight", "--model", "point-mass", "--grid", "300", "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "result.json").read_text())
    assert {"lap_time_s", "method", "grid", "solve_time_s", "status"} <= set(result)
    # Point mass, mu = 1, rest to rest on (2.66): the SOCP reference at N = 1000 is 20.398 s (bench/topp.py);
    # a coarser grid cannot be more than ~0.5% off that.
    assert result["lap_time_s"] == pytest.approx(20.398, rel=5e-3)


# Modules that `singletrack --help` must not load: the numerics behind the commands (cli/: heavy imports
# sit inside each command's handler).
HEAVY_MODULES = ("casadi", "numpy", "scipy", "xarray", "matplotlib", "singletrack.models", "singletrack.ocp",
                 "singletrack.mpc", "singletrack.analysis")


def test_help_imports_no_numerics():
    from singletrack.cli import COMMANDS

    code = (
        "import sys\n"
        "from singletrack.cli import main\n"
        "for argv in [['--help']] + [[c, '--help'] for c in sys.argv[1:]]:\n"
        "    try:\n"
        "        main(argv)\n"
        "    except SystemExit:\n"
        "        pass\n"
        f"print('loaded:', *[m for m in {HEAVY_MODULES!r} if m in sys.modules])\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, *(c.NAME for c in COMMANDS)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "loaded:"


def test_copied_choices_and_defaults_match_the_library():
    """cli/ keeps its own copies of choices and defaults so that --help imports no numerics."""
    from dataclasses import fields

    from singletrack.analysis import compare, contact_report, doa_report, maneuver_report, rides, scenarios, topp_report
    from singletrack.cli import closed_loop as cli_closed_loop
    from singletrack.cli import compare as cli_compare
    from singletrack.cli import contact as cli_contact
    from singletrack.cli import doa as cli_doa
    from singletrack.cli import estimate as cli_estimate
    from singletrack.cli import maneuver as cli_maneuver
    from singletrack.cli import topp as cli_topp
    from singletrack.ocp.maneuvers import MANEUVERS, ManeuverOptions

    assert cli_compare.SCENARIOS == compare.COMPARE_SCENARIOS and cli_compare.CONTROLLERS == compare.CONTROLLERS
    assert cli_closed_loop.SCENARIOS == tuple(scenarios.SCENARIOS)
    assert cli_maneuver.MANEUVERS == MANEUVERS and cli_maneuver.GUESSES == maneuver_report.GUESSES
    defaults = {f.name: f.default for f in fields(ManeuverOptions)}
    assert {k: defaults[k] for k in cli_maneuver.DEFAULTS} == cli_maneuver.DEFAULTS
    assert set(cli_maneuver.OPTION_FIELDS) <= set(defaults)
    assert cli_topp.PATHS == topp_report.PATHS
    assert cli_contact.FORCES == contact_report.FORCES and cli_contact.BENDING_SIGNS == contact_report.BENDING_SIGNS
    assert cli_doa.SYSTEMS == doa_report.SYSTEMS and cli_doa.METHODS == doa_report.METHODS
    assert set(doa_report.METHODS) == {m for ms in doa_report.METHODS_BY_SYSTEM.values() for m in ms}
    assert cli_estimate.SCENARIOS == rides.SCENARIOS and cli_estimate.STYLES == rides.STYLES


def test_quiet_run_writes_the_run_record_in_summary_json(tmp_path, capsys):
    assert main(["-q", "whipple", "--v-max", "6", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out == ""  # -q: no report
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["weave_speed_m_s"] == pytest.approx(4.29238253634111, abs=1e-10)  # the command's own keys stay
    run = summary["run"]
    assert run["command_line"] == ["singletrack", "-q", "whipple", "--v-max", "6", "--out", str(tmp_path)]
    assert run["exit_status"] == 0 and run["outcome"] == "completed" and run["wall_time_s"] > 0
    assert run["versions"]["singletrack"] and run["versions"]["numpy"]


def test_summary_json_of_a_command_without_one_and_a_failed_run(tmp_path, capsys):
    """topp writes result.json only; an infeasible start (1 m/s above the v_max of a 25 m turn) exits 1."""
    assert main(["topp", "--grid", "50", "--out", str(tmp_path / "ok")]) == 0
    run = json.loads((tmp_path / "ok" / "summary.json").read_text())["run"]
    assert run["outcome"] == "completed" and run["command_line"][1] == "topp"
    status = main(["topp", "--grid", "50", "--path", "eight-25m", "--start-speed", "79", "--out",
                   str(tmp_path / "bad")])
    run = json.loads((tmp_path / "bad" / "summary.json").read_text())["run"]
    assert status == 1 and run["exit_status"] == 1 and run["outcome"] == "failed"


def test_maneuver_line_names_a_baseline_only_when_one_ran():
    from singletrack.cli.maneuver import _baseline_text

    assert _baseline_text({"baseline_controller": None, "baseline_time_s": None}) == ""
    assert _baseline_text({"baseline_controller": "velocity field", "baseline_time_s": 12.3456}) == \
        "; baseline 12.3456 s (velocity field)"
    assert _baseline_text({"baseline_controller": "nmpc", "baseline_time_s": None}) == "; baseline no lap (nmpc)"
