"""What the closed loop adds to the plant and the sensor: measurement noise and disturbances.

`MeasurementNoise` is additive white Gaussian noise on measured states and
scalar outputs, by name (§2.6.3 for the dissertation's values); `NoiseDraws`
is one run's noise, drawn up front so that every controller sees the same
sequence. `Disturbance` adds exogenous inputs to the plant's control and to
its right-hand side, which the controller does not see.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from singletrack._validate import nonnegative
from singletrack.errors import ConfigError, ModelError
from singletrack.models.core import Model
from singletrack.mpc.simulation.plant import scalar_output_names
from singletrack.mpc.simulation.termination import Outcome, Termination, finite

__all__ = ["MeasurementNoise", "Disturbance", "NoiseDraws"]

_DEG = math.pi / 180.0
_ACCEL_UNITS = {"m/s^2", "ms^-2", "m/s2"}


def _normalize_unit(unit: str) -> str:
    return unit.replace(" ", "").replace("**", "^").replace("s-2", "s^-2")


@dataclass(frozen=True)
class MeasurementNoise:
    """Additive zero-mean white Gaussian measurement noise, by variable name.

    Parameters
    ----------
    std : Mapping[str, float]
        Standard deviation per state or scalar-output name, in that variable's
        SI unit (rad for angles). Stored as a sorted tuple of pairs so the
        object is immutable and hashable.

    Notes
    -----
    At each control instant the simulator draws one standard normal vector
    from ``numpy.random.Generator(PCG64(seed))``; all draws for the run are
    made up front in a fixed order (states in model order, then outputs in
    model order), so two controllers simulated with the same seed see the
    same noise sequence, whatever they do and however long they survive.
    Names are checked against the plant in `simulate`: an unknown name raises
    `ConfigError`.
    """

    std: tuple[tuple[str, float], ...] = field(default=())

    def __post_init__(self) -> None:
        raw = self.std
        items = raw.items() if isinstance(raw, Mapping) else raw
        try:
            pairs = [(str(k), float(v)) for k, v in items]
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"MeasurementNoise.std = {raw!r}; accepted: mapping name -> float") from exc
        names = [k for k, _ in pairs]
        if len(set(names)) != len(names):
            raise ConfigError(f"MeasurementNoise.std has duplicate names: {names}")
        for k, v in pairs:
            nonnegative(f"MeasurementNoise.std[{k!r}]", v)
        object.__setattr__(self, "std", tuple(sorted(pairs)))

    def as_dict(self) -> dict[str, float]:
        """Standard deviations by name (SI units, rad for angles)."""
        return dict(self.std)

    def scaled(self, k: float) -> MeasurementNoise:
        """Noise with every standard deviation multiplied by ``k`` (>= 0), e.g. 3 for robustness runs."""
        k = nonnegative("MeasurementNoise.scaled: k", k)
        return MeasurementNoise({n: s * k for n, s in self.std})

    @classmethod
    def dissertation(cls, model: Model) -> MeasurementNoise:
        """The noise of §2.6.3 (Zhang 2014) mapped onto a model's variables.

        "We add white noise with standard variations 0.02 m/s, 0.005 m/s^2,
        0.3 degs, and 0.6 degs to velocity, acceleration, roll angle, and yaw
        angle measurements."

        * every state with unit ``m/s`` (e.g. ``v_rx``, ``v_ry``) -> 0.02 m/s;
        * every state or scalar output with unit ``m/s^2`` -> 0.005 m/s^2;
        * ``phi_b`` (roll) -> 0.3 deg = 5.236e-3 rad, ``psi`` (yaw) -> 0.6 deg
          = 1.047e-2 rad, when the model has them.

        Angular rates (rad/s) and positions are noise-free, as in the text.

        Parameters
        ----------
        model : Model

        Returns
        -------
        MeasurementNoise
        """
        std: dict[str, float] = {}
        for v in model.x:
            unit = _normalize_unit(v.unit)
            if unit == "m/s":
                std[v.name] = 0.02
            elif unit in _ACCEL_UNITS:
                std[v.name] = 0.005
        for name, unit in model.output_units.items():
            if _normalize_unit(unit) in _ACCEL_UNITS and name in scalar_output_names(model):
                std[name] = 0.005
        if "phi_b" in model.x:
            std["phi_b"] = 0.3 * _DEG
        if "psi" in model.x:
            std["psi"] = 0.6 * _DEG
        return cls(std)


@dataclass(frozen=True)
class Disturbance:
    """Exogenous inputs acting on the plant (not seen by the controller).

    Parameters
    ----------
    control : callable ``(t, x) -> array (n_u,)``, optional
        Added to the applied control *after* actuator limits (an input torque
        or force disturbance acting beside the actuator). Units of the controls.
    state : callable ``(t, x) -> array (n_x,)``, optional
        Added to the right-hand side: ``xdot = f(x, u, p) + w``. Units of
        ``xdot`` (state unit per s).

    Notes
    -----
    Both are evaluated at the start of each plant step with the true
    ``(t_k, x_k)`` and held constant over ``[t_k, t_{k+1})``. A non-finite
    value stops the run with ``termination="nan_disturbance"``.
    """

    control: Callable[[float, np.ndarray], Any] | None = None
    state: Callable[[float, np.ndarray], Any] | None = None

    def __post_init__(self) -> None:
        for label in ("control", "state"):
            fn = getattr(self, label)
            if fn is not None and not callable(fn):
                raise ConfigError(f"Disturbance.{label} of type {type(fn).__name__}; "
                                  "accepted: callable (t, x) -> array")


def evaluate_disturbance(fn: Callable[[float, np.ndarray], Any], label: str, t: float, x: np.ndarray,
                         names: Sequence[str]) -> tuple[np.ndarray, Outcome | None]:
    """``fn(t, x)`` as a float vector over ``names`` and, if it is not finite, the `Outcome` that stops the run.

    Parameters
    ----------
    fn : callable ``(t, x) -> array``
        `Disturbance.control` or `Disturbance.state`.
    label : str
        ``"control"`` or ``"state"``, for the messages.
    t : float
        Time, s.
    x : numpy.ndarray, shape (n_x,)
        True state (``fn`` gets a copy).
    names : sequence of str
        The control or state names, one per entry of the result.

    Raises
    ------
    ModelError
        ``fn`` returned another shape than ``(len(names),)``.
    """
    value = np.array(fn(t, x.copy()), dtype=float).reshape(-1)
    if value.shape != (len(names),):
        raise ModelError(f"Disturbance.{label} returned shape {value.shape}, expected ({len(names)},)")
    if finite(value):
        return value, None
    return value, Outcome.nonfinite(Termination.NAN_DISTURBANCE, t, value, names,
                                    f"{label} disturbance non-finite in {{detail}} at t = {t:g} s; stopped there")


@dataclass(frozen=True)
class NoiseDraws:
    """One run's measurement noise, drawn up front (see `MeasurementNoise`).

    Attributes
    ----------
    spec : dict of str -> float
        Standard deviation by name (what the Dataset's ``noise`` attribute records).
    states : tuple of (int, str, float)
        Noisy states: index into the state vector, name, standard deviation.
    outputs : tuple of (int, str, float)
        Noisy scalar outputs: index into the scalar-output vector, name, standard deviation.
    draws : numpy.ndarray, shape (n_calls, n_noisy)
        The noise of each controller call, states then outputs, in their units.
    """

    spec: dict[str, float]
    states: tuple[tuple[int, str, float], ...]
    outputs: tuple[tuple[int, str, float], ...]
    draws: np.ndarray

    @classmethod
    def draw(cls, noise: MeasurementNoise | None, state_names: Sequence[str], output_names: Sequence[str],
             n_calls: int, seed: int) -> NoiseDraws:
        """Check the names of ``noise`` against the plant and draw ``n_calls`` vectors from PCG64(seed).

        Raises
        ------
        ConfigError
            A name that is neither a state nor a scalar output.
        """
        spec = noise.as_dict() if noise is not None else {}
        unknown = sorted(set(spec) - set(state_names) - set(output_names))
        if unknown:
            raise ConfigError(
                f"noise: unknown variables {unknown}; accepted: states {list(state_names)} "
                f"or scalar outputs {list(output_names)}"
            )
        states = tuple((i, n, spec[n]) for i, n in enumerate(state_names) if spec.get(n, 0.0) > 0)
        outputs = tuple((i, n, spec[n]) for i, n in enumerate(output_names) if spec.get(n, 0.0) > 0)
        rng = np.random.Generator(np.random.PCG64(seed))
        n_noisy = len(states) + len(outputs)
        # All draws up front (fixed order) so every controller sees the same sequence.
        draws = rng.standard_normal((n_calls, n_noisy)) if n_noisy else np.zeros((n_calls, 0))
        draws *= np.array([s for _, _, s in states + outputs])
        return cls(spec, states, outputs, draws)

    @property
    def noisy(self) -> tuple[tuple[int, str, float], ...]:
        """Noisy states then noisy outputs, in the column order of `draws`."""
        return self.states + self.outputs

    @property
    def state_index(self) -> np.ndarray:
        """Indices of the noisy states in the state vector."""
        return np.array([i for i, _, _ in self.states], dtype=int)

    @property
    def output_index(self) -> np.ndarray:
        """Indices of the noisy outputs in the scalar-output vector."""
        return np.array([i for i, _, _ in self.outputs], dtype=int)
