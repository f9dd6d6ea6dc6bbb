"""The Ch.2 scenarios: stable metric keys, the CLI, and the path-following error bound."""

from __future__ import annotations

import json
import math

import numpy as np

from singletrack.analysis.metrics import METRIC_KEYS
from singletrack.analysis.scenarios import run_scenario
from singletrack.cli import main


def test_metrics_have_the_stable_keys_and_files_are_written(tmp_path):
    result = run_scenario("general", out=tmp_path, t_final=8.0)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert set(METRIC_KEYS) <= set(m)
    for k in METRIC_KEYS:
        assert m[k] is None or math.isfinite(m[k]), k
    for name in ("trajectory.nc", "trajectory.png", "states.png", "slips.png", "error.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert m["termination"] == "completed" and m["lap_time_s"] is None  # 8 s of a 168 s lap
    assert result.metrics == m


def test_eight_path_augmented_stays_within_the_field_basin():
    """Velocity field (augmented) on (2.66), §2.6.3 noise, seed 0, one lap.

    Bound: with the errors scaled by L = 10 m the field's correction term
    sin(e/L) points back to the path while |e| < pi L; we require the error to
    stay within a quarter of that, pi L / 4 = 7.85 m, where sin is still within
    10% of linear, so the field acts as designed.
    """
    m = run_scenario("eight-path", v0=0.0, variant="augmented", t_final=42.0, seed=0).metrics
    assert m["termination"] == "completed"
    assert m["max_position_error_m"] < math.pi * 10.0 / 4
    assert m["lap_time_s"] is not None and 38.0 < m["lap_time_s"] < 42.0  # tau_dot stays close to 1


def test_text_variant_from_0_1_m_s_is_reported_as_a_fall_not_hidden():
    """The printed scenario starts at 0.1 m/s: below ~1.3 m/s steering cannot balance the model (reproduction.md)."""
    m = run_scenario("eight-path", t_final=10.0).metrics
    assert m["termination"] == "stop_when" and "phi_b" in m["termination_detail"]


def test_closed_loop_cli(tmp_path, capsys):
    assert main(["closed-loop", "--scenario", "eight-tracking", "--t-final", "3", "--out", str(tmp_path)]) == 0
    assert "eight-tracking (eic)" in capsys.readouterr().out
    assert json.loads((tmp_path / "metrics.json").read_text())["controller"] == "eic"
    assert np.isfinite(json.loads((tmp_path / "metrics.json").read_text())["rms_position_error_m"])
