"""The launch from walking pace: a minimum-time OCP from 0.1 m/s upright onto the flying lap of (2.66).

The eight-path scenario of Sec. 2.6.3 starts at (0, 40), the top of the "8" (2.66), at 0.1 m/s.
Below ``v_c = sqrt(g l_t l_b cos(xi) / h_b)`` = 1.3 m/s (Table 2.1) the steering's roll authority
``g l_t l_b cos(xi) / l - h_b v^2 / l`` is positive, above it negative (docs/reproduction.md):
steering into the lean raises the motorcycle below ``v_c`` and lowers it above.  A controller
that predicts the model sees both and can ride through the change.

This OCP gives that controller its reference (time formulation, free final time ``T``, the
augmented motorcycle ``+ tau, + nu`` of `singletrack.ocp.maneuvers.models`):

    min T  subject to  the lap OCPs' physical constraints (`tire_and_steer_rows`, `contact_limit_rows`,
                       ``|phi_b| <= phi_max``, the slip bounds),
                       ``|e_t| <= FOOT_POINT_TOL`` and the corridor ``|r - P(tau)| <= w`` about (2.66),
                       x(0) = (0, 40, psi = 0, upright, at rest in roll, v_rx = v0, v_ry = 0, sigma = 0), tau(0) = 0,
                       x(T) = the flying lap's state at ``tau = tau_join`` (all eight states and tau; X, Y
                       through the normal offset ``e_n(T)``, as the laps' periodicity does).

"The path speed" of the issue is therefore the optimal lap's speed at the junction: the launch ends
*on* the minimum-time lap of (2.66) (`run_maneuver("eight-laptime")`), so a tracking controller
follows one continuous reference, the launch and then the flying laps.  ``tau_join`` is a
parameter, not optimized: `singletrack.analysis.launch` uses 10 (the crossing of the "8", where the lap
passes upright); the full-state join at 5 stopped at local infeasibility (docs/reproduction.md).

The model at 0.1 m/s
--------------------
The Ch.2 model has no singularity at low speed: yaw is kinematic (``psi_dot = sigma v_rx / l``),
the slip ratios are inputs, and the two side slips divide by ``sqrt(v^2 + v_eps^2)`` with
``v_eps = 0.5 m/s`` (`MotorcycleOptions.v_eps`), never by ``v``.  So the OCP is well defined at
0.1 m/s, but below a few m/s it is the *regularized* model: at 0.1 m/s the side slips are
``0.1 / 0.51`` = 0.20 of the unregularized ones, at 1.3 m/s 0.93, and the relative error falls
below 1 % only above 3.53 m/s.  The exact-tire plant of the comparison uses the same ``v_eps``,
so plant and prediction agree; neither is the unregularized slip kinematics below ~3.5 m/s.
`low_speed_report` measures how long a launch spends there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from singletrack._validate import in_range, integer, nonnegative, one_of, positive
from singletrack.errors import ConfigError
from singletrack.models.limits import ActuatorLimits
from singletrack.ocp.contact_limits import contact_limit_rows, longitudinal_peak, tire_and_steer_rows
from singletrack.ocp.maneuvers.models import (
    LAP_X_SCALE,
    augmented_model,
    foot_offsets,
    lap_motorcycle,
    lissajous_reference,
)
from singletrack.ocp.maneuvers.options import ManeuverOptions
from singletrack.ocp.ocp import OCP, InitialGuess
from singletrack.ocp.result import OCPResult
from singletrack.ocp.transcription import TranscriptionOptions

__all__ = ["LaunchOptions", "build_launch", "solve_launch", "steering_authority", "authority_crossing_speed",
           "low_speed_report"]


@dataclass(frozen=True)
class LaunchOptions:
    """Options of the launch OCP.

    Attributes
    ----------
    v0 : float
        Initial speed, m/s (Sec. 2.6.3: 0.1).
    N : int
        Mesh intervals.
    load_margin : float
        Lower bound on the normal loads (2.31) and the dynamic loads (`contact_limit_rows`), N (0: the
        physical limit, which the minimum-time launch rides: the front wheel at 0 N, a wheelie limit).
    v_min : float
        Lower bound on ``v_rx``, m/s (below ``v0``: the optimum may not slow down, but the bound is
        not meant to be active).
    actuator_limits : ActuatorLimits or None
        Extra control bounds intersected with the maneuver's (e.g. the comparison's
        `ACTUATOR_LIMITS`); a mapping ``name -> (lo, hi)`` is converted to `ActuatorLimits`
        (immutable and hashable, as a frozen dataclass's field should be).
    maneuver : ManeuverOptions
        The lap OCP's options (tire law, corridor, roll and steer limits, slip margin, contact limits).
    max_iter : int
        Ipopt iteration limit.
    start_intervals, start_fraction : int, float
        The first ``start_intervals`` mesh intervals cover ``start_fraction`` of T (the rest uniform):
        at walking pace the side slips relax in ~3 ms (``v_eps`` over the lateral stiffness) and the
        speed changes by 10 m/s^2; on a uniform mesh of 40 intervals (0.12 s) the first interval's
        node speed was 1.51 m/s where RK4 of its controls at 10 ms gives 0.50 m/s.
    """

    v0: float = 0.1
    load_margin: float = 0.0
    N: int = 60
    start_intervals: int = 20
    start_fraction: float = 0.05
    v_min: float = 0.05
    actuator_limits: ActuatorLimits | None = None
    maneuver: ManeuverOptions = field(default_factory=ManeuverOptions)
    max_iter: int = 3000

    def __post_init__(self) -> None:
        if self.actuator_limits is not None and not isinstance(self.actuator_limits, ActuatorLimits):
            object.__setattr__(self, "actuator_limits", ActuatorLimits(self.actuator_limits))
        positive("LaunchOptions.v0", self.v0, unit="m/s")
        positive("LaunchOptions.v_min", self.v_min, unit="m/s")
        if self.v_min > self.v0:
            raise ConfigError(f"LaunchOptions.v_min = {self.v_min!r}; accepted: <= v0 = {self.v0}")
        integer("LaunchOptions.N", self.N, minimum=4)
        integer("LaunchOptions.max_iter", self.max_iter, minimum=1)
        integer("LaunchOptions.start_intervals", self.start_intervals, minimum=0)
        if self.start_intervals >= self.N:
            raise ConfigError(f"LaunchOptions.start_intervals = {self.start_intervals!r}; accepted: < N = {self.N}")
        in_range("LaunchOptions.start_fraction", self.start_fraction, 0.0, 1.0, closed=(False, False))

    def mesh(self) -> np.ndarray:
        """Interval fractions of T, shape (N,)."""
        k, n = self.start_intervals, self.N - self.start_intervals
        if k == 0:
            return np.full(self.N, 1.0 / self.N)
        return np.concatenate([np.full(k, self.start_fraction / k), np.full(n, (1.0 - self.start_fraction) / n)])


#: Largest |e_t| (m) of the launch's tau from the foot point: the chord of tau over an interval of
#: 0.07 s under 10 m/s^2 deviates from the motion by a dt^2 / 8 = 6 mm; 0.1 m leaves ample room
#: and costs nothing: the corridor is imposed on the distance to P(tau), an upper bound of the distance to the curve.
FOOT_POINT_TOL = 0.1


def steering_authority(params, v):
    """The steering's roll authority ``(g l_t l_b cos(xi) - h_b v^2) / l`` (m^2/s^2 per m: m/s^2), at speeds ``v``.

    The coefficient of the steer in the roll equation of the Ch.2 motorcycle at small angles
    (docs/reproduction.md, eight-path row): positive below `authority_crossing_speed`, negative above.
    """
    v = np.asarray(v, dtype=float)
    g, l_t, l_b, xi, h_b, l = (float(getattr(params, n)) for n in ("g", "l_t", "l_b", "xi", "h_b", "l"))
    return (g * l_t * l_b * math.cos(xi) - h_b * v**2) / l


def authority_crossing_speed(params) -> float:
    """``sqrt(g l_t l_b cos(xi) / h_b)``, m/s: where `steering_authority` changes sign (1.3 m/s, Table 2.1)."""
    g, l_t, l_b, xi, h_b = (float(getattr(params, n)) for n in ("g", "l_t", "l_b", "xi", "h_b"))
    return math.sqrt(g * l_t * l_b * math.cos(xi) / h_b)


def _guess(md, tr, x0: np.ndarray, xT: np.ndarray, T: float, n: int = 200) -> InitialGuess:
    """Constant acceleration along the curve from ``x0``'s speed to ``xT``'s; roll, steer blended linearly."""
    ix = md.x.index
    path = tr.path()
    tau_j = float(xT[ix("tau")])
    s_j = float(path.s_of_tau(tau_j)) if hasattr(path, "s_of_tau") else _arc(tr, tau_j)
    v0, vj = float(x0[ix("v_rx")]), float(xT[ix("v_rx")])
    t = np.linspace(0.0, T, n + 1)
    a = (vj - v0) / T
    s = v0 * t + 0.5 * a * t**2
    s *= s_j / s[-1]
    v = np.gradient(s, t)
    tau = np.asarray(path.tau_of_s(s)) if hasattr(path, "tau_of_s") else np.interp(s, *_arc_table(tr, tau_j)[::-1])
    w = t / T
    x = x0[None, :] + w[:, None] * (xT - x0)[None, :]
    pos = np.column_stack([tr.center[0] + tr.a_x * np.sin(tr.w_x * tau + tr.phase_x),
                           tr.center[1] + tr.a_y * np.cos(tr.w_y * tau + tr.phase_y)])
    x[:, ix("X")], x[:, ix("Y")], x[:, ix("tau")], x[:, ix("v_rx")] = pos[:, 0], pos[:, 1], tau, v
    dX = tr.a_x * tr.w_x * np.cos(tr.w_x * tau + tr.phase_x)
    dY = -tr.a_y * tr.w_y * np.sin(tr.w_y * tau + tr.phase_y)
    x[:, ix("psi")] = np.unwrap(np.arctan2(dY, dX))
    u = np.zeros((n + 1, md.nu))
    u[:, md.u.index("omega_sigma")] = np.gradient(x[:, ix("sigma")], t)
    u[:, md.u.index("nu")] = np.gradient(tau, t)
    u[:, md.u.index("lambda_rs")] = 0.05
    return InitialGuess(t, x, u, T)


def _arc_table(tr, tau_j: float, n: int = 2000):
    tau = np.linspace(0.0, tau_j, n + 1)
    sp = np.hypot(tr.a_x * tr.w_x * np.cos(tr.w_x * tau + tr.phase_x),
                  tr.a_y * tr.w_y * np.sin(tr.w_y * tau + tr.phase_y))
    s = np.concatenate([[0.0], np.cumsum(0.5 * (sp[1:] + sp[:-1]) * np.diff(tau))])
    return tau, s


def _arc(tr, tau_j: float) -> float:
    return float(_arc_table(tr, tau_j)[1][-1])


def build_launch(x_join: dict, options: LaunchOptions | None = None, curve: str = "eight-laptime",
                 T_guess: float | None = None, join: str = "state") -> tuple[OCP, object, InitialGuess]:
    """The launch OCP to the state ``x_join`` (name -> value: the eight motorcycle states and ``tau``).

    ``join="state"``: every state of ``x_join`` at T; ``"speed"``: only ``tau``, ``v_rx`` and the
    normal offset (the issue's "to the path speed, on the path"; roll, steer and rates free).
    Returns the OCP, its model (the augmented motorcycle) and the default initial guess.
    """
    o = options or LaunchOptions()
    mo = o.maneuver
    tr = lissajous_reference(curve)
    base = lap_motorcycle(mo)
    md = augmented_model(base)
    missing = [n for n in md.state_names if n not in x_join]
    if missing:
        raise ConfigError(f"build_launch: x_join lacks {missing}; accepted: the states {list(md.state_names)}")
    xT = np.array([float(x_join[n]) for n in md.state_names])
    tau_j = float(xT[md.x.index("tau")])
    in_range("build_launch: tau_join", tau_j, 0.0, float(tr.period), closed=(False, True))
    d = np.asarray(tr.evaluate(0.0, 1), dtype=float)
    x0 = np.zeros(md.nx)
    ix = md.x.index
    x0[ix("X")], x0[ix("Y")] = d[0]
    x0[ix("psi")] = math.atan2(d[1][1], d[1][0])
    x0[ix("v_rx")] = o.v0
    s_j = _arc(tr, tau_j)
    T_g = T_guess or 2.0 * s_j / (o.v0 + xT[ix("v_rx")])
    ocp = OCP(md, o.N, t_final=None, t_final_bounds=(0.1 * T_g, 10.0 * T_g), t_final_guess=T_g,
              transcription=TranscriptionOptions(method=mo.transcription, degree=mo.degree),
              x_scale=dict(LAP_X_SCALE, tau=max(tau_j, 1.0)),
              u_scale={"nu": max(tau_j, 1.0) / T_g, "lambda_fs": 0.05, "lambda_rs": 0.05}, mesh=o.mesh())
    phi_max, steer_max = math.radians(mo.phi_max_deg), math.radians(mo.steer_max_deg)
    ocp.set_state_bounds(phi_b=(-phi_max, phi_max), v_rx=(o.v_min, math.inf),
                         sigma=(-math.tan(steer_max), math.tan(steer_max)))
    lam = mo.slip_margin * longitudinal_peak(base)
    ub = dict(omega_sigma=(-mo.steer_rate_max, mo.steer_rate_max), lambda_fs=(0.0, lam), lambda_rs=(-lam, lam))
    for k, lo, hi in (o.actuator_limits.bounds if o.actuator_limits is not None else ()):
        if k not in ub:
            raise ConfigError(f"LaunchOptions.actuator_limits: {k!r}; accepted: {', '.join(ub)}")
        ub[k] = (max(ub[k][0], float(lo)), min(ub[k][1], float(hi)))
    ocp.set_control_bounds(**ub)
    w = mo.corridor

    def geometric(x, u, p):
        return foot_offsets(tr, md, x)

    # The corridor as the distance to P(tau), |r - P(tau)| <= w, with tau within FOOT_POINT_TOL of the foot
    # point (|e_t| <= tol), not the laps' equality e_t = 0: with nu piecewise constant, tau is linear over
    # an interval, and e_t = 0 at its collocation points asks the along-track motion to be linear too,
    # which a launch at ~10 m/s^2 is not (Ipopt: local infeasibility 5.6e-4, also at v0 = 2 m/s).  The
    # distance to the curve is at most the distance to any of its points: the corridor holds exactly.
    ocp.add_path_constraint(lambda x, u, p: ca.vertcat(geometric(x, u, p)[0], ca.sumsqr(geometric(x, u, p)) / w**2),
                            [-FOOT_POINT_TOL, 0.0], [FOOT_POINT_TOL, 1.0], name="corridor")
    h = md.output_function
    rows, lo, hi = tire_and_steer_rows(base, mo)
    nonnegative("LaunchOptions.load_margin", o.load_margin, unit="N")
    m_g = float(base.info.params.m) * float(base.info.params.g)
    lo = [o.load_margin / m_g] * 2 + list(lo[2:])  # rows 0, 1: F_fz / (m g), F_rz / (m g)
    ocp.add_path_constraint(lambda x, u, p: rows(h(x=x, u=u, p=p), x[:base.nx], u[:base.nu], p), lo, hi,
                            name="tire_and_steer")
    if mo.contact_limits:
        c_rows, c_lo, c_hi = contact_limit_rows(base)
        c_lo = [o.load_margin / m_g] * 2 + list(c_lo[2:])
        ocp.add_path_constraint(lambda x, u, p: c_rows(x[:base.nx], u[:base.nu], p), c_lo, c_hi,
                                name="contact_limits")
    # x(0) fixed; at T every state but X, Y fixed, and (e_t, e_n)(T) = (0, the join state's e_n): with
    # tau(T) that fixes X(T), Y(T) once.
    ocp.fix_initial(**dict(zip(md.state_names, x0)))
    one_of("build_launch: join", join, ("state", "speed"))
    kept = ("tau", "v_rx") if join == "speed" else [n for n in md.state_names if n not in ("X", "Y")]
    ocp.fix_final(**{n: v for n, v in zip(md.state_names, xT) if n in kept})
    e_n_join = float(ca.evalf(foot_offsets(tr, md, ca.DM(xT))[1]))
    ocp.add_boundary_constraint(lambda x0_, xT_, T: geometric(xT_, None, None) - ca.DM([0.0, e_n_join]), 0.0, 0.0,
                                name="join_offset")
    ocp.minimize_final_time()
    return ocp, md, _guess(md, tr, x0, xT, T_g)


def solve_launch(x_join: dict, options: LaunchOptions | None = None, curve: str = "eight-laptime",
                 initial_guess=None, join: str = "state") -> OCPResult:
    """Build and solve `build_launch` (Ipopt); the result is verified by re-simulation (`OCPResult.verify`)."""
    o = options or LaunchOptions()
    ocp, _, guess = build_launch(x_join, o, curve, join=join)
    return ocp.solve("ipopt", options={"max_iter": o.max_iter}, initial_guess=initial_guess or guess)


def low_speed_report(t, v, params, v_eps: float = 0.5) -> dict:
    """Time spent where the slip regularization matters, and the authority crossing, of a speed trace.

    ``t, v``: times (s) and speeds (m/s), shape (n,).  Returns the crossing time of
    `authority_crossing_speed` (s; None if not crossed), the time below 3.53 m/s (where
    ``sqrt(v^2 + v_eps^2)`` is more than 1 % above ``v``) and the factor ``v / sqrt(v^2 + v_eps^2)`` at the start.
    """
    t, v = np.asarray(t, dtype=float), np.asarray(v, dtype=float)
    vc = authority_crossing_speed(params)
    above = np.flatnonzero(v >= vc)
    v1 = v_eps / math.sqrt(1.01**2 - 1.0)  # sqrt(v^2 + v_eps^2) = 1.01 v
    below = np.flatnonzero(v >= v1)
    return {"crossing_speed_m_s": vc, "crossing_time_s": float(t[above[0]]) if above.size else None,
            "regularized_1pct_speed_m_s": v1,
            "time_below_1pct_speed_s": float(t[below[0]] - t[0]) if below.size else float(t[-1] - t[0]),
            "slip_factor_at_start": float(v[0] / math.sqrt(v[0] ** 2 + v_eps**2))}



