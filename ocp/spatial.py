"""Spatial (path-parameter) formulation of a planar vehicle model about a reference curve.

For path problems (lap times, path following) the independent variable is
the curve's parameter ``tau`` instead of time.  The position and heading
states ``X, Y, psi`` of a model are replaced by the curvilinear coordinates
of the reference curve ``P(tau)`` (unit tangent ``t``, left normal
``n = (-t_y, t_x)``, signed curvature ``kappa = dpsi_p/ds``, parametric
speed ``sigma = |dP/dtau|``)::

    r = P(tau) + e_n n(tau),        psi = psi_p(tau) + e_psi

and time ``t`` becomes a state.  With ``r_dot`` the model's velocity of
``r`` and ``(v_t, v_n)`` its components along ``(t, n)``::

    s_dot   = v_t / (1 - kappa e_n)          (arc length of the foot point)
    tau_dot = s_dot / sigma
    e_n'    = v_n / tau_dot,   e_psi' = (psi_dot - kappa s_dot) / tau_dot,
    x_b'    = x_b_dot / tau_dot,   t' = 1 / tau_dot           (' = d/dtau)

where ``x_b`` are the remaining (body) states.  A `Model` is autonomous,
so ``tau`` itself is carried as the last state (``tau' = 1``, integrated
exactly by every transcription).  This needs a model that is
invariant under planar rigid motions: ``f`` of the body states does not
depend on ``X, Y, psi``, and ``(X_dot, Y_dot)`` rotates with ``psi``; then
``(v_t, v_n)`` is the model's ``(X_dot, Y_dot)`` evaluated at ``X = Y = 0``,
``psi = e_psi`` (`spatial_model` checks both).  The map is one to one while
``|e_n| < 1 / |kappa|`` and ``tau_dot > 0``.

Why: the mesh is fixed in space (uniform in ``tau``), the corridor is a
bound on ``e_n``, the lap time is the state ``t(tau_end)``, and the
foot-point condition of a time-domain formulation (an equality
``(r - P(tau)) . t = 0`` with ``tau`` a state) disappears.  This is the
standard form of minimum-lap-time problems (e.g. Lot & Biral's curvilinear
coordinates for motorcycles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError, ModelError
from singletrack.models.core import Model, ModelInfo

__all__ = ["CurveFrame", "SpatialInfo", "spatial_model", "to_cartesian", "from_cartesian", "BODY_EXCLUDED"]

BODY_EXCLUDED = ("X", "Y", "psi")


@dataclass(frozen=True)
class CurveFrame:
    """Frenet frame of a plane curve ``P(tau)``, symbolic in ``tau``.

    Attributes
    ----------
    function : casadi.Function
        ``tau -> (X, Y, t_x, t_y, kappa, sigma)``: the point (m), the unit
        tangent, the signed curvature (1/m) and ``sigma = |dP/dtau|`` (m per
        unit of ``tau``).
    period : float or None
        Parameter period of a closed curve.
    """

    function: ca.Function
    period: float | None = None

    @classmethod
    def from_expression(cls, tau: ca.SX, X: ca.SX, Y: ca.SX, period: float | None = None) -> CurveFrame:
        """The frame of ``P(tau) = (X(tau), Y(tau))`` (SX expressions of the scalar SX symbol ``tau``)."""
        dX, dY = ca.jacobian(X, tau), ca.jacobian(Y, tau)
        ddX, ddY = ca.jacobian(dX, tau), ca.jacobian(dY, tau)
        sig = ca.sqrt(dX**2 + dY**2)
        kappa = (dX * ddY - dY * ddX) / sig**3
        fun = ca.Function("curve_frame", [tau], [X, Y, dX / sig, dY / sig, kappa, sig],
                          ["tau"], ["X", "Y", "t_x", "t_y", "kappa", "sigma"])
        return cls(fun, period)

    @classmethod
    def lissajous(cls, tr) -> CurveFrame:
        """The frame of a `singletrack.ocp.paths.LissajousTrajectory` (tau = its time parameter)."""
        tau = ca.SX.sym("tau")
        X = tr.center[0] + tr.a_x * ca.sin(tr.w_x * tau + tr.phase_x)
        Y = tr.center[1] + tr.a_y * ca.cos(tr.w_y * tau + tr.phase_y)
        return cls.from_expression(tau, X, Y, float(tr.period))

    def evaluate(self, tau) -> dict[str, np.ndarray]:
        """Numeric frame at parameters ``tau`` (shape (M,)); adds the unwrapped heading ``psi_p`` (rad)."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        out = self.function.map(tau.size)(tau[None, :])
        names = self.function.name_out()
        vals = {n: np.array(v).ravel() for n, v in zip(names, out)}
        vals["psi_p"] = np.unwrap(np.arctan2(vals["t_y"], vals["t_x"]))
        return vals


