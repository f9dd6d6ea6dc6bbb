"""The Ch.2 motorcycle `Model`: derived equations, tire laws (2.29)-(2.30)/(2.61)-(2.62) and load transfer (2.31)."""

from __future__ import annotations

import math
from dataclasses import fields
from types import SimpleNamespace

import casadi as ca

from singletrack._validate import finite, nonnegative
from singletrack.errors import ConfigError
from singletrack.models import tires
from singletrack.models.ch2_motorcycle.equations import derive_equations, param_symbols
from singletrack.models.ch2_motorcycle.options import (
    BODY_PARAMS,
    CONTROL_MIRROR,
    CONTROL_NAMES,
    CONTROL_UNITS,
    COUPLED_TIRE_PARAMS,
    PIECEWISE_TIRE_PARAMS,
    STATE_MIRROR,
    STATE_NAMES,
    STATE_UNITS,
    MotorcycleInfo,
    MotorcycleOptions,
    TireKind,
)
from singletrack.models.core import Mirror, Model
from singletrack.models.lagrange import (
    linear_form,
)
from singletrack.models.params import CoupledTireParams, MotorcycleParams, load_params


def _regularized_speed(v, v_eps):
    """sqrt(v^2 + v_eps^2): |v| for |v| >> v_eps, relative error v_eps^2/(2 v^2); never zero."""
    return ca.sqrt(v**2 + v_eps**2)


def _tire_forces(P, opts: MotorcycleOptions, state, control, F_fz, F_rz):
    """Slip kinematics (2.22)-(2.27) and the tire laws; returns forces and slips (SAE)."""
    _, _, _, phi_b, _, v_rx, v_ry, sigma = (state[i] for i in range(8))
    omega_sigma, lambda_fs, lambda_rs = control[0], control[1], control[2]
    xi, R_t = P["xi"], P["R_t"]
    c_xi, s_xi, c_phi = ca.cos(xi), ca.sin(xi), ca.cos(phi_b)
    root = ca.sqrt(1 + sigma**2)

    # Rear side slip (2.22), regularized.
    lambda_rg = -v_ry / _regularized_speed(v_rx, opts.v_eps)
    # Front: contact velocity (2.24) in the wheelbase frame, resolved in the wheel's ground axes.
    phis_dot = omega_sigma * c_phi / c_xi  # (2.3)
    v_fx = v_rx
    v_fy = v_ry + sigma * v_rx - R_t * phis_dot * s_xi * c_phi  # (2.24), l psi_dot = sigma v_rx
    v_fxw = (v_fx + sigma * v_fy) / root
    v_fyw = (-sigma * v_fx + v_fy) / root
    lambda_fg = -v_fyw / _regularized_speed(v_fxw, opts.v_eps)
    phi_s = ca.atan(sigma * c_phi / c_xi)  # (2.2)
    camber_f = phi_b + phi_s * s_xi  # (2.7)

    if opts.coupled:
        # Coupled law (2.61)-(2.62): stiffnesses and peaks depend on the other slip.
        cp = SimpleNamespace(**{n: P[n] for n in COUPLED_TIRE_PARAMS})
        camber_ratio = P["k_phi"] / P["k_gamma"]

        def law_parameters(lam_s, lam_g, camber):
            k_x, lam_sm, k_y, lam_gm = tires.coupled_parameters(
                lam_s, lam_g, cp, sharpness=opts.sharpness if opts.smooth else None)
            lam_eq = tires.camber_equivalent_slip(lam_g, camber, camber_ratio, 1.0)
            return (k_x, lam_sm, cp.lambda_max, cp.alpha_x), (k_y, lam_gm, cp.x_max, cp.alpha_y), lam_eq
    else:
        # Piecewise-linear law (2.28)-(2.30) with Table 2.1's stiffnesses.
        x_m_gamma = ca.tan(P["lambda_gm"])

        def law_parameters(lam_s, lam_g, camber):
            lam_eq = tires.camber_equivalent_slip(lam_g, camber, P["k_phi"], P["k_gamma"])
            return ((P["k_lambda"], P["lambda_sm"], P["lambda_max"], P["alpha_x"]),
                    (P["k_gamma"], x_m_gamma, P["gamma_ratio_max"], P["alpha_y"]), lam_eq)

    def force(x, k, x_m, x_max, alpha):
        if opts.smooth:
            return tires.smooth_piecewise_linear_force(x, k, x_m, x_max, alpha, opts.sharpness)
        return tires.piecewise_linear_force(x, k, x_m, x_max, alpha)

    def law(lam_s, lam_g, camber, F_z):
        """SAE forces on the vehicle; stiffnesses are per nominal load and scale with F_z ([1])."""
        law_x, law_y, lam_eq = law_parameters(lam_s, lam_g, camber)
        if opts.tire == "none":
            return 0 * F_z, 0 * F_z, lam_eq
        scale = F_z / P["F_z_nominal"]
        return -scale * force(lam_s, *law_x), scale * force(lam_eq, *law_y), lam_eq

    F_fx, F_fy, lam_feq = law(lambda_fs, lambda_fg, camber_f, F_fz)
    F_rx, F_ry, lam_req = law(lambda_rs, lambda_rg, phi_b, F_rz)
    slips = dict(lambda_fgamma=lambda_fg, lambda_rgamma=lambda_rg, lambda_feq=lam_feq, lambda_req=lam_req,
                 phi_s=phi_s, camber_f=camber_f, v_fxw=v_fxw)
    return ca.vertcat(F_fx, F_fy, F_rx, F_ry), slips


