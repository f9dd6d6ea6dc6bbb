"""`result_summary` (the maneuver's result.json) reports the re-simulation that decided ``verified``.

Outside truth: `OCPResult.verify` run afresh on the same result; the summary
must carry its numbers without integrating again (one integration per result,
so the verdict and the figures cannot disagree).
"""

from __future__ import annotations

import math

import pytest
from test_ocp import double_integrator, min_time_di

from singletrack.analysis.maneuver_report import result_summary
from singletrack.ocp.result import OCPResult
from singletrack.ocp.transcription import TranscriptionOptions


def test_summary_reuses_the_solve_verification(monkeypatch):
    res = min_time_di(1.7, 20, TranscriptionOptions()).solve("ipopt", {"tol": 1e-10})
    assert res.verification is not None
    fresh = res.verify(double_integrator())

    def no_second_integration(self, *a, **k):
        raise AssertionError("result_summary re-simulated a result that has its verification")

    monkeypatch.setattr(OCPResult, "verify", no_second_integration)
    s = result_summary("di", res, double_integrator())
    # same integrator, tolerances and resolution: the numbers agree to CVODES' repeatability (exact here)
    assert s["max_verify_deviation"] == pytest.approx(fresh.max_state_deviation, rel=0, abs=1e-12)
    assert s["max_path_violation"] == pytest.approx(fresh.max_path_violation, rel=0, abs=1e-12)
    assert s["verified"] is True and math.isnan(s["verify_max_position_error_m"])  # no X/Y states


def test_summary_without_verification_integrates():
    res = min_time_di(1.7, 10, TranscriptionOptions()).solve(verify=False)
    assert res.verification is None
    s = result_summary("di", res, double_integrator())
    assert s["verified"] is None and s["max_verify_deviation"] < 1e-6  # bang-bang exact on the mesh
