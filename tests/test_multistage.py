"""Robust multi-stage NMPC (`MultiStageNMPC`, `ScenarioTree`): a 2-scenario tree on the eight-tracking start.

Short horizons (N = 8) and CasADi's virtual machine (``codegen=False``) keep each build to a few
seconds; qpOASES (an active-set solver: it solves each QP exactly, to rounding) makes the
comparisons exact rather than to an iterative solver's tolerance.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from singletrack.analysis.compare.cases import CompareOptions, prediction_tire, tire_set_motorcycle
from singletrack.analysis.scenarios import SCENARIOS, scenario_initial_state, scenario_reference
from singletrack.errors import ConfigError
from singletrack.mpc.nmpc import MultiStageNMPC, NMPCTracking, ScenarioTree
from singletrack.mpc.nmpc.scenarios import TIRE_STIFFNESS

SCENARIO = "eight-tracking"


@pytest.fixture(scope="module")
def setup():
    o = CompareOptions()
    spec = replace(SCENARIOS[SCENARIO], v0=None)
    plant = tire_set_motorcycle(spec.tire, o)
    reference = scenario_reference(SCENARIO)
    prediction = tire_set_motorcycle(prediction_tire(spec.tire), o)
    options = replace(o.nmpc, horizon=8, codegen=False, qpsol="qpoases", init_iterations=5)
    return prediction, reference, options, scenario_initial_state(plant, reference, spec)


def _nominal(setup):
    prediction, reference, options, _x0 = setup
    return NMPCTracking(prediction, reference, options)


def test_identical_two_scenario_tree_moves_as_the_nominal_nmpc(setup):
    """Two identical scenarios with weights of mean 1: the stacked QP is twice the nominal one (the
    Levenberg-Marquardt term included) plus equality rows its symmetric solution meets, so the
    first move is the nominal NMPC's over several closed-loop steps."""
    x0 = setup[3]
    nominal = _nominal(setup)
    # without the tree's own load bounds (the nominal NMPC has none)
    tree = MultiStageNMPC(_nominal(setup), ScenarioTree(scenarios=[{}, {}]), load_margin=None)
    assert tree.S == 2 and tree.problem.nw == 2 * nominal.problem.nw
    for k in range(4):
        ua, ia = nominal.step(0.02 * k, x0)
        ub, ib = tree.step(0.02 * k, x0)
        assert ia["success"] and ib["success"]
        # 1e-8: both QPs are solved exactly by the active-set qpOASES; what is left is the rounding of a
        # KKT system of twice the size and twice the scale (measured 1e-12..4e-10 with OSQP's polish).
        np.testing.assert_allclose(ub, ua, rtol=0, atol=1e-8)
        assert ib["cost"] == pytest.approx(2 * ia["cost"], rel=1e-8)  # S x the nominal cost (same reason)


