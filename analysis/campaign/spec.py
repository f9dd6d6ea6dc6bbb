"""What a campaign runs: cases, and the perturbation distributions a Monte Carlo draws its cases from.

A `Case` is the whole input of one run: an identifier, its parameters (plain JSON values) and a seed.
A case function (`singletrack.analysis.campaign.cases`) is a pure function of those: the same case
gives the same record on any worker, at any time, in any order, which is what makes a killed
campaign resumable (`singletrack.analysis.campaign.engine`).

Perturbations
-------------
`PerturbationSpec` maps a perturbed quantity (`PERTURBED`) to a distribution (`Uniform`, `Normal`,
`Choice`).  Sample ``i`` of a campaign with seed ``K`` is drawn from its own generator,
``numpy.random.default_rng([K, i])``, in the sorted order of the quantity names, so it does not
depend on how many samples there are, on which ran before it, or on the worker.  Every
controller of a robustness campaign runs on the same samples (common random numbers), so
the controllers are compared on the same worlds.

Validation happens when a spec is built, before anything runs: an unknown quantity, a
distribution whose support leaves the quantity's admissible range (a uniform mass factor from
-0.1, a normal without a positive lower cut), an empty or reversed interval raise `ConfigError`.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from singletrack._validate import finite, integer, nonnegative
from singletrack.errors import ConfigError

__all__ = [
    "Case",
    "Uniform",
    "Normal",
    "Choice",
    "Quantity",
    "PERTURBED",
    "PerturbationSpec",
    "DEFAULT_PERTURBATIONS",
    "parse_distribution",
    "parse_perturbations",
    "cases_fingerprint",
]


# --------------------------------------------------------------------------- cases
def _plain(value, where: str):
    """``value`` as plain JSON types (str, int, float, bool, None, lists, str-keyed dicts); else ConfigError."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(f"{where} = {value!r}; accepted: a finite number")
        return v
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, Mapping):
        return {str(k): _plain(v, f"{where}[{k!r}]") for k, v in value.items()}
    raise ConfigError(f"{where} of type {type(value).__name__}; accepted: str, int, float, bool, None, lists, dicts")


@dataclass(frozen=True)
class Case:
    """One run of a campaign: the complete input of a case function.

    Attributes
    ----------
    case_id : str
        Unique in its campaign; the key of its record in the store.
    params : dict
        Plain JSON values (validated), passed to the case function.
    seed : int
        Seed of everything random in the run, >= 0.
    """

    case_id: str
    params: dict = field(default_factory=dict)
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.case_id, str) or not self.case_id:
            raise ConfigError(f"Case.case_id = {self.case_id!r}; accepted: a non-empty str")
        if not isinstance(self.params, Mapping):
            raise ConfigError(f"Case.params of type {type(self.params).__name__}; accepted: a mapping")
        object.__setattr__(self, "params", _plain(dict(self.params), f"Case {self.case_id!r} params"))
        object.__setattr__(self, "seed", integer(f"Case {self.case_id!r} seed", self.seed, minimum=0))

    def key(self) -> str:
        """Canonical JSON of the whole case (identifier, parameters, seed)."""
        return json.dumps({"case_id": self.case_id, "params": self.params, "seed": self.seed}, sort_keys=True)


def cases_fingerprint(cases) -> str:
    """SHA-256 over the canonical JSON of ``cases`` in order: a resumed campaign must plan the same cases."""
    h = hashlib.sha256()
    for c in cases:
        h.update(c.key().encode())
        h.update(b"\n")
    return h.hexdigest()


# --------------------------------------------------------------------------- distributions
@dataclass(frozen=True)
class Uniform:
    """Uniform on ``[low, high]`` (``low == high`` is a constant)."""

    low: float
    high: float

    def __post_init__(self) -> None:
        lo = finite("Uniform.low", self.low)
        hi = finite("Uniform.high", self.high)
        if hi < lo:
            raise ConfigError(f"Uniform.high = {self.high!r} < low = {self.low!r}; accepted: high >= low")
        object.__setattr__(self, "low", lo)
        object.__setattr__(self, "high", hi)

    @property
    def support(self) -> tuple[float, float]:
        return self.low, self.high

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))

    def describe(self) -> str:
        return f"uniform on [{self.low:g}, {self.high:g}]"


