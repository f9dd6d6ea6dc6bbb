"""Named model variables: `Variable`, the ordered `VariableSet` backed by one CasADi vector, and `Mirror`.

A `singletrack.models.core.Model` holds three `VariableSet` (states, controls, parameters);
variables are reached by name, ``model.x["phi_b"]``, never by magic index.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from singletrack.errors import ModelError

__all__ = ["Variable", "VariableSet", "Mirror"]


@dataclass(frozen=True)
class Variable:
    """One named scalar of a model.

    Attributes
    ----------
    name : str
        ASCII symbol name, as in the dissertation (``phi_b``, ``v_rx``).
    index : int
        Position in its vector.
    unit : str
        SI unit (``"rad"``, ``"m/s"``, ``"1"`` for dimensionless).
    lower, upper : float
        Bounds (``-inf``/``inf`` when unbounded).
    sym : casadi.SX
        The scalar symbol inside the model's symbolic vector.
    description : str
        One line of meaning.
    """

    name: str
    index: int
    unit: str
    lower: float
    upper: float
    sym: ca.SX = field(repr=False, compare=False)
    description: str = ""


class VariableSet(Sequence):
    """Ordered, immutable set of named variables backed by one CasADi SX vector."""

    def __init__(
        self,
        kind: str,
        sym: ca.SX,
        names: Sequence[str],
        units: Sequence[str] | None = None,
        lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None,
        descriptions: Sequence[str] | None = None,
    ) -> None:
        n = sym.numel()
        if sym.size2() != 1 and n > 0:
            raise ModelError(f"{kind}: symbol must be a column vector, got shape {sym.shape}")
        names = list(names)
        if len(names) != n:
            raise ModelError(f"{kind}: {len(names)} names given for a vector of size {n}")
        if len(set(names)) != n:
            dup = sorted({s for s in names if names.count(s) > 1})
            raise ModelError(f"{kind}: duplicate names {dup}")
        units = list(units) if units is not None else ["1"] * n
        lower = list(lower) if lower is not None else [-math.inf] * n
        upper = list(upper) if upper is not None else [math.inf] * n
        descriptions = list(descriptions) if descriptions is not None else [""] * n
        for label, seq in (("units", units), ("lower", lower), ("upper", upper), ("descriptions", descriptions)):
            if len(seq) != n:
                raise ModelError(f"{kind}: {label} has {len(seq)} entries, expected {n}")
        self.kind = kind
        self.sym = sym
        self._vars = tuple(
            Variable(names[i], i, units[i], float(lower[i]), float(upper[i]), sym[i], descriptions[i])
            for i in range(n)
        )
        for v in self._vars:
            if not v.lower <= v.upper:
                raise ModelError(f"{kind} '{v.name}': lower bound {v.lower} exceeds upper bound {v.upper}")
        self._index = {v.name: v.index for v in self._vars}

    def __len__(self) -> int:
        return len(self._vars)

    def __getitem__(self, key):  # type: ignore[override]
        if isinstance(key, str):
            try:
                return self._vars[self._index[key]]
            except KeyError:
                raise ModelError(f"unknown {self.kind} '{key}'; known: {list(self._index)}") from None
        return self._vars[key]

    def __contains__(self, key) -> bool:
        return key in self._index

    def index(self, name: str) -> int:  # type: ignore[override]
        """Position of variable ``name``."""
        return self[name].index

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self._vars)

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(v.unit for v in self._vars)

    @property
    def lower(self) -> np.ndarray:
        return np.array([v.lower for v in self._vars], dtype=float)

    @property
    def upper(self) -> np.ndarray:
        return np.array([v.upper for v in self._vars], dtype=float)

    def __repr__(self) -> str:
        return f"VariableSet({self.kind}: {', '.join(self.names)})"


@dataclass(frozen=True)
class Mirror:
    """Left/right mirror map ``x -> S_x x``, ``u -> S_u u`` with diagonal sign matrices.

    A model has the symmetry when ``f(S_x x, S_u u, p) = S_x f(x, u, p)``.

    Attributes
    ----------
    state_sign : tuple of float, shape (n_x,)
        +1 for variables that keep their sign, -1 for those that flip.
    control_sign : tuple of float, shape (n_u,)
    """

    state_sign: tuple[float, ...]
    control_sign: tuple[float, ...]

    def __post_init__(self) -> None:
        for label, seq in (("state_sign", self.state_sign), ("control_sign", self.control_sign)):
            if any(s not in (-1.0, 1.0) for s in seq):
                raise ModelError(f"Mirror.{label} entries must be +1 or -1, got {seq}")

    def state(self, x: np.ndarray) -> np.ndarray:
        """Mirror image of states, shape (..., n_x)."""
        return np.asarray(x) * np.asarray(self.state_sign)

    def control(self, u: np.ndarray) -> np.ndarray:
        """Mirror image of controls, shape (..., n_u)."""
        return np.asarray(u) * np.asarray(self.control_sign)
