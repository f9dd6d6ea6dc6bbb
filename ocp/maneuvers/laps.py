"""The lap OCPs of the Ch.2 motorcycle on the "8"s (2.66)-(2.67) and their mapping back to time.

Formulation (default: spatial)
------------------------------
The Lissajous curves (2.66)-(2.67) are ``P(tau) = (a_x sin(w_x tau), a_y cos(w_y tau))``
with a period ``tau_end``.  The laps are solved in the curvilinear
coordinates of the curve with ``tau`` as the independent variable
(`singletrack.ocp.spatial`): states ``e_n, e_psi`` (normal offset and
heading error), the body states ``phi_b, dphi_b, v_rx, v_ry, sigma``, time
``t`` and ``tau``; the cost is the Mayer term ``t(tau_end)``; the mesh is
uniform in ``tau``, i.e. fixed in space.  At every node and collocation point

* ``|e_n| <= w``: the corridor (a state bound);
* normal loads ``F_fz, F_rz >= 0`` (2.31); ``|phi_b| <= phi_max``,
  ``|phi_s| <= steer_max`` (2.2), ``|omega_sigma| <= steer_rate_max``;
* the arguments of the tire laws within ``slip_margin`` of their peaks
  (the stable range): ``|lambda_eq| <= slip_margin lambda_gm(lambda_s)``
  for the camber-equivalent side slips of (2.30), with ``lambda_gm`` of the
  coupled law (2.62) (or ``tan(lambda_gm)`` of Table 2.1 with
  ``tire="smooth"``), and ``|lambda_s| <= slip_margin lambda_sm0`` (2.61);
  rear-only traction (Remark 2.3): ``lambda_fs >= 0`` (front brakes only);
* ``v_rx >= v_min``, ``s_dot >= v_min / 2`` and
  ``|e_psi| <= SPATIAL_HEADING_ERROR_MAX`` (the map stays one to one);
* the load-transfer loop margin ``D = det(M + J_F G) / det(M) >= 0.25``
  (`load_loop_margin_function`).

Flying lap: periodic in every state but ``t`` and ``tau``.  The result is
mapped back to time (`time_domain_lap`) and verified there: each interval's
controls are re-integrated with CVODES on the Cartesian model (time as the
independent variable), an independent check of the spatial transcription.

The tire law is the smooth coupled law (2.61)-(2.62) (``tire="coupled_smooth"``,
the issue's choice and the law of the closed-loop comparisons' plant).  Its
peak force-to-load ratios are high, ``k_0x lambda_sm0 / F_nom = 2.8`` and
``k_0y lambda_gm0 / F_nom = 1.65`` at Sec. 2.6.1's constants (Table 2.1's
law: 2.6 and 1.57; errata E15, E47), so the minimum-time laps ride at the
limits of wheel lift (one normal load at 0) and of lean.

The time formulation (``formulation="time"``: time as the independent
variable, free final time, ``tau`` a ninth state with rate ``nu`` a fourth
control and the foot-point equality ``e_t = (r - P(tau)) . t(tau) = 0``) is
kept for comparison.  It finds poor local optima: on agile-eight-laptime
15.8-31.5 s from the kinematic guess (Table 2.1's law), and from the spatial
optimum without contact limits (7.72 s) it moves away to 29.55 s (N = 40,
952 iterations) and stops at the iteration limit at N = 80.  The spatial
formulation reached that 7.72 s from the kinematic guess in 66 iterations
(N = 40, 2.7 s); with the contact limits it reaches 7.730 s in 132
iterations (10.6 s), the same lap as from the NMPC's (to 2e-6).

Why the loop margin
-------------------
The slip ratios are controls, so each tire force is ``mu(lambda) F_z`` and
the loads (2.31) depend on the accelerations those forces cause: the
accelerations solve ``(M + J_F G) acc = ...``.  Upright and straight,
``D = 1 - (h_b / l)(mu_f + mu_r)``: braking the front against rear
traction (gains adding up) makes it singular, e.g. at
``lambda_fs = -lambda_rs = 0.043`` with Table 2.1's tire.  Without the bound
the minimum-time optimum at N = 40 (T = 8.59 s) had ``D < 0`` at 18 of its
40 nodes: it rode the branch of the loop beyond the singularity, where a
pitch degree of freedom would be unstable (the rigid no-pitch model has no
meaning there).  Re-integrating its controls crossed ``D = 0`` (loads of
2e4 N of opposite sign, accelerations of 300 m/s^2), which is why CVODES
failed on 8 of its 40 intervals: not stiffness (the Jacobian's eigenvalues
stay below 100 1/s along those intervals), and not the smooth tire or
``v_eps``.

Paths from a file: with ``ManeuverOptions.path_file`` the maneuver `PATH_FILE_LAP` laps the
closed curve of that CSV (`lap_reference`: a `singletrack.ocp.paths.WaypointCurve`, the periodic
quintic spline of ``--path-file`` written as CasADi piecewise polynomials, with ``tau`` its
chord-length parameter); everything above applies unchanged.

Time formulation's boundary conditions: ``tau(0) = 0``, ``tau(T) = tau_end``,
periodic conditions on the motorcycle states but ``X, Y`` and an equal
normal offset ``e_n(T) = e_n(0)`` (which makes ``X, Y`` periodic without a
redundant equality).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from singletrack._validate import in_range, nonnegative
from singletrack.errors import ConfigError
from singletrack.models.core import Model
from singletrack.ocp.contact_limits import contact_limit_rows, longitudinal_peak, tire_and_steer_rows
from singletrack.ocp.maneuvers.guesses import guess_speed, kinematic_guess, spatial_guess, topp_guess
from singletrack.ocp.maneuvers.lane_change import build_lane_change
from singletrack.ocp.maneuvers.models import (
    LAP_X_SCALE,
    augmented_model,
    foot_offsets,
    lap_motorcycle,
    lissajous_reference,
    maneuver_model,
)
from singletrack.ocp.maneuvers.options import ManeuverOptions
from singletrack.ocp.ocp import OCP, InitialGuess
from singletrack.ocp.paths import LissajousTrajectory, WaypointCurve
from singletrack.ocp.result import OCPResult
from singletrack.ocp.spatial import CurveFrame, spatial_model, to_cartesian
from singletrack.ocp.transcription import TranscriptionOptions

__all__ = ["build_maneuver", "SPATIAL_HEADING_ERROR_MAX", "time_domain_lap", "verification_errors", "PATH_FILE_LAP",
           "lap_reference"]

#: The maneuver name of the lap on ``ManeuverOptions.path_file`` (`lap_reference`).
PATH_FILE_LAP = "path-file-laptime"


def lap_reference(name: str, options: ManeuverOptions) -> LissajousTrajectory | WaypointCurve:
    """The reference curve of lap ``name``: a Lissajous "8" of the catalogue or the closed path file.

    Both give what the lap OCPs use: ``period`` (parameter range of one lap) and ``path()``
    (the `ParametricPath` in arc length, with ``tau_of_s``); the symbolic curve is
    `_curve_frame` and `_foot_offsets`.  ``name == PATH_FILE_LAP`` takes the curve of
    ``options.path_file`` (`singletrack.ocp.paths.WaypointCurve`, a C^4 periodic quintic spline
    in its chord-length parameter); the lap OCPs are periodic flying laps, so an open path file
    is refused.

    Raises
    ------
    ConfigError
        A path file with a catalogue name (or the reverse), an open path file, or any fault of
        the file (`singletrack.ocp.paths.read_waypoints`: the message names its row).
    """
    file = options.path_file
    if file is None:
        if name == PATH_FILE_LAP:
            raise ConfigError(f"maneuver {PATH_FILE_LAP!r} without ManeuverOptions.path_file; accepted: path_file = "
                              "a CSV of x, y waypoints")
        return lissajous_reference(name)
    if name != PATH_FILE_LAP:
        raise ConfigError(f"path_file = {str(file)!r} with maneuver {name!r}: one curve only; accepted: maneuver "
                          f"{PATH_FILE_LAP!r} with a path file, or no path file")
    curve = WaypointCurve(file)
    if not curve.closed:
        raise ConfigError(f"path file {str(file)!r} is an open path (its last row does not repeat its first); the "
                          "lap OCPs are periodic flying laps; accepted: a closed path file (last row = first row)")
    return curve


def _curve_frame(ref: LissajousTrajectory | WaypointCurve) -> CurveFrame:
    """The symbolic Frenet frame of a `lap_reference` (`singletrack.ocp.spatial.CurveFrame`)."""
    if isinstance(ref, LissajousTrajectory):
        return CurveFrame.lissajous(ref)
    tau = ca.SX.sym("tau")
    return CurveFrame.from_expression(tau, *ref.symbolic(tau), ref.period)


def _foot_offsets(ref: LissajousTrajectory | WaypointCurve, md: Model, x):
    """`foot_offsets` of the rear contact from a `lap_reference`: ``(e_t, e_n)``, m."""
    if isinstance(ref, LissajousTrajectory):
        return foot_offsets(ref, md, x)
    ix = md.x.index
    Xd, Yd, tx, ty = ref.point_tangent_sym(x[ix("tau")])
    dx, dy = x[ix("X")] - Xd, x[ix("Y")] - Yd
    return ca.vertcat(dx * tx + dy * ty, -dx * ty + dy * tx)


def _slip_bounds(options: ManeuverOptions, base: Model) -> dict:
    """Control bounds of the lap maneuvers: steer rate, front braking only, slips within the stable range."""
    in_range("ManeuverOptions.slip_margin", options.slip_margin, 0.0, 1.0, closed=(False, True))
    lam_sm = options.slip_margin * longitudinal_peak(base)
    return dict(omega_sigma=(-options.steer_rate_max, options.steer_rate_max),
                lambda_fs=(0.0, lam_sm), lambda_rs=(-lam_sm, lam_sm))

def _with_load_margin(lower: list, load_margin: float, base: Model) -> list:
    """``lower`` of `tire_and_steer_rows` / `contact_limit_rows` with rows 0, 1 (``F_fz / (m g)``,
    ``F_rz / (m g)``) raised from 0 to ``load_margin / (m g)``; ``load_margin`` in N (>= 0)."""
    nonnegative("build_maneuver: load_margin", load_margin, unit="N")
    P = base.info.params
    return [float(load_margin) / (float(P.m) * float(P.g))] * 2 + list(lower[2:])


def build_maneuver(name: str, options: ManeuverOptions | None = None, *, tracking_time: float | None = None,
                   load_margin: float = 0.0) -> tuple[OCP, Model, InitialGuess]:
    """The OCP of maneuver ``name``, its model and its default initial guess.

    For the laps the model is the spatial one (`singletrack.ocp.spatial.spatial_model`)
    when ``options.formulation == "spatial"`` (the default), the augmented
    one (`augmented_model`) when it is ``"time"``.

    With ``tracking_time`` (time formulation only) the OCP is the first
    homotopy phase instead: fixed final time, cost
    ``int (e_n^2 + 0.1 omega_sigma^2) dt`` (m^2 s), same constraints.
    Its solution is dynamically consistent and starts the minimum-time phase.

    ``load_margin`` (N, laps only): the normal loads (2.31) and the dynamic loads of the contact
    limits bounded below by it instead of 0.  0 (default) is the physical limit the minimum-time
    lap rides (a wheel unloaded); a closed loop tracking the lap needs headroom
    (`singletrack.mpc.lap_tracking`, "Which lap to track").
    """
    options = options or ManeuverOptions()
    if options.path_file is not None and name != PATH_FILE_LAP:
        lap_reference(name, options)  # refuses the combination, naming both
    if name == "lane-change":
        if tracking_time is not None:
            raise ConfigError("build_maneuver: lane-change has no tracking (homotopy) phase")
        if load_margin:
            raise ConfigError(f"build_maneuver: load_margin = {load_margin!r} with lane-change; "
                              "accepted: 0 (laps only)")
        return build_lane_change(options)
    if options.formulation == "spatial":
        if tracking_time is not None:
            raise ConfigError("build_maneuver: the tracking (homotopy) phase needs formulation='time'")
        return _build_lap_spatial(name, options, load_margin)
    tr = lap_reference(name, options)
    base = lap_motorcycle(options)
    md = augmented_model(base)
    P = dict(zip(md.parameter_names, md.p_default))
    iu = md.u.index
    tau_end = float(tr.period)
    path_len = tr.path().length
    v_g = options.v_guess or guess_speed(tr, md)
    T_g = path_len / v_g
    ocp = OCP(md, options.N, t_final=tracking_time, t_final_bounds=(0.2 * T_g, 5.0 * T_g), t_final_guess=T_g,
              transcription=TranscriptionOptions(method=options.transcription, degree=options.degree,
                                                residual=options.residual),
              x_scale=dict(LAP_X_SCALE, tau=tau_end),
              u_scale={"nu": tau_end / T_g, "lambda_fs": 0.05, "lambda_rs": 0.05})
    phi_max, steer_max = math.radians(options.phi_max_deg), math.radians(options.steer_max_deg)
    ocp.set_state_bounds(phi_b=(-phi_max, phi_max), v_rx=(options.v_min, math.inf),
                         sigma=(-math.tan(steer_max), math.tan(steer_max)))
    ocp.set_control_bounds(**_slip_bounds(options, base))
    w = options.corridor

    def geometric(x, u, p):
        return _foot_offsets(tr, md, x)

    ocp.add_path_constraint(geometric, [0.0, -w], [0.0, w], name="corridor")
    h = md.output_function
    rows, lo, hi = tire_and_steer_rows(base, options)
    lo = _with_load_margin(lo, load_margin, base)
    ocp.add_path_constraint(lambda x, u, p: rows(h(x=x, u=u, p=p), x[:base.nx], u[:base.nu], p), lo, hi,
                            name="tire_and_steer")
    if options.contact_limits:
        c_rows, c_lo, c_hi = contact_limit_rows(base)
        c_lo = _with_load_margin(c_lo, load_margin, base)
        ocp.add_path_constraint(lambda x, u, p: c_rows(x[:base.nx], u[:base.nu], p), c_lo, c_hi,
                                name="contact_limits")
    ocp.fix_initial(tau=0.0)
    ocp.fix_final(tau=tau_end)
    # Flying lap: periodic in every state but X, Y, whose periodicity follows from tau(T) = tau(0) + period,
    # e_t = 0 and an equal normal offset; imposing it as well would repeat e_t(T) = 0 (LICQ fails).
    ocp.periodic(*[n for n in base.state_names if n not in ("X", "Y")])
    ocp.add_boundary_constraint(lambda x0, xT, T: geometric(xT, None, None)[1] - geometric(x0, None, None)[1],
                                0.0, 0.0, name="periodic_offset")
    if tracking_time is None:
        ocp.minimize_final_time()
        r, lam_ref = options.slip_regularization, float(P["lambda_sm"])
        if r > 0:
            ocp.set_lagrange(lambda x, u, p: r * ((u[iu("lambda_fs")] / lam_ref) ** 2
                                                  + (u[iu("lambda_rs")] / lam_ref) ** 2))
    else:
        def track(x, u, p):
            e = geometric(x, u, p)[1]
            return e**2 + 0.1 * u[iu("omega_sigma")] ** 2

        ocp.set_lagrange(track)
    if options.guess == "topp":
        return ocp, md, topp_guess(md, tr, options.slip_margin, phi_max)
    return ocp, md, kinematic_guess(md, tr, v_g)

# Heading error bound of the spatial laps, rad: keeps tau_dot > 0 (the map to curvilinear coordinates one to one);
# a bound, not a modelling choice: it must not be active at the optimum (checked in the tests).
SPATIAL_HEADING_ERROR_MAX = math.pi / 3

def _build_lap_spatial(name: str, options: ManeuverOptions, load_margin: float = 0.0
                       ) -> tuple[OCP, Model, InitialGuess]:
    """Flying lap in curvilinear coordinates: ``min t(tau_end)`` with the mesh uniform in ``tau``.

    States ``e_n, e_psi, phi_b, dphi_b, v_rx, v_ry, sigma, t, tau``
    (`spatial.spatial_model`); the corridor is the bound ``|e_n| <= w``; the
    lap is periodic in every state but ``t`` and ``tau``; ``t(0) = tau(0) = 0``.
    """
    tr = lap_reference(name, options)
    base = lap_motorcycle(options)
    sm = spatial_model(base, _curve_frame(tr), name=f"{base.name}_{name.replace('-', '_')}")
    P = dict(zip(sm.parameter_names, sm.p_default))
    tau_end = float(tr.period)
    v_g = options.v_guess or guess_speed(tr, base)
    T_g = tr.path().length / v_g
    ocp = OCP(sm, options.N, t_final=tau_end,
              transcription=TranscriptionOptions(method=options.transcription, degree=options.degree,
                                                residual=options.residual),
              x_scale={"e_n": 1.0, "e_psi": 0.2, "v_rx": 10.0, "phi_b": 0.5, "sigma": 0.2, "t": T_g,
                       "tau": tau_end},
              u_scale={"lambda_fs": 0.05, "lambda_rs": 0.05})
    phi_max, steer_max = math.radians(options.phi_max_deg), math.radians(options.steer_max_deg)
    w = options.corridor
    ocp.set_state_bounds(e_n=(-w, w), e_psi=(-SPATIAL_HEADING_ERROR_MAX, SPATIAL_HEADING_ERROR_MAX),
                         phi_b=(-phi_max, phi_max), v_rx=(options.v_min, math.inf),
                         sigma=(-math.tan(steer_max), math.tan(steer_max)))
    ocp.set_control_bounds(**_slip_bounds(options, base))
    h = sm.output_function
    rows, lo, hi = tire_and_steer_rows(base, options)
    lo = _with_load_margin(lo, load_margin, base)
    zi = sm.x.index
    names = list(base.state_names)

    def x_path(z):
        return ca.vertcat(*[0.0 if n in ("X", "Y") else z[zi("e_psi")] if n == "psi" else z[zi(n)] for n in names])

    def physical(z, u, p):
        o = h(x=z, u=u, p=p)
        return ca.vertcat(rows(o, x_path(z), u, p), o["s_dot"])

    ocp.add_path_constraint(physical, lo + [0.5 * options.v_min], hi + [math.inf], name="tire_and_steer")
    if options.contact_limits:
        c_rows, c_lo, c_hi = contact_limit_rows(base)
        c_lo = _with_load_margin(c_lo, load_margin, base)
        ocp.add_path_constraint(lambda z, u, p: c_rows(x_path(z), u, p), c_lo, c_hi, name="contact_limits")
    ocp.fix_initial(t=0.0, tau=0.0)
    ocp.periodic(*[n for n in sm.state_names if n not in ("t", "tau")])
    ocp.set_mayer(lambda z0, zT, T: zT[zi("t")])
    r, lam_ref = options.slip_regularization, float(P["lambda_sm"])
    if r > 0:
        iu = sm.u.index
        ocp.set_lagrange(lambda z, u, p: r * ((u[iu("lambda_fs")] / lam_ref) ** 2
                                              + (u[iu("lambda_rs")] / lam_ref) ** 2) / h(x=z, u=u, p=p)["tau_dot"])
    md = augmented_model(base)
    guess = topp_guess(md, tr, options.slip_margin, phi_max) if options.guess == "topp" \
        else kinematic_guess(md, tr, v_g)
    return ocp, sm, spatial_guess(sm, guess)

def time_domain_lap(res: OCPResult, sm: Model, options: ManeuverOptions, name: str) -> OCPResult:
    """The spatial lap ``res`` as an `OCPResult` of the augmented model (`maneuver_model`), in time.

    Nodes at the times ``t(tau_k)``; the controls are those of the spatial
    intervals (constant over ``[t_k, t_{k+1}]``, the same functions of
    time), with ``nu = (tau_{k+1} - tau_k) / (t_{k+1} - t_k)``.  The path
    function (for `OCPResult.verify`) holds the normal offset ``e_n``
    (from the state ``tau``) and the physical constraints.  ``stats`` keeps
    the spatial solve's statistics and ``formulation = "spatial"``.
    """
    md = maneuver_model(name, options)
    period = float(lap_reference(name, options).period)
    xb, t = to_cartesian(sm, res.x)
    tau = res.state("tau")
    dt = np.diff(t)
    nu = np.where(dt > 0, np.diff(tau) / np.where(dt > 0, dt, 1.0), 0.0)
    return OCPResult(
        status=res.status, message=res.message, solver=res.solver, transcription=res.transcription,
        t=t, x=np.column_stack([xb, tau]), u=np.column_stack([res.u, nu]), t_final=float(t[-1] - t[0]),
        cost=res.cost, iterations=res.iterations, solve_time_s=res.solve_time_s,
        constraint_violation=res.constraint_violation, state_names=tuple(md.state_names),
        control_names=tuple(md.control_names), p=res.p, stats=dict(res.stats, formulation="spatial"),
        path_function=_lap_path_function(name, md, options),
        verified=res.verified, verify_reasons=res.verify_reasons, warnings=res.warnings,
        chattering=res.chattering,
        x_scale=np.array([LAP_X_SCALE.get(n, period if n == "tau" else 1.0) for n in md.state_names]),
    )

def _lap_path_function(name: str, md: Model, options: ManeuverOptions) -> ca.Function:
    """``(x, u, p) -> (values, lower, upper)``: ``e_n`` and the physical rows, on the augmented model."""
    tr = lap_reference(name, options)
    base = lap_motorcycle(options)
    x, u, p = ca.SX.sym("x", md.nx), ca.SX.sym("u", md.nu), ca.SX.sym("p", md.n_p)
    e_n = _foot_offsets(tr, md, x)[1]
    rows, lo, hi = tire_and_steer_rows(base, options)
    o = md.output_function(x=x, u=u, p=p)
    vals = [e_n, rows(o, x[:base.nx], u[:base.nu], p)]
    w = options.corridor
    lo, hi = [-w] + lo, [w] + hi
    if options.contact_limits:
        c_rows, c_lo, c_hi = contact_limit_rows(base)
        vals.append(c_rows(x[:base.nx], u[:base.nu], p))
        lo, hi = lo + c_lo, hi + c_hi
    return ca.Function("lap_path", [x, u, p], [ca.vertcat(*vals), ca.DM(lo), ca.DM(hi)])

def verification_errors(res: OCPResult, model: Model) -> tuple[float, float]:
    """Max re-simulation deviation of position (m) and roll (deg) of a maneuver result (`OCPResult.verify`)."""
    v = res.verify(model)
    d = v.max_state_deviation_by_name
    return max(d["X"], d["Y"]), math.degrees(d["phi_b"])
