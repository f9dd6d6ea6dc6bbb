"""Steer-step entry into a steady turn: the feed-forward of the open-loop demo, with an optional roll stabilizer.

The Ch.2 motorcycle is unstable in roll at every speed (an inverted pendulum
whose only restoring input is the steering), so a purely open-loop steer step
capsizes within about a second: ``stabilize=False`` shows that.  The default
adds a gain-scheduled LQR on the roll/steer/speed subsystem about the
equilibrium family of steady turns, which is the smallest feedback that lets
the open-loop feed-forward be seen.  It is a demonstration device, not one of
the dissertation's controllers (those are EIC and velocity-field, in later
modules).

Reference: ``sigma_ref(t)`` ramps from 0 to ``sigma_step`` over ``ramp_time``
starting at ``t_step`` (smoothstep ``3s^2 - 2s^3``, so the steering rate is
continuous); at every ``sigma_ref`` the feed-forward is the steady turn
(`singletrack.models.ch2_motorcycle.steady_turn`) at speed ``v_rx``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg import solve_continuous_are

from singletrack._validate import in_range, integer, nonnegative, positive
from singletrack.models.ch2_motorcycle import steady_turn
from singletrack.models.core import Model

__all__ = ["SteerStepOptions", "SteerStepController"]

_Z = ("phi_b", "dphi_b", "v_rx", "v_ry", "sigma")  # the subsystem the LQR sees
_V = ("omega_sigma", "lambda_rs")


@dataclass(frozen=True)
class SteerStepOptions:
    """Steer-step maneuver.

    Attributes
    ----------
    v_rx : float
        Running speed, m/s.
    sigma_step : float
        Final steering variable; the turn radius of C2 is about ``l / sigma_step``, m.
    t_step : float
        Start of the steering ramp, s.
    ramp_time : float
        Duration of the smoothstep ramp, s (> 0).
    stabilize : bool
        Add the roll stabilizer (True) or apply the feed-forward alone (False).
    omega_sigma_max, lambda_max : float
        Actuator limits on ``|omega_sigma|`` (1/s) and ``|lambda_rs|`` (1).
    schedule_points : int
        Steady turns computed along the ramp for the reference and the gains.
    """

    v_rx: float = 12.0
    sigma_step: float = 0.05
    t_step: float = 1.0
    ramp_time: float = 1.0
    stabilize: bool = True
    omega_sigma_max: float = 2.0
    lambda_max: float = 0.2
    schedule_points: int = 11

    def __post_init__(self) -> None:
        open_interval = (False, False)
        in_range("SteerStepOptions.v_rx", self.v_rx, 0.5, math.inf, unit="m/s", closed=open_interval)
        # |sigma_step| < 0.6: a turn radius above l/0.6.
        in_range("SteerStepOptions.sigma_step", self.sigma_step, -0.6, 0.6, closed=open_interval)
        nonnegative("SteerStepOptions.t_step", self.t_step, unit="s")
        positive("SteerStepOptions.ramp_time", self.ramp_time, unit="s")
        positive("SteerStepOptions.omega_sigma_max", self.omega_sigma_max, unit="1/s")
        in_range("SteerStepOptions.lambda_max", self.lambda_max, 0.0, 1.0, closed=open_interval)
        integer("SteerStepOptions.schedule_points", self.schedule_points, minimum=2)


class SteerStepController:
    """Feed-forward steer step into a steady turn, optionally roll-stabilized (a `Controller`).

    Parameters
    ----------
    model : Model
        The prediction model for the feed-forward and the gains (a `motorcycle`).
    options : SteerStepOptions
    p : array_like, optional
        Model parameters (default: the model's).
    """

    def __init__(self, model: Model, options: SteerStepOptions | None = None, p=None) -> None:
        self.model = model
        self.options = options or SteerStepOptions()
        self.p = model.p_default if p is None else np.asarray(p, dtype=float)
        o = self.options
        self._zi = [model.x.index(n) for n in _Z]
        self._vi = [model.u.index(n) for n in _V]
        self.sigmas = np.linspace(0.0, o.sigma_step, o.schedule_points)
        turns = [steady_turn(model, o.v_rx, s, self.p) for s in self.sigmas]
        self.turns = turns
        self.gains = np.array([self._lqr(t.state, t.control) for t in turns])
        self._t0 = 0.0

    def _lqr(self, x_e: np.ndarray, u_e: np.ndarray) -> np.ndarray:
        x, u = self.model.x.sym, self.model.u.sym
        f = self.model.f(x, u, self.p)
        jac = ca.Function("AB", [x, u], [ca.jacobian(f, x), ca.jacobian(f, u)])
        A_full, B_full = (np.array(m) for m in jac(x_e, u_e))
        A = A_full[np.ix_(self._zi, self._zi)]
        B = B_full[np.ix_(self._zi, self._vi)]
        # Bryson weights: 2 deg roll, 0.2 rad/s roll rate, 0.5 m/s speed, 0.5 m/s side slip, 0.02 steering;
        # inputs at a tenth of their limits.
        Q = np.diag(1 / np.array([np.deg2rad(2.0), 0.2, 0.5, 0.5, 0.02]) ** 2)
        R = np.diag(1 / (0.1 * np.array([self.options.omega_sigma_max, self.options.lambda_max])) ** 2)
        P = solve_continuous_are(A, B, Q, R)
        return np.linalg.solve(R, B.T @ P)

    def sigma_reference(self, t: float) -> tuple[float, float]:
        """``(sigma_ref, d sigma_ref / dt)`` at time ``t`` (s): a C^1 smoothstep ramp."""
        o = self.options
        s = float(np.clip((t - self._t0 - o.t_step) / o.ramp_time, 0.0, 1.0))
        shape = s * s * (3.0 - 2.0 * s)
        rate = 6.0 * s * (1.0 - s) / o.ramp_time
        return float(shape * o.sigma_step), float(rate * o.sigma_step)

    def reset(self, t0: float, x0: np.ndarray) -> None:
        self._t0 = float(t0)

    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        o = self.options
        x = np.asarray(y, dtype=float)
        sigma_ref, rate = self.sigma_reference(t)
        # Interpolate the equilibrium family and the gains in sigma (piecewise linear).
        w = sigma_ref / o.sigma_step * (len(self.sigmas) - 1) if o.sigma_step != 0 else 0.0
        i0 = int(min(np.floor(w), len(self.sigmas) - 2))
        a = w - i0
        x_e = (1 - a) * self.turns[i0].state + a * self.turns[i0 + 1].state
        u_e = (1 - a) * self.turns[i0].control + a * self.turns[i0 + 1].control
        u = u_e.copy()
        u[self.model.u.index("omega_sigma")] = rate
        if o.stabilize:
            K = (1 - a) * self.gains[i0] + a * self.gains[i0 + 1]
            dv = -K @ (x[self._zi] - x_e[self._zi])
            u[self._vi] += dv
        limits = np.array([o.omega_sigma_max, o.lambda_max])
        clipped = np.abs(u[self._vi]) > limits
        u[self._vi] = np.clip(u[self._vi], -limits, limits)
        info = {"sigma_ref": sigma_ref, "phi_ref": float(x_e[self.model.x.index("phi_b")]),
                "clip_omega_sigma": bool(clipped[0]), "clip_lambda_rs": bool(clipped[1])}
        return u, info
