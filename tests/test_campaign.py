"""Campaign specs, store and summary (issue 17) without a cluster: validation, sampling, atomic records, CIs."""

import json
import math
import sqlite3

import numpy as np
import pytest

from singletrack.analysis.campaign import (
    DEFAULT_PERTURBATIONS,
    Case,
    Choice,
    Normal,
    PerturbationSpec,
    Record,
    RecordStore,
    SuccessTally,
    Uniform,
    binomial_ci95,
    execute,
    failure_mode,
    load_records,
    parse_perturbations,
    probe_case,
    robustness_cases,
)
from singletrack.analysis.campaign.cases import probe_value
from singletrack.errors import ConfigError


# --------------------------------------------------------------------------- perturbation specs
@pytest.mark.parametrize("spec", [
    {"mass": Uniform(0.8, 1.2)},                       # unknown quantity
    {"m": Uniform(-0.1, 1.2)},                         # a negative mass factor
    {"m": Uniform(0.0, 1.2)},                          # a zero mass factor (open lower bound)
    {"h_b": Normal(1.0, 0.1)},                         # untruncated normal reaches h_b <= 0
    {"delay": Choice((0.0, -0.01))},                   # negative delay
    {"noise": Uniform(-1.0, 2.0)},                     # negative noise factor
])
def test_perturbation_spec_rejects_impossible(spec):
    with pytest.raises(ConfigError):
        PerturbationSpec(spec)


@pytest.mark.parametrize("make", [
    lambda: Uniform(1.2, 0.8),                         # reversed interval
    lambda: Uniform(float("nan"), 1.0),
    lambda: Normal(1.0, -0.1),                         # negative std
    lambda: Normal(1.0, 0.01, 2.0, 3.0),               # window holds ~0 of the mass
    lambda: Choice(()),
])
def test_distributions_reject_bad_parameters(make):
    with pytest.raises(ConfigError):
        make()


@pytest.mark.parametrize("items", [["m=uniform:0.8"], ["m=gauss:1,2"], ["mass=uniform:0.8,1.2"], ["m"],
                                   ["h_b=normal:1,0.1"], ["m=uniform:a,b"]])
def test_parse_perturbations_rejects(items):
    with pytest.raises(ConfigError):
        parse_perturbations(items)


def test_parse_perturbations_overrides_and_removes():
    spec = parse_perturbations(["m=normal:1,0.05,0.8,1.2", "delay=none"])
    d = dict(spec.distributions)
    assert d["m"] == Normal(1.0, 0.05, 0.8, 1.2)
    assert "delay" not in d
    assert d["h_b"] == dict(DEFAULT_PERTURBATIONS.distributions)["h_b"]


def test_samples_are_reproducible_and_independent_of_the_campaign_size():
    # Sample i comes from default_rng([seed, i]): it does not depend on the other samples.
    a = [DEFAULT_PERTURBATIONS.sample(7, i) for i in range(5)]
    b = DEFAULT_PERTURBATIONS.sample(7, 3)
    assert a[3] == b
    assert a[0] != DEFAULT_PERTURBATIONS.sample(8, 0)
    for s in a:
        assert 0.8 <= s["m"] <= 1.2 and 0.8 <= s["h_b"] <= 1.2 and 1.0 <= s["noise"] <= 3.0
        assert s["delay"] in (0.0, 0.01, 0.02)


def test_normal_draws_match_the_truncated_distribution():
    # 4000 draws of N(1, 0.1) truncated to [0.9, 1.3]: mean against the closed-form truncated mean.
    # Tolerance: 4 standard errors of the sample mean (sd of the truncated law ~0.07 / sqrt(4000)).
    from scipy.stats import truncnorm

    spec = PerturbationSpec({"m": Normal(1.0, 0.1, 0.9, 1.3)})
    v = np.array([spec.sample(0, i)["m"] for i in range(4000)])
    law = truncnorm(-1.0, 3.0, loc=1.0, scale=0.1)
    assert v.min() >= 0.9 and v.max() <= 1.3
    assert abs(v.mean() - law.mean()) < 4 * law.std() / math.sqrt(v.size)


def test_delay_is_rounded_to_the_plant_step():
    spec = PerturbationSpec({"delay": Uniform(0.0, 0.03)})
    for i in range(50):
        d = spec.sample(1, i)["delay"]
        assert abs(d / 0.005 - round(d / 0.005)) < 1e-9


def test_robustness_cases_validate_before_running():
    with pytest.raises(ConfigError):
        robustness_cases("no-such-scenario", ("eic",), 2, 0, 1.0)
    with pytest.raises(ConfigError):
        robustness_cases("eight-tracking", ("eic", "pid"), 2, 0, 1.0)
    with pytest.raises(ConfigError):
        robustness_cases("eight-tracking", ("eic",), 0, 0, 1.0)
    with pytest.raises(ConfigError):
        robustness_cases("eight-tracking", ("eic",), 2, 0, -1.0)
    cases = robustness_cases("eight-tracking", ("eic", "velocity-field"), 3, 5, 1.0)
    assert [c.case_id for c in cases] == ["eic/0000", "velocity-field/0000", "eic/0001", "velocity-field/0001",
                                          "eic/0002", "velocity-field/0002"]
    # common random numbers: both controllers of one sample see the same plant and the same noise seed
    assert cases[0].params["m"] == cases[1].params["m"] and cases[0].seed == cases[1].seed
    assert cases[0].params["m"] != cases[2].params["m"]


