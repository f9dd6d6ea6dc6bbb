"""Tracking the minimum-time lap (`singletrack.mpc.lap_tracking`, issue 19 part 1)."""

from __future__ import annotations

import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.mpc.lap_tracking import LapTrackingNMPC, OCPLapReference
from singletrack.mpc.nmpc.options import NMPCOptions
from singletrack.ocp.maneuvers.models import lap_motorcycle
from singletrack.ocp.maneuvers.options import ManeuverOptions


def _straight_reference(model, v=8.0, T=4.0, K=8):
    """Upright straight running at speed v along X: an exact equilibrium of the motorcycle.

    The rear slip ratio that balances the drag (dv_rx/dt = -0.042 m/s^2 at 8 m/s with zero inputs)
    is found by the secant method on dv_rx/dt(lambda_rs) = 0; every other input is 0.
    """
    t = np.linspace(0.0, T, K + 1)
    x = np.zeros((K + 1, model.nx))
    x[:, model.state_names.index("X")] = v * t
    x[:, model.state_names.index("v_rx")] = v
    iv, ir = model.state_names.index("v_rx"), model.control_names.index("lambda_rs")

    def accel(lam):
        u = np.zeros(model.nu)
        u[ir] = lam
        return float(np.asarray(model.f(x[0], u, model.p_default)).ravel()[iv])

    a, b = 0.0, 1e-3
    for _ in range(30):
        fa, fb = accel(a), accel(b)
        if fb == fa:
            break
        a, b = b, b - fb * (b - a) / (fb - fa)
    assert abs(accel(b)) < 1e-12
    u = np.zeros((K, model.nu))
    u[:, ir] = b
    f0 = np.asarray(model.f(x[0], u[0], model.p_default)).ravel()
    assert np.allclose(np.delete(f0, model.state_names.index("X")), 0.0, atol=1e-12)  # an equilibrium
    return OCPLapReference(t, x, u, model.state_names, model.control_names)


