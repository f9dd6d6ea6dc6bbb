"""Minimum-time maneuvers of the Ch.2 motorcycle, runnable by name.

==========================  ================================================================
``agile-eight-laptime``     minimum time of one flying lap of the agile "8" (2.67) within a
                            corridor of +-w (default 1.5 m) about the curve
``eight-laptime``           the same on the "8" of (2.66)
``lane-change``             an ISO 3888-1-like double lane change at maximum entry speed
                            (`LaneChange`; coasting: no longitudinal slip)
==========================  ================================================================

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

Mesh refinement (`run_maneuver`)
--------------------------------
After a successful solve the controls are re-simulated with CVODES from
each node (`OCPResult.verify`); N doubles until the position deviation is
below 1 cm and the roll deviation below 0.5 deg (the issue's criteria), each
mesh warm-started from the coarser solution.

Time formulation's boundary conditions: ``tau(0) = 0``, ``tau(T) = tau_end``,
periodic conditions on the motorcycle states but ``X, Y`` and an equal
normal offset ``e_n(T) = e_n(0)`` (which makes ``X, Y`` periodic without a
redundant equality).
The default initial guess is kinematic: constant speed along the curve with
the steady-turn roll ``atan(v^2 kappa / g)`` and steer ``l kappa``; the
velocity-field baseline of Sec. 2.6.2 does not complete (2.67) in our
simulations (``bench/results/ch2_scenarios.json``: it falls), so there is no
velocity-field lap to start from or compare with on (2.67): the feedback
baseline there is the path-following NMPC
(`singletrack.analysis.maneuver_report.nmpc_lap`); on (2.66) the velocity
field completes a lap in 40.06 s (`singletrack.analysis.maneuver_report.baseline_lap`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError
from singletrack.models.ch2_motorcycle import MotorcycleOptions, motorcycle
from singletrack.models.core import Model, ModelInfo
from singletrack.ocp import paths
from singletrack.ocp.ocp import OCP, InitialGuess
from singletrack.ocp.contact_limits import (
    contact_limit_rows,
    load_loop_margin_function,
    longitudinal_peak,
    tire_and_steer_rows,
)
from singletrack.ocp.lane_change import LaneChange, build_lane_change
from singletrack.ocp.result import OCPResult, Status
from singletrack.ocp.spatial import CurveFrame, from_cartesian, spatial_model, to_cartesian
from singletrack.ocp.transcription import TranscriptionOptions

__all__ = ["ManeuverOptions", "MANEUVERS", "augmented_model", "build_maneuver", "kinematic_guess",
           "LaneChange", "load_loop_margin_function", "maneuver_curve", "maneuver_model", "run_maneuver",
           "spatial_guess", "time_domain_lap", "topp_guess", "verification_errors"]

MANEUVERS = ("agile-eight-laptime", "eight-laptime", "lane-change")


@dataclass(frozen=True)
class ManeuverOptions:
    """Options of a maneuver OCP.

    Attributes
    ----------
    N : int
        Mesh intervals.
    transcription : {"radau", "hermite-simpson", "multiple-shooting"}
    degree : int
        Radau degree.
    solver : {"ipopt", "fatrop", "sqpmethod"}
    corridor : float
        Half width w of the corridor about the curve, m (> 0).
    phi_max_deg, steer_max_deg : float
        Limits on |phi_b| and |phi_s|, deg.
    steer_rate_max : float
        Limit on |omega_sigma| = |d tan(phi_g)/dt|, 1/s.
    v_min : float
        Minimum forward speed, m/s.
    v_guess : float or None
        Speed of the kinematic initial guess, m/s (None: from the curvature, see `_v_guess`).
    max_iter : int
        Solver iteration limit (per phase).
    slip_margin : float
        Slips are kept within ``slip_margin`` times the peaks ``lambda_sm``,
        ``tan(lambda_gm)``: the smooth law's kink sits at the peak, and a
        constraint active on a kink stalls Newton's method (0 < margin <= 1).
    tire : {"coupled_smooth", "smooth"}
        Tire law of the OCP model (`MotorcycleOptions.tire`): the smooth
        coupled law (2.61)-(2.62) of Sec. 2.6.1 (the issue's choice, and
        the law of the closed-loop comparisons' plant), or the smooth form
        of Table 2.1's uncoupled piecewise law (2.28)-(2.30).
    contact_limits : bool
        Impose the contact-force limits of `singletrack.ocp.contact_limits`
        (True): per wheel the friction ellipse of the slip-law force plus the
        reaction of the kinematic yaw (2.5), at the dynamic normal load,
        which must be >= 0.  The tire laws alone do not bound the yaw
        reaction (errata E47).
    sharpness : float
        Softplus sharpness of the smooth tire law (`MotorcycleOptions.sharpness`), 1.
    load_loop_margin : float
        Lower bound on ``D = det(M + J_F G) / det(M)`` (see
        `load_loop_margin_function`), 1.  The load-transfer loop (2.31) of
        the no-pitch model is singular at ``D = 0`` (loads go to +-inf) and
        nonphysical beyond; without this bound the minimum-time optimum
        rides front braking against rear traction across ``D = 0`` and the
        re-simulation of its controls fails (0 < margin < 1).
    slip_regularization : float
        Weight ``r`` of ``r int ((lambda_fs / lambda_sm)^2 + (lambda_rs / lambda_sm)^2) dt``
        added to the lap time (dimensionless, >= 0): it removes the
        interval-to-interval chattering of the slip controls on singular
        arcs, at a lap-time cost bounded by ``r T``.
    guess : {"kinematic", "topp"}
        Default initial guess of the lap maneuvers: constant speed
        (`kinematic_guess`, speed ``v_guess``) or the point-mass TOPP speed
        profile at ``slip_margin`` of the tire peaks and ``phi_max_deg``
        (`topp_guess`).
    refine : bool
        Mesh refinement: after a successful solve, `OCPResult.verify`
        re-simulates the controls; while the position deviation exceeds
        ``position_tol`` or the roll deviation ``roll_tol_deg``, N is doubled
        (up to ``max_N``) and the OCP re-solved from the coarser solution.
    max_N : int
        Largest mesh of the refinement.
    position_tol : float
        Verification tolerance on ``X, Y``, m (the issue: 1 cm).
    roll_tol_deg : float
        Verification tolerance on ``phi_b``, deg (the issue: 0.5 deg).
    formulation : {"spatial", "time"}
        Independent variable of the lap maneuvers: the curve parameter
        ``tau`` (`singletrack.ocp.spatial`: curvilinear coordinates, the
        mesh fixed in space, the lap time a state) or time (free final
        time, ``tau`` a state with the foot-point equality).  The lane
        change is always in time.  Results are returned in time either way.
    homotopy : bool
        Solve a fixed-time corridor-tracking OCP first (from the kinematic
        guess) and start the minimum-time OCP from its solution.  Off by
        default: at N = 40 the tracking phase stopped with
        Error_In_Step_Computation while the direct minimum-time solve converged.
    """

    N: int = 40
    transcription: str = "radau"
    degree: int = 3
    solver: str = "ipopt"
    corridor: float = 1.5
    phi_max_deg: float = 55.0
    steer_max_deg: float = 35.0
    steer_rate_max: float = 2.0
    v_min: float = 1.0
    v_guess: float | None = None
    max_iter: int = 2000
    homotopy: bool = False
    formulation: str = "spatial"
    refine: bool = True
    guess: str = "kinematic"
    max_N: int = 320
    position_tol: float = 0.01
    roll_tol_deg: float = 0.5
    tire: str = "coupled_smooth"
    contact_limits: bool = True
    sharpness: float = 1000.0
    slip_margin: float = 0.9
    load_loop_margin: float = 0.25
    slip_regularization: float = 0.0

    def __post_init__(self) -> None:
        if int(self.N) != self.N or self.N < 4:
            raise ConfigError(f"ManeuverOptions.N = {self.N!r}; accepted: integer >= 4")
        for name in ("corridor", "phi_max_deg", "steer_max_deg", "steer_rate_max", "v_min"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ConfigError(f"ManeuverOptions.{name} = {v!r}; accepted: finite > 0")
        if self.phi_max_deg >= 90 or self.steer_max_deg >= 90:
            raise ConfigError("ManeuverOptions: phi_max_deg and steer_max_deg must be < 90")
        if self.formulation not in ("spatial", "time"):
            raise ConfigError(f"ManeuverOptions.formulation = {self.formulation!r}; accepted: 'spatial', 'time'")
        if self.homotopy and self.formulation == "spatial":
            raise ConfigError("ManeuverOptions: homotopy is a phase of the time formulation; pass formulation='time'")
        if self.tire not in ("coupled_smooth", "smooth"):
            raise ConfigError(f"ManeuverOptions.tire = {self.tire!r}; accepted: 'coupled_smooth', 'smooth'")
        if self.guess not in ("kinematic", "topp"):
            raise ConfigError(f"ManeuverOptions.guess = {self.guess!r}; accepted: 'kinematic', 'topp'")
        if int(self.max_N) != self.max_N or self.max_N < 4:
            raise ConfigError(f"ManeuverOptions.max_N = {self.max_N!r}; accepted: integer >= 4")
        for name in ("position_tol", "roll_tol_deg"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ConfigError(f"ManeuverOptions.{name} = {v!r}; accepted: finite > 0")
        if not (self.slip_regularization >= 0 and math.isfinite(self.slip_regularization)):
            raise ConfigError(f"ManeuverOptions.slip_regularization = {self.slip_regularization!r}; accepted: >= 0")
        if not 0 < self.load_loop_margin < 1:
            raise ConfigError(f"ManeuverOptions.load_loop_margin = {self.load_loop_margin!r}; accepted: (0, 1)")
        TranscriptionOptions(method=self.transcription, degree=self.degree)


def augmented_model(base: Model) -> Model:
    """``base`` with the path parameter ``tau`` as a state and ``nu = dtau/dt`` as a control.

    The outputs of ``base`` are kept (evaluated on the first states and controls).
    """
    nx, nu = base.nx, base.nu
    x = ca.SX.sym("x", nx + 1)
    u = ca.SX.sym("u", nu + 1)
    p = ca.SX.sym("p", base.n_p)
    xdot = ca.vertcat(base.f(x[:nx], u[:nu], p), u[nu])
    outs = {}
    if base.output_function is not None:
        vals = base.output_function(x[:nx], u[:nu], p)
        vals = vals if isinstance(vals, (list, tuple)) else [vals]
        outs = {k: (v, base.output_units[k]) for k, v in zip(base.output_names, vals)}
    return Model.from_casadi(
        f"{base.name}_tau", x, u, xdot, p,
        state_names=list(base.state_names) + ["tau"], control_names=list(base.control_names) + ["nu"],
        parameter_names=list(base.parameter_names), p_default=base.p_default,
        state_units=list(base.x.units) + ["1"], control_units=list(base.u.units) + ["1/s"],
        parameter_units=list(base.p.units),
        state_bounds=(list(base.x.lower) + [-math.inf], list(base.x.upper) + [math.inf]),
        control_bounds=(list(base.u.lower) + [0.0], list(base.u.upper) + [math.inf]),
        outputs=outs, info=ModelInfo(params=base.info.params, equation=base.info.equation, base=base.info),
    )


def _lissajous(name: str) -> paths.LissajousTrajectory:
    if name == "agile-eight-laptime":
        return paths.agile_eight_2_67()
    if name == "eight-laptime":
        return paths.eight_2_66()
    raise ConfigError(f"maneuver {name!r}; accepted: {', '.join(MANEUVERS)}")


def maneuver_curve(name: str) -> paths.ParametricPath:
    """The closed reference curve of maneuver ``name`` (arc length in m)."""
    return _lissajous(name).path()


def _curve_sym(tr: paths.LissajousTrajectory, tau):
    X = tr.center[0] + tr.a_x * ca.sin(tr.w_x * tau + tr.phase_x)
    Y = tr.center[1] + tr.a_y * ca.cos(tr.w_y * tau + tr.phase_y)
    dX = tr.a_x * tr.w_x * ca.cos(tr.w_x * tau + tr.phase_x)
    dY = -tr.a_y * tr.w_y * ca.sin(tr.w_y * tau + tr.phase_y)
    n = ca.sqrt(dX**2 + dY**2)
    return X, Y, dX / n, dY / n


def _foot_offsets(tr: paths.LissajousTrajectory, md: Model, x):
    """``(e_t, e_n)``: the rear contact's offsets from ``P(tau)`` along the tangent and the left normal, m.

    ``x`` holds the augmented model's states (``X, Y, tau`` by name).
    """
    ix = md.x.index
    Xd, Yd, tx, ty = _curve_sym(tr, x[ix("tau")])
    dx, dy = x[ix("X")] - Xd, x[ix("Y")] - Yd
    return ca.vertcat(dx * tx + dy * ty, -dx * ty + dy * tx)


def kinematic_guess(model: Model, tr: paths.LissajousTrajectory, v: float, n: int = 400) -> InitialGuess:
    """Constant-speed lap along the curve with steady-turn roll and steer (augmented model)."""
    L = tr.path().length
    s = np.linspace(0.0, L, n + 1)
    return _guess_along(model, tr, s, s / v, np.full(n + 1, float(v)))


def topp_guess(model: Model, tr: paths.LissajousTrajectory, mu_scale: float = 0.9, phi_max: float | None = None,
               n: int = 400) -> InitialGuess:
    """Lap along the curve at the point-mass time-optimal speed profile (`singletrack.ocp.topp`, flying lap).

    The g-g limits are `topp_constraints.motorcycle_limits` of Table 2.1 with
    the tire peaks scaled by ``mu_scale`` and lean limit ``phi_max`` (rad);
    roll and steer as in `kinematic_guess`, pointwise.
    """
    from singletrack.ocp.topp import TOPPProblem, solve_topp
    from singletrack.ocp.topp_constraints import motorcycle_limits

    path = tr.path()
    lim = motorcycle_limits(model.info.params, mu_scale=mu_scale, phi_max=phi_max)
    prof = solve_topp(TOPPProblem(path, n, lim.constraints, periodic=True), "socp")
    if not prof.ok:
        raise ConfigError(f"topp_guess: TOPP failed ({prof.status.value}: {prof.message})")
    return _guess_along(model, tr, np.asarray(prof.s), np.asarray(prof.t), np.asarray(prof.v))


def _guess_along(model: Model, tr: paths.LissajousTrajectory, s: np.ndarray, t: np.ndarray, v: np.ndarray
                 ) -> InitialGuess:
    """States along the curve at arc lengths s (m), times t (s) and speeds v (m/s), shape (n+1,) each."""
    path = tr.path()
    n = s.size - 1
    pos = np.asarray(path.position(s))
    pos = pos if pos.shape == (n + 1, 2) else pos.T
    psi = np.asarray(path.heading(s))
    kappa = np.asarray(path.curvature(s))
    tau = np.asarray(path.tau_of_s(s)) if hasattr(path, "tau_of_s") else s / path.length * tr.period
    tau[-1] = tr.period
    pr = model.info.params
    g, lw = float(pr.g), float(pr.l)
    x = np.zeros((n + 1, model.nx))
    ix = model.x.index
    x[:, ix("X")], x[:, ix("Y")], x[:, ix("psi")] = pos[:, 0], pos[:, 1], psi
    x[:, ix("phi_b")] = np.arctan(v**2 * kappa / g)
    x[:, ix("dphi_b")] = np.gradient(x[:, ix("phi_b")], t)
    x[:, ix("v_rx")] = v
    x[:, ix("sigma")] = lw * kappa
    x[:, ix("tau")] = tau
    u = np.zeros((n + 1, model.nu))
    u[:, model.u.index("omega_sigma")] = np.gradient(x[:, ix("sigma")], t)
    u[:, model.u.index("nu")] = np.gradient(tau, t)
    return InitialGuess(t, x, u, float(t[-1]))


def _v_guess(tr, model) -> float:
    """Speed at which the tightest turn of the curve needs 0.5 g lateral acceleration, m/s."""
    path = tr.path()
    k = np.max(np.abs(path.curvature(np.linspace(0, path.length, 2000))))
    return float(math.sqrt(0.5 * float(model.info.params.g) / k))


def _slip_bounds(options: ManeuverOptions, base: Model) -> dict:
    """Control bounds of the lap maneuvers: steer rate, front braking only, slips within the stable range."""
    if not 0 < options.slip_margin <= 1:
        raise ConfigError(f"ManeuverOptions.slip_margin = {options.slip_margin!r}; accepted: (0, 1]")
    lam_sm = options.slip_margin * longitudinal_peak(base)
    return dict(omega_sigma=(-options.steer_rate_max, options.steer_rate_max),
                lambda_fs=(0.0, lam_sm), lambda_rs=(-lam_sm, lam_sm))


_LAP_X_SCALE = {"X": 10.0, "Y": 10.0, "v_rx": 10.0, "phi_b": 0.5, "sigma": 0.2}  # typical magnitudes


def _lap_motorcycle(options: ManeuverOptions) -> Model:
    return motorcycle(options=MotorcycleOptions(tire=options.tire, sharpness=options.sharpness))


def maneuver_model(name: str, options: ManeuverOptions | None = None) -> Model:
    """The model of the (time-domain) `OCPResult` that `run_maneuver` returns for ``name``.

    The augmented motorcycle (`augmented_model`: ``+ tau``, ``+ nu``) for the
    laps, whatever the formulation; the motorcycle for the lane change.
    ``result.verify(maneuver_model(name, options))`` re-simulates a result.
    """
    options = options or ManeuverOptions()
    if name == "lane-change":
        return _lap_motorcycle(options)
    _lissajous(name)
    return augmented_model(_lap_motorcycle(options))


def build_maneuver(name: str, options: ManeuverOptions | None = None, *, tracking_time: float | None = None
                   ) -> tuple[OCP, Model, InitialGuess]:
    """The OCP of maneuver ``name``, its model and its default initial guess.

    For the laps the model is the spatial one (`singletrack.ocp.spatial.spatial_model`)
    when ``options.formulation == "spatial"`` (the default), the augmented
    one (`augmented_model`) when it is ``"time"``.

    With ``tracking_time`` (time formulation only) the OCP is the first
    homotopy phase instead: fixed final time, cost
    ``int (e_n^2 + 0.1 omega_sigma^2) dt`` (m^2 s), same constraints.
    Its solution is dynamically consistent and starts the minimum-time phase.
    """
    options = options or ManeuverOptions()
    if name == "lane-change":
        if tracking_time is not None:
            raise ConfigError("build_maneuver: lane-change has no tracking (homotopy) phase")
        return build_lane_change(options)
    if options.formulation == "spatial":
        if tracking_time is not None:
            raise ConfigError("build_maneuver: the tracking (homotopy) phase needs formulation='time'")
        return _build_lap_spatial(name, options)
    tr = _lissajous(name)
    base = _lap_motorcycle(options)
    md = augmented_model(base)
    P = dict(zip(md.parameter_names, md.p_default))
    iu = md.u.index
    tau_end = float(tr.period)
    path_len = tr.path().length
    v_g = options.v_guess or _v_guess(tr, md)
    T_g = path_len / v_g
    ocp = OCP(md, options.N, final_time=tracking_time, final_time_bounds=(0.2 * T_g, 5.0 * T_g), final_time_guess=T_g,
              transcription=TranscriptionOptions(method=options.transcription, degree=options.degree),
              x_scale=dict(_LAP_X_SCALE, tau=tau_end),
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
    ocp.add_path_constraint(lambda x, u, p: rows(h(x=x, u=u, p=p), x[:base.nx], u[:base.nu], p), lo, hi,
                            name="tire_and_steer")
    if options.contact_limits:
        c_rows, c_lo, c_hi = contact_limit_rows(base)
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


def _build_lap_spatial(name: str, options: ManeuverOptions) -> tuple[OCP, Model, InitialGuess]:
    """Flying lap in curvilinear coordinates: ``min t(tau_end)`` with the mesh uniform in ``tau``.

    States ``e_n, e_psi, phi_b, dphi_b, v_rx, v_ry, sigma, t, tau``
    (`spatial.spatial_model`); the corridor is the bound ``|e_n| <= w``; the
    lap is periodic in every state but ``t`` and ``tau``; ``t(0) = tau(0) = 0``.
    """
    tr = _lissajous(name)
    base = _lap_motorcycle(options)
    sm = spatial_model(base, CurveFrame.lissajous(tr), name=f"{base.name}_{name.replace('-', '_')}")
    P = dict(zip(sm.parameter_names, sm.p_default))
    tau_end = float(tr.period)
    v_g = options.v_guess or _v_guess(tr, base)
    T_g = tr.path().length / v_g
    ocp = OCP(sm, options.N, final_time=tau_end,
              transcription=TranscriptionOptions(method=options.transcription, degree=options.degree),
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


def spatial_guess(sm: Model, guess: InitialGuess | OCPResult) -> InitialGuess:
    """A time-domain lap guess of the augmented model (states ``... , tau``) as a guess of the spatial OCP.

    Rows where ``tau`` does not increase are dropped (the spatial mesh is in ``tau``).
    """
    t, x, u = (np.asarray(a, dtype=float) for a in (guess.t, guess.x, guess.u))
    n_base = sm.info.base_model.nx
    if x.shape[1] != n_base + 1:
        raise ConfigError(f"spatial_guess: the guess has {x.shape[1]} states; accepted: {n_base + 1} "
                          "(the augmented model's, tau last)")
    if u.shape[0] == t.size - 1:
        u = np.vstack([u, u[-1:]])
    tau = x[:, -1]
    keep = np.concatenate([[True], np.diff(np.maximum.accumulate(tau)) > 0]) & (tau >= np.maximum.accumulate(tau))
    t, x, u, tau = t[keep], x[keep], u[keep], tau[keep]
    z = from_cartesian(sm, x[:, :n_base], tau, t - t[0])
    return InitialGuess(tau, z, u[:, :sm.nu], float(tau[-1] - tau[0]))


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
    xb, t = to_cartesian(sm, res.x)
    tau = res.state("tau")
    dt = np.diff(t)
    nu = np.where(dt > 0, np.diff(tau) / np.where(dt > 0, dt, 1.0), 0.0)
    return OCPResult(
        status=res.status, message=res.message, solver=res.solver, transcription=res.transcription,
        t=t, x=np.column_stack([xb, tau]), u=np.column_stack([res.u, nu]), final_time=float(t[-1] - t[0]),
        cost=res.cost, iterations=res.iterations, wall_time_s=res.wall_time_s,
        constraint_violation=res.constraint_violation, state_names=tuple(md.state_names),
        control_names=tuple(md.control_names), p=res.p, stats=dict(res.stats, formulation="spatial"),
        path_function=_lap_path_function(name, md, options),
        x_scale=np.array([_LAP_X_SCALE.get(n, float(_lissajous(name).period) if n == "tau" else 1.0)
                          for n in md.state_names]),
    )


def _lap_path_function(name: str, md: Model, options: ManeuverOptions) -> ca.Function:
    """``(x, u, p) -> (values, lower, upper)``: ``e_n`` and the physical rows, on the augmented model."""
    tr = _lissajous(name)
    base = _lap_motorcycle(options)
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


def run_maneuver(name: str, *, initial_guess: InitialGuess | OCPResult | None = None, **options) -> OCPResult:
    """Solve maneuver ``name`` (see `MANEUVERS`), refining the mesh until the solution verifies.

    The report (``solution.nc``, figures, ``result.json``) is written by
    `singletrack.analysis.maneuver_report.write_report` (analysis sits above ocp).

    Mesh refinement (``refine``, default on): after each successful solve
    the controls are re-simulated (`OCPResult.verify`, CVODES); while the
    position or roll deviation exceeds its tolerance, N doubles (up to
    ``max_N``) and the OCP is re-solved from the coarser solution,
    interpolated onto the finer mesh.  ``result.stats["mesh_history"]``
    lists each mesh's ``N, status, final_time_s, iterations, solve_time_s,
    verify_position_m, verify_roll_deg``; ``result.stats["total_solve_time_s"]``
    sums the solves.  The last result is returned (verified or not: its
    history says which).

    Parameters
    ----------
    name : str
    initial_guess : InitialGuess or OCPResult, optional
        Start of the first (coarsest) solve of the augmented model (states
        ``base states + tau``, controls ``base controls + nu``), in place of
        the default guess of ``options.guess``; e.g. a feedback controller's
        lap (`singletrack.analysis.maneuver_report.trajectory_guess`).
    **options
        Fields of `ManeuverOptions`; unknown names raise `ConfigError`.

    Returns
    -------
    OCPResult
        In time, of `maneuver_model` (the augmented motorcycle for the laps,
        also when solved in the spatial formulation: `time_domain_lap`);
        ``result.verify(maneuver_model(name))`` re-simulates it.
    """
    known = {f.name for f in fields(ManeuverOptions)}
    bad = sorted(set(options) - known)
    if bad:
        raise ConfigError(f"run_maneuver: unknown options {bad}; accepted: {sorted(known)}")
    opts = replace(ManeuverOptions(), **options)
    ocp, model, guess = build_maneuver(name, opts)
    spatial = name != "lane-change" and opts.formulation == "spatial"
    md = maneuver_model(name, opts)
    if initial_guess is not None:
        guess = spatial_guess(model, initial_guess) if spatial else initial_guess
    solver_opts = {"max_iter": opts.max_iter}
    if opts.homotopy:
        track, _, _ = build_maneuver(name, opts, tracking_time=float(guess.final_time))
        first = track.solve(opts.solver, solver_opts, initial_guess=guess)
        if first.success:
            guess = first
    history, total = [], 0.0
    N = opts.N
    while True:
        raw = ocp.solve(opts.solver, solver_opts, initial_guess=guess)
        res = time_domain_lap(raw, model, opts, name) if spatial else raw
        total += res.wall_time_s
        entry = {"N": N, "status": res.status.value, "final_time_s": res.final_time, "iterations": res.iterations,
                 "solve_time_s": res.wall_time_s, "verify_position_m": None, "verify_roll_deg": None}
        history.append(entry)
        if not (opts.refine and res.success):
            break
        pos, roll = verification_errors(res, md)
        entry.update(verify_position_m=pos, verify_roll_deg=roll)
        if (pos < opts.position_tol and roll < opts.roll_tol_deg) or 2 * N > opts.max_N:
            break
        N *= 2
        ocp, _, _ = build_maneuver(name, replace(opts, N=N))
        guess = raw
    message = res.message
    if res.status is Status.INFEASIBLE:
        message = (f"{name}: no feasible motion found within a corridor of +-{opts.corridor:g} m, |phi_b| <= "
                   f"{opts.phi_max_deg:g} deg, |phi_s| <= {opts.steer_max_deg:g} deg, |omega_sigma| <= "
                   f"{opts.steer_rate_max:g} 1/s (solver: {res.message}; constraint violation "
                   f"{res.constraint_violation:.3g} at N = {N})")
    return replace(res, message=message, stats=dict(res.stats, mesh_history=history, total_solve_time_s=total))