def motorcycle(
    params: MotorcycleParams | None = None,
    tire: TireKind = "piecewise",
    *,
    tire_params: CoupledTireParams | None = None,
    options: MotorcycleOptions | None = None,
) -> Model:
    """The Ch.2 motorcycle (2.16), (2.34) as a `Model`.

    Parameters
    ----------
    params : MotorcycleParams, optional
        Table 2.1 values (`singletrack.models.params.load_params("motorcycle")` by default).
    tire : {"piecewise", "smooth", "coupled", "coupled_smooth", "none"}
        Tire law; shorthand for ``options.tire``.
    tire_params : CoupledTireParams, optional
        §2.6.1 constants for the coupled laws (loaded by default).
    options : MotorcycleOptions, optional
        Full options; its ``tire`` wins over the ``tire`` argument when given.

    Returns
    -------
    Model
        States ``X, Y, psi, phi_b, dphi_b, v_rx, v_ry, sigma``; controls
        ``omega_sigma, lambda_fs, lambda_rs``; parameters by name; outputs
        ``phi_s`` (2.2), slips, tire forces, normal loads, ``M_s`` (2.12),
        accelerations and energy.  ``model.info.implicit`` (a `MotorcycleInfo`) is the
        implicit form ``(x, u, acc, p) -> (residual, forces, loads, M, b,
        J_F)`` with ``acc = (ddphi_b, dv_rx, dv_ry)``: ``residual = 0`` at the
        model's accelerations, the tire forces are SAE forces on the vehicle
        at the loads those accelerations imply (2.31).
    """
    opts = options if options is not None else MotorcycleOptions(tire=tire)
    params = params if params is not None else load_params("motorcycle")
    if not isinstance(params, MotorcycleParams):
        raise ConfigError(f"motorcycle: params must be MotorcycleParams, got {type(params).__name__}")
    names = list(BODY_PARAMS) + list(PIECEWISE_TIRE_PARAMS)
    values = {n: float(getattr(params, n)) for n in names}
    if opts.coupled:
        tire_params = tire_params if tire_params is not None else load_params("coupled_tire")
        for n in COUPLED_TIRE_PARAMS:
            if n not in names:
                names.append(n)
            values[n] = float(getattr(tire_params, n))
    P = param_symbols(names)
    eqs = derive_equations(P)
    state, acc = eqs.state, eqs.acc
    control = ca.SX.sym("u", 3)
    control_subs = lambda e: ca.substitute(e, eqs.control[0], control[0])  # noqa: E731

    _, _, psi, phi_b, dphi_b, v_rx, v_ry, sigma = (state[i] for i in range(8))
    m, l, l_b = P["m"], P["l"], P["l_b"]
    a_Bx = control_subs(eqs.a_Bx)
    if opts.load_transfer:
        height = P["h_b"] * ca.cos(phi_b)
        F_fz = l_b / l * m * P["g"] - height / l * m * a_Bx  # (2.31)
        F_rz = (l - l_b) / l * m * P["g"] + height / l * m * a_Bx
    else:
        F_fz = l_b / l * m * P["g"] + 0 * a_Bx
        F_rz = (l - l_b) / l * m * P["g"] + 0 * a_Bx
    forces, slips = _tire_forces(P, opts, state, control, F_fz, F_rz)

    # Forces are linear in the accelerations through the loads: solve the loop exactly.
    M = control_subs(eqs.mass_matrix)
    Jf = control_subs(eqs.force_matrix)
    b = control_subs(eqs.bias)
    G, F0 = linear_form(forces, acc)
    acc_sol = ca.solve(M + ca.mtimes(Jf, G), -(b + ca.mtimes(Jf, F0)))
    ddphi, dv_rx, dv_ry = acc_sol[0], acc_sol[1], acc_sol[2]
    # Implicit form E(x, u, acc) = M acc + b + J_F F(x, u, acc) = 0 (rows roll, longitudinal, lateral; / m),
    # with the tire forces and loads it uses: for controllers that invert the model and for implicit OCPs.
    p_syms = ca.vertcat(*[P[n] for n in names])
    implicit = ca.Function(
        "motorcycle_implicit", [state, control, acc, p_syms],
        [ca.mtimes(M, acc) + b + ca.mtimes(Jf, forces), forces, ca.vertcat(F_fz, F_rz), M, b, Jf],
        ["x", "u", "acc", "p"], ["residual", "forces", "loads", "M", "b", "J_F"],
    )

    psi_dot = sigma * v_rx / l
    xdot = ca.vertcat(
        ca.cos(psi) * v_rx - ca.sin(psi) * v_ry,
        ca.sin(psi) * v_rx + ca.cos(psi) * v_ry,
        psi_dot,
        dphi_b,
        ddphi,
        dv_rx,
        dv_ry,
        control[0],
    )
    solved = lambda e: ca.substitute(e, acc, acc_sol)  # noqa: E731
    F_num = solved(forces)
    F_fz_num, F_rz_num = solved(F_fz), solved(F_rz)
    R_t, l_t = P["R_t"], P["l_t"]
    camber_f = slips["camber_f"]
    M_s = l_t / ca.sqrt(1 + (l_t / R_t) ** 2) * (F_num[1] * ca.cos(camber_f) - F_fz_num * ca.sin(camber_f))  # (2.12)
    v_ref = _regularized_speed(v_rx, opts.v_eps)
    outputs = {
        "phi_s": (slips["phi_s"], "rad"),
        "psi_dot": (psi_dot, "rad/s"),
        "lambda_fgamma": (slips["lambda_fgamma"], "1"),
        "lambda_rgamma": (slips["lambda_rgamma"], "1"),
        "gamma_f": (ca.atan(slips["lambda_fgamma"]), "rad"),
        "gamma_r": (ca.atan(slips["lambda_rgamma"]), "rad"),
        "lambda_feq": (slips["lambda_feq"], "1"),
        "lambda_req": (slips["lambda_req"], "1"),
        "F_fx": (F_num[0], "N"),
        "F_fy": (F_num[1], "N"),
        "F_rx": (F_num[2], "N"),
        "F_ry": (F_num[3], "N"),
        "F_fz": (F_fz_num, "N"),
        "F_rz": (F_rz_num, "N"),
        "M_s": (M_s, "N*m"),
        "dv_rx": (dv_rx, "m/s^2"),
        "dv_ry": (dv_ry, "m/s^2"),
        "a_Bx": (solved(a_Bx), "m/s^2"),
        "a_lat": (dv_ry + psi_dot * v_rx, "m/s^2"),
        "omega_f": ((1 - control[1]) * slips["v_fxw"] / R_t, "rad/s"),
        "omega_r": ((1 - control[2]) * v_ref / R_t, "rad/s"),
        "energy": (control_subs(eqs.energy), "J"),
    }
    outputs = {k: (ca.substitute(v, eqs.control[0], control[0]), unit) for k, (v, unit) in outputs.items()}

    units = {f.name: params.unit(f.name) for f in fields(params)} if hasattr(params, "unit") else {}
    if opts.coupled and tire_params is not None and hasattr(tire_params, "unit"):
        units.update({n: tire_params.unit(n) for n in COUPLED_TIRE_PARAMS})
    p_vec = ca.vertcat(*[P[n] for n in names])
    bounds_lo = [-math.inf, -math.inf, -math.inf, -math.pi / 2, -math.inf, -math.inf, -math.inf, -math.inf]
    bounds_hi = [math.inf, math.inf, math.inf, math.pi / 2, math.inf, math.inf, math.inf, math.inf]
    model = Model.from_casadi(
        f"motorcycle_{opts.tire}",
        state,
        control,
        xdot,
        p_vec,
        state_names=STATE_NAMES,
        control_names=CONTROL_NAMES,
        parameter_names=names,
        p_default=[values[n] for n in names],
        state_units=STATE_UNITS,
        control_units=CONTROL_UNITS,
        parameter_units=[units.get(n, "") for n in names],
        state_bounds=(bounds_lo, bounds_hi),
        control_bounds=([-math.inf, -1.0, -1.0], [math.inf, 1.0, 1.0]),
        outputs=outputs,
        mirror=Mirror(STATE_MIRROR, CONTROL_MIRROR),
        info=MotorcycleInfo(params=params, equation="(2.17)-(2.31)", tire_params=tire_params, options=opts,
                            implicit=implicit),
    )
    return model


def split_braking_traction(
    force_total: float,
    front_capacity: float,
) -> tuple[float, float]:
    """Distribute a total longitudinal force between the wheels (Remark 2.3).

    Traction (``force_total > 0``, forward) comes from the rear only.  Braking
    (``force_total < 0``) is taken by the front first, up to its capacity (the
    force at the peak slip ``lambda_sm``); the rest is braked at the rear.

    Parameters
    ----------
    force_total : float
        Required longitudinal force on the vehicle, N (SAE: forward positive).
    front_capacity : float
        Largest braking force the front tire can give (>= 0), N.

    Returns
    -------
    (front, rear) : tuple of float
        SAE forces on the vehicle, N; ``front <= 0``.
    """
    finite("split_braking_traction: force_total", force_total, unit="N")
    nonnegative("split_braking_traction: front_capacity", front_capacity, unit="N")
    if force_total >= 0:
        return 0.0, float(force_total)
    front = -min(-force_total, front_capacity)
    return float(front), float(force_total - front)
