"""Actuator limits keyed by control name, shared by the plant, the baselines and the NMPC.

One `ActuatorLimits` says, for each limited control, its interval ``[lower, upper]``
in the control's SI unit. Controls it does not name are unlimited. It never
assumes a control order: every array it returns is laid out by the control
names that the caller passes (normally ``model.control_names``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from singletrack.errors import ConfigError

__all__ = ["ActuatorLimits"]


@dataclass(frozen=True, init=False)
class ActuatorLimits:
    """Box limits on controls, by name.

    Parameters
    ----------
    bounds : mapping str -> (float, float)
        ``{control name: (lower, upper)}`` in the control's unit; ``lower <= upper``,
        neither NaN, ``-inf``/``inf`` for a one-sided limit.

    Attributes
    ----------
    bounds : tuple of (str, float, float)
        The limits in the order given (immutable and hashable).

    Examples
    --------
    >>> lim = ActuatorLimits({"omega_sigma": (-1.0, 1.0), "lambda_fs": (0.0, 0.1)})
    >>> lim.upper(("omega_sigma", "lambda_fs", "lambda_rs")).tolist()
    [1.0, 0.1, inf]
    """

    bounds: tuple[tuple[str, float, float], ...]

    def __init__(self, bounds: Mapping[str, Sequence[float]] | None = None) -> None:
        if bounds is None:
            bounds = {}
        if isinstance(bounds, ActuatorLimits):
            bounds = bounds.as_dict()
        if not isinstance(bounds, Mapping):
            raise ConfigError(f"actuator_limits of type {type(bounds).__name__}; "
                              "accepted: ActuatorLimits, None, or mapping name -> (lo, hi)")
        rows = []
        for name, pair in bounds.items():
            if not isinstance(name, str):
                raise ConfigError(f"actuator_limits key {name!r}; accepted: a control name (str)")
            try:
                lo, hi = (float(v) for v in pair)
            except (TypeError, ValueError):
                raise ConfigError(f"actuator_limits[{name!r}] = {pair!r}; accepted: (lo, hi) floats") from None
            if math.isnan(lo) or math.isnan(hi) or lo > hi:
                raise ConfigError(f"actuator_limits[{name!r}] = {pair!r}; accepted: lo <= hi, not NaN")
            rows.append((name, lo, hi))
        object.__setattr__(self, "bounds", tuple(rows))

    # ------------------------------------------------------------------ views
    @property
    def names(self) -> tuple[str, ...]:
        """Names of the limited controls."""
        return tuple(n for n, _, _ in self.bounds)

    def as_dict(self) -> dict[str, tuple[float, float]]:
        """``{name: (lower, upper)}``."""
        return {n: (lo, hi) for n, lo, hi in self.bounds}

    def __contains__(self, name: object) -> bool:
        return name in self.names

    def __getitem__(self, name: str) -> tuple[float, float]:
        try:
            return self.as_dict()[name]
        except KeyError:
            raise ConfigError(f"actuator limit {name!r} is not set; set: {list(self.names)}") from None

    def check_names(self, control_names: Sequence[str], who: str = "actuator_limits") -> None:
        """Raise `ConfigError` if a limit names a control not in ``control_names``."""
        unknown = [n for n in self.names if n not in control_names]
        if unknown:
            raise ConfigError(f"{who}: unknown control(s) {unknown}; accepted: {list(control_names)}")

    def lower(self, control_names: Sequence[str]) -> np.ndarray:
        """Lower limits in the order of ``control_names`` (``-inf`` where unlimited), shape (n_u,)."""
        self.check_names(control_names)
        d = self.as_dict()
        return np.array([d.get(n, (-math.inf, math.inf))[0] for n in control_names], dtype=float)

    def upper(self, control_names: Sequence[str]) -> np.ndarray:
        """Upper limits in the order of ``control_names`` (``inf`` where unlimited), shape (n_u,)."""
        self.check_names(control_names)
        d = self.as_dict()
        return np.array([d.get(n, (-math.inf, math.inf))[1] for n in control_names], dtype=float)

    def scale(self, name: str) -> float:
        """Magnitude of the limit of ``name``: ``max(|lower|, |upper|)``, for normalizing that input."""
        lo, hi = self[name]
        return max(abs(lo), abs(hi))

    def clip(self, control_names: Sequence[str], u) -> tuple[np.ndarray, np.ndarray]:
        """Clip ``u`` (shape (n_u,) in the order of ``control_names``).

        Returns
        -------
        u_clipped : numpy.ndarray, shape (n_u,)
        clipped : numpy.ndarray of bool, shape (n_u,)
            True where the limit was active.
        """
        u = np.asarray(u, dtype=float)
        lo, hi = self.lower(control_names), self.upper(control_names)
        out = np.clip(u, lo, hi)
        return out, out != u

    def replace(self, **bounds: Sequence[float]) -> ActuatorLimits:
        """A copy with some limits set or changed by name."""
        return ActuatorLimits({**self.as_dict(), **bounds})