def test_two_scenario_tree_shares_its_first_input_only(setup):
    """Nominal and h_b x1.3: the first inputs of the two plans are equal (non-anticipativity), the
    later ones differ (recourse), and the applied control is the shared first input."""
    x0 = setup[3]
    tree = MultiStageNMPC(_nominal(setup), ScenarioTree(scenarios=[{}, {"h_b": 1.3}]))
    for k in range(3):
        u, info = tree.step(0.02 * k, x0)
        assert info["success"]
        (X1, U1), (X2, U2) = tree.scenario_plans()
        # 1e-9: an equality row of the QP, met exactly by the active-set solver (to rounding)
        np.testing.assert_allclose(U2[0], U1[0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(u, np.clip(U1[0, :3], tree._u_lower, tree._u_upper), rtol=0, atol=1e-12)
        # the shared root: x_0 = x_meas is an equality row of each scenario (met to rounding)
        np.testing.assert_allclose(X2[0], X1[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(X1[0], x0, rtol=0, atol=1e-12)
        assert np.max(np.abs(U2[1:] - U1[1:])) > 1e-4  # the scenarios' recourse differs
        assert np.max(np.abs(X2[-1] - X1[-1])) > 1e-4  # and so do their predictions


def _planned_loads(tree, model):
    """The smaller normal load (2.31) of each scenario's plan per stage, shape ``(S, N)``, N."""
    f = model.output_function
    out = []
    for s, (X, U) in enumerate(tree.scenario_plans()):
        p = model.p_default * tree.scales[s]
        out.append([min(float(f(x=X[k], u=U[k], p=p)["F_fz"]), float(f(x=X[k], u=U[k], p=p)["F_rz"]))
                    for k in range(U.shape[0])])
    return np.array(out)


def test_soft_load_bounds_raise_every_scenarios_planned_loads(setup):
    """The soft bounds ``F_fz, F_rz >= margin`` of every scenario (stage 0 included: its load depends
    on the applied input).  From the eight-tracking start, without them the h_b x1.3 scenario plans
    a rear load of ~530 N (braking transfers load to the front); with the margin at half the weight
    ``m g / 2`` (both loads can meet it only together, at one longitudinal acceleration) every
    scenario's smaller load rises to within 5 % of it on every stage."""
    prediction, x0 = setup[0], setup[3]
    st = prediction.output_function(x=x0, u=np.zeros(3), p=prediction.p_default)
    half = 0.5 * (float(st["F_fz"]) + float(st["F_rz"]))  # m g / 2: (2.31) sums to m g
    lows = {}
    for margin in (None, half):
        tree = MultiStageNMPC(_nominal(setup), ScenarioTree(scenarios=[{}, {"h_b": 1.3}]), load_margin=margin)
        assert tree._ns == (0 if margin is None else 4)  # one slack per load and scenario
        for k in range(3):
            _u, info = tree.step(0.02 * k, x0)
            assert info["success"]
        lows[margin] = _planned_loads(tree, prediction)
    assert lows[None].min() < 0.5 * half  # the bound is active: without it a load falls far below
    # 5 %: the quadratic penalty is not exact (the violation shrinks as 1/weight) and RTI plans are one
    # Gauss-Newton step from the nonlinear loads; measured 1300 N against the margin of 1345 N
    assert lows[half].min() > 0.95 * half
    assert lows[half][:, 0].min() > 0.95 * half  # stage 0: the measured state with the applied input


@pytest.mark.parametrize("margin, match", [
    (float("nan"), "load_margin = nan"),
    (float("inf"), "load_margin = inf"),
    ("high", "load_margin = 'high'"),
])
def test_load_margin_must_be_finite(setup, margin, match):
    with pytest.raises(ConfigError, match=match):
        MultiStageNMPC(_nominal(setup), ScenarioTree(scenarios=[{}, {}]), load_margin=margin)


@pytest.mark.parametrize("kw, match", [
    (dict(ranges={"h_x": 0.2}), "'h_x', not a parameter"),
    (dict(scenarios=[{}, {"mass": 1.2}]), "'mass', not a parameter"),
    (dict(ranges={"I_xz": 0.2}), "'I_xz' = 0.0 .* not varied"),
])
def test_scenario_names_must_be_model_parameters(setup, kw, match):
    with pytest.raises(ConfigError, match=match):
        MultiStageNMPC(_nominal(setup), ScenarioTree(**kw))


@pytest.mark.parametrize("kw, match", [
    (dict(ranges={"h_b": 1.2}), r"ranges\['h_b'\] = 1.2; accepted: 0 < r < 1"),
    (dict(ranges={"m": 0.0}), r"ranges\['m'\] = 0.0; accepted: 0 < r < 1"),
    (dict(ranges={TIRE_STIFFNESS: -0.2}), r"ranges\['tire_stiffness'\] = -0.2"),
    (dict(ranges={"m": float("nan")}), r"ranges\['m'\] = nan"),
    (dict(scenarios=[{}, {"m": -1.2}]), r"scenarios\[1\]\['m'\] = -1.2; accepted: a finite multiplier > 0"),
    (dict(scenarios=[{}, {"m": "heavy"}]), "accepted: a mapping parameter name -> number"),
    (dict(scenarios=[]), "a non-empty sequence"),
    (dict(ranges={"m": 0.2}, scenarios=[{}]), "both ranges and scenarios"),
    (dict(ranges={}), "at least one parameter range"),
    (dict(ranges={"m": 0.2}, weights=[1, 2]), "3 finite weights > 0"),
    (dict(ranges={"m": 0.2}, weights=[1, 0, 1]), "3 finite weights > 0"),
    (dict(combination="all"), "combination"),
])
def test_scenario_ranges_must_be_physical(kw, match):
    with pytest.raises(ConfigError, match=match):
        ScenarioTree(**kw)


def test_default_tree_is_h_b_mass_and_tires_at_20_percent(setup):
    tree = ScenarioTree()
    assert tree.names() == ["nominal", "h_b x1.2", "h_b x0.8", "m x1.2", "m x0.8", "tire_stiffness x1.2",
                            "tire_stiffness x0.8"]
    np.testing.assert_allclose(tree.weights, 1.0)
    scales = tree.resolve(setup[0])
    names = list(setup[0].parameter_names)
    tires = [n for n in ("k_lambda", "k_gamma", "k_phi", "k_0x", "k_0y") if n in names]
    assert tires and np.all(scales[5, [names.index(n) for n in tires]] == 1.2)
    assert np.count_nonzero(scales != 1.0) == 4 + 2 * len(tires)
    product = ScenarioTree(combination="product")
    assert len(product) == 27 and product.names()[0] == "nominal"
    assert len({s for s in product.scenarios}) == 27
    np.testing.assert_allclose(ScenarioTree(scenarios=[{}, {}], weights=[1, 3]).weights, [0.5, 1.5])


def test_compare_runs_nmpc_multistage_when_named():
    """``nmpc-multistage`` is a controller of `run_case` (not of the default set); a short run on the
    comparison's plant reports the NMPC's solver statistics."""
    from singletrack.analysis.compare import CONTROLLERS, run_case
    from singletrack.analysis.compare.cases import KNOWN_CONTROLLERS

    assert "nmpc-multistage" in KNOWN_CONTROLLERS and "nmpc-multistage" not in CONTROLLERS
    o = CompareOptions(save_datasets=False)
    o = replace(o, nmpc=replace(o.nmpc, horizon=4, codegen=False, init_iterations=2))
    res = run_case(SCENARIO, "nmpc-multistage", options=o, t_final=0.06)
    m = res.metrics
    assert m["termination"] != "exception", m["termination_detail"]
    assert m["fallbacks"] == 0 and m["solve_time_median_s"] > 0
    with pytest.raises(ConfigError, match="nmpc-multistage"):
        run_case(SCENARIO, "nmpc-robust", options=o, t_final=0.06)


def test_compile_options_reach_the_stacked_qp_data(setup, tmp_path, monkeypatch):
    """`MultiStageNMPC.compile_options` decide how its QP data are compiled: with a usable limit they run
    as C (the same function: the first moves equal the VM's to rounding), with a limit no compiler
    meets they stay in CasADi's VM (a warning, not an error)."""
    import shutil

    from singletrack.codegen import CompileOptions

    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("SINGLETRACK_CACHE_DIR", str(tmp_path))  # a fresh cache: the compiler really runs
    prediction, reference, options, x0 = setup
    tree = ScenarioTree(scenarios=[{}, {"h_b": 1.3}])
    vm = MultiStageNMPC(NMPCTracking(prediction, reference, options), tree)
    on = replace(options, codegen=True)
    compiled = MultiStageNMPC(NMPCTracking(prediction, reference, on), tree,
                              compile_options=CompileOptions(flags=("-O0",), timeout_s=600.0))
    assert compiled.problem.codegen and not vm.problem.codegen
    assert compiled.options.codegen  # the controller's options are the nominal's, unchanged
    for k in range(3):
        ua, _ = vm.step(0.02 * k, x0)
        ub, _ = compiled.step(0.02 * k, x0)
        # 1e-9: the same arithmetic in C and in the VM, solved exactly by qpOASES (rounding only)
        np.testing.assert_allclose(ub, ua, rtol=0, atol=1e-9)
    with pytest.warns(RuntimeWarning, match="virtual machine"):
        slow = MultiStageNMPC(NMPCTracking(prediction, reference, on), tree,
                              compile_options=CompileOptions(flags=("-O2",), timeout_s=1e-3))
    assert not slow.problem.codegen


@pytest.mark.parametrize("kw, match", [
    (dict(flags="-O1"), r"CompileOptions.flags = '-O1'; accepted: a tuple"),
    (dict(flags=("O1",)), "accepted: a tuple of compiler flags"),
    (dict(timeout_s=0.0), "CompileOptions.timeout_s = 0.0"),
    (dict(timeout_s=float("nan")), "CompileOptions.timeout_s = nan"),
])
def test_compile_options_are_validated(kw, match):
    from singletrack.codegen import CompileOptions

    with pytest.raises(ConfigError, match=match):
        CompileOptions(**kw)


def test_multistage_compile_options_must_be_compile_options(setup):
    with pytest.raises(ConfigError, match="MultiStageNMPC.compile_options of type float"):
        MultiStageNMPC(_nominal(setup), ScenarioTree(scenarios=[{}, {}]), compile_options=600.0)


def test_campaign_case_reports_a_controller_left_in_the_vm(monkeypatch, tmp_path):
    """`closed_loop_case`'s ``codegen_fallbacks`` counts the compile warnings of the case's own build: 0
    with a compiler, >= 1 when the compiler named by $CC does not exist (the QP data then run in the VM)."""
    import shutil

    from singletrack.analysis.campaign.cases import closed_loop_case

    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("SINGLETRACK_CACHE_DIR", str(tmp_path))
    params = {"scenario": SCENARIO, "controller": "nmpc", "t_final": 0.04, "nmpc_horizon": 4, "keep_trajectory": "none"}
    assert closed_loop_case(params, 0).metrics["codegen_fallbacks"] == 0
    monkeypatch.setenv("CC", "no-such-compiler-singletrack")
    out = closed_loop_case(params, 0).metrics
    assert out["codegen_fallbacks"] >= 1 and out["termination"] != "exception"


def test_multistage_backup_qpsol_is_validated(setup):
    with pytest.raises(ConfigError, match="MultiStageNMPC.backup_qpsol = 'ipopt'; accepted"):
        MultiStageNMPC(_nominal(setup), ScenarioTree(scenarios=[{}, {}]), backup_qpsol="ipopt")


def test_tree_of_a_path_follower_backs_up_with_osqp():
    """The path follower's second QP solver (proxqp by default) is replaced by OSQP in its tree
    (`MULTISTAGE_BACKUP_QPSOL`: proxqp did not return for minutes on the stacked QP); None removes it."""
    from singletrack.mpc.nmpc import NMPCPathFollowing
    from singletrack.mpc.nmpc.multistage import MULTISTAGE_BACKUP_QPSOL

    o = CompareOptions()
    spec = SCENARIOS["agile-eight"]
    prediction = tire_set_motorcycle(prediction_tire(spec.tire), o)
    options = replace(o.nmpc, horizon=4, codegen=False, init_iterations=2)
    nominal = NMPCPathFollowing(prediction, scenario_reference("agile-eight"), options)
    assert nominal.path_options.backup_qpsol == "proxqp" and nominal._backup_qp is not None
    tree = MultiStageNMPC(nominal, ScenarioTree(scenarios=[{}, {"h_b": 1.2}]))
    assert MULTISTAGE_BACKUP_QPSOL == "osqp" and tree.path_options.backup_qpsol == "osqp"
    assert tree._backup_qp is not None and tree._backup_qp.name() == "nmpc_ms_qp_backup"
    assert nominal.path_options.backup_qpsol == "proxqp"  # the nominal controller keeps its own
    assert MultiStageNMPC(nominal, ScenarioTree(scenarios=[{}, {}]), backup_qpsol=None)._backup_qp is None
