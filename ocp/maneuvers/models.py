"""The models of the maneuver OCPs: the Ch.2 motorcycle, augmented with the curve parameter ``tau``.

`maneuver_model` is the model of the (time-domain) result of
`singletrack.ocp.maneuvers.run_maneuver`; `augmented_model` adds ``tau`` and
its rate ``nu`` to a model; `lissajous_reference` and `maneuver_curve` give the
reference curves (2.66)-(2.67) of the laps, `foot_offsets` the rear contact's
offsets from them.
"""

from __future__ import annotations

import math

import casadi as ca

from singletrack.errors import ConfigError
from singletrack.models.ch2_motorcycle import MotorcycleOptions, motorcycle
from singletrack.models.core import Model, ModelInfo
from singletrack.models.tires.sets import tire_set_params
from singletrack.ocp import paths
from singletrack.ocp.maneuvers.options import MANEUVERS, ManeuverOptions

__all__ = ["augmented_model", "lissajous_reference", "maneuver_curve", "curve_point_sym", "foot_offsets",
           "LAP_X_SCALE", "lap_motorcycle", "maneuver_model"]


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

def lap_motorcycle(options: ManeuverOptions) -> Model:
    """The Ch.2 motorcycle of the maneuvers: ``options.tire`` law with the gains of ``options.tire_set``."""
    params, tire_params = tire_set_params(getattr(options, "tire_set", "table-2-1"))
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
