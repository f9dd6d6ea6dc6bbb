"""metrics.json `outcome` and `t_end_s` (issue 18)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import xarray as xr

from singletrack.analysis.metrics import METRIC_KEYS, OUTCOME_KEYS, OUTCOMES, run_outcome, scenario_metrics
from singletrack.models.core import Model
from singletrack.mpc.controller import ConstantControl
from singletrack.mpc.simulation import roll_limit, simulate


def _run(termination="completed", detail="", loads=(100.0, 50.0)):
    t = np.linspace(0.0, 1.0, 5)
    ones = np.ones_like(t)
    data = {k: ("time", 0.01 * ones) for k in ("phi_b", "phi_s", "lambda_fs", "lambda_rs", "gamma_f", "gamma_r",
                                               "omega_sigma", "X", "Y")}
    data.update(F_fz=("time", loads[0] * ones), F_rz=("time", np.linspace(100.0, loads[1], 5)))
    data.update(info_X_ref=("control_time", np.zeros(4)), info_Y_ref=("control_time", np.zeros(4)))
    return xr.Dataset(data, coords={"time": t, "control_time": t[:-1]},
                      attrs={"termination": termination, "termination_detail": detail, "wall_time": 0.1})


@pytest.mark.parametrize("kw, expected", [
    ({}, "completed"),
    ({"loads": (100.0, -1.0)}, "wheel_lift"),        # rear load negative at the end
    ({"loads": (100.0, 0.0)}, "completed"),          # zero load: touching, not lifted (same rule as compare)
    ({"termination": "stop_when", "detail": "fall: |phi_b| > 60 deg"}, "fell"),
    ({"termination": "stop_when", "detail": "wall-time budget exceeded (5 s)"}, "error"),
    ({"termination": "nan_state", "detail": "phi_b"}, "error"),
    ({"termination": "integrator_error"}, "error"),
])
def test_outcome_rules(kw, expected):
    assert run_outcome(_run(**kw)) == expected


def test_metrics_carry_outcome_and_end_time():
    m = scenario_metrics(_run(loads=(100.0, -1.0)))
    assert set(METRIC_KEYS) | set(OUTCOME_KEYS) == set(m)
    assert m["outcome"] == "wheel_lift" and m["outcome"] in OUTCOMES and m["t_end_s"] == 1.0


def test_roll_limit_reason_is_classified_as_fell():
    # the real fall detector's reason, from an unstable toy: phi_b' = phi_b grows past 60 deg at t = ln(1.047/0.01)
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    m = Model.from_casadi("capsize", x, u, x + u, state_names=["phi_b"], control_names=["w"], state_units=["rad"])
    ds = simulate(m, ConstantControl([0.0]), [0.01], 10.0, 0.01, stop_when=roll_limit(m, 60.0))
    assert run_outcome(ds) == "fell"
    assert float(ds.time.values[-1]) == pytest.approx(np.log(np.radians(60.0) / 0.01), abs=0.011)  # one step
