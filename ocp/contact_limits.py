"""Physical limits of the Ch.2 motorcycle's contact forces, for OCP path constraints.

Two quantities the tire laws (2.28)-(2.30) and the loads (2.31) do not see:

The yaw reaction of (2.5)
-------------------------
The Ch.2 model's yaw is kinematic, ``psi_dot = sigma v_rx / l`` (2.5): a
nonholonomic constraint with a reaction ``lambda`` (N m).  Its generalized
force ``lambda (-sigma/l cos psi, -sigma/l sin psi, 0, 0, 1)`` on
``(X, Y, phi_b, sigma, psi)`` is, by virtual power, the force system

* ``R_f = sqrt(1 + sigma^2) lambda / l`` at the front contact C1, normal to
  the front wheel's ground heading (along ``j_f = (-sigma, 1) / sqrt(1 + sigma^2)``),
* ``R_r = -lambda / l`` at the rear contact C2, along the rear frame's ``j``,

(the choice of the split is the one that puts each force normal to its
wheel's plane; the longitudinal split is otherwise free).  These are lateral
contact forces that no slip law produced: with the rear side slip relaxed,
the constraint (2.5) still yaws the vehicle at the steering's rate, and the
ground must supply the yaw couple.  ``lambda`` follows from the yaw balance
about the centre of mass B (Newton-Euler, equivalent to the Lagrangian
(2.9)-(2.14) the model is derived from)::

    d/dt H_Z = M_Z(tires) + lambda (1 - h_b sigma sin(phi_b) / l),
    H_Z = (I_yy sin^2 phi_b + I_zz cos^2 phi_b) psi_dot - I_xz dphi_b cos phi_b.

The longitudinal momentum balance ``m a_Bx = F_x(tires) - C_d v_rx |v_rx| -
sigma lambda / l`` gives ``lambda`` a second, independent way (used by the
tests).

The dynamic normal load
-----------------------
(2.31) balances pitch only, so ``F_fz + F_rz = m g`` always.  The CoM height
``h_b cos(phi_b)`` accelerates with roll, ``a_Bz = h_b (ddphi_b sin phi_b +
dphi_b^2 cos phi_b)`` (down), and the ground supplies ``N = m (g - a_Bz)``:
a fast roll through upright (``dphi_b^2 > g / h_b``, 4.0 rad/s with Table
2.1) needs ``N < 0`` -- the ground would have to pull.  The dynamic loads
split ``N`` by the same pitch balance as (2.31):
``F_fz^dyn = (l_b N - h_b cos(phi_b) m a_Bx) / l``, ``F_rz^dyn = ((l - l_b) N
+ h_b cos(phi_b) m a_Bx) / l`` (equal to (2.31) when ``a_Bz = 0``).

The friction ellipse
--------------------
Each contact can transmit at most the peak of its own laws at its dynamic
load: ``(F_x / mu_x)^2 + ((F_y + R) / mu_y)^2 <= (F_z^dyn)^2`` with
the pure-slip peaks per unit load of the model's laws (`tire_peaks`: 2.59
and 1.57 for Table 2.1's (2.29)-(2.30)).  The laws (2.29)-(2.30) are separate, so
without this bound nothing couples the two directions either.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import casadi as ca

from singletrack.errors import ConfigError
from singletrack.models import tires
from singletrack.models.ch2_motorcycle import motorcycle_info
from singletrack.models.core import Model

__all__ = ["CONTACT_OUTPUTS", "contact_forces_function", "contact_limit_rows", "load_loop_margin_function",
           "longitudinal_peak", "tire_and_steer_rows", "tire_peaks"]

CONTACT_OUTPUTS = ("yaw_reaction", "R_f", "R_r", "a_B", "N_dyn", "F_fz_dyn", "F_rz_dyn", "friction_f",
                   "friction_r", "lambda_long")


def _params(model: Model) -> dict:
    motorcycle_info(model, "contact_limits")
    if "k_gamma" not in model.parameter_names:
        raise ConfigError(f"contact_limits: model {model.name!r} lacks the piecewise tire parameters of Table 2.1")
    return dict(zip(model.parameter_names, model.p_default))


def tire_peaks(model: Model) -> tuple[float, float]:
    """``(mu_x, mu_y)``: pure-slip peak force per unit normal load of the model's tire laws, 1.

    The laws scale with ``F_z / F_z_nominal``.  Table 2.1's piecewise law (2.29)-(2.30):
    ``mu_x = k_lambda lambda_sm / F_z_nominal``, ``mu_y = k_gamma tan(lambda_gm) / F_z_nominal``
    (2.59 and 1.57).  The coupled law (2.61)-(2.62) at zero slip in the other direction:
    ``mu_x = k_0x lambda_sm0 / F_z_nominal``, ``mu_y = k_0y lambda_gm0 / F_z_nominal``;
    combined slip only lowers its peaks, so the ellipse through them is an outer bound.
    """
    P = _params(model)
    if motorcycle_info(model, "tire_peaks").options.coupled:
        return (float(P["k_0x"] * P["lambda_sm0"] / P["F_z_nominal"]),
                float(P["k_0y"] * P["lambda_gm0"] / P["F_z_nominal"]))
    return (float(P["k_lambda"] * P["lambda_sm"] / P["F_z_nominal"]),
            float(P["k_gamma"] * math.tan(P["lambda_gm"]) / P["F_z_nominal"]))


def contact_forces_function(model: Model) -> ca.Function:
    """The yaw reaction of (2.5), the dynamic loads and the friction-ellipse use of each contact.

    Parameters
    ----------
    model : Model
        The Ch.2 motorcycle (`singletrack.models.ch2_motorcycle.motorcycle`), 8 states, 3 controls.

    Returns
    -------
    casadi.Function
        ``(x (8,), u (3,), p (n_p,))`` ->

        * ``yaw_reaction`` -- ``lambda``, N m;
        * ``R_f``, ``R_r`` -- its lateral contact forces (front along ``j_f``, rear along ``j``), N;
        * ``a_B`` (3,) -- CoM acceleration in the wheelbase frame (x forward, y right, z down), m/s^2;
        * ``N_dyn`` -- total normal load ``m (g - a_Bz)``, N;
        * ``F_fz_dyn``, ``F_rz_dyn`` -- its split by the pitch balance of (2.31), N;
        * ``friction_f``, ``friction_r`` -- ``(F_x / mu_x)^2 + ((F_y + R) / mu_y)^2 - (F_z^dyn)^2``
          divided by ``(m g)^2`` (<= 0: within the ellipse), 1;
        * ``lambda_long`` -- ``lambda`` from the longitudinal balance instead,
          ``l (F_x(tires) + drag - m a_Bx) / sigma`` (N m; meaningless at ``sigma = 0``), for checks.
    """
    _params(model)  # validates: the Ch.2 motorcycle with its tire parameters
    if model.nx < 8 or model.nu < 3:
        raise ConfigError(f"contact_forces_function: model {model.name!r} has {model.nx} states, {model.nu} controls")
    mu_x, mu_y = tire_peaks(model)
    x, u, p = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu), ca.SX.sym("p", model.n_p)
    ip = {n: i for i, n in enumerate(model.parameter_names)}
    m, g, l, l_b, h = (p[ip[n]] for n in ("m", "g", "l", "l_b", "h_b"))
    Iyy, Izz, Ixz, Cd = (p[ip[n]] for n in ("I_yy", "I_zz", "I_xz", "C_d"))
    ix = model.x.index
    phi, dphi, vx, vy, sig = (x[ix(n)] for n in ("phi_b", "dphi_b", "v_rx", "v_ry", "sigma"))
    om = u[model.u.index("omega_sigma")]
    xdot = model.f(x, u, p)
    o = model.output_function(x=x, u=u, p=p)
    ddphi, dvx, dvy = xdot[ix("dphi_b")], o["dv_rx"], o["dv_ry"]
    s, c = ca.sin(phi), ca.cos(phi)
    psid = sig * vx / l  # (2.5)
    psidd = (om * vx + sig * dvx) / l
    # CoM velocity in the wheelbase frame (text after (2.9)) and its rate in the rotating frame
    vBx, vBy = vx - h * psid * s, vy + l_b * psid + h * dphi * c
    aBx = dvx - h * (psidd * s + psid * dphi * c) - psid * vBy
    aBy = dvy + l_b * psidd + h * (ddphi * c - dphi**2 * s) + psid * vBx
    aBz = h * (ddphi * s + dphi**2 * c)
    # tire forces on the vehicle in the wheelbase frame: front from its wheel axes (heading tan = sigma)
    root = ca.sqrt(1 + sig**2)
    F_fx, F_fy, F_rx, F_ry = o["F_fx"], o["F_fy"], o["F_rx"], o["F_ry"]
    F1x, F1y = (F_fx - sig * F_fy) / root, (sig * F_fx + F_fy) / root
    # Z moments about B: C1 - B = (l - l_b, -h sin phi), C2 - B = (-l_b, -h sin phi) horizontally
    M_tires = (l - l_b) * F1y + h * s * F1x - l_b * F_ry + h * s * F_rx
    dH = 2 * (Iyy - Izz) * s * c * dphi * psid + (Iyy * s**2 + Izz * c**2) * psidd - Ixz * (ddphi * c - dphi**2 * s)
    lam = (dH - M_tires) / (1 - h * sig * s / l)
    R_f, R_r = root * lam / l, -lam / l
    drag = -Cd * vx * ca.fabs(vx)
    lam_long = l * (F1x + F_rx + drag - m * aBx) / sig
    N = m * (g - aBz)
    F_fz = (l_b * N - h * c * m * aBx) / l
    F_rz = ((l - l_b) * N + h * c * m * aBx) / l
    mg2 = (m * g) ** 2
    fr_f = ((F_fx / mu_x) ** 2 + ((F_fy + R_f) / mu_y) ** 2 - F_fz**2) / mg2
    fr_r = ((F_rx / mu_x) ** 2 + ((F_ry + R_r) / mu_y) ** 2 - F_rz**2) / mg2
    return ca.Function("contact_forces", [x, u, p],
                       [lam, R_f, R_r, ca.vertcat(aBx, aBy, aBz), N, F_fz, F_rz, fr_f, fr_r, lam_long],
                       ["x", "u", "p"], list(CONTACT_OUTPUTS))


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
        The Ch.2 motorcycle (or a model derived from it).

    Returns
    -------
    casadi.Function
        ``(x (8,), u (3,), p (n_p,)) -> D`` (dimensionless).
    """
    imp = motorcycle_info(base, "load_loop_margin_function").implicit
    x, u, p = ca.SX.sym("x", base.nx), ca.SX.sym("u", base.nu), ca.SX.sym("p", base.n_p)
    acc = ca.SX.sym("acc", imp.size1_in(2))
    out = imp(x=x, u=u, acc=acc, p=p)
    jac = ca.jacobian(out["residual"], acc)  # M + J_F G: the residual is affine in acc
    return ca.Function("load_loop_margin", [x, u, p], [ca.det(jac) / ca.det(out["M"])], ["x", "u", "p"], ["D"])


