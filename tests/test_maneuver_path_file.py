"""``maneuver --path-file`` (issue 18): the lap OCP on a CSV of waypoints, against outside truth.

* The symbolic spline (`WaypointCurve`) is the scipy spline it was built from, to rounding,
  with its derivatives (what the spatial model and the exact Hessian differentiate).
* A circle: the minimum-time flying lap is a steady turn on the corridor's inner edge, so the
  collocation is exact at any N; its lap time is compared with the fastest steady turn of the
  Cartesian model at that radius, an independent 6-unknown NLP (no curve, no spatial map).
* The agile "8" (2.67) sampled into a CSV gives the catalogue's lap time (slow: a benchmark-sized
  solve, ``-m slow``).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.ocp.maneuvers import ManeuverOptions, run_maneuver
from singletrack.ocp.maneuvers.laps import PATH_FILE_LAP, build_maneuver
from singletrack.ocp.paths import WaypointCurve, agile_eight_2_67
from singletrack.ocp.paths.waypoints import fit_waypoints


def _write(path, xy):
    path.write_text("x,y\n" + "".join(f"{float(x)!r},{float(y)!r}\n" for x, y in xy))
    return path


def _circle(tmp_path, R, M):
    th = np.linspace(0.0, 2.0 * math.pi, M + 1)
    th[-1] = 0.0  # the closing row repeats the first exactly
    return _write(tmp_path / "circle.csv", zip(R * np.cos(th), R * np.sin(th)))


def test_symbolic_spline_is_the_scipy_spline(tmp_path):
    tr = agile_eight_2_67()
    tau = np.linspace(0.0, tr.period, 61)
    f = _write(tmp_path / "eight.csv", zip(tr.a_x * np.sin(tr.w_x * tau), tr.a_y * np.cos(tr.w_y * tau)))
    curve = WaypointCurve(f)
    spline, closed, period = fit_waypoints(f)
    assert curve.closed and closed and curve.period == period
    t = ca.SX.sym("t")
    D = curve.derivatives_sym(t, 5)
    fun = ca.Function("d", [t], [ca.vertcat(*[ca.vertcat(*d) for d in D])]).map(400)
    u = np.random.default_rng(1).uniform(-period, 2.0 * period, 400)  # wraps on both sides
    got = np.array(fun(u[None, :]))
    for k in range(6):
        ref = spline(np.mod(u, period), nu=k)
        # the same polynomials in another basis: agreement to rounding, ~1e-13 relative to each order's scale
        np.testing.assert_allclose(got[2 * k:2 * k + 2].T, ref, rtol=0, atol=1e-11 * np.abs(ref).max())
    # exact AD through the piece selection: d/dt of the symbolic first derivative is the second
    j = ca.Function("j", [t], [ca.jacobian(D[1][0], t)])
    assert float(j(3.3)) == pytest.approx(float(spline(3.3, nu=2)[0]), rel=1e-12)


def _steady_cornering(options: ManeuverOptions, radius: float) -> tuple[float, float]:
    """Fastest steady turn of the rear contact on a circle of ``radius`` (m) under the lap OCP's limits.

    Unknowns ``phi_b, v_rx, v_ry, sigma, lambda_fs, lambda_rs`` (``dphi_b = omega_sigma = 0``,
    pose 0); equalities ``ddphi_b = dv_rx = dv_ry = 0`` and ``|(X_dot, Y_dot)| = radius psi_dot``;
    the same tire, steer, load, loop-margin and contact rows and bounds as the OCP.  Returns
    ``(lap time 2 pi radius / speed in s, phi_b in rad)``.
    """
    from singletrack.models.ch2_motorcycle import steady_turn
    from singletrack.ocp.contact_limits import contact_limit_rows, longitudinal_peak, tire_and_steer_rows
    from singletrack.ocp.maneuvers.models import lap_motorcycle

    base = lap_motorcycle(options)
    ix, iu = base.x.index, base.u.index
    w = ca.SX.sym("w", 6)
    x = ca.SX.zeros(base.nx)
    for k, n in enumerate(("phi_b", "v_rx", "v_ry", "sigma")):
        x[ix(n)] = w[k]
    u = ca.SX.zeros(base.nu)
    u[iu("lambda_fs")], u[iu("lambda_rs")] = w[4], w[5]
    p = ca.DM(base.p_default)
    f = base.f(x, u, p)
    speed2 = f[ix("X")] ** 2 + f[ix("Y")] ** 2
    rows, lo, hi = tire_and_steer_rows(base, options)
    c_rows, c_lo, c_hi = contact_limit_rows(base)
    g = ca.vertcat(f[ix("dphi_b")], f[ix("v_rx")], f[ix("v_ry")], speed2 - (radius * f[ix("psi")]) ** 2,
                   rows(base.output_function(x=x, u=u, p=p), x, u, p), c_rows(x, u, p))
    glo = [0.0] * 4 + lo + c_lo
    ghi = [0.0] * 4 + hi + c_hi
    lam = options.slip_margin * longitudinal_peak(base)
    phi = math.radians(options.phi_max_deg)
    st = steady_turn(base, 8.0, float(base.info.params.l) / radius)  # a slow steady turn to start from
    solver = ca.nlpsol("steady", "ipopt", {"x": w, "f": -speed2, "g": g},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-10})
    sol = solver(x0=[st.phi_b, st.v_rx, st.v_ry, st.sigma, 0.0, st.lambda_rs],
                 lbx=[-phi, options.v_min, -math.inf, -math.inf, 0.0, -lam], ubx=[phi, math.inf, math.inf, math.inf, lam, lam],
                 lbg=glo, ubg=ghi)
    assert solver.stats()["success"], solver.stats()["return_status"]
    v = math.sqrt(-float(sol["f"]))
    return 2.0 * math.pi * radius / v, float(sol["x"][0])


def test_circle_lap_is_the_steady_cornering_limit(tmp_path):
    R, M = 20.0, 48
    f = _circle(tmp_path, R, M)
    opts = dict(N=8, refine=False, max_iter=200, path_file=str(f))
    res = run_maneuver(PATH_FILE_LAP, **opts)
    assert res.success, res.message
    options = ManeuverOptions(**opts)
    T_steady, phi_steady = _steady_cornering(options, R - options.corridor)
    # The spline circle is not exactly the circle: its largest relative curvature error e moves the inner
    # edge's radius by about R e; the lap time is 2 pi r / v(r) with v ~ r^a, 0 <= a <= 1 (a = 1/2 for a
    # lateral-acceleration or lean limit), so a relative radius error d moves it by at most d.
    path = WaypointCurve(f).path()
    e = float(np.abs(path.curvature(np.linspace(0.0, path.length, 4001)) * R - 1.0).max())
    d = e * R / (R - options.corridor)
    # plus Ipopt's tolerances (1e-8 on the OCP's scaled KKT residual, 1e-10 above): 1e-7 relative
    assert res.t_final == pytest.approx(T_steady, rel=d + 1e-7), (res.t_final, T_steady, d)
    assert d < 1e-3  # 48 waypoints: the comparison is sharp
    np.testing.assert_allclose(res.state("phi_b"), phi_steady, atol=1e-3)
    # it rides the inner edge at constant speed: a steady turn, which the collocation represents exactly
    r = np.hypot(res.state("X"), res.state("Y"))
    np.testing.assert_allclose(r, R - options.corridor, atol=R * e + 1e-6)


def test_time_formulation_guess_lies_on_the_file_curve(tmp_path):
    """The time formulation's foot-point rows (e_t, e_n) on the file's curve vanish along its kinematic guess."""
    f = _circle(tmp_path, 20.0, 48)
    ocp, md, guess = build_maneuver(PATH_FILE_LAP, ManeuverOptions(N=8, formulation="time", path_file=str(f)))
    fun, lo, hi = ocp._path[0].fun, ocp._path[0].lower, ocp._path[0].upper
    vals = np.array([np.array(fun(guess.x[k], guess.u[k], md.p_default)).ravel() for k in range(0, guess.t.size, 23)])
    # the guess's points are the path's own (tau_of_s: Newton to ~1e-10 m on the arc-length table)
    np.testing.assert_allclose(vals, 0.0, atol=1e-6)
    assert list(lo) == [0.0, -1.5] and list(hi) == [0.0, 1.5]
    # moved 0.7 m along the left normal (-sin psi, cos psi): e_t stays 0, e_n = 0.7 (the tangent is right)
    ix = md.x.index
    x = guess.x[40].copy()
    x[ix("X")] -= 0.7 * math.sin(x[ix("psi")])
    x[ix("Y")] += 0.7 * math.cos(x[ix("psi")])
    np.testing.assert_allclose(np.array(fun(x, guess.u[40], md.p_default)).ravel(), [0.0, 0.7], atol=1e-6)


def test_open_path_and_name_mismatch_are_refused(tmp_path):
    x = np.linspace(0.0, 50.0, 11)
    f_open = _write(tmp_path / "open.csv", zip(x, 5.0 * np.sin(x / 8.0)))
    with pytest.raises(ConfigError, match="open path"):
        build_maneuver(PATH_FILE_LAP, ManeuverOptions(path_file=str(f_open)))
    f = _circle(tmp_path, 20.0, 24)
    with pytest.raises(ConfigError, match="one curve only"):
        build_maneuver("lane-change", ManeuverOptions(path_file=str(f)))
    with pytest.raises(ConfigError, match="path_file"):
        build_maneuver(PATH_FILE_LAP, ManeuverOptions())


@pytest.mark.slow
def test_agile_eight_from_a_csv_matches_the_catalogue(tmp_path):
    """The agile "8" (2.67) sampled at 121 points: the same lap as the catalogue's at N = 20.

    The two OCPs differ in their meshes, not only in the curve: uniform in the Lissajous parameter
    (catalogue) or in the spline's chord length (file), so the nodes sit at other places along the
    path.  The tolerance is therefore the catalogue's own discretization error at N = 20, measured
    here as |T(20) - T(40)|, plus the spline's fit error (its curvature error times the lap time).
    """
    tr = agile_eight_2_67()
    tau = np.linspace(0.0, tr.period, 121)
    f = _write(tmp_path / "eight.csv", zip(tr.a_x * np.sin(tr.w_x * tau), tr.a_y * np.cos(tr.w_y * tau)))
    cat20 = run_maneuver("agile-eight-laptime", N=20, refine=False)
    cat40 = run_maneuver("agile-eight-laptime", N=40, refine=False)
    fil20 = run_maneuver(PATH_FILE_LAP, N=20, refine=False, path_file=str(f))
    assert cat20.success and cat40.success and fil20.success
    ref, path = tr.path(), WaypointCurve(f).path()
    s = np.linspace(0.0, path.length, 4001)
    k_err = float(np.abs(path.curvature(s) - ref.curvature(ref.length * s / path.length)).max()
                  / np.abs(ref.curvature(s * ref.length / path.length)).max())
    tol = abs(cat20.t_final - cat40.t_final) + k_err * cat20.t_final
    assert abs(fil20.t_final - cat20.t_final) <= tol, (fil20.t_final, cat20.t_final, cat40.t_final, k_err)
