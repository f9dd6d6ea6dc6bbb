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


def test_first_seconds_pass_through_the_sign_change_without_a_fall():
    # A short launch (speed join: tau = 3 of (2.66) at 8 m/s, the comparison's actuator limits, 250 N load
    # margin) tracked by the lap-tracking NMPC on the exact-tire plant with the Sec. 2.6.3 noise for 1.2 s.
    from singletrack.analysis.compare.cases import ACTUATOR_LIMITS
    from singletrack.analysis.lap_tracking import run_lap_tracking
    from singletrack.mpc.lap_tracking import OCPLapReference

    o = LaunchOptions(N=30, start_intervals=10, actuator_limits=ACTUATOR_LIMITS.as_dict(), load_margin=250.0)
    from singletrack.ocp.maneuvers.models import lissajous_reference

    X3, Y3 = np.asarray(lissajous_reference("eight-laptime").evaluate(3.0, 0), dtype=float)[0]
    x_join = {n: 0.0 for n in ("psi", "phi_b", "dphi_b", "v_ry", "sigma")} | {"X": X3, "Y": Y3, "v_rx": 8.0, "tau": 3.0}
    ocp, md, guess = build_launch(x_join, o, join="speed")
    res = ocp.solve("ipopt", options={"max_iter": o.max_iter}, initial_guess=guess)
    assert res.success, res.message
    assert res.state("v_rx")[0] == pytest.approx(0.1) and res.state("v_rx")[-1] == pytest.approx(8.0)
    # the OCP's controls re-integrated (CVODES) reproduce its states: 5 cm, 1 deg (the laps' criteria x 5 and x 2)
    from singletrack.ocp.maneuvers.laps import verification_errors

    dpos, droll = verification_errors(res, md)
    assert dpos < 0.05 and droll < 1.0, (dpos, droll)
    ref = OCPLapReference.from_result(res, lap_motorcycle(ManeuverOptions()))
    run = run_lap_tracking(ref, t_final=1.2, curve="eight-laptime", load_margin=250.0, actuator_limits=ACTUATOR_LIMITS)
    ds = run.dataset
    t, v, phi = ds["time"].values, ds["v_rx"].values, ds["phi_b"].values
    assert t[-1] == pytest.approx(1.2)  # not stopped by the comparison's fall rule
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