@dataclass(frozen=True)
class Normal:
    """Normal ``N(mean, std^2)`` truncated to ``[low, high]`` (drawn by rejection; infinite ends allowed)."""

    mean: float
    std: float
    low: float = -math.inf
    high: float = math.inf

    #: Rejection draws are capped: a truncation window holding less than ~1e-3 of the mass is refused.
    MIN_MASS = 1e-3

    def __post_init__(self) -> None:
        finite("Normal.mean", self.mean)
        nonnegative("Normal.std", self.std)
        for name in ("low", "high"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or math.isnan(v):
                raise ConfigError(f"Normal.{name} = {v!r}; accepted: a number (inf allowed)")
        if not self.low <= self.high:
            raise ConfigError(f"Normal.high = {self.high!r} < low = {self.low!r}; accepted: high >= low")
        if self.std == 0 and not self.low <= self.mean <= self.high:
            raise ConfigError(f"Normal(mean={self.mean:g}, std=0) outside [{self.low:g}, {self.high:g}]")
        if self.std > 0 and self._mass() < self.MIN_MASS:
            raise ConfigError(f"Normal(mean={self.mean:g}, std={self.std:g}) truncated to [{self.low:g}, "
                              f"{self.high:g}] keeps {self._mass():.2g} of its mass; accepted: >= {self.MIN_MASS:g}")

    def _mass(self) -> float:
        def cdf(z):
            return 0.5 * (1.0 + math.erf((z - self.mean) / (self.std * math.sqrt(2.0))))
        return cdf(self.high) - cdf(self.low)

    @property
    def support(self) -> tuple[float, float]:
        return self.low, self.high

    def draw(self, rng: np.random.Generator) -> float:
        if self.std == 0:
            return float(self.mean)
        while True:  # terminates: the window holds >= MIN_MASS of the mass (checked above)
            v = float(rng.normal(self.mean, self.std))
            if self.low <= v <= self.high:
                return v

    def describe(self) -> str:
        cut = f" truncated to [{self.low:g}, {self.high:g}]" if math.isfinite(self.low) or math.isfinite(
            self.high) else ""
        return f"normal(mean {self.mean:g}, std {self.std:g}){cut}"


@dataclass(frozen=True)
class Choice:
    """One of ``values``, each with equal probability."""

    values: tuple[float, ...]

    def __post_init__(self) -> None:
        try:
            vals = tuple(self.values)
        except TypeError as exc:
            raise ConfigError(f"Choice.values = {self.values!r}; accepted: a non-empty sequence of numbers") from exc
        if not vals:
            raise ConfigError("Choice.values = (); accepted: a non-empty sequence of numbers")
        object.__setattr__(self, "values", tuple(finite(f"Choice.values[{i}]", v) for i, v in enumerate(vals)))

    @property
    def support(self) -> tuple[float, float]:
        return min(self.values), max(self.values)

    def draw(self, rng: np.random.Generator) -> float:
        return float(self.values[int(rng.integers(len(self.values)))])

    def describe(self) -> str:
        return "one of {" + ", ".join(f"{v:g}" for v in self.values) + "}"


Distribution = Uniform | Normal | Choice


# --------------------------------------------------------------------------- perturbed quantities
@dataclass(frozen=True)
class Quantity:
    """A perturbable quantity: what it means, its unit and its admissible range."""

    name: str
    meaning: str
    unit: str
    lower: float
    lower_open: bool
    #: Draws are rounded to a multiple of this (0: not rounded): the measurement delay is a whole
    #: number of plant steps (`singletrack.mpc.simulate`).
    quantum: float = 0.0

    def check(self, dist) -> None:
        lo, _ = dist.support
        bad = lo <= self.lower if self.lower_open else lo < self.lower
        if bad:
            bound = f"> {self.lower:g}" if self.lower_open else f">= {self.lower:g}"
            raise ConfigError(f"perturbation {self.name} = {dist.describe()} can draw {self.name} = {lo:g}"
                              f"{' ' + self.unit if self.unit else ''}; accepted: a distribution with support {bound}"
                              f" ({self.meaning})")

    def value(self, x: float) -> float:
        if self.quantum:
            return round(round(x / self.quantum) * self.quantum, 12)
        return x


#: Plant step of the closed loops (`CompareOptions.dt`): the delay quantum.
_PLANT_STEP_S = 0.005

#: The quantities a robustness campaign perturbs.  The factors scale the plant's parameters only;
#: the controllers' prediction models keep the nominal values (`singletrack.analysis.compare`).
PERTURBED: dict[str, Quantity] = {q.name: q for q in (
    Quantity("m", "plant mass factor", "", 0.0, True),
    Quantity("h_b", "plant CoG height factor", "", 0.0, True),
    Quantity("tire_stiffness", "factor of every plant tire stiffness", "", 0.0, True),
    Quantity("delay", "measurement delay, rounded to the 5 ms plant step", "s", 0.0, False, _PLANT_STEP_S),
    Quantity("noise", "factor of the §2.6.3 noise standard deviations", "", 0.0, False),
)}


@dataclass(frozen=True)
class PerturbationSpec:
    """Distributions of the perturbed quantities, by name (validated against `PERTURBED`).

    Attributes
    ----------
    distributions : tuple of (str, distribution)
        Sorted by name; a mapping is accepted.  A quantity left out keeps its nominal value
        (factor 1, no delay, noise factor 1).
    """

    distributions: tuple = ()

    def __post_init__(self) -> None:
        raw = self.distributions
        items = raw.items() if isinstance(raw, Mapping) else raw
        pairs = []
        for item in items:
            try:
                name, dist = item
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"PerturbationSpec entry {item!r}; accepted: (name, distribution)") from exc
            if name not in PERTURBED:
                raise ConfigError(f"perturbation {name!r} is unknown; accepted: {', '.join(PERTURBED)}")
            if not isinstance(dist, (Uniform, Normal, Choice)):
                raise ConfigError(f"perturbation {name} = {dist!r}; accepted: Uniform, Normal or Choice")
            PERTURBED[name].check(dist)
            pairs.append((str(name), dist))
        names = [n for n, _ in pairs]
        if len(set(names)) != len(names):
            raise ConfigError(f"PerturbationSpec names {names}; accepted: each quantity at most once")
        object.__setattr__(self, "distributions", tuple(sorted(pairs, key=lambda p: p[0])))

    def sample(self, seed: int, index: int) -> dict[str, float]:
        """Sample ``index`` of a campaign seeded ``seed``: {quantity: value}, with every quantity of `PERTURBED`.

        Also ``noise_seed`` (int): the seed of that sample's measurement-noise sequence.
        """
        integer("seed", seed, minimum=0)
        integer("index", index, minimum=0)
        rng = np.random.default_rng([seed, index])
        out = {"m": 1.0, "h_b": 1.0, "tire_stiffness": 1.0, "delay": 0.0, "noise": 1.0}
        for name, dist in self.distributions:
            out[name] = PERTURBED[name].value(dist.draw(rng))
        out["noise_seed"] = int(rng.integers(2**31 - 1))
        return out

    def describe(self) -> dict[str, str]:
        """{quantity: description of its distribution} for the summary."""
        return {n: d.describe() for n, d in self.distributions}


