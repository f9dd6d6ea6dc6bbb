"""Nonlinear disturbance observer (6.6)-(6.7) for a scalar input disturbance on one acceleration row.

For ``dx2 = f(x) + b(x) u + b_w(x) d`` (the bicycle rows of (6.4)) and ``p(x_b) = -gamma x2``,
``l = dp/dx_b = [0, -gamma]`` (the text prints ``[-gamma 0]^T``; only the x2 slot is consistent
with ``p``), the observer

    dz/dt = -beta z - l2 [b_w p + f + b u],   d_hat = z + p,   beta = l2 b_w = -gamma b_w,

gives ``d(d_tilde)/dt = -beta d_tilde`` (6.7) for constant ``d``.  With Table 6.1
``b_1w < 0`` near upright, so ``beta > 0`` needs ``gamma > 0``; the text's gamma = -3, -10
give ``beta < 0`` (a diverging observer; errata). `DisturbanceObserver` refuses them.

``z`` is advanced between samples by the exact solution of its linear ODE with the
inputs held (exponential integrator), so it is stable for any sample period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from singletrack.errors import ConfigError

__all__ = ["NDOBOptions", "DisturbanceObserver"]


@dataclass(frozen=True)
class NDOBOptions:
    """Observer gain: ``p(x_b) = -gamma * x2`` (6.6); ``beta = -gamma * b_w`` must be > 0."""

    gamma: float = 3.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gamma) and self.gamma != 0):
            raise ConfigError(f"NDOBOptions.gamma = {self.gamma!r}; accepted: finite, nonzero")


class DisturbanceObserver:
    """NDOB (6.6) on one row ``dx2 = f + b u + b_w d``; reusable by any model with such a row.

    Parameters
    ----------
    options : NDOBOptions
    b_w_nominal : float
        ``b_w`` at the operating point (1/(kg m^2)), used to check ``beta > 0``.

    Raises
    ------
    ConfigError
        If ``beta = -gamma b_w_nominal <= 0`` (the observer would diverge).
    """

    def __init__(self, options: NDOBOptions, b_w_nominal: float) -> None:
        beta = -options.gamma * b_w_nominal
        if not beta > 0:
            raise ConfigError(
                f"DisturbanceObserver: gamma = {options.gamma} with b_w = {b_w_nominal:.4g} gives beta = {beta:.4g} "
                "<= 0 (diverging error dynamics (6.7)); accepted: gamma with -gamma*b_w > 0, here gamma "
                f"{'> 0' if b_w_nominal < 0 else '< 0'}")
        self.options = options
        self.z = 0.0
        self.t = 0.0

    def reset(self, t0: float, x2: float, d0: float = 0.0) -> None:
        """Start at ``t0`` (s) with the estimate ``d_hat = d0`` (N m) at roll rate ``x2`` (rad/s)."""
        self.t = float(t0)
        self.z = float(d0) - self.p(x2)

    def p(self, x2: float) -> float:
        """``p(x_b) = -gamma x2``."""
        return -self.options.gamma * x2

    def beta(self, b_w: float) -> float:
        """Error-dynamics rate of (6.7), 1/s."""
        return -self.options.gamma * b_w

    def estimate(self, x2: float) -> float:
        """``d_hat = z + p(x_b)``."""
        return self.z + self.p(x2)

    def update(self, t: float, x2: float, f: float, b: float, b_w: float, u: float) -> float:
        """Advance ``z`` from the last time to ``t`` with ``x``-terms and ``u`` held; return ``d_hat``.

        Parameters
        ----------
        t : float
            New time, s.
        x2, f, b, b_w, u : float
            Roll rate (rad/s), drift (1/s^2), input gains and the input held since the last call.
        """
        h = float(t) - self.t
        if h < 0:
            raise ConfigError(f"DisturbanceObserver.update: t = {t} is before the last update {self.t}")
        gamma = self.options.gamma
        beta = -gamma * b_w
        forcing = gamma * (b_w * self.p(x2) + f + b * u)        # -l2 [b_w p + f + b u], l2 = -gamma
        if h > 0:
            if abs(beta) * h > 1e-12:
                e = math.exp(-beta * h)
                self.z = e * self.z + (1 - e) / beta * forcing
            else:
                self.z = self.z + h * (forcing - beta * self.z)
        self.t = float(t)
        return self.estimate(x2)
