"""The scenario tree of a robust multi-stage NMPC: which parameter sets it predicts with (`ScenarioTree`).

A scenario is a set of multipliers of the prediction model's parameters by name (``{"h_b": 1.2}``:
the centre of gravity 20 % higher; the alias `TIRE_STIFFNESS` scales every tire-stiffness parameter
the model has, `TIRE_STIFFNESS_PARAMETERS`).  A tree is built from relative ranges ``{name: r}``
(the parameter varies over ``[1 - r, 1 + r]`` of its nominal value) in one of two ways:

* ``"extremes"`` (default): the nominal scenario and, per range, its two ends with every other
  parameter nominal: ``1 + 2 k`` scenarios for k ranges (7 for h_b, mass and tire stiffness);
* ``"product"``: every combination of ``{1 - r, 1, 1 + r}`` over the ranges, as do-mpc's
  ``set_uncertainty_values`` (``3^k`` scenarios, 27 for three ranges), nominal first;

or given explicitly (``scenarios=``).  The weights of the scenarios' costs are normalized to mean 1
(`ScenarioTree.weights`): a tree of S identical scenarios then has S times the nominal cost, and
with the Levenberg-Marquardt term of every copy its Gauss-Newton QP is S times the nominal one, so
its first move is the nominal NMPC's (tests/test_multistage.py).

Validation (`ScenarioTree.resolve`, before any function is built): every name must be a parameter
of the model or the alias; a range must be in (0, 1) (so that ``1 - r > 0``: a scaled mass, height
or stiffness stays positive), an explicit multiplier finite and > 0, and the scaled parameter's
nominal value finite and non-zero (a multiplier of 0 does not vary it).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from singletrack._validate import one_of
from singletrack.errors import ConfigError
from singletrack.models.core import Model

__all__ = ["ScenarioTree", "TIRE_STIFFNESS", "TIRE_STIFFNESS_PARAMETERS", "DEFAULT_RANGES"]

#: Alias of every tire-stiffness parameter a motorcycle model carries.
TIRE_STIFFNESS = "tire_stiffness"
#: The tire-stiffness parameters (Table 2.1's piecewise law k_lambda, k_gamma, k_phi; the coupled
#: law's (2.61)-(2.62) k_0x, k_0y), scaled together by `TIRE_STIFFNESS`.
TIRE_STIFFNESS_PARAMETERS = ("k_lambda", "k_gamma", "k_phi", "k_0x", "k_0y")
#: Issue 19's tree: h_b, mass and tire stiffness at +-20 %.
DEFAULT_RANGES = (("h_b", 0.2), ("m", 0.2), (TIRE_STIFFNESS, 0.2))


def _pairs(who: str, value) -> tuple[tuple[str, float], ...]:
    items = value.items() if isinstance(value, Mapping) else value
    try:
        pairs = tuple((k, float(v)) for k, v in items)
    except (TypeError, ValueError):
        raise ConfigError(f"ScenarioTree.{who} = {value!r}; accepted: a mapping parameter name -> number") from None
    for k, _ in pairs:
        if not isinstance(k, str):
            raise ConfigError(f"ScenarioTree.{who}: key {k!r}; accepted: parameter names (str)")
    if len({k for k, _ in pairs}) != len(pairs):
        raise ConfigError(f"ScenarioTree.{who}: a name appears twice in {[k for k, _ in pairs]}")
    return pairs


@dataclass(frozen=True, init=False)
class ScenarioTree:
    """Scenarios (parameter multipliers by name) and their weights; robust horizon 1.

    Parameters
    ----------
    ranges : mapping name -> r, optional
        Relative ranges, ``0 < r < 1``: the parameter (or `TIRE_STIFFNESS`) takes ``1 - r``, 1 and
        ``1 + r`` times its nominal value.  Default `DEFAULT_RANGES`.  Not with ``scenarios``.
    combination : {"extremes", "product"}
        How the ranges make scenarios (module docstring).
    scenarios : sequence of mapping name -> multiplier, optional
        Explicit scenarios (``{}`` is the nominal one); multipliers finite and > 0.
    weights : sequence of float, optional
        One weight > 0 per scenario (default equal); normalized to mean 1.

    Attributes
    ----------
    scenarios : tuple of tuple of (str, float)
        The multipliers of each scenario, in order.
    weights : numpy.ndarray, shape (S,)
        Mean 1.

    Raises
    ------
    ConfigError
        On a range outside (0, 1), a multiplier <= 0 or not finite, a weight <= 0, a wrong number of
        weights, or both ``ranges`` and ``scenarios``.  Names are checked by `resolve`.
    """

    scenarios: tuple
    weights: np.ndarray
    combination: str

    def __init__(self, ranges: Mapping | None = None, combination: str = "extremes",
                 scenarios: Sequence[Mapping] | None = None, weights: Sequence[float] | None = None) -> None:
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen dataclass)
        one_of("ScenarioTree.combination", combination, ("extremes", "product"))
        put("combination", combination)
        if scenarios is not None:
            if ranges is not None:
                raise ConfigError("ScenarioTree: both ranges and scenarios given; accepted: one of them")
            if isinstance(scenarios, (str, Mapping)) or not isinstance(scenarios, Sequence) or not scenarios:
                raise ConfigError(f"ScenarioTree.scenarios = {scenarios!r}; accepted: a non-empty sequence of "
                                  "mappings parameter name -> multiplier")
            tree = tuple(_pairs(f"scenarios[{i}]", s) for i, s in enumerate(scenarios))
            for i, s in enumerate(tree):
                for k, f in s:
                    if not (math.isfinite(f) and f > 0):
                        raise ConfigError(f"ScenarioTree.scenarios[{i}][{k!r}] = {f!r}; accepted: a finite "
                                          "multiplier > 0")
        else:
            rng = _pairs("ranges", DEFAULT_RANGES if ranges is None else ranges)
            if not rng:
                raise ConfigError("ScenarioTree.ranges = {}; accepted: at least one parameter range")
            for k, r in rng:
                if not (math.isfinite(r) and 0 < r < 1):
                    raise ConfigError(f"ScenarioTree.ranges[{k!r}] = {r!r}; accepted: 0 < r < 1 (the parameter "
                                      "varies over [1 - r, 1 + r] of its nominal value and must stay positive)")
            if combination == "extremes":
                tree = ((),) + tuple(((k, 1 + sgn * r),) for k, r in rng for sgn in (1, -1))
            else:
                levels = [(1.0, 1 + r, 1 - r) for _k, r in rng]
                tree = tuple(tuple((k, f) for (k, _r), f in zip(rng, combo) if f != 1.0)
                             for combo in itertools.product(*levels))
        put("scenarios", tree)
        S = len(tree)
        if weights is None:
            w = np.ones(S)
        else:
            try:
                w = np.asarray(weights, dtype=float).ravel()
            except (TypeError, ValueError):
                w = np.array([np.nan])
            if w.shape != (S,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
                raise ConfigError(f"ScenarioTree.weights = {weights!r}; accepted: {S} finite weights > 0 (one per "
                                  "scenario)")
        w = w * (S / w.sum())
        w.setflags(write=False)
        put("weights", w)

    def __len__(self) -> int:
        return len(self.scenarios)

    def names(self) -> list[str]:
        """A label per scenario, e.g. ``"nominal"``, ``"h_b x1.2"``."""
        return [", ".join(f"{k} x{f:g}" for k, f in s) or "nominal" for s in self.scenarios]

    def resolve(self, model: Model) -> np.ndarray:
        """The multiplier of every parameter of ``model`` in every scenario, shape ``(S, n_p)``.

        Raises
        ------
        ConfigError
            A name that is neither a parameter of ``model`` nor `TIRE_STIFFNESS` (or the alias on a
            model without tire stiffnesses), or a scaled parameter whose nominal value is 0 or not finite.
        """
        names = list(model.parameter_names)
        p0 = np.asarray(model.p_default, dtype=float)
        tires = [n for n in TIRE_STIFFNESS_PARAMETERS if n in names]
        scales = np.ones((len(self.scenarios), len(names)))
        for i, s in enumerate(self.scenarios):
            for key, f in s:
                targets = tires if key == TIRE_STIFFNESS else [key]
                if key not in names and (key != TIRE_STIFFNESS or not tires):
                    raise ConfigError(f"ScenarioTree: scenario {i} scales {key!r}, not a parameter of model "
                                      f"{model.name!r}; accepted: {names} or {TIRE_STIFFNESS!r}")
                for n in targets:
                    j = names.index(n)
                    if not (math.isfinite(p0[j]) and p0[j] != 0):
                        raise ConfigError(f"ScenarioTree: parameter {n!r} = {float(p0[j])!r} of model "
                                          f"{model.name!r} is not varied by a multiplier; accepted: parameters "
                                          "with a finite, non-zero nominal value")
                    scales[i, j] *= f
        return scales