def test_reference_interpolation_and_hold():
    # linear data: linear interpolation is exact; inputs are held over their interval; t wraps by the period
    t = np.array([0.0, 1.0, 3.0])
    x = np.column_stack([t, 2 * t])
    u = np.array([[5.0], [7.0]])
    r = OCPLapReference(t, x, u, ("a", "b"), ("c",))
    np.testing.assert_allclose(r.states([0.5, 2.0])[:, 1], [1.0, 4.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.controls([0.0, 0.99, 1.0, 2.9]).ravel(), [5, 5, 7, 7])
    np.testing.assert_allclose(r.states(3.5), r.states(0.5), rtol=0, atol=1e-15)
    with pytest.raises(ConfigError, match="OCPLapReference.x"):
        OCPLapReference(t, x[:2], u, ("a", "b"), ("c",))
    with pytest.raises(ConfigError, match="increasing"):
        OCPLapReference(t[::-1], x, u, ("a", "b"), ("c",))


def test_missing_names_raise():
    model = lap_motorcycle(ManeuverOptions())
    r = OCPLapReference([0.0, 1.0], np.zeros((2, 2)), np.zeros((1, 1)), ("X", "Y"), ("omega_sigma",))
    with pytest.raises(ConfigError, match="the reference has no"):
        LapTrackingNMPC(model, r)


def test_equilibrium_reference_is_held_exactly():
    # On an exact equilibrium (upright, straight, zero inputs) with the prediction model as the plant
    # and no noise, the least-squares cost is zero at the reference: the NMPC must return the
    # feed-forward (the trim input) and the state must stay on the reference (RK4 of an equilibrium is exact).
    model = lap_motorcycle(ManeuverOptions())
    ref = _straight_reference(model)
    ctrl = LapTrackingNMPC(model, ref, NMPCOptions(horizon=10, dt=0.05, mode="nlp"))  # Ipopt: tol 1e-8
    x = ref.states(0.0)[0]
    ctrl.reset(0.0, x)
    u_ff = ref.controls(0.0)[0]
    for k in range(10):
        u, info = ctrl.step(0.05 * k, ref.states(0.05 * k)[0])
        assert info["success"]
        # 1e-6: Ipopt's tolerance (1e-8) on a well-conditioned least-squares problem
        assert np.max(np.abs(u - u_ff)) < 1e-6, (u, u_ff)
        xs, _ = ctrl.plan()
        assert np.max(np.abs(xs[:, :] - ref.states(0.05 * k + 0.05 * np.arange(11)))) < 1e-6


@pytest.mark.slow  # solves the N = 40 lap OCP (about 20 s of CPU)
def test_follows_the_ocp_lap_for_one_second():
    # Outside truth: the OCP's own nodes.  Plant = prediction model (coupled_smooth), no noise, no filter.
    from singletrack.analysis.lap_tracking import optimal_lap, run_lap_tracking

    ref = optimal_lap(N=40)
    assert ref.period == pytest.approx(7.730, abs=2e-3)  # the verified optimum (docs/reproduction.md)
    run = run_lap_tracking(ref, noise=False, plant_tire="coupled_smooth", filtered=False, t_final=1.0)
    ds = run.dataset
    t = ds["time"].values
    for k in np.flatnonzero(ref.t_nodes <= 1.0):
        i = int(np.argmin(np.abs(t - ref.t_nodes[k])))
        assert abs(t[i] - ref.t_nodes[k]) <= 0.0025
        dX = abs(ds["X"].values[i] - ref.x_nodes[k, ref.state_names.index("X")])
        dY = abs(ds["Y"].values[i] - ref.x_nodes[k, ref.state_names.index("Y")])
        dphi = abs(ds["phi_b"].values[i] - ref.x_nodes[k, ref.state_names.index("phi_b")])
        # 5 cm (a thirtieth of the +-1.5 m corridor; includes up to 2.5 ms of sampling offset at
        # ~10 m/s) and 1 deg (twice the OCP refinement's 0.5 deg re-simulation criterion)
        assert max(dX, dY) < 0.05, (k, dX, dY)
        assert np.degrees(dphi) < 1.0, (k, np.degrees(dphi))


def test_compare_registers_the_ocp_scenarios_with_the_issue_keys():
    # the names scripts rely on (issue 19, What 4), in the analysis registry and the CLI's copy of it
    from singletrack.analysis.compare.optimal import OPTIMAL_SCENARIOS, optimal_entry
    from singletrack.cli.compare import OPTIMAL_SCENARIOS as CLI_NAMES

    assert OPTIMAL_SCENARIOS == CLI_NAMES == ("agile-eight-optimal", "eight-optimal", "eight-path-launch")
    e = optimal_entry({"lap_time_s": None, "wheel_lift": np.bool_(True), "ocp_lap_time_s": 7.996,
                       "_distance": np.zeros(3), "t_end_s": 2.0})
    assert e["lap_time_s"] is None and e["wheel_lift"] is True and e["ocp_lap_time_s"] == 7.996
    assert "_distance" not in e and e["t_end_s"] == 2.0
    with pytest.raises(ConfigError, match="scenario"):
        from singletrack.analysis.compare.optimal import run_optimal_scenario

        run_optimal_scenario("agile-eight", "/nonexistent")


def test_load_margin_is_refused_where_it_has_no_meaning():
    from singletrack.ocp.maneuvers.laps import build_maneuver

    with pytest.raises(ConfigError, match="load_margin"):
        build_maneuver("eight-laptime", ManeuverOptions(N=8), load_margin=-1.0)
    with pytest.raises(ConfigError, match="lane-change"):
        build_maneuver("lane-change", ManeuverOptions(N=8), load_margin=250.0)


def test_shortened_eight_lap_on_the_noisy_plant_keeps_both_wheels_down():
    # The eight-optimal reference (the lap OCP of (2.66) with loads >= 250 N and the corridor 1.4 m,
    # analysis.compare.optimal.EIGHT_LAP), its first 4 s in closed loop on the exact-tire plant with the
    # Sec. 2.6.3 noise: the stretch where the lap without the margin lifts the front wheel (3.30 s: it
    # accelerates out of the first curve at the wheelie limit, front load 2 N in the OCP).
    from singletrack.analysis.compare.optimal import EIGHT_LAP, LOAD_MARGIN
    from singletrack.analysis.lap_tracking import optimal_lap, run_lap_tracking

    ref = optimal_lap("eight-laptime", **EIGHT_LAP)
    model = lap_motorcycle(ManeuverOptions())
    # the OCP's own loads, re-evaluated from its nodes by the model's output function (2.31): the bound
    # holds to Ipopt's tolerance (1e-8 on F/(m g), 2.7e-5 N; 1e-3 N is ample) and is active (the lap
    # rides it: the bound binds at the collocation points, the nodes are the intervals' ends: 251.4 N measured)
    ix = [ref.state_names.index(n) for n in model.state_names]
    iu = [ref.control_names.index(n) for n in model.control_names]
    low = min(min(float(o["F_fz"]), float(o["F_rz"]))
              for o in (model.output_function(x=ref.x_nodes[k, ix], u=ref.u_nodes[k, iu], p=model.p_default)
                        for k in range(ref.u_nodes.shape[0])))
    assert LOAD_MARGIN - 1e-3 <= low < LOAD_MARGIN + 5.0, low
    run = run_lap_tracking(ref, t_final=4.0, curve="eight-laptime", load_margin=LOAD_MARGIN)
    m = run.metrics
    assert m["t_end_s"] == pytest.approx(4.0)  # no fall
    assert not m["wheel_lift"] and m["min_normal_load_N"] > 0.0, m["min_normal_load_N"]
    assert m["max_path_distance_m"] <= 1.5  # the optimum's corridor (the reference keeps 1.4 m)
    assert m["fallbacks"] == 0
    # on the OCP's schedule: the position at 4 s within 0.5 m of the reference's (2.5 x the Bryson
    # position unit 0.2 m of the tracking cost)
    ds = run.dataset
    xr = ref.states(ds["time"].values[-1])[0]
    err = np.hypot(ds["X"].values[-1] - xr[ref.state_names.index("X")], ds["Y"].values[-1] - xr[ref.state_names.index("Y")])
    assert err < 0.5, err


def test_closed_loop_progress_reports_each_tenth_and_keeps_the_stop_rule():
    from singletrack.analysis.lap_tracking import closed_loop_progress

    lines = []

    def fall(t, x):
        return "fall" if x[0] > 1.0 else None

    watch = closed_loop_progress(fall, 2.0, lines.append)
    out = [watch(t, np.array([0.0])) for t in np.arange(0.0, 2.0 + 1e-9, 0.005)]  # the plant's 5 ms steps
    assert len(lines) == 10 and "t =  2.00 / 2.00 s" in lines[-1] and "t =  0.20 / 2.00 s" in lines[0]
    assert all(o is None for o in out) and watch(2.0, np.array([2.0])) == "fall"
    assert closed_loop_progress(fall, 2.0, None) is fall
