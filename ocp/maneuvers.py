"""Minimum-time maneuvers of the Ch.2 motorcycle, runnable by name.

==========================  ================================================================
``agile-eight-laptime``     minimum time of one flying lap of the agile "8" (2.67) within a
                            corridor of +-w (default 1.5 m) about the curve
``eight-laptime``           the same on the "8" of (2.66)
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
* ``v_rx >= v_min``.

Boundary conditions: ``tau(0) = 0``, ``tau(T) = tau_end``, periodic
(flying lap) conditions on the motorcycle states but ``X, Y`` and an equal
normal offset ``e_n(T) = e_n(0)`` (which makes ``X, Y`` periodic without a
redundant equality).  The cost is ``T``.
The initial guess is kinematic: constant speed along the curve with the
steady-turn roll ``atan(v^2 kappa / g)`` and steer ``l kappa``; the
velocity-field baseline of Sec. 2.6.2 does not complete (2.67) in our
simulations (``bench/results/ch2_scenarios.json``: it falls), so there is no
baseline lap to start from or compare with.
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
from singletrack.ocp.result import OCPResult
from singletrack.ocp.transcription import TranscriptionOptions

__all__ = ["ManeuverOptions", "MANEUVERS", "augmented_model", "build_maneuver", "kinematic_guess", "maneuver_curve",
           "run_maneuver"]

MANEUVERS = ("agile-eight-laptime", "eight-laptime")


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
    sharpness: float = 1000.0
    slip_margin: float = 0.9

    def __post_init__(self) -> None:
        if int(self.N) != self.N or self.N < 4:
            raise ConfigError(f"ManeuverOptions.N = {self.N!r}; accepted: integer >= 4")
        for name in ("corridor", "phi_max_deg", "steer_max_deg", "steer_rate_max", "v_min"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ConfigError(f"ManeuverOptions.{name} = {v!r}; accepted: finite > 0")
        if self.phi_max_deg >= 90 or self.steer_max_deg >= 90:
            raise ConfigError("ManeuverOptions: phi_max_deg and steer_max_deg must be < 90")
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
    path = tr.path()
    L = path.length
    T = L / v
    t = np.linspace(0.0, T, n + 1)
    s = v * t
    pos = np.asarray(path.position(s))
    pos = pos if pos.shape == (n + 1, 2) else pos.T
    psi = np.asarray(path.heading(s))
    kappa = np.asarray(path.curvature(s))
    tau = np.asarray(path.tau_of_s(s)) if hasattr(path, "tau_of_s") else s / L * tr.period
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
    return InitialGuess(t, x, u, T)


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

    def physical(x, u, p):
        o = h(x=x, u=u, p=p)
        return ca.vertcat(o["F_fz"] / m_g, o["F_rz"] / m_g, o["phi_s"], o["lambda_fgamma"], o["lambda_rgamma"])

    ocp.add_path_constraint(physical, [0.0, 0.0, -steer_max, -gam, -gam],
                            [math.inf, math.inf, steer_max, gam, gam], name="tire_and_steer")
    ocp.fix_initial(tau=0.0)
    ocp.fix_final(tau=tau_end)
    # Flying lap: periodic in every state but X, Y, whose periodicity follows from tau(T) = tau(0) + period,
    # e_t = 0 and an equal normal offset; imposing it as well would repeat e_t(T) = 0 (LICQ fails).
    ocp.periodic(*[n for n in base.state_names if n not in ("X", "Y")])
    ocp.add_boundary_constraint(lambda x0, xT, T: geometric(xT, None, None)[1] - geometric(x0, None, None)[1],
                                0.0, 0.0, name="periodic_offset")
    if tracking_time is None:
        ocp.minimize_final_time()
    else:
        def track(x, u, p):
            e = geometric(x, u, p)[1]
            return e**2 + 0.1 * u[iu("omega_sigma")] ** 2

        ocp.set_lagrange(track)
    return ocp, md, kinematic_guess(md, tr, v_g)


def run_maneuver(name: str, **options) -> OCPResult:
    """Solve maneuver ``name`` (see `MANEUVERS`).

    The report (``solution.nc``, figures, ``result.json``) is written by
    `singletrack.analysis.maneuver_report.write_report` (analysis sits above ocp).

    Parameters
    ----------
    name : str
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
    solver_opts = {"max_iter": opts.max_iter}
    if opts.homotopy:
        track, _, _ = build_maneuver(name, opts, tracking_time=float(guess.final_time))
        first = track.solve(opts.solver, solver_opts, initial_guess=guess)
        if first.success:
            guess = first
    return ocp.solve(opts.solver, solver_opts, initial_guess=guess)
