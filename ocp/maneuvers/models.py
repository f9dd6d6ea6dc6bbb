"""The models of the maneuver OCPs: the Ch.2 motorcycle, augmented with the curve parameter ``tau``.

`maneuver_model` is the model of the (time-domain) result of
`singletrack.ocp.maneuvers.run_maneuver`; `augmented_model` adds ``tau`` and
its rate ``nu`` to a model; `lissajous_reference` and `maneuver_curve` give the
reference curves (2.66)-(2.67) of the laps, `foot_offsets` the rear contact's
offsets from them.  `maneuver_params` gives the parameters of the model:
the tire set's, with `ManeuverOptions.parameters` applied.
"""

from __future__ import annotations

import math

import casadi as ca

from singletrack._validate import named_pairs
from singletrack.errors import ConfigError
from singletrack.models.ch2_motorcycle import MotorcycleOptions, motorcycle
from singletrack.models.core import Model, ModelInfo
from singletrack.models.tires.sets import tire_set_params
from singletrack.ocp import paths
from singletrack.ocp.maneuvers.options import MANEUVERS, ManeuverOptions

__all__ = ["augmented_model", "lissajous_reference", "maneuver_curve", "curve_point_sym", "foot_offsets",
           "LAP_X_SCALE", "lap_motorcycle", "maneuver_model", "maneuver_params", "parameter_names",
           "FRICTION_SCALE"]

#: The pseudo-parameter of `ManeuverOptions.parameters` that scales the tire laws' force gains.
FRICTION_SCALE = "friction_scale"
#: Force gains a friction scale multiplies: Table 2.1's piecewise law and Sec. 2.6.1's coupled law.
_GAINS = {"params": ("k_lambda", "k_gamma", "k_phi"), "tire_params": ("k_0x", "k_0y")}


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

def lissajous_reference(name: str) -> paths.LissajousTrajectory:
    if name == "agile-eight-laptime":
        return paths.agile_eight_2_67()
    if name == "eight-laptime":
        return paths.eight_2_66()
    raise ConfigError(f"maneuver {name!r}; accepted: {', '.join(MANEUVERS)}")

def maneuver_curve(name: str, options: ManeuverOptions | None = None) -> paths.ParametricPath:
    """The closed reference curve of maneuver ``name`` (arc length in m; ``options.path_file``'s if set)."""
    if options is not None and options.path_file is not None:
        return paths.WaypointCurve(options.path_file).path()
    return lissajous_reference(name).path()

def curve_point_sym(tr: paths.LissajousTrajectory, tau):
    X = tr.center[0] + tr.a_x * ca.sin(tr.w_x * tau + tr.phase_x)
    Y = tr.center[1] + tr.a_y * ca.cos(tr.w_y * tau + tr.phase_y)
    dX = tr.a_x * tr.w_x * ca.cos(tr.w_x * tau + tr.phase_x)
    dY = -tr.a_y * tr.w_y * ca.sin(tr.w_y * tau + tr.phase_y)
    n = ca.sqrt(dX**2 + dY**2)
    return X, Y, dX / n, dY / n

def foot_offsets(tr: paths.LissajousTrajectory, md: Model, x):
    """``(e_t, e_n)``: the rear contact's offsets from ``P(tau)`` along the tangent and the left normal, m.

    ``x`` holds the augmented model's states (``X, Y, tau`` by name).
    """
    ix = md.x.index
    Xd, Yd, tx, ty = curve_point_sym(tr, x[ix("tau")])
    dx, dy = x[ix("X")] - Xd, x[ix("Y")] - Yd
    return ca.vertcat(dx * tx + dy * ty, -dx * ty + dy * tx)

LAP_X_SCALE = {"X": 10.0, "Y": 10.0, "v_rx": 10.0, "phi_b": 0.5, "sigma": 0.2}  # typical magnitudes

def parameter_names() -> tuple[str, ...]:
    """The names `ManeuverOptions.parameters` accepts: Table 2.1's, Sec. 2.6.1's and `FRICTION_SCALE`."""
    from singletrack.models.params import load_params

    names = list(load_params("motorcycle").as_dict())
    names += [n for n in load_params("coupled_tire").as_dict() if n not in names]
    return (*names, FRICTION_SCALE)


def _overrides(value) -> tuple[tuple[str, float], ...]:
    """``ManeuverOptions.parameters`` as ``((name, value), ...)``, names known and once, values finite."""
    pairs = value.items() if isinstance(value, dict) else value
    try:
        pairs = [(k, v) for k, v in pairs]
    except (TypeError, ValueError):
        raise ConfigError(f"ManeuverOptions.parameters = {value!r}; accepted: (name, value) pairs") from None
    names = [k for k, _ in pairs]
    if len(set(names)) != len(names):
        raise ConfigError(f"ManeuverOptions.parameters names {names}; accepted: each name once")
    return named_pairs("ManeuverOptions.parameters", dict(pairs), parameter_names(), accepted_value="finite",
                       check=math.isfinite)