#: The default robustness distributions: the +-20 % of the fixed robustness set
#: (`singletrack.analysis.compare.ROBUSTNESS_CASES`) as uniform ranges, a delay of 0, 10 or 20 ms,
#: and 1x to 3x the §2.6.3 noise.
DEFAULT_PERTURBATIONS = PerturbationSpec((
    ("m", Uniform(0.8, 1.2)),
    ("h_b", Uniform(0.8, 1.2)),
    ("tire_stiffness", Uniform(0.8, 1.2)),
    ("delay", Choice((0.0, 0.01, 0.02))),
    ("noise", Uniform(1.0, 3.0)),
))


# --------------------------------------------------------------------------- text form
_KINDS = {"uniform": (Uniform, (2,)), "normal": (Normal, (2, 4)), "choice": (Choice, None)}


def parse_distribution(text: str):
    """``"uniform:LOW,HIGH"``, ``"normal:MEAN,STD[,LOW,HIGH]"`` or ``"choice:V1,V2,..."`` as a distribution."""
    kind, sep, rest = str(text).partition(":")
    kind = kind.strip().lower()
    if not sep or kind not in _KINDS:
        raise ConfigError(f"distribution {text!r}; accepted: uniform:LOW,HIGH, normal:MEAN,STD[,LOW,HIGH], "
                          "choice:V1,V2,...")
    try:
        numbers = [float(v) for v in rest.split(",")]
    except ValueError as exc:
        raise ConfigError(f"distribution {text!r}: {rest!r} is not a list of numbers") from exc
    cls, counts = _KINDS[kind]
    if counts is not None and len(numbers) not in counts:
        raise ConfigError(f"distribution {text!r} has {len(numbers)} numbers; accepted: "
                          f"{' or '.join(map(str, counts))} for {kind}")
    return cls(tuple(numbers)) if cls is Choice else cls(*numbers)


def parse_perturbations(items, *, base: PerturbationSpec | None = DEFAULT_PERTURBATIONS) -> PerturbationSpec:
    """``["NAME=DIST", ...]`` (`parse_distribution`) over ``base``: named entries replace the base's.

    ``NAME=none`` removes a quantity (it keeps its nominal value).
    """
    merged = dict(base.distributions) if base is not None else {}
    for item in items or ():
        name, sep, dist = str(item).partition("=")
        name = name.strip()
        if not sep:
            raise ConfigError(f"perturbation {item!r}; accepted: NAME=DIST with NAME in {', '.join(PERTURBED)}")
        if name not in PERTURBED:
            raise ConfigError(f"perturbation {name!r} is unknown; accepted: {', '.join(PERTURBED)}")
        if dist.strip().lower() == "none":
            merged.pop(name, None)
        else:
            merged[name] = parse_distribution(dist)
    return PerturbationSpec(tuple(merged.items()))