def _check_invariance(model: Model, ix: dict[str, int]) -> None:
    x, u, p = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu), ca.SX.sym("p", model.n_p)
    f = model.f(x, u, p)
    pose = ca.vertcat(x[ix["X"]], x[ix["Y"]], x[ix["psi"]])
    body = [i for i in range(model.nx) if i not in ix.values()]
    if ca.depends_on(f[body], pose) or ca.depends_on(f[ix["psi"]], pose) \
            or ca.depends_on(ca.vertcat(f[ix["X"]], f[ix["Y"]]), ca.vertcat(x[ix["X"]], x[ix["Y"]])):
        raise ModelError(f"spatial_model: {model.name!r} is not invariant under planar translations and rotations "
                         "(its body dynamics or yaw rate depend on X, Y or psi)")
    # rotation covariance of (X_dot, Y_dot), checked at a generic point
    rng = np.random.default_rng(0)
    xv, uv = rng.uniform(-0.3, 0.3, model.nx), rng.uniform(-0.05, 0.05, model.nu)
    xv[model.x.index("v_rx") if "v_rx" in model.state_names else 0] += 5.0
    pv = np.asarray(model.p_default, float)
    a = 0.7
    xr = xv.copy()
    xr[ix["psi"]] += a
    f0, f1 = np.array(model.f(xv, uv, pv)).ravel(), np.array(model.f(xr, uv, pv)).ravel()
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]) @ f0[[ix["X"], ix["Y"]]]
    if not np.allclose(rot, f1[[ix["X"], ix["Y"]]], rtol=1e-9, atol=1e-9 * (1 + np.abs(rot).max())):
        raise ModelError(f"spatial_model: (X_dot, Y_dot) of {model.name!r} does not rotate with psi")


def spatial_model(model: Model, frame: CurveFrame, *, name: str | None = None) -> Model:
    """``model`` in curvilinear coordinates of ``frame`` with ``tau`` as the independent variable.

    Parameters
    ----------
    model : Model
        A planar vehicle model with states ``X, Y, psi`` (m, m, rad) and any
        body states, invariant under planar rigid motions (checked).
    frame : CurveFrame
        The reference curve.
    name : str, optional

    Returns
    -------
    Model
        States ``e_n`` (m), ``e_psi`` (rad), the body states of ``model`` in
        their order, ``t`` (s); the controls and parameters of ``model``;
        ``f = dz/dtau``.  Outputs: those of ``model`` evaluated in the path
        frame (``X = Y = 0``, ``psi = e_psi``: outputs that depend on the
        absolute pose are not meaningful), plus ``s_dot`` (m/s), ``tau_dot``
        (1/s) and ``one_minus_kappa_en`` (1).  ``info`` is a
        `SpatialInfo` with ``base_model``, ``frame`` and the base model's info.
    """
    names = list(model.state_names)
    missing = [n for n in BODY_EXCLUDED if n not in names]
    if missing:
        raise ModelError(f"spatial_model: {model.name!r} lacks the pose states {missing}")
    ix = {n: names.index(n) for n in BODY_EXCLUDED}
    _check_invariance(model, ix)
    body = [n for n in names if n not in BODY_EXCLUDED]
    nb = len(body)
    z = ca.SX.sym("z", nb + 4)
    u, p = ca.SX.sym("u", model.nu), ca.SX.sym("p", model.n_p)
    e_n, e_psi, tau = z[0], z[1], z[nb + 3]
    xb = {n: z[2 + i] for i, n in enumerate(body)}
    x_path = ca.vertcat(*[0.0 if n in ("X", "Y") else e_psi if n == "psi" else xb[n] for n in names])
    fx = model.f(x_path, u, p)
    _, _, _, _, kappa, sig = frame.function(tau)
    den = 1.0 - kappa * e_n
    s_dot = fx[ix["X"]] / den
    tau_dot = s_dot / sig
    dz = ca.vertcat(fx[ix["Y"]], fx[ix["psi"]] - kappa * s_dot, *[fx[names.index(n)] for n in body], 1.0, tau_dot)
    dz = dz / tau_dot
    outs = {}
    if model.output_function is not None:
        vals = model.output_function(x_path, u, p)
        vals = vals if isinstance(vals, (list, tuple)) else [vals]
        outs = {k: (v, model.output_units[k]) for k, v in zip(model.output_names, vals)}
    outs.update(s_dot=(s_dot, "m/s"), tau_dot=(tau_dot, "1/s"), one_minus_kappa_en=(den, "1"))
    unit = dict(zip(names, model.x.units))
    lo, hi = dict(zip(names, model.x.lower)), dict(zip(names, model.x.upper))
    state_names = ["e_n", "e_psi", *body, "t", "tau"]
    return Model.from_casadi(
        name or f"{model.name}_spatial", z, u, dz, p,
        state_names=state_names, control_names=list(model.control_names),
        parameter_names=list(model.parameter_names), p_default=model.p_default,
        state_units=["m", "rad", *[unit[n] for n in body], "s", "1"],
        control_units=list(model.u.units), parameter_units=list(model.p.units),
        state_bounds=([-math.inf, -math.inf, *[lo[n] for n in body], -math.inf, -math.inf],
                      [math.inf, math.inf, *[hi[n] for n in body], math.inf, math.inf]),
        control_bounds=(list(model.u.lower), list(model.u.upper)),
        outputs=outs, info=SpatialInfo(params=model.info.params, equation=model.info.equation, base=model.info,
                                      base_model=model, frame=frame),
    )