def maneuver_params(options: ManeuverOptions | None = None):
    """``(MotorcycleParams, CoupledTireParams)`` of a maneuver's model.

    The gains of ``options.tire_set`` (`tire_set_params`), then ``options.parameters``: a named
    value replaces the parameter in every set that has it (``lambda_max``, ``alpha_x`` and
    ``alpha_y`` are in both; the coupled laws use Sec. 2.6.1's), and `FRICTION_SCALE` ``c``
    multiplies the force gains ``k_lambda, k_gamma, k_phi`` (2.28)-(2.30) and ``k_0x, k_0y``
    (2.61)-(2.62), so both laws' peak force-to-load ratios (`law_peaks`) scale by ``c`` at the same
    peak slips (the shape the ``road`` tire set scales, `singletrack.models.tires.sets`).

    Dimensional analysis checks the hook: ``m``, the inertias, ``C_d``, ``F_z_nominal`` and
    the friction scale all times 3 leave the lane change's optimum unchanged (to the last bit at
    N = 20, tests/test_campaign_sweep_doa.py); ``g``, the force gains and ``F_z_nominal`` times 4
    with ``steer_rate_max`` and ``v_min`` times 2 halved the eight's lap time to 2.6e-6 (15.014536 s
    to 7.507288 s at N = 40; not exact because the slips' regularization speed ``v_eps`` = 0.5 m/s
    does not scale).

    Raises
    ------
    ConfigError
        An unknown name, a name given twice, a value the parameter schema rejects (a negative
        mass, ``l_b >= l``), a friction scale <= 0, or gains whose peak exceeds ``MU_MAX``.
    """
    from singletrack.models.tires.sets import law_peaks
    from singletrack.ocp.topp.constraints import MU_MAX

    options = options or ManeuverOptions()
    params, tire_params = tire_set_params(getattr(options, "tire_set", "table-2-1"))
    pairs = dict(_overrides(getattr(options, "parameters", ())))
    scale = pairs.pop(FRICTION_SCALE, None)
    p_names, t_names = set(params.as_dict()), set(tire_params.as_dict())
    if any(k in p_names for k in pairs):
        params = params.with_overrides(**{k: v for k, v in pairs.items() if k in p_names})
    if any(k in t_names for k in pairs):
        tire_params = tire_params.with_overrides(**{k: v for k, v in pairs.items() if k in t_names})
    if scale is not None:
        if not scale > 0:
            raise ConfigError(f"ManeuverOptions.parameters[{FRICTION_SCALE!r}] = {scale!r}; accepted: > 0")
        params = params.with_overrides(**{k: scale * getattr(params, k) for k in _GAINS["params"]})
        tire_params = tire_params.with_overrides(**{k: scale * getattr(tire_params, k)
                                                    for k in _GAINS["tire_params"]})
    peak = max(*law_peaks(params), *law_peaks(params, tire_params))
    if peak > MU_MAX:
        raise ConfigError(f"ManeuverOptions.parameters = {getattr(options, 'parameters', ())!r} give a peak "
                          f"force-to-load ratio {peak:.6g}; accepted: peaks <= {MU_MAX:g} (road tyres peak near 1.2)")
    return params, tire_params


def lap_motorcycle(options: ManeuverOptions) -> Model:
    """The Ch.2 motorcycle of the maneuvers: ``options.tire`` law with the parameters of `maneuver_params`."""
    params, tire_params = maneuver_params(options)
    return motorcycle(params, tire_params=tire_params,
                      options=MotorcycleOptions(tire=options.tire, sharpness=options.sharpness))

def maneuver_model(name: str, options: ManeuverOptions | None = None) -> Model:
    """The model of the (time-domain) `OCPResult` that `run_maneuver` returns for ``name``.

    The augmented motorcycle (`augmented_model`: ``+ tau``, ``+ nu``) for the
    laps, whatever the formulation; the motorcycle for the lane change.
    ``result.verify(maneuver_model(name, options))`` re-simulates a result.
    """
    options = options or ManeuverOptions()
    if name == "lane-change":
        return lap_motorcycle(options)
    if options.path_file is None:  # a path-file lap's name and file are checked by `laps.lap_reference`
        lissajous_reference(name)
    return augmented_model(lap_motorcycle(options))
