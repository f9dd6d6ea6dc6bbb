"""The ISO 3888-1-like double lane change of the Ch.2 motorcycle at maximum entry speed.

`build_lane_change` returns the OCP, its model and its initial guess;
``singletrack.ocp.maneuvers.run_maneuver("lane-change")`` solves it with mesh
refinement.  The motorcycle coasts (both slip ratios held at 0, Remark 2.3's
throttle released at the entry gate), so steering ``omega_sigma`` is the only
control; the cost is ``-v_rx(0)``.

Contact limits (why the entry speed used to be 58 m/s)
------------------------------------------------------
Without `singletrack.ocp.contact_limits` (``contact_limits=False``), the
optimum at N = 40 with Table 2.1's law entered at 58.1 m/s (T = 2.001 s):
the rear contact's path curved at up to 136 m/s^2 (14 g) while the tire
forces moved the centre of mass at their peak, 1.57 g.  The contact point
swung about the CoM: yaw accelerations of 85 rad/s^2, supplied by the
reaction of the kinematic yaw (2.5) (up to 5450 N m, i.e. lateral contact
forces of 1.48 m g at each wheel that no slip law produced), and roll rates
of 8.9 rad/s through upright, where the CoM's centripetal acceleration
``h_b dphi_b^2`` is 4.97 g and the ground would have to pull with 3.97 m g
while (2.31) still reports ``F_fz + F_rz = m g``.  The fix bounds the
physical contact forces: per wheel, the slip-law force plus the yaw
reaction within the friction ellipse of the laws' own peaks at the dynamic
normal load, which must be >= 0 (`contact_limits.contact_forces_function`).

With it (N = 40, verified without refinement): 49.51 m/s, T = 2.340 s with
Table 2.1's law (the same optimum from guesses at 12, 25 and 40 m/s; 50.11
and 50.29 m/s at N = 80 and 160); 50.10 m/s, T = 2.313 s with the coupled
law.  For reference, a point mass at constant speed through the cones at
``mu_y g`` passes at 62.1 m/s (`point_mass_speed_bound`; the cosine
centreline alone allows 23.6 m/s, but the cones leave the rear contact a
1.13-1.29 m wide lane: ISO 3888-1 sizes the lanes for the vehicle's width,
and the cones here bind a point).  The motorcycle is slower than the point
mass because it must roll from lean to lean, and the dynamic load lifts
off at ``|dphi_b| > sqrt(g / h_b)`` (3.98 rad/s) through upright: in the
N = 40 optimum the reversal from +40 to -46 deg takes 0.58 s (t = 0.47 to
1.05 s; >= 0.39 s even at 3.98 rad/s throughout), 28 m (X = 23 to 51 m)
of the 110 m, with the lateral acceleration passing through zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from singletrack._validate import in_range, integer, nonnegative, one_of, positive
from singletrack.models.ch2_motorcycle import MotorcycleOptions, motorcycle
from singletrack.models.core import Model
from singletrack.ocp.contact_limits import contact_limit_rows, tire_and_steer_rows
from singletrack.ocp.maneuvers.models import maneuver_params
from singletrack.ocp.maneuvers.options import ManeuverOptions
from singletrack.ocp.ocp import OCP, InitialGuess
from singletrack.ocp.transcription import TranscriptionOptions

__all__ = ["LaneChange", "build_lane_change", "lane_change_guess", "point_mass_speed_bound"]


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

    def __post_init__(self) -> None:
        for name in ("l1", "l2", "l3", "l4", "l5", "offset", "width", "blend"):
            positive(f"LaneChange.{name}", getattr(self, name), unit="m")

    @property
    def length(self) -> float:
        return self.l1 + self.l2 + self.l3 + self.l4 + self.l5

    @property
    def half_widths(self) -> tuple[float, float, float]:
        return tuple(0.5 * (k * self.width + 0.25) for k in (1.1, 1.2, 1.3))

    def edges(self, X):
        """``(lo(X), hi(X))`` of the cone envelope (CasADi or numpy X), m."""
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

    def centreline_curvature_max(self) -> float:
        """Largest curvature of `centreline`, 1/m (analytic).

        A cosine step of height ``a`` over length ``L`` has ``Y'' = (a/2) (pi/L)^2 cos(.)``
        and ``Y' = 0`` where ``|Y''|`` peaks (its ends), so ``kappa_max = (a/2) (pi/L)^2``
        for the shorter transition.
        """
        return 0.5 * self.offset * (math.pi / min(self.l2, self.l4)) ** 2


def lane_change_guess(model: Model, lc: LaneChange, v: float, n: int = 400) -> InitialGuess:
    """Constant-speed pass along the cosine centreline with steady-turn roll and steer.

    Parameters
    ----------
    model : Model
        The Ch.2 motorcycle (8 states, 3 controls).
    lc : LaneChange
    v : float
        Speed, m/s (> 0).
    n : int
        Samples - 1.

    Returns
    -------
    InitialGuess
        ``t`` (n+1,), ``x`` (n+1, 8), ``u`` (n+1, 3), final time ``lc.length / v``.
    """
    positive("lane_change_guess: v", v, unit="m/s")
    T = lc.length / v
    t = np.linspace(0.0, T, n + 1)
    X = v * t
    Y = lc.centreline(X)
    dY = np.gradient(Y, X)
    d2Y = np.gradient(dY, X)
    kappa = d2Y / (1 + dY**2) ** 1.5
    pr = model.info.params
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


def build_lane_change(options: ManeuverOptions, lc: LaneChange | None = None, *, contact_limits: bool | None = None
                      ) -> tuple[OCP, Model, InitialGuess]:
    """Double lane change at maximum entry speed: min ``-v_rx(0)``, upright and straight at entry and exit.

    Coasting (the ISO 3888-1 driver releases the throttle at the entry
    gate): both slip ratios are held at 0, so steering ``omega_sigma`` is
    the only control.  The final time is free; ``X(T)`` is the end of the
    exit lane, and the final heading, roll, roll rate and steer are zero.

    Path constraints at every node and collocation point: the cones
    (`LaneChange.edges`) on the rear contact; the tire-law and steer rows of
    `singletrack.ocp.contact_limits.tire_and_steer_rows` ((2.31) loads >= 0,
    ``|phi_s| <= steer_max``, the camber-equivalent slips within
    ``slip_margin`` of the lateral peak, ``D >= load_loop_margin``); and, with
    ``contact_limits``, per wheel the friction ellipse of the slip-law force
    plus the yaw reaction of (2.5) at the dynamic normal load, and that load
    >= 0 (`singletrack.ocp.contact_limits`).

    Parameters
    ----------
    options : ManeuverOptions
        Read: ``N, transcription, degree, sharpness, v_guess, phi_max_deg,
        steer_max_deg, steer_rate_max, v_min, slip_margin, load_loop_margin``
        and ``tire`` ("smooth": Table 2.1's law, the default when ``options``
        has no ``tire``; or "coupled_smooth": (2.61)-(2.62)).
    lc : LaneChange, optional
        Geometry (default `LaneChange()`).
    contact_limits : bool, optional
        Impose the contact-force limits (default ``options.contact_limits``, True).  False gives the earlier
        formulation, whose optimum is nonphysical (see the module docstring);
        kept to reproduce it.

    Returns
    -------
    (OCP, Model, InitialGuess)
        The OCP of the Ch.2 motorcycle, the model (``options.tire``), and
        `lane_change_guess` at ``options.v_guess`` (12 m/s when None).
    """
    lc = lc or LaneChange()
    if contact_limits is None:
        contact_limits = getattr(options, "contact_limits", True)
    in_range("ManeuverOptions.slip_margin", options.slip_margin, 0.0, 1.0, closed=(False, True))
    tire = one_of("build_lane_change: tire", getattr(options, "tire", "smooth"), ("smooth", "coupled_smooth"))
    params, tire_params = maneuver_params(options)
    md = motorcycle(params, tire_params=tire_params, options=MotorcycleOptions(tire=tire, sharpness=options.sharpness))
    v_g = options.v_guess or 12.0
    T_g = lc.length / v_g
    ocp = OCP(md, options.N, t_final=None, t_final_bounds=(0.2 * T_g, 5.0 * T_g), t_final_guess=T_g,
              transcription=TranscriptionOptions(method=options.transcription, degree=options.degree,
                                                residual=options.residual),
              x_scale={"X": lc.length, "Y": lc.offset, "v_rx": 10.0, "phi_b": 0.5, "sigma": 0.2})
    phi_max, steer_max = math.radians(options.phi_max_deg), math.radians(options.steer_max_deg)
    ocp.set_state_bounds(phi_b=(-phi_max, phi_max), v_rx=(options.v_min, math.inf),
                         sigma=(-math.tan(steer_max), math.tan(steer_max)))
    ocp.set_control_bounds(omega_sigma=(-options.steer_rate_max, options.steer_rate_max),
                           lambda_fs=(0.0, 0.0), lambda_rs=(0.0, 0.0))
    ix = md.x.index
    h = md.output_function

    def cones(x, u, p):
        lo, hi = lc.edges(x[ix("X")])
        return ca.vertcat(x[ix("Y")] - lo, hi - x[ix("Y")])

    ocp.add_path_constraint(cones, [0.0, 0.0], [math.inf, math.inf], name="cones")
    rows, lo, hi = tire_and_steer_rows(md, options)
    ocp.add_path_constraint(lambda x, u, p: rows(h(x=x, u=u, p=p), x, u, p), lo, hi, name="tire_and_steer")
    if contact_limits:
        c_rows, c_lo, c_hi = contact_limit_rows(md)
        ocp.add_path_constraint(c_rows, c_lo, c_hi, name="contact_limits")
    ocp.fix_initial(X=0.0, Y=0.0, psi=0.0, phi_b=0.0, dphi_b=0.0, v_ry=0.0, sigma=0.0)
    ocp.fix_final(X=lc.length, psi=0.0, phi_b=0.0, dphi_b=0.0, sigma=0.0)
    ocp.set_mayer(lambda x0, xT, T: -x0[ix("v_rx")] / 10.0)  # entry speed in units of 10 m/s
    return ocp, md, lane_change_guess(md, lc, v_g)


def point_mass_speed_bound(lc: LaneChange, a_max: float, *, widen: float = 0.0, n: int = 400) -> float:
    """Fastest constant speed of a point mass through the cones at ``|a_lat| <= a_max``, m/s.

    The path ``Y(X)`` with heading ``theta`` and curvature ``kappa`` starts at
    ``Y = theta = 0`` and ends with ``theta = 0``, stays within the cone
    edges widened by ``widen`` on each side, and minimizes ``K = max |kappa|``
    (Ipopt on ``n`` trapezoidal intervals); the bound is ``sqrt(a_max / K)``.

    Parameters
    ----------
    lc : LaneChange
    a_max : float
        Lateral acceleration limit, m/s^2 (> 0), e.g. ``mu_y g``.
    widen : float
        Extra half width, m (>= 0): e.g. how far the CoM may sit from the rear
        contact, on which the cones act.
    n : int
        Intervals (>= 20).

    Returns
    -------
    float

    Raises
    ------
    SolverError
        If Ipopt does not converge.
    """
    from singletrack.errors import SolverError

    positive("point_mass_speed_bound: a_max", a_max, unit="m/s^2")
    nonnegative("point_mass_speed_bound: widen", widen, unit="m")
    n = integer("point_mass_speed_bound: n", n, minimum=20)
    X = np.linspace(0.0, lc.length, n + 1)
    dX = X[1] - X[0]
    opti = ca.Opti()
    Y, th, kap, K = opti.variable(n + 1), opti.variable(n + 1), opti.variable(n + 1), opti.variable()
    # d/dX of (Y, theta) along the path: tan(theta) and kappa / cos(theta) (arc length ds = dX / cos(theta))
    fY, fth = ca.tan(th), kap / ca.cos(th)
    opti.subject_to(Y[1:] - Y[:-1] == 0.5 * dX * (fY[1:] + fY[:-1]))
    opti.subject_to(th[1:] - th[:-1] == 0.5 * dX * (fth[1:] + fth[:-1]))
    lo, hi = lc.edges(X)
    opti.subject_to(opti.bounded(lo - widen, Y, hi + widen))
    opti.subject_to(opti.bounded(-K, kap, K))
    opti.subject_to(opti.bounded(-1.2, th, 1.2))
    opti.subject_to([Y[0] == 0, th[0] == 0, th[-1] == 0])
    opti.minimize(K * 100.0)
    opti.set_initial(Y, lc.centreline(X))
    opti.set_initial(K, lc.centreline_curvature_max())
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "max_iter": 500})
    try:
        sol = opti.solve()
    except RuntimeError as exc:
        raise SolverError(f"point_mass_speed_bound: Ipopt failed ({exc})") from exc
    return float(math.sqrt(a_max / float(sol.value(K))))