def test_case_rejects_non_json_params():
    with pytest.raises(ConfigError):
        Case("a", {"x": object()})
    with pytest.raises(ConfigError):
        Case("a", {"x": float("inf")})
    with pytest.raises(ConfigError):
        Case("", {})


# --------------------------------------------------------------------------- store
def _rec(i, status="done"):
    return Record(f"c{i}", "m:f", {"x": i}, i, status, {"value": float(i)}, wall_time_s=0.1, cpu_time_s=0.1,
                  worker="w", version="0", artifacts={"blob": bytes([i])})


def test_store_commits_each_record_and_refuses_duplicates(tmp_path):
    path = tmp_path / "records.sqlite"
    with RecordStore(path) as store:
        assert store.put(_rec(1)) and store.put(_rec(2, "failed"))
        assert not store.put(_rec(1))          # a second record of c1 is refused ...
        assert store.duplicated_ids() == ["c1"]  # ... and reported
        assert store.count() == 2
    with RecordStore(path) as store:            # reopened: everything committed is there, once
        assert store.done_ids() == {"c1", "c2"}
        assert store.artifact("c2", "blob") == bytes([2])
        assert store.duplicated_ids() == []
    df = load_records(tmp_path)
    assert list(df["case_id"]) == ["c1", "c2"] and list(df["metrics.value"]) == [1.0, 2.0]
    assert list(df["status"]) == ["done", "failed"]
    # plain SQL works too (the store is a documented SQLite file)
    with sqlite3.connect(path) as db:
        assert db.execute("SELECT COUNT(*) FROM records").fetchone()[0] == 2


def test_store_rejects_another_plan(tmp_path):
    cases = [Case("a", {}, 0)]
    with RecordStore(tmp_path / "s.sqlite") as store:
        store.plan(cases, "f1", "m:f")
        store.plan(cases, "f1", "m:f")          # the same plan again: fine
        with pytest.raises(ConfigError):
            store.plan(cases, "f2", "m:f")


def test_execute_records_exceptions_with_traceback():
    ok = execute(probe_case, Case("a", {"x": 2.0}, 3))
    assert ok.status == "done" and ok.metrics["value"] == probe_value({"x": 2.0}, 3) and ok.traceback == ""
    bad = execute(probe_case, Case("b", {"fail": True}, 0))
    assert bad.status == "failed" and "RuntimeError: probe case asked to fail" in bad.traceback
    assert bad.version and bad.worker


# --------------------------------------------------------------------------- summary
def test_binomial_ci_matches_closed_forms():
    # Clopper-Pearson: k = 0 gives [0, 1 - (alpha/2)^(1/n)], k = n gives [(alpha/2)^(1/n), 1].
    n = 37
    lo, hi = binomial_ci95(0, n)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-10)
    lo, hi = binomial_ci95(n, n)
    assert lo == pytest.approx(0.025 ** (1 / n), rel=1e-10) and hi == 1.0
    # interior k: the beta quantiles of the Clopper-Pearson construction
    from scipy.stats import beta

    lo, hi = binomial_ci95(6, 8)
    assert lo == pytest.approx(beta.ppf(0.025, 6, 3), rel=1e-8) and hi == pytest.approx(beta.ppf(0.975, 7, 2),
                                                                                        rel=1e-8)
    assert binomial_ci95(0, 0) is None


def test_success_tally_counts_modes():
    def rec(ctrl, status, **m):
        return Record(f"{ctrl}{len(m)}{status}{m.get('success_reason', '')}", "f", {"controller": ctrl}, 0, status, m)

    t = SuccessTally(("eic", "nmpc"))
    t.add(rec("eic", "done", success=True, success_reason="ok", rms_position_error_m=0.1))
    t.add(rec("eic", "done", success=False, success_reason="fell at 1.20 s"))
    t.add(rec("eic", "done", success=False, success_reason="wheel lift at 0.30 s"))
    t.add(rec("nmpc", "failed"))
    d = t.as_dict()
    assert d["success_rate"]["eic"]["successes"] == 1 and d["success_rate"]["eic"]["n"] == 3
    assert d["failure_modes"]["eic"]["fall"] == 1 and d["failure_modes"]["eic"]["wheel_lift"] == 1
    assert d["success_rate"]["nmpc"] == {"successes": 0, "n": 1, "rate": 0.0, "ci95": binomial_ci95(0, 1)}
    assert d["failure_modes"]["nmpc"]["engine_failure"] == 1
    assert d["errors"]["eic"]["rms_position_error_m"]["median"] == 0.1
    json.dumps(d, allow_nan=False)
    assert failure_mode(rec("eic", "done", success=False, success_reason="error 6.00 m")) == "position_error"