_COUPLED_NAMES = ("k_0x", "k_0y", "a_1", "a_2", "a_3", "lambda_sm0", "lambda_gm0", "x_max")


def longitudinal_peak(model: Model) -> float:
    """Peak longitudinal slip ratio of the model's tire law: ``lambda_sm0`` (coupled, (2.61)) or ``lambda_sm``."""
    P = _params(model)
    return float(P["lambda_sm0"] if motorcycle_info(model, "contact_limits").options.coupled else P["lambda_sm"])


def tire_and_steer_rows(model: Model, options):
    """The tire-law and steer path constraints of the maneuvers: ``(rows, lower, upper)``.

    ``rows(o, x, u, p)`` takes the model's outputs ``o`` (a dict of SX) at
    states ``x`` (8,), controls ``u`` (3,) and parameters ``p``, and stacks

    * ``F_fz / (m g)``, ``F_rz / (m g)`` >= 0: the loads of (2.31);
    * ``phi_s`` within ``+-steer_max`` (2.2);
    * ``lambda_feq / lambda_gm(lambda_fs)``, ``lambda_req / lambda_gm(lambda_rs)``
      within ``+-slip_margin``: the arguments of the lateral laws (the
      camber-equivalent slips of (2.30)) in the laws' stable range, with
      ``lambda_gm`` the peak of (2.62) (coupled: ``(a_3 |lambda_s| + 1)
      lambda_gm0``) or Table 2.1's ``tan(lambda_gm)``;
    * the load-loop margin ``D >= load_loop_margin`` (`load_loop_margin_function`).

    Parameters
    ----------
    model : Model
        The Ch.2 motorcycle with a smooth law ("smooth" or "coupled_smooth").
    options : ManeuverOptions
        Read: ``steer_max_deg, slip_margin, sharpness, load_loop_margin``.
    """
    P = _params(model)
    m_g = float(P["m"]) * float(P["g"])
    steer_max = math.radians(options.steer_max_deg)
    loop = load_loop_margin_function(model)
    coupled = motorcycle_info(model, "contact_limits").options.coupled
    names = list(model.parameter_names)
    iu = model.u.index

    def lateral_peak(lam_s, p):
        if not coupled:
            return ca.tan(p[names.index("lambda_gm")])
        cp = SimpleNamespace(**{n: p[names.index(n)] for n in _COUPLED_NAMES}, lambda_max=P["lambda_max"],
                             alpha_x=P["alpha_x"], alpha_y=P["alpha_y"])
        return tires.coupled_parameters(lam_s, 0.0 * lam_s, cp, sharpness=options.sharpness).lambda_gm

    def rows(o, x, u, p):
        return ca.vertcat(o["F_fz"] / m_g, o["F_rz"] / m_g, o["phi_s"],
                          o["lambda_feq"] / lateral_peak(u[iu("lambda_fs")], p),
                          o["lambda_req"] / lateral_peak(u[iu("lambda_rs")], p), loop(x, u, p))

    mg = options.slip_margin
    return rows, [0.0, 0.0, -steer_max, -mg, -mg, options.load_loop_margin], \
        [math.inf, math.inf, steer_max, mg, mg, math.inf]


def contact_limit_rows(model: Model):
    """The contact-force limits as path-constraint rows: ``(rows(x, u, p), lower, upper)``.

    Rows ``F_fz_dyn / (m g)``, ``F_rz_dyn / (m g)`` >= 0 and ``friction_f``,
    ``friction_r`` <= 0 of `contact_forces_function` (dynamic loads, and the
    friction ellipse of the slip-law force plus the yaw reaction of (2.5)).
    """
    P = _params(model)
    m_g = float(P["m"]) * float(P["g"])
    contact = contact_forces_function(model)

    def rows(x, u, p):
        c = contact(x=x, u=u, p=p)
        return ca.vertcat(c["F_fz_dyn"] / m_g, c["F_rz_dyn"] / m_g, c["friction_f"], c["friction_r"])

    return rows, [0.0, 0.0, -math.inf, -math.inf], [math.inf, math.inf, 0.0, 0.0]