@dataclass(frozen=True)
class SpatialInfo(ModelInfo):
    """`ModelInfo` of a model in curvilinear coordinates (`spatial_model`).

    Attributes
    ----------
    base_model : Model
        The Cartesian model it was built from; ``base`` is that model's info.
    frame : CurveFrame
        The reference curve; the independent variable is its parameter ``tau``.
    """

    base_model: Model | None = None
    frame: CurveFrame | None = None


def _spatial_info(spatial: Model) -> SpatialInfo:
    info = spatial.info if isinstance(spatial, Model) else None
    if not isinstance(info, SpatialInfo):
        raise ConfigError(f"model {getattr(spatial, 'name', spatial)!r} is not a spatial_model(); "
                          "accepted: the result of singletrack.ocp.spatial.spatial_model")
    return info


def to_cartesian(spatial: Model, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States of the base model and times from spatial states.

    Parameters
    ----------
    spatial : Model
        A `spatial_model`.
    z : numpy.ndarray, shape (M, n_z)
        Spatial states (``tau`` increasing along the rows, for the unwrapped heading).

    Returns
    -------
    x : numpy.ndarray, shape (M, n_x)
        States of ``spatial.info.base_model``.
    t : numpy.ndarray, shape (M,)
        Times, s.
    """
    base, frame = _spatial_info(spatial).base_model, _spatial_info(spatial).frame
    z = np.atleast_2d(np.asarray(z, dtype=float))
    zi = spatial.x.index
    fr = frame.evaluate(z[:, zi("tau")])
    e_n = z[:, zi("e_n")]
    x = np.zeros((z.shape[0], base.nx))
    for i, n in enumerate(base.state_names):
        if n == "X":
            x[:, i] = fr["X"] - e_n * fr["t_y"]
        elif n == "Y":
            x[:, i] = fr["Y"] + e_n * fr["t_x"]
        elif n == "psi":
            x[:, i] = fr["psi_p"] + z[:, zi("e_psi")]
        else:
            x[:, i] = z[:, zi(n)]
    return x, z[:, zi("t")].copy()


def from_cartesian(spatial: Model, x: np.ndarray, tau: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spatial states from base-model states ``x`` (M, n_x) at curve parameters ``tau`` (M,) and times ``t`` (M,).

    ``tau`` must be the foot-point parameter of each ``(X, Y)`` (the
    tangential offset is discarded); ``e_psi`` is wrapped to ``(-pi, pi]``.
    """
    base, frame = _spatial_info(spatial).base_model, _spatial_info(spatial).frame
    x = np.atleast_2d(np.asarray(x, dtype=float))
    tau, t = np.asarray(tau, dtype=float).ravel(), np.asarray(t, dtype=float).ravel()
    if not (tau.size == t.size == x.shape[0]):
        raise ConfigError(f"from_cartesian: {x.shape[0]} states, {tau.size} parameters, {t.size} times")
    fr = frame.evaluate(tau)
    bi = base.x.index
    dx, dy = x[:, bi("X")] - fr["X"], x[:, bi("Y")] - fr["Y"]
    z = np.zeros((x.shape[0], spatial.nx))
    zi = spatial.x.index
    z[:, zi("e_n")] = -dx * fr["t_y"] + dy * fr["t_x"]
    z[:, zi("e_psi")] = np.angle(np.exp(1j * (x[:, bi("psi")] - fr["psi_p"])))
    for n in base.state_names:
        if n not in BODY_EXCLUDED:
            z[:, zi(n)] = x[:, bi(n)]
    z[:, zi("t")], z[:, zi("tau")] = t, tau
    return z
