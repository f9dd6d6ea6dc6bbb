"""Steady turns of the Ch.2 motorcycle: the roll equilibrium of (2.54) and a named-state helper."""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from singletrack._validate import finite, positive
from singletrack.errors import ConfigError
from singletrack.models.ch2_motorcycle.options import STATE_NAMES
from singletrack.models.core import Model


def motorcycle_state(**values: float) -> np.ndarray:
    """A state vector by name (missing entries zero), shape (8,)."""
    x = np.zeros(len(STATE_NAMES))
    for k, v in values.items():
        if k not in STATE_NAMES:
            raise ConfigError(f"motorcycle_state: unknown state '{k}'; accepted: {list(STATE_NAMES)}")
        x[STATE_NAMES.index(k)] = float(v)
    return x


@dataclass(frozen=True)
class SteadyTurn:
    """A steady turn of the Ch.2 motorcycle: constant ``v_rx``, ``sigma``, roll and side slip.

    Attributes
    ----------
    v_rx : float
        Longitudinal speed, m/s.
    sigma : float
        Kinematic steering variable (turn curvature times wheelbase), 1.
    phi_b : float
        Roll angle, rad.
    v_ry : float
        Lateral (sliding) velocity of C2, m/s.
    lambda_rs : float
        Rear slip ratio that holds the speed against drag, 1 (< 0: traction).
    state, control : numpy.ndarray, shapes (8,), (3,)
        The equilibrium in model order (X = Y = psi = 0).
    residual : float
        max |(ddphi_b, dv_rx, dv_ry)| at the solution.
    """

    v_rx: float
    sigma: float
    phi_b: float
    v_ry: float
    lambda_rs: float
    state: np.ndarray
    control: np.ndarray
    residual: float


def steady_turn(model: Model, v_rx: float, sigma: float, p=None, *, lambda_fs: float = 0.0,
                tol: float = 1e-12) -> SteadyTurn:
    """Solve for the steady turn at speed ``v_rx`` and steering ``sigma`` (Newton, exact Jacobian).

    Unknowns ``(phi_b, v_ry, lambda_rs)`` make ``ddphi_b = dv_rx = dv_ry = 0``
    with ``omega_sigma = 0``.  The roll root is the equilibrium of (2.54) with
    ``u^ext = 0`` (plus the rigid-frame term recorded in docs/errata.md, E6).

    Parameters
    ----------
    model : Model
        A model from `motorcycle`.
    v_rx : float
        Speed, m/s (> 0).
    sigma : float
        Steering variable; ``l / sigma`` is the turn radius of C2, m.
    p : array_like, optional
        Parameter vector (defaults to the model's).
    lambda_fs : float
        Front slip held fixed (0: free rolling).
    tol : float
        Residual tolerance, m/s^2 and rad/s^2.

    Returns
    -------
    SteadyTurn

    Raises
    ------
    SolverError
        If Newton's method does not reach ``tol``.
    """
    from singletrack.errors import SolverError

    positive("steady_turn: v_rx", v_rx, unit="m/s")
    finite("steady_turn: sigma", sigma)
    ix = {n: i for i, n in enumerate(model.state_names)}
    pv = model.p_default if p is None else np.asarray(p, dtype=float)
    z = ca.SX.sym("z", 3)
    x = ca.SX.zeros(8)
    x[ix["phi_b"]], x[ix["v_ry"]], x[ix["v_rx"]], x[ix["sigma"]] = z[0], z[1], v_rx, sigma
    u = ca.vertcat(0.0, lambda_fs, z[2])
    f = model.f(x, u, pv)
    g = ca.Function("g", [z], [ca.vertcat(f[ix["dphi_b"]], f[ix["v_rx"]], f[ix["v_ry"]])])
    l, grav = float(pv[model.p.index("l")]), float(pv[model.p.index("g")])
    zk = np.array([math.atan(sigma * v_rx**2 / (l * grav)), 0.0, -0.005])
    jac = g.jacobian()
    res = np.inf
    for _ in range(60):
        r = np.array(g(zk)).ravel()
        res = float(np.abs(r).max())
        if res < tol:
            break
        J = np.array(jac(zk, r))
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        # Damped Newton: keep the roll step below 0.2 rad so the iterate stays in the valid lean range.
        zk = zk + step * min(1.0, 0.2 / max(abs(step[0]), 1e-300))
    if not res < tol:
        raise SolverError(f"steady_turn(v_rx={v_rx}, sigma={sigma}): Newton stopped at residual {res:.3g} > {tol:g}")
    state = motorcycle_state(phi_b=zk[0], v_ry=zk[1], v_rx=v_rx, sigma=sigma)
    return SteadyTurn(float(v_rx), float(sigma), float(zk[0]), float(zk[1]), float(zk[2]), state,
                      np.array([0.0, lambda_fs, zk[2]]), res)
