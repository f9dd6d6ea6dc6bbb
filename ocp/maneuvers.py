"""Minimum-time maneuvers of the Ch.2 motorcycle, runnable by name.

==========================  ================================================================
``agile-eight-laptime``     minimum time of one flying lap of the agile "8" (2.67) within a
                            corridor of +-w (default 1.5 m) about the curve
``eight-laptime``           the same on the "8" of (2.66)
``lane-change``             an ISO 3888-1-like double lane change at maximum entry speed
                            (`LaneChange`; coasting: no longitudinal slip)
==========================  ================================================================

Formulation (time domain, path parameter as a state)
----------------------------------------------------
The Lissajous curves (2.66)-(2.67) are ``P(tau) = (a_x sin(w_x tau), a_y cos(w_y tau))``
with a period ``tau_end``.  The motorcycle model (smooth tires, the
piecewise law's differentiable stand-in) is augmented with the path
parameter ``tau`` as a ninth state and its rate ``nu = dtau/dt >= 0`` as a
fourth control.  At every node and collocation point

* ``e_t = (r - P(tau)) . t(tau) = 0``: ``P(tau)`` is the foot point of the
  rear contact ``r = (X, Y)`` (t, n the unit tangent and normal);
* ``|e_n| = |(r - P(tau)) . n(tau)| <= w``: the corridor;
* normal loads ``F_fz, F_rz >= 0`` (2.31); ``|phi_b| <= phi_max``,
  ``|phi_s| <= steer_max`` (2.2), ``|omega_sigma| <= steer_rate_max``;
* side-slip ratios within the peak ``tan(lambda_gm)`` of (2.29) (the
  stable range of the tire), longitudinal slips within ``lambda_sm``;
  rear-only traction (Remark 2.3): ``lambda_fs >= 0`` (front brakes only);
* ``v_rx >= v_min``;
* the load-transfer loop margin ``D = det(M + J_F G) / det(M) >= 0.25``
  (`load_loop_margin_function`).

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

Boundary conditions: ``tau(0) = 0``, ``tau(T) = tau_end``, periodic
(flying lap) conditions on the motorcycle states but ``X, Y`` and an equal
normal offset ``e_n(T) = e_n(0)`` (which makes ``X, Y`` periodic without a
redundant equality).  The cost is ``T``.
The initial guess is kinematic: constant speed along the curve with the
steady-turn roll ``atan(v^2 kappa / g)`` and steer ``l kappa``; the
velocity-field baseline of Sec. 2.6.2 does not complete (2.67) in our
simulations (``bench/results/ch2_scenarios.json``: it falls), so there is no
baseline lap to start from or compare with on (2.67); on (2.66) it completes
a lap in 40.06 s (`singletrack.analysis.maneuver_report.baseline_lap`).
The optimum is local: Ipopt's answer depends on the mesh (N = 40: 31.48 s,
N = 80: 18.23 s from the N = 40 solution), and the point-mass TOPP on the
fixed curve (`singletrack.ocp.topp`, friction ellipse at 0.9 of the tire
peaks, 55 deg lean) is 8.52 s: a quasi-static bound that ignores roll
dynamics and the steer-rate limit, not a certificate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError
from singletrack.models.ch2_motorcycle import MotorcycleOptions, motorcycle
from singletrack.models.core import Model
from singletrack.ocp import paths
from singletrack.ocp.ocp import OCP, InitialGuess
from singletrack.ocp.result import OCPResult, Status
from singletrack.ocp.transcription import TranscriptionOptions

__all__ = ["ManeuverOptions", "MANEUVERS", "augmented_model", "build_maneuver", "kinematic_guess",
           "LaneChange", "load_loop_margin_function", "maneuver_curve", "run_maneuver", "topp_guess",
           "verification_errors"]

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
    refine: bool = True
    guess: str = "kinematic"
    max_N: int = 320
    position_tol: float = 0.01
    roll_tol_deg: float = 0.5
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
    p = ca.SX.sym("p", base.np)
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
        outputs=outs, metadata=dict(base.metadata, augmented_from=base.name),
    )


def load_loop_margin_function(base: Model) -> ca.Function:
    """``D(x, u, p) = det(M + J_F G) / det(M)``: the conditioning of the load-transfer loop (2.31).

    The Ch.2 model's accelerations solve ``(M + J_F G) acc = -(b + J_F F_0)``
    where the tire forces ``F = F_0 + G acc`` depend on the accelerations
    through the normal loads (2.31) (`models.ch2_motorcycle.motorcycle`).
    ``D = 1`` without slip (``G = 0``); it falls as the slips' force
    coefficients times ``h_b / l`` approach 1 (e.g. front braking against
    rear traction near wheel lift), where the loads and accelerations go to
    infinity: the rigid no-pitch model has no meaning there.  ``1 / D``
    bounds the loads' amplification by the loop.

    Parameters
    ----------
    base : Model
        The Ch.2 motorcycle (``metadata["implicit"]`` present).

    Returns
    -------
    casadi.Function
        ``(x (8,), u (3,), p (n_p,)) -> D`` (dimensionless).
    """
    imp = base.metadata.get("implicit")
    if imp is None:
        raise ConfigError(f"load_loop_margin_function: model {base.name!r} has no metadata['implicit']")
    x, u, p = ca.SX.sym("x", base.nx), ca.SX.sym("u", base.nu), ca.SX.sym("p", base.np)
    acc = ca.SX.sym("acc", imp.size1_in(2))
    out = imp(x=x, u=u, acc=acc, p=p)
    jac = ca.jacobian(out["residual"], acc)  # M + J_F G: the residual is affine in acc
    return ca.Function("load_loop_margin", [x, u, p], [ca.det(jac) / ca.det(out["M"])], ["x", "u", "p"], ["D"])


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
    lim = motorcycle_limits(model.metadata["params"], mu_scale=mu_scale, phi_max=phi_max)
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
    pr = model.metadata["params"]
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
    return float(math.sqrt(0.5 * float(model.metadata["params"].g) / k))


def build_maneuver(name: str, options: ManeuverOptions | None = None, *, tracking_time: float | None = None
                   ) -> tuple[OCP, Model, InitialGuess]:
    """The OCP of maneuver ``name``, its (augmented) model and its default initial guess.

    With ``tracking_time`` the OCP is the first homotopy phase instead: fixed
    final time, cost ``int (e_n^2 + 0.1 omega_sigma^2) dt`` (m^2 s), same constraints.
    Its solution is dynamically consistent and starts the minimum-time phase.
    """
    options = options or ManeuverOptions()
    if name == "lane-change":
        if tracking_time is not None:
            raise ConfigError("build_maneuver: lane-change has no tracking (homotopy) phase")
        return _build_lane_change(options)
    tr = _lissajous(name)
    base = motorcycle(options=MotorcycleOptions(tire="smooth", sharpness=options.sharpness))
    md = augmented_model(base)
    P = dict(zip(md.parameter_names, md.p_default))
    ix, iu = md.x.index, md.u.index
    tau_end = float(tr.period)
    path_len = tr.path().length
    v_g = options.v_guess or _v_guess(tr, md)
    T_g = path_len / v_g
    ocp = OCP(md, options.N, final_time=tracking_time, final_time_bounds=(0.2 * T_g, 5.0 * T_g), final_time_guess=T_g,
              transcription=TranscriptionOptions(method=options.transcription, degree=options.degree),
              x_scale={"X": 10.0, "Y": 10.0, "v_rx": 10.0, "tau": tau_end, "phi_b": 0.5, "sigma": 0.2},
              u_scale={"nu": tau_end / T_g, "lambda_fs": 0.05, "lambda_rs": 0.05})
    phi_max, steer_max = math.radians(options.phi_max_deg), math.radians(options.steer_max_deg)
    ocp.set_state_bounds(phi_b=(-phi_max, phi_max), v_rx=(options.v_min, math.inf),
                         sigma=(-math.tan(steer_max), math.tan(steer_max)))
    if not 0 < options.slip_margin <= 1:
        raise ConfigError(f"ManeuverOptions.slip_margin = {options.slip_margin!r}; accepted: (0, 1]")
    lam_sm = options.slip_margin * float(P["lambda_sm"])
    ocp.set_control_bounds(omega_sigma=(-options.steer_rate_max, options.steer_rate_max),
                           lambda_fs=(0.0, lam_sm), lambda_rs=(-lam_sm, lam_sm))
    w = options.corridor
    m_g = float(P["m"]) * float(P["g"])
    gam = options.slip_margin * math.tan(float(P["lambda_gm"]))

    def geometric(x, u, p):
        Xd, Yd, tx, ty = _curve_sym(tr, x[ix("tau")])
        dx, dy = x[ix("X")] - Xd, x[ix("Y")] - Yd
        return ca.vertcat(dx * tx + dy * ty, -dx * ty + dy * tx)

    ocp.add_path_constraint(geometric, [0.0, -w], [0.0, w], name="corridor")
    h = md.output_function

    loop = load_loop_margin_function(base)

    def physical(x, u, p):
        o = h(x=x, u=u, p=p)
        return ca.vertcat(o["F_fz"] / m_g, o["F_rz"] / m_g, o["phi_s"], o["lambda_fgamma"], o["lambda_rgamma"],
                          loop(x[:base.nx], u[:base.nu], p))

    ocp.add_path_constraint(physical, [0.0, 0.0, -steer_max, -gam, -gam, options.load_loop_margin],
                            [math.inf, math.inf, steer_max, gam, gam, math.inf], name="tire_and_steer")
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


@dataclass(frozen=True)
class LaneChange:
    """Geometry of the ISO 3888-1-like double lane change (all lengths in m).

    Sections along X: entry lane ``[0, l1]``, transition ``l2``, offset lane
    ``l3`` (centre shifted by ``offset`` to the right, SAE +Y), transition
    ``l4``, exit lane ``l5``.  Lane widths follow ISO 3888-1's rule
    ``(1.1, 1.2, 1.3) * width + 0.25`` with the vehicle width ``width``
    (0.8 m for a motorcycle: an assumption, ISO 3888-1 is written for cars).
    The rear contact point (X, Y) stays within the cone envelope: lower edge
    ``lo(X)``, upper edge ``hi(X)``; in the transitions only the outer cones
    bind.  The edges are blended with logistic steps of length ``blend``
    so that the constraint is smooth.
    """

    l1: float = 15.0
    l2: float = 30.0
    l3: float = 25.0
    l4: float = 25.0
    l5: float = 15.0
    offset: float = 3.5
    width: float = 0.8
    blend: float = 0.25

    @property
    def length(self) -> float:
        return self.l1 + self.l2 + self.l3 + self.l4 + self.l5

    @property
    def half_widths(self) -> tuple[float, float, float]:
        return tuple(0.5 * (k * self.width + 0.25) for k in (1.1, 1.2, 1.3))

    def edges(self, X):
        """``(lo(X), hi(X))`` of the cone envelope (CasADi or numpy X)."""
        exp = ca.exp if isinstance(X, (ca.SX, ca.MX)) else np.exp
        step = lambda a: 1.0 / (1.0 + exp(-(X - a) / self.blend))  # noqa: E731
        w1, w3, w5 = self.half_widths
        x2, x3, x4, x5 = (self.l1, self.l1 + self.l2, self.l1 + self.l2 + self.l3,
                          self.l1 + self.l2 + self.l3 + self.l4)
        lo = -w1 + (self.offset - w3 + w1) * (step(x3) - step(x4)) + (w1 - w5) * step(x4)
        hi = w1 + (self.offset + w3 - w1) * (step(x2) - step(x5)) + (w5 - w1) * step(x5)
        return lo, hi

    def centreline(self, X: np.ndarray) -> np.ndarray:
        """A smooth (cosine) centreline through the lanes, for the initial guess, m."""
        X = np.asarray(X, dtype=float)
        a2, a3 = self.l1, self.l1 + self.l2
        a4, a5 = a3 + self.l3, a3 + self.l3 + self.l4
        up = np.clip((X - a2) / (a3 - a2), 0, 1)
        down = np.clip((X - a4) / (a5 - a4), 0, 1)
        return self.offset * (0.5 - 0.5 * np.cos(np.pi * up)) - self.offset * (0.5 - 0.5 * np.cos(np.pi * down))


def _lane_change_guess(model: Model, lc: LaneChange, v: float, n: int = 400) -> InitialGuess:
    """Constant-speed pass along the cosine centreline with steady-turn roll and steer."""
    T = lc.length / v
    t = np.linspace(0.0, T, n + 1)
    X = v * t
    Y = lc.centreline(X)
    dY = np.gradient(Y, X)
    d2Y = np.gradient(dY, X)
    kappa = d2Y / (1 + dY**2) ** 1.5
    pr = model.metadata["params"]
    x = np.zeros((n + 1, model.nx))
    ix = model.x.index
    x[:, ix("X")], x[:, ix("Y")], x[:, ix("psi")] = X, Y, np.arctan(dY)
    x[:, ix("phi_b")] = np.arctan(v**2 * kappa / float(pr.g))
    x[:, ix("dphi_b")] = np.gradient(x[:, ix("phi_b")], t)
    x[:, ix("v_rx")] = v
    x[:, ix("sigma")] = float(pr.l) * kappa
    u = np.zeros((n + 1, model.nu))
    u[:, model.u.index("omega_sigma")] = np.gradient(x[:, ix("sigma")], t)
    return InitialGuess(t, x, u, T)


def _build_lane_change(options: ManeuverOptions, lc: LaneChange | None = None) -> tuple[OCP, Model, InitialGuess]:
    """Double lane change at maximum entry speed: min ``-v_rx(0)``, upright and straight at entry and exit.

    Coasting (the ISO 3888-1 driver releases the throttle at the entry
    gate): both slip ratios are held at 0, so steering ``omega_sigma`` is
    the only control.  The final time is free; ``X(T)`` is the end of the
    exit lane, and the final heading, roll, roll rate and steer are zero.
    """
    lc = lc or LaneChange()
    md = motorcycle(options=MotorcycleOptions(tire="smooth", sharpness=options.sharpness))
    P = dict(zip(md.parameter_names, md.p_default))
    v_g = options.v_guess or 12.0
    T_g = lc.length / v_g
    ocp = OCP(md, options.N, final_time=None, final_time_bounds=(0.2 * T_g, 5.0 * T_g), final_time_guess=T_g,
              transcription=TranscriptionOptions(method=options.transcription, degree=options.degree),
              x_scale={"X": lc.length, "Y": lc.offset, "v_rx": 10.0, "phi_b": 0.5, "sigma": 0.2})
    phi_max, steer_max = math.radians(options.phi_max_deg), math.radians(options.steer_max_deg)
    ocp.set_state_bounds(phi_b=(-phi_max, phi_max), v_rx=(options.v_min, math.inf),
                         sigma=(-math.tan(steer_max), math.tan(steer_max)))
    ocp.set_control_bounds(omega_sigma=(-options.steer_rate_max, options.steer_rate_max),
                           lambda_fs=(0.0, 0.0), lambda_rs=(0.0, 0.0))
    ix = md.x.index
    gam = options.slip_margin * math.tan(float(P["lambda_gm"]))
    m_g = float(P["m"]) * float(P["g"])
    h = md.output_function
    loop = load_loop_margin_function(md)

    def cones(x, u, p):
        lo, hi = lc.edges(x[ix("X")])
        return ca.vertcat(x[ix("Y")] - lo, hi - x[ix("Y")])

    ocp.add_path_constraint(cones, [0.0, 0.0], [math.inf, math.inf], name="cones")

    def physical(x, u, p):
        o = h(x=x, u=u, p=p)
        return ca.vertcat(o["F_fz"] / m_g, o["F_rz"] / m_g, o["phi_s"], o["lambda_fgamma"], o["lambda_rgamma"],
                          loop(x, u, p))

    ocp.add_path_constraint(physical, [0.0, 0.0, -steer_max, -gam, -gam, options.load_loop_margin],
                            [math.inf, math.inf, steer_max, gam, gam, math.inf], name="tire_and_steer")
    ocp.fix_initial(X=0.0, Y=0.0, psi=0.0, phi_b=0.0, dphi_b=0.0, v_ry=0.0, sigma=0.0)
    ocp.fix_final(X=lc.length, psi=0.0, phi_b=0.0, dphi_b=0.0, sigma=0.0)
    ocp.set_mayer(lambda x0, xT, T: -x0[ix("v_rx")] / 10.0)  # entry speed in units of 10 m/s
    return ocp, md, _lane_change_guess(md, lc, v_g)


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
        Of the augmented model; ``result.verify(build_maneuver(name)[1])`` re-simulates it.
    """
    known = {f.name for f in fields(ManeuverOptions)}
    bad = sorted(set(options) - known)
    if bad:
        raise ConfigError(f"run_maneuver: unknown options {bad}; accepted: {sorted(known)}")
    opts = replace(ManeuverOptions(), **options)
    ocp, md, guess = build_maneuver(name, opts)
    if initial_guess is not None:
        guess = initial_guess
    solver_opts = {"max_iter": opts.max_iter}
    if opts.homotopy:
        track, _, _ = build_maneuver(name, opts, tracking_time=float(guess.final_time))
        first = track.solve(opts.solver, solver_opts, initial_guess=guess)
        if first.success:
            guess = first
    history, total = [], 0.0
    N = opts.N
    while True:
        res = ocp.solve(opts.solver, solver_opts, initial_guess=guess)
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
        guess = res
    message = res.message
    if res.status is Status.INFEASIBLE:
        message = (f"{name}: no feasible motion found within a corridor of +-{opts.corridor:g} m, |phi_b| <= "
                   f"{opts.phi_max_deg:g} deg, |phi_s| <= {opts.steer_max_deg:g} deg, |omega_sigma| <= "
                   f"{opts.steer_rate_max:g} 1/s (solver: {res.message}; constraint violation "
                   f"{res.constraint_violation:.3g} at N = {N})")
    return replace(res, message=message, stats=dict(res.stats, mesh_history=history, total_solve_time_s=total))
