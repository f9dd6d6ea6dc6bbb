"""The double lane change and the contact-force limits it is solved under.

Fast: the cone geometry (ISO 3888-1 widths), the yaw reaction of (2.5) from two
independent momentum balances, the dynamic normal load and the friction
ellipse against hand computations, the point-mass speed bound against the
centreline and a scaling law.  Slow: the full solve (verification, limits,
bound) and the earlier formulation's loophole.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.models.ch2_motorcycle import MotorcycleOptions, motorcycle, steady_turn
from singletrack.ocp.contact_limits import contact_forces_function, tire_peaks
from singletrack.ocp.maneuvers import (
    LaneChange,
    ManeuverOptions,
    build_lane_change,
    lane_change_guess,
    maneuver_model,
    point_mass_speed_bound,
    run_maneuver,
    verification_errors,
)
from singletrack.status import SolveStatus as Status


@pytest.fixture(scope="module")
def model():
    return motorcycle(options=MotorcycleOptions(tire="smooth"))


@pytest.fixture(scope="module")
def contact(model):
    return contact_forces_function(model)


def _params(model):
    return dict(zip(model.parameter_names, model.p_default))


def _eval(contact, model, x, u):
    return {k: np.array(v).ravel() for k, v in contact(x=x, u=u, p=model.p_default).items()}


def test_cone_envelope_matches_iso_3888_1_widths(model):
    lc = LaneChange()
    w1, w3, w5 = lc.half_widths
    # ISO 3888-1 lane widths (1.1, 1.2, 1.3) * width + 0.25 with a 0.8 m wide motorcycle
    assert (2 * w1, 2 * w3, 2 * w5) == pytest.approx((1.13, 1.21, 1.29), abs=1e-12)
    # mid-section values: the logistic blends (0.25 m) are exp(-7.5 / 0.25) ~ 1e-13 away at 7.5 m
    for X, lo, hi in ((7.5, -w1, w1), (57.5, lc.offset - w3, lc.offset + w3), (102.5, -w5, w5),
                      (30.0, -w1, lc.offset + w3), (82.5, -w5, lc.offset + w3)):
        got = lc.edges(np.array(X))
        assert float(got[0]) == pytest.approx(lo, abs=1e-6) and float(got[1]) == pytest.approx(hi, abs=1e-6)
    # the default guess (cosine centreline) stays inside the cones everywhere
    g = lane_change_guess(model, lc, 12.0)
    lo, hi = lc.edges(g.x[:, 0])
    assert np.all(g.x[:, 1] >= lo - 1e-9) and np.all(g.x[:, 1] <= hi + 1e-9)
    with pytest.raises(ConfigError):
        LaneChange(offset=0.0)
    with pytest.raises(ConfigError):
        lane_change_guess(model, lc, -1.0)


def test_centreline_curvature_max_is_the_sampled_maximum():
    lc = LaneChange()
    X = np.linspace(0.0, lc.length, 200001)
    Y = lc.centreline(X)
    dY, d2Y = np.gradient(Y, X), np.gradient(np.gradient(Y, X), X)
    kappa = np.abs(d2Y) / (1 + dY**2) ** 1.5
    # central differences on a 0.55 mm grid: O(h^2) error ~1e-9 relative, the kink at the section ends
    # smears one sample; 1e-4 relative covers both
    assert float(kappa.max()) == pytest.approx(lc.centreline_curvature_max(), rel=1e-4)


def test_yaw_reaction_agrees_between_yaw_and_longitudinal_balances(model, contact):
    # lambda from the yaw balance about B and from the longitudinal momentum balance are independent
    # Newton-Euler readings of the Lagrangian model; the lateral balance has no reaction term at all
    P = _params(model)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = np.array([0.0, 0.0, rng.uniform(-1, 1), rng.uniform(-0.9, 0.9), rng.uniform(-4, 4),
                      rng.uniform(3, 50), rng.uniform(-2, 2), rng.choice([-1, 1]) * rng.uniform(0.02, 0.5)])
        u = np.array([rng.uniform(-2, 2), rng.uniform(0, 0.08), rng.uniform(-0.08, 0.08)])
        c = _eval(contact, model, x, u)
        o = model.outputs(x, u)
        # rounding of O(1e4) N m sums: 1e-8 relative
        assert c["yaw_reaction"][0] == pytest.approx(c["lambda_long"][0], rel=1e-8, abs=1e-6)
        sig, root = x[7], math.sqrt(1 + x[7] ** 2)
        lateral = o["F_ry"] + (sig * o["F_fx"] + o["F_fy"]) / root
        assert P["m"] * c["a_B"][1] == pytest.approx(lateral, rel=1e-9, abs=1e-6)
        # the CoM's longitudinal acceleration is the model's own a_Bx output (App. B)
        assert c["a_B"][0] == pytest.approx(o["a_Bx"], rel=1e-10, abs=1e-10)


def test_steering_flick_on_a_straight_line_needs_more_than_the_rear_tire_has(model, contact):
    # upright, straight, no sliding: H_Z = I_zz psi_dot, so lambda = I_zz omega v / l - (l - l_b) F_fy
    P = _params(model)
    mu_x, mu_y = tire_peaks(model)
    assert (mu_x, mu_y) == pytest.approx((41504 * 0.1 / 1600, 23968 * math.tan(math.radians(6)) / 1600), rel=1e-12)
    v, om = 30.0, ManeuverOptions().steer_rate_max
    x = np.array([0, 0, 0, 0, 0, v, 0, 0.0])
    u = np.array([om, 0.0, 0.0])
    o, c = model.outputs(x, u), _eval(contact, model, x, u)
    lam = P["I_zz"] * om * v / P["l"] - (P["l"] - P["l_b"]) * o["F_fy"]
    assert c["yaw_reaction"][0] == pytest.approx(lam, rel=1e-9)  # rounding
    # no roll motion: the dynamic loads are (2.31)'s
    assert c["N_dyn"][0] == pytest.approx(P["m"] * P["g"], rel=1e-12)
    assert c["F_rz_dyn"][0] == pytest.approx(o["F_rz"], rel=1e-9)
    fr_r = (((o["F_rx"] / mu_x) ** 2 + ((o["F_ry"] - lam / P["l"]) / mu_y) ** 2 - o["F_rz"] ** 2)
            / (P["m"] * P["g"]) ** 2)
    assert c["friction_r"][0] == pytest.approx(fr_r, rel=1e-9)
    # lambda = 60 kg m^2 * 2 * 30 / 1.37 - 0.56 * 244 = 2491 N m: R_r = 1818 N at the rear against
    # mu_y F_rz = 1.57 * 1026 N = 1616 N (with no lateral slip force at all): outside
    assert c["friction_r"][0] > 0
    # at a tenth of the steering rate the rear reaction (~180 N) is well inside
    assert _eval(contact, model, x, u * 0.1)["friction_r"][0] < 0


def test_dynamic_load_of_a_roll_through_upright(model, contact):
    # at phi_b = 0 the CoM's vertical acceleration is h_b dphi_b^2 (down) whatever ddphi_b is
    P = _params(model)
    for w in (1.0, 3.0, math.sqrt(P["g"] / P["h_b"]), 6.0):
        x = np.array([0, 0, 0, 0, w, 20.0, 0, 0.0])
        u = np.zeros(3)
        c, o = _eval(contact, model, x, u), model.outputs(x, u)
        N = P["m"] * (P["g"] - P["h_b"] * w**2)
        assert c["N_dyn"][0] == pytest.approx(N, rel=1e-9, abs=1e-9)  # rounding
        # the split by (2.31)'s pitch balance: the load change goes l_b / l to the front
        assert c["F_fz_dyn"][0] - o["F_fz"] == pytest.approx(P["l_b"] / P["l"] * (N - P["m"] * P["g"]), abs=1e-8)
    # lift-off at dphi_b^2 = g / h_b (3.98 rad/s with Table 2.1)
    assert _eval(contact, model, np.array([0, 0, 0, 0, 4.1, 20.0, 0, 0]), np.zeros(3))["N_dyn"][0] < 0


def test_steady_turn_is_within_the_limits_at_moderate_lean(model, contact):
    # a steady turn has no roll or yaw acceleration: dynamic loads equal (2.31), and at 0.5 g the
    # tires are far from their 1.57 peak
    v, R = 15.0, 45.9  # v^2 / R = 4.9 m/s^2
    st = steady_turn(model, v, _params(model)["l"] / R)
    c, o = _eval(contact, model, st.state, st.control), model.outputs(st.state, st.control)
    assert c["a_B"][2] == pytest.approx(0.0, abs=1e-12)
    assert c["F_fz_dyn"][0] == pytest.approx(o["F_fz"], rel=1e-9) and c["F_rz_dyn"][0] == pytest.approx(o["F_rz"],
                                                                                                        rel=1e-9)
    assert c["friction_f"][0] < 0 and c["friction_r"][0] < 0


def test_point_mass_bound_lies_between_the_centreline_and_the_tightest_circle():
    lc = LaneChange()
    a = 9.81
    v = point_mass_speed_bound(lc, a)
    # the centreline is a feasible path, so the optimal path's speed is at least the centreline's
    assert v >= math.sqrt(a / lc.centreline_curvature_max())
    # necessary condition: from Y = 0 heading 0, a path with |kappa| <= K has Y(X) <= R - sqrt(R^2 - X^2),
    # R = 1/K; reaching the offset lane's lower edge at X = 47 m (8 blend lengths past its cone) needs
    # K >= 2 Y / (X^2 + Y^2)
    X = lc.l1 + lc.l2 + 2.0
    Y = float(lc.edges(np.array(X))[0])
    assert v <= math.sqrt(a * (X**2 + Y**2) / (2 * Y))
    # the bound is sqrt(a / K) with K independent of a: exact up to Ipopt's tolerance (1e-8 on K * 100)
    assert point_mass_speed_bound(lc, 4 * a) == pytest.approx(2 * v, rel=1e-6)
    # widening the cones can only help
    assert point_mass_speed_bound(lc, a, widen=0.3) > v
    with pytest.raises(ConfigError):
        point_mass_speed_bound(lc, 0.0)


def test_contact_limits_are_a_path_constraint_of_the_ocp():
    ocp, md, _ = build_lane_change(ManeuverOptions(N=8))
    assert "contact_limits" in [c.name for c in ocp._path]
    ocp_old, _, _ = build_lane_change(ManeuverOptions(N=8), contact_limits=False)
    assert "contact_limits" not in [c.name for c in ocp_old._path]


@pytest.mark.slow
def test_lane_change_solves_verifies_and_respects_the_contact_limits():
    opts = ManeuverOptions()
    res, md = run_maneuver("lane-change"), maneuver_model("lane-change")
    assert res.status in (Status.SOLVED, Status.ACCEPTABLE), res.message
    pos, roll = verification_errors(res, md)
    assert pos < 0.01 and roll < 0.5  # the criteria: 1 cm, 0.5 deg
    assert np.all(res.control("lambda_fs") == 0.0) and np.all(res.control("lambda_rs") == 0.0)  # coasting
    lo, hi = LaneChange().edges(res.state("X"))
    assert np.all(res.state("Y") >= lo - 1e-6) and np.all(res.state("Y") <= hi + 1e-6)  # Ipopt's tol with slack
    # at every node: dynamic loads >= 0 and the total contact forces within the friction ellipse
    c = {k: np.array(v).ravel() for k, v in
         contact_forces_function(md).map(res.N)(x=res.x[:-1].T, u=res.u.T, p=md.p_default).items()}
    mg = _params(md)["m"] * _params(md)["g"]
    assert float(np.min(c["F_fz_dyn"])) > -1e-6 * mg and float(np.min(c["F_rz_dyn"])) > -1e-6 * mg
    assert float(np.max(c["friction_f"])) < 1e-6 and float(np.max(c["friction_r"])) < 1e-6
    # outside reference: a point mass at constant speed through the cones at mu_y g.  The motorcycle's CoM may
    # sit h_b sin(phi_max) beside the rear contact the cones bind, so the cones are widened by that
    # much; what the bound still ignores (loads above m g while the roll decelerates, the yaw offset
    # l_b sin(psi), the drag that lets the entry speed exceed the mean) is why it is a reference, not a proof
    mu_y = tire_peaks(md)[1]
    P = _params(md)
    widen = P["h_b"] * math.sin(math.radians(opts.phi_max_deg))
    v0 = float(res.state("v_rx")[0])
    assert v0 < point_mass_speed_bound(LaneChange(), mu_y * P["g"], widen=widen)
    # and faster than the constant-speed guess it started from (12 m/s): the optimizer moved
    assert v0 > 12.0


@pytest.mark.slow
def test_without_contact_limits_the_optimum_needs_the_ground_to_pull():
    # the earlier formulation: its optimum rolls through upright faster than sqrt(g / h_b), where the
    # dynamic normal load is negative, and yaws with reactions beyond the friction ellipse
    opts = ManeuverOptions()
    res = run_maneuver("lane-change", max_N=opts.N, contact_limits=False)  # one mesh, N = 40
    md = maneuver_model("lane-change")
    assert res.success, res.message
    c = {k: np.array(v).ravel() for k, v in
         contact_forces_function(md).map(res.N)(x=res.x[:-1].T, u=res.u.T, p=md.p_default).items()}
    mg = _params(md)["m"] * _params(md)["g"]
    # measured at the N = 40 nodes: -3.17 m g (Table 2.1 law), -3.52 m g (coupled law)
    assert float(np.min(c["N_dyn"])) < -mg
    assert float(np.max(c["friction_r"])) > 0.5  # measured 1.51, 1.39: far outside, not a tolerance effect
