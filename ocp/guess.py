"""The initial guess of an OCP: a trajectory interpolated onto the mesh."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from singletrack.errors import ConfigError

__all__ = ["InitialGuess"]


@dataclass(frozen=True)
class InitialGuess:
    """A trajectory to start the solver from, interpolated onto the mesh.

    Attributes
    ----------
    t : numpy.ndarray, shape (M,)
        Increasing times (any origin); mapped linearly onto [0, T].
    x : numpy.ndarray, shape (M, n_x)
    u : numpy.ndarray, shape (M, n_u) or (M-1, n_u)
    t_final : float or None
        Guess of T (default ``t[-1] - t[0]``).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    t_final: float | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
            raise ConfigError(f"InitialGuess.t: shape {t.shape}; accepted: strictly increasing, >= 2 points")
        x, u = np.atleast_2d(np.asarray(self.x, dtype=float)), np.atleast_2d(np.asarray(self.u, dtype=float))
        if x.shape[0] != t.size:
            raise ConfigError(f"InitialGuess.x has {x.shape[0]} rows for {t.size} times")
        if u.shape[0] not in (t.size, t.size - 1):
            raise ConfigError(f"InitialGuess.u has {u.shape[0]} rows; accepted: {t.size} or {t.size - 1}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "u", u)

    def at(self, frac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States (len(frac), n_x) and controls (len(frac), n_u) at fractions of the horizon."""
        tt = self.t[0] + np.asarray(frac) * (self.t[-1] - self.t[0])
        xs = np.column_stack([np.interp(tt, self.t, self.x[:, i]) for i in range(self.x.shape[1])])
        tu = self.t if self.u.shape[0] == self.t.size else self.t[:-1]
        us = np.column_stack([np.interp(tt, tu, self.u[:, i]) for i in range(self.u.shape[1])]) \
            if self.u.shape[1] else np.zeros((len(tt), 0))
        return xs, us
