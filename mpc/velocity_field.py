"""Velocity-field path following with time suspension (§2.6.2): the dissertation's path-following baseline.

The desired path ``(X_d(tau), Y_d(tau))`` is parameterized by ``tau``, not by
time.  At each control instant:

* the potential (2.63) ``U = beta_1/2 [(1 - cos(X - X_d)) + (1 - cos(Y - Y_d))]``
  measures the position error;
* the self-pacing weights ``lambda_1 = exp(-beta_2 U)`` and ``lambda_2 = 2 - lambda_1``
  set the velocity field (2.64)
  ``V = lambda_1 dP_d/dtau - lambda_2 h [sin(X - X_d), sin(Y - Y_d)]``;
* the time suspension (2.65) ``d tau/dt = lambda_1`` advances the path
  parameter, an augmented state of the controller (Remark 2.6);
* the EIC controller of §2.5 (`singletrack.mpc.eic.EICTracking`) tracks the
  "special trajectory" of §2.6.2: position = the current position,
  velocity = ``V``, higher derivatives = 0.

``h`` in (2.64) is not defined in the text; it is the gain of the error
term, in m/s (the field's sines are dimensionless), and a parameter here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from singletrack._validate import finite, nonnegative, positive
from singletrack.models.core import Model
from singletrack.mpc.eic import EICGains, EICLimits, EICTracking, require_c4

__all__ = ["VelocityFieldOptions", "VelocityFieldPathFollowing"]


@dataclass(frozen=True)
class VelocityFieldOptions:
    """Parameters of (2.63)-(2.65).

    Attributes
    ----------
    beta_1 : float
        Potential gain of (2.63), 1 (the text: 0.0025 for (2.66), 0.00825 for (2.67)).
    beta_2 : float
        Self-pacing parameter of (2.64), 1 (the text: 100 and 80; 0 disables time suspension).
    h : float
        Gain of the error term of (2.64), m/s (not given in the text).
    tau0 : float
        Initial path parameter.
    feedforward_acceleration : bool
        False (the text): the special trajectory's derivatives of order 2-4 are
        zero.  True: its second derivative is the path's, ``lambda_1^2 d^2P_d/dtau^2``
        (an addition of ours: the zero acceleration makes the EIC fight the
        centripetal acceleration of every curve).
    error_length : float
        Length ``L`` (m) that scales the position errors inside (2.63)-(2.64):
        ``cos((X - X_d)/L)``, ``sin((X - X_d)/L)``.  The text has ``L = 1 m``
        implicitly (its sines and cosines take metres), which makes the field
        point back to the path only while the error is below ``pi L``.
    """

    beta_1: float = 0.0025
    beta_2: float = 100.0
    h: float = 1.0
    tau0: float = 0.0
    feedforward_acceleration: bool = False
    error_length: float = 1.0

    def __post_init__(self) -> None:
        positive("VelocityFieldOptions.beta_1", self.beta_1)
        nonnegative("VelocityFieldOptions.beta_2", self.beta_2)
        nonnegative("VelocityFieldOptions.h", self.h, unit="m/s")
        positive("VelocityFieldOptions.error_length", self.error_length, unit="m")
        finite("VelocityFieldOptions.tau0", self.tau0)


class _SpecialTrajectory:
    """The §2.6.2 reference fed to EIC: current position, field velocity, zero higher derivatives."""

    continuity = 99  # smooth in (X, Y, tau); its derivatives are set to zero by construction (§2.6.2)

    def __init__(self) -> None:
        self.position = np.zeros(2)
        self.velocity = np.zeros(2)
        self.acceleration = np.zeros(2)

    def evaluate(self, t, order=4):
        out = np.zeros((order + 1, 2))
        out[0], out[1] = self.position, self.velocity
        if order >= 2:
            out[2] = self.acceleration
        return out


class VelocityFieldPathFollowing:
    """Velocity-field path following (2.63)-(2.65) on top of EIC (§2.5), a `Controller`.

    Parameters
    ----------
    model : Model
        Prediction model (`singletrack.models.motorcycle`).
    path : object
        Path parameterized by ``tau`` with ``evaluate(tau, order)`` returning ``(order+1, 2)``
        derivatives with respect to ``tau`` (e.g. ``singletrack.ocp.paths.eight_2_66()``); C^4.
    options : VelocityFieldOptions
    gains, limits : EICGains, EICLimits, optional
        Passed to the inner EIC controller.
    p : array_like, optional
        Prediction-model parameters.
    """

    def __init__(self, model: Model, path, options: VelocityFieldOptions | None = None,
                 gains: EICGains | None = None, limits: EICLimits | None = None, p=None) -> None:
        require_c4(path, "VelocityFieldPathFollowing")
        self.path = path
        self.options = options or VelocityFieldOptions()
        self._special = _SpecialTrajectory()
        self.eic = EICTracking(model, self._special, gains=gains, limits=limits, p=p)
        self._ix = {n: i for i, n in enumerate(model.state_names)}
        self.tau = self.options.tau0
        self._t_prev: float | None = None
        self._lam1_prev = 1.0

    def field(self, X: float, Y: float, tau: float) -> tuple[np.ndarray, float, float]:
        """Velocity field (2.64) at position (X, Y) m and parameter tau: ``(V, lambda_1, U)``."""
        o = self.options
        d = np.asarray(self.path.evaluate(tau, 1), dtype=float)
        ex, ey = (X - d[0, 0]) / o.error_length, (Y - d[0, 1]) / o.error_length
        U = 0.5 * o.beta_1 * ((1 - math.cos(ex)) + (1 - math.cos(ey)))  # (2.63)
        lam1 = math.exp(-o.beta_2 * U)
        lam2 = 2.0 - lam1
        V = lam1 * d[1] - lam2 * o.h * np.array([math.sin(ex), math.sin(ey)])  # (2.64)
        return V, lam1, U

    def reset(self, t0: float, x0: np.ndarray) -> None:
        x0 = np.asarray(x0, dtype=float)
        self.tau = self.options.tau0
        self._t_prev = None
        X, Y = x0[self._ix["X"]], x0[self._ix["Y"]]
        V, _, _ = self.field(X, Y, self.tau)
        self._special.position = np.array([X, Y])
        self._special.velocity = V
        self.eic.reset(t0, x0)

    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        x = np.asarray(y, dtype=float)
        X, Y = x[self._ix["X"]], x[self._ix["Y"]]
        # Time suspension (2.65): advance tau over the elapsed period with the weight of its start.
        if self._t_prev is not None:
            self.tau += self._lam1_prev * float(t - self._t_prev)
        self._t_prev = float(t)
        V, lam1, U = self.field(X, Y, self.tau)
        self._lam1_prev = lam1
        self._special.position = np.array([X, Y])
        self._special.velocity = V
        if self.options.feedforward_acceleration:
            self._special.acceleration = lam1**2 * np.asarray(self.path.evaluate(self.tau, 2), dtype=float)[2]
        u, info = self.eic.step(t, y)
        d = np.asarray(self.path.evaluate(self.tau, 0), dtype=float)
        info.update({"tau": self.tau, "tau_dot": lam1, "potential": U, "V_x": float(V[0]), "V_y": float(V[1]),
                     "X_ref": float(d[0, 0]), "Y_ref": float(d[0, 1]),
                     "position_error": float(math.hypot(X - d[0, 0], Y - d[0, 1]))})
        return u, info
