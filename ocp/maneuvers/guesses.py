"""Initial guesses of the lap OCPs: kinematic, TOPP, and their mapping onto the spatial formulation.

The default initial guess is kinematic: constant speed along the curve with
the steady-turn roll ``atan(v^2 kappa / g)`` and steer ``l kappa``; the
velocity-field baseline of Sec. 2.6.2 does not complete (2.67) in our
simulations (``bench/results/ch2_scenarios.json``: it falls), so there is no
velocity-field lap to start from or compare with on (2.67): the feedback
baseline there is the path-following NMPC
(`singletrack.analysis.maneuver_report.nmpc_lap`); on (2.66) the velocity
field completes a lap in 40.06 s (`singletrack.analysis.maneuver_report.baseline_lap`).

`topp_guess` rides the point-mass time-optimal speed profile instead
(`singletrack.ocp.topp`); `spatial_guess` maps any time-domain guess of the
augmented model onto the spatial OCP.
"""

from __future__ import annotations

import math

import numpy as np

from singletrack.errors import ConfigError
from singletrack.models.core import Model
from singletrack.ocp import paths
from singletrack.ocp.ocp import InitialGuess
from singletrack.ocp.result import OCPResult
from singletrack.ocp.spatial import from_cartesian

__all__ = ["kinematic_guess", "topp_guess", "guess_speed", "spatial_guess"]


def kinematic_guess(model: Model, tr: paths.LissajousTrajectory, v: float, n: int = 400) -> InitialGuess:
    """Constant-speed lap along the curve with steady-turn roll and steer (augmented model)."""
    L = tr.path().length
    s = np.linspace(0.0, L, n + 1)
    return _guess_along(model, tr, s, s / v, np.full(n + 1, float(v)))

def topp_guess(model: Model, tr: paths.LissajousTrajectory, mu_scale: float = 0.9, phi_max: float | None = None,
               n: int = 400) -> InitialGuess:
    """Lap along the curve at the point-mass time-optimal speed profile (`singletrack.ocp.topp`, flying lap).

    The g-g limits are `singletrack.ocp.topp.constraints.motorcycle_limits` of Table 2.1 with
    the tire peaks scaled by ``mu_scale`` and lean limit ``phi_max`` (rad);
    roll and steer as in `kinematic_guess`, pointwise.
    """
    from singletrack.ocp.topp import TOPPProblem, motorcycle_limits, solve_topp

    path = tr.path()
    lim = motorcycle_limits(model.info.params, mu_scale=mu_scale, phi_max=phi_max)
    prof = solve_topp(TOPPProblem(path, n, lim.constraints, periodic=True), "socp")
    if not prof.success:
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
    pr = model.info.params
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

def guess_speed(tr, model) -> float:
    """Speed at which the tightest turn of the curve needs 0.5 g lateral acceleration, m/s."""
    path = tr.path()
    k = np.max(np.abs(path.curvature(np.linspace(0, path.length, 2000))))
    return float(math.sqrt(0.5 * float(model.info.params.g) / k))

def spatial_guess(sm: Model, guess: InitialGuess | OCPResult) -> InitialGuess:
    """A time-domain lap guess of the augmented model (states ``... , tau``) as a guess of the spatial OCP.

    Rows where ``tau`` does not increase are dropped (the spatial mesh is in ``tau``).
    """
    t, x, u = (np.asarray(a, dtype=float) for a in (guess.t, guess.x, guess.u))
    n_base = sm.info.base_model.nx
    if x.shape[1] != n_base + 1:
        raise ConfigError(f"spatial_guess: the guess has {x.shape[1]} states; accepted: {n_base + 1} "
                          "(the augmented model's, tau last)")
    if u.shape[0] == t.size - 1:
        u = np.vstack([u, u[-1:]])
    tau = x[:, -1]
    keep = np.concatenate([[True], np.diff(np.maximum.accumulate(tau)) > 0]) & (tau >= np.maximum.accumulate(tau))
    t, x, u, tau = t[keep], x[keep], u[keep], tau[keep]
    z = from_cartesian(sm, x[:, :n_base], tau, t - t[0])
    return InitialGuess(tau, z, u[:, :sm.nu], float(tau[-1] - tau[0]))
