"""The launch from walking pace (issue 19, part 3): the launch OCP and the first seconds in closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.ocp.maneuvers.launch import (
    LaunchOptions,
    authority_crossing_speed,
    build_launch,
    low_speed_report,
    steering_authority,
)
from singletrack.ocp.maneuvers.models import lap_motorcycle
from singletrack.ocp.maneuvers.options import ManeuverOptions

PARAMS = lap_motorcycle(ManeuverOptions()).info.params


def test_authority_crossing_matches_the_printed_derivation():
    # docs/reproduction.md (eight-path row): the authority changes sign at v = 1.3 m/s with Table 2.1
    vc = authority_crossing_speed(PARAMS)
    assert round(vc, 1) == 1.3
    assert steering_authority(PARAMS, vc) == pytest.approx(0.0, abs=1e-12)
    assert steering_authority(PARAMS, 0.1) > 0 > steering_authority(PARAMS, 2.0)


def test_low_speed_report_closed_forms():
    t = np.linspace(0.0, 1.0, 101)
    v = 0.1 + 10.0 * t  # crosses 1.314 m/s at t = 0.1214 -> sample 13 (0.13 s)
    r = low_speed_report(t, v, PARAMS)
    assert r["crossing_time_s"] == pytest.approx(0.13, abs=1e-12)
    assert r["slip_factor_at_start"] == pytest.approx(0.1 / math.sqrt(0.1**2 + 0.5**2), rel=1e-12)
    assert r["regularized_1pct_speed_m_s"] == pytest.approx(3.53, abs=5e-3)  # the note's 3.53 m/s


def test_bad_options_raise():
    with pytest.raises(ConfigError, match="LaunchOptions.v_min"):
        LaunchOptions(v0=0.1, v_min=0.2)
    with pytest.raises(ConfigError, match="start_intervals"):
        LaunchOptions(N=10, start_intervals=10)
    with pytest.raises(ConfigError, match="x_join lacks"):
        build_launch({"tau": 3.0})
    with pytest.raises(ConfigError, match="actuator_limits"):
        build_launch({n: 0.0 for n in ("X", "Y", "psi", "phi_b", "dphi_b", "v_ry", "sigma")} | {"v_rx": 8.0, "tau": 3.0},
                     LaunchOptions(actuator_limits={"nu": (0, 1)}))


def test_actuator_limits_are_the_projects_type():
    from singletrack.analysis.compare.cases import ACTUATOR_LIMITS
    from singletrack.models.limits import ActuatorLimits

    o = LaunchOptions(actuator_limits={"lambda_rs": (-0.1, 0.1)})
    assert isinstance(o.actuator_limits, ActuatorLimits) and o.actuator_limits["lambda_rs"] == (-0.1, 0.1)
    assert hash(LaunchOptions(actuator_limits=ACTUATOR_LIMITS)) == hash(LaunchOptions(actuator_limits=ACTUATOR_LIMITS))
    with pytest.raises(ConfigError, match="actuator_limits"):
        LaunchOptions(actuator_limits=[("lambda_rs", -0.1, 0.1)])


def test_substeps_make_the_walking_pace_prediction_stable():
    # Outside truth: over one NMPC interval (0.05 s) at the launch's start (0.1 m/s, the OCP's traction
    # input) RK4's map of the linearized model is R(hA)^n, R(z) = sum_k z^k / k! (k <= 4), whose
    # eigenvalues are R(h lambda)^n; the exact map's are exp(0.05 lambda).  The model's own unstable roll
    # mode (+3.6 1/s) grows by exp(0.18) = 1.2 per interval either way; the lateral tire mode (-857 1/s)
    # decays in truth.  The comparison's 4 substeps blow it up (the cause of the front lift at t = 0);
    # `stable_rk4_substeps`' choice keeps RK4's largest factor at the exact one.
    import casadi as ca

    from singletrack.mpc.launch import RK4_REAL_STABILITY, stable_rk4_substeps

    model = lap_motorcycle(ManeuverOptions())
    x = np.zeros(model.nx)
    x[model.state_names.index("v_rx")] = 0.1
    u = np.array([0.0026, 0.0001, -0.0648])  # the launch OCP's first input (omega_sigma, lambda_fs, lambda_rs)
    xs = ca.SX.sym("x", model.nx)
    A = np.asarray(ca.Function("A", [xs], [ca.jacobian(model.f(xs, ca.DM(u), model.p_default), xs)])(x))

    lam = np.linalg.eigvals(A)

    def rho(n):
        z = lam * 0.05 / n
        return float(np.max(np.abs(sum(z**k / math.factorial(k) for k in range(5)) ** n)))

    exact = float(np.max(np.abs(np.exp(0.05 * lam))))
    n = stable_rk4_substeps(model, x, u, 0.05)
    assert rho(4) > 1e6 * exact  # |lambda| h = 10.7 at h = 12.5 ms: the prediction blows up over one interval
    # RK4's error on the roll mode over 0.05 s is ~(0.18)^5 / 120 = 2e-6 relative: 1e-4 is ample
    assert rho(n) == pytest.approx(exact, rel=1e-4)
    assert n * RK4_REAL_STABILITY * 0.75 >= 0.05 * float(np.max(np.abs(lam)))
    assert stable_rk4_substeps(model, x, u, 0.05, fraction=1.0) < n  # the margin costs substeps
    with pytest.raises(ConfigError, match="dt"):
        stable_rk4_substeps(model, x, u, 0.0)


def test_first_seconds_pass_through_the_sign_change_without_a_fall():
    # A launch with the speed join (tau = 10 of (2.66), the crossing the full launch joins, at 12 m/s; the
    # comparison's actuator limits, 250 N load margin) tracked by the lap-tracking NMPC on the exact-tire
    # plant with the Sec. 2.6.3 noise for 2 s, with the launch's NMPC options (the RK4 substeps of a stable
    # prediction at 0.1 m/s).  The run and its 2 s horizon end before the OCP's T: an `OCPLapReference`
    # is periodic, and past T it would wrap to the 0.1 m/s start (a shorter launch, to tau = 3 in 2.3 s,
    # lifted a wheel at 0.3 s, where the horizon reached T).
    from singletrack.analysis.compare.cases import ACTUATOR_LIMITS
    from singletrack.analysis.compare.metrics import normal_load_stats, solver_stats
    from singletrack.analysis.lap_tracking import run_lap_tracking
    from singletrack.analysis.launch import launch_nmpc_options
    from singletrack.mpc.lap_tracking import OCPLapReference

    o = LaunchOptions(N=40, start_intervals=15, actuator_limits=ACTUATOR_LIMITS, load_margin=250.0)
    from singletrack.ocp.maneuvers.models import lissajous_reference

    Xj, Yj = np.asarray(lissajous_reference("eight-laptime").evaluate(10.0, 0), dtype=float)[0]
    x_join = {n: 0.0 for n in ("psi", "phi_b", "dphi_b", "v_ry", "sigma")} | {"X": Xj, "Y": Yj, "v_rx": 12.0, "tau": 10.0}
    ocp, md, guess = build_launch(x_join, o, join="speed")
    res = ocp.solve("ipopt", options={"max_iter": o.max_iter}, initial_guess=guess)
    assert res.success, res.message
    assert res.state("v_rx")[0] == pytest.approx(0.1) and res.state("v_rx")[-1] == pytest.approx(12.0)
    # the OCP's controls re-integrated (CVODES) reproduce its states: 5 cm, 1 deg (the laps' criteria x 5 and x 2)
    from singletrack.ocp.maneuvers.laps import verification_errors

    dpos, droll = verification_errors(res, md)
    assert dpos < 0.05 and droll < 1.0, (dpos, droll)
    ref = OCPLapReference.from_result(res, lap_motorcycle(ManeuverOptions()))
    opts = launch_nmpc_options(ref)
    assert opts.substeps > 4
    T = 2.0
    assert T + opts.horizon * opts.dt < res.t_final  # the reference does not wrap within the run
    run = run_lap_tracking(ref, t_final=T, curve="eight-laptime", load_margin=250.0, actuator_limits=ACTUATOR_LIMITS,
                           options=opts)
    ds = run.dataset
    # no wheel lift, from t = 0 on (with the comparison's 4 substeps: -1540 N at t = 0 on the full launch),
    # and every QP solved (4 substeps: the first three fail)
    loads = normal_load_stats(ds)
    assert loads["wheel_lift_time_s"] is None and loads["min_normal_load_N"] > 0.0, loads
    assert solver_stats(ds, "nmpc")["fallbacks"] == 0
    t, v, phi = ds["time"].values, ds["v_rx"].values, ds["phi_b"].values
    assert t[-1] == pytest.approx(T)  # not stopped by the comparison's fall rule
    vc = authority_crossing_speed(PARAMS)
    assert v[0] == pytest.approx(0.1) and v[-1] > 2 * vc  # through the sign change, with room
    assert np.sign(steering_authority(PARAMS, v[0])) == 1 and np.sign(steering_authority(PARAMS, v[-1])) == -1
    # no fall: the roll follows the OCP's within 5 deg (the lap tracking's Bryson roll unit 3 deg, plus the
    # 0.3 deg noise and the filter), far from the comparison's fall limit
    from singletrack.analysis.compare.cases import CompareOptions

    phi_ref = ref.state("phi_b", t)
    err = np.degrees(np.max(np.abs(phi - phi_ref)))
    assert err < 5.0, err
    assert np.degrees(np.max(np.abs(phi))) < CompareOptions().fall_roll_deg
