"""The linearized Whipple bicycle of the Meijaard et al. (2007) benchmark.

Meijaard, J. P., Papadopoulos, J. M., Ruina, A. and Schwab, A. L. (2007).
*Linearized dynamics equations for the balance and steer of a bicycle: a
benchmark and review.* Proc. R. Soc. A 463, 1955-1982,
https://doi.org/10.1098/rspa.2007.1857.

The equations of motion (eq. 5.3 of the paper) about the upright, straight,
constant-speed motion are

.. math::  M \\ddot q + v C_1 \\dot q + (g K_0 + v^2 K_2) q = f,

with ``q = [phi, delta]`` (roll, steer; rad) and ``f = [T_phi, T_delta]``
(roll and steer torque; N m).  The matrices come from the 26 benchmark
parameters through Appendix A (A1-A24) of the paper, as implemented by
``bicycleparameters.bicycle.benchmark_par_to_canonical``; they are not
re-typed here.

Parameter names are those of ``bicycleparameters`` (``lam`` for the steer-axis
tilt, ``rR`` for the rear-wheel radius, ``IBxz`` ...).  The default values are
Table 1 of the paper, shipped as ``params/whipple/meijaard_2007_benchmark.toml``
(copied verbatim from ``bicycleparameters/tests/parameter_sets/benchmark-benchmark.yml``,
which is not part of that package's supported interface).  The other copy it
ships, ``app-data/bicycles/Benchmark/Parameters/BenchmarkBenchmark.txt``, rounds
``IHxx, IHxz, IHzz`` to 0.0589, -0.0076, 0.0071 and does not reproduce the paper's 14-digit results; it is not used.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from scipy.optimize import brentq

from singletrack._validate import integer, positive
from singletrack.errors import ConfigError, ModelError

__all__ = [
    "PARAMETER_INFO",
    "ParameterInfo",
    "CriticalSpeeds",
    "WhippleBenchmark",
    "benchmark_parameters",
    "BENCHMARK_FILE",
    "whipple_benchmark",
]


class ParameterInfo(NamedTuple):
    """Unit, accepted open/closed range and meaning of one benchmark parameter."""

    unit: str
    lower: float
    upper: float
    lower_closed: bool
    description: str

    def accepts(self, value: float) -> bool:
        """Whether ``value`` (a finite float) lies in the accepted range."""
        above = value >= self.lower if self.lower_closed else value > self.lower
        return above and value < self.upper

    def range_text(self) -> str:
        """The accepted range as text, e.g. ``(0, inf) kg``."""
        left = "[" if self.lower_closed else "("
        return f"{left}{self.lower:g}, {self.upper:g}) {self.unit}"


_INF = math.inf
_POS = dict(lower=0.0, upper=_INF, lower_closed=False)
_NONNEG = dict(lower=0.0, upper=_INF, lower_closed=True)
_ANY = dict(lower=-_INF, upper=_INF, lower_closed=False)

#: The 26 parameters of Meijaard et al. (2007) Table 1, in the table's order,
#: with the names of ``bicycleparameters``.  Axes: x forward, z down, origin at
#: the rear contact point, so mass centres above the ground have z < 0.
PARAMETER_INFO: Mapping[str, ParameterInfo] = MappingProxyType(
    {
        "w": ParameterInfo("m", **_POS, description="wheelbase"),
        "c": ParameterInfo("m", **_ANY, description="trail"),
        "lam": ParameterInfo(
            "rad", lower=-math.pi / 2, upper=math.pi / 2, lower_closed=False,
            description="steer axis tilt from the vertical (pi/2 - head angle)",
        ),
        "g": ParameterInfo("m/s^2", **_POS, description="gravity"),
        "rR": ParameterInfo("m", **_POS, description="rear wheel radius"),
        "mR": ParameterInfo("kg", **_POS, description="rear wheel mass"),
        "IRxx": ParameterInfo("kg m^2", **_NONNEG, description="rear wheel diametral inertia (= IRzz)"),
        "IRyy": ParameterInfo("kg m^2", **_NONNEG, description="rear wheel polar inertia"),
        "xB": ParameterInfo("m", **_ANY, description="rear frame B mass centre, x"),
        "zB": ParameterInfo("m", **_ANY, description="rear frame B mass centre, z"),
        "mB": ParameterInfo("kg", **_POS, description="rear frame (with rider) B mass"),
        "IBxx": ParameterInfo("kg m^2", **_NONNEG, description="rear frame B inertia, xx"),
        "IBxz": ParameterInfo("kg m^2", **_ANY, description="rear frame B inertia, xz"),
        "IByy": ParameterInfo("kg m^2", **_NONNEG, description="rear frame B inertia, yy"),
        "IBzz": ParameterInfo("kg m^2", **_NONNEG, description="rear frame B inertia, zz"),
        "xH": ParameterInfo("m", **_ANY, description="front frame H mass centre, x"),
        "zH": ParameterInfo("m", **_ANY, description="front frame H mass centre, z"),
        "mH": ParameterInfo("kg", **_POS, description="front frame (fork, handlebar) H mass"),
        "IHxx": ParameterInfo("kg m^2", **_NONNEG, description="front frame H inertia, xx"),
        "IHxz": ParameterInfo("kg m^2", **_ANY, description="front frame H inertia, xz"),
        "IHyy": ParameterInfo("kg m^2", **_NONNEG, description="front frame H inertia, yy"),
        "IHzz": ParameterInfo("kg m^2", **_NONNEG, description="front frame H inertia, zz"),
        "rF": ParameterInfo("m", **_POS, description="front wheel radius"),
        "mF": ParameterInfo("kg", **_POS, description="front wheel mass"),
        "IFxx": ParameterInfo("kg m^2", **_NONNEG, description="front wheel diametral inertia (= IFzz)"),
        "IFyy": ParameterInfo("kg m^2", **_NONNEG, description="front wheel polar inertia"),
    }
)

# Inertia tensors (xx, yy, zz, xz) of the four bodies, for the principal-inertia
# checks.  The wheels are axisymmetric: Izz = Ixx (paper, section 4).
_BODY_INERTIA = {
    "R": ("IRxx", "IRyy", "IRxx", None),
    "B": ("IBxx", "IByy", "IBzz", "IBxz"),
    "H": ("IHxx", "IHyy", "IHzz", "IHxz"),
    "F": ("IFxx", "IFyy", "IFxx", None),
}

# Round-off allowance of the principal-inertia checks, relative to the trace:
# a thin disc has I_polar = 2 I_diametral exactly, which rounding of typed
# values may push a few ulp past the triangle inequality.
_INERTIA_RTOL = 1e-12


#: Table 1 of Meijaard et al. (2007), shipped with singletrack (copied verbatim from
#: bicycleparameters' ``tests/parameter_sets/benchmark-benchmark.yml``; the TOML names its source).
BENCHMARK_FILE: Path = Path(__file__).resolve().parents[1] / "params" / "whipple" / "meijaard_2007_benchmark.toml"


def benchmark_parameters() -> dict[str, float]:
    """Return the benchmark parameters of Meijaard et al. (2007), Table 1.

    Read from `BENCHMARK_FILE` (``params/whipple/meijaard_2007_benchmark.toml``);
    a fresh dict on every call.

    Returns
    -------
    dict of str to float
        The 26 parameters named as in `PARAMETER_INFO`, SI units
        (m, kg, kg m^2, rad, m/s^2).

    Raises
    ------
    ModelError
        If the file is unreadable or does not hold exactly the 26 parameters
        with the units of `PARAMETER_INFO`.
    """
    import tomllib

    path = BENCHMARK_FILE
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ModelError(
            f"benchmark parameter file {path} is not readable ({exc}); "
            "pass all 26 parameters explicitly as WhippleBenchmark(params=...)"
        ) from exc
    values = data.get("values", {})
    if set(values) != set(PARAMETER_INFO):
        raise ModelError(f"{path} holds parameters {sorted(values)}, expected {sorted(PARAMETER_INFO)}")
    for key, info in PARAMETER_INFO.items():
        if values[key].get("unit") != info.unit:
            raise ModelError(f"{path}: {key} has unit {values[key].get('unit')!r}, expected {info.unit!r}")
    return {key: float(values[key]["value"]) for key in PARAMETER_INFO}


def _validated(params: Mapping[str, object]) -> dict[str, float]:
    """Check a complete parameter mapping and return it as floats in table order."""
    if not isinstance(params, Mapping):
        raise ConfigError(f"params must be a mapping of parameter names to numbers, got {params!r}")
    accepted = ", ".join(PARAMETER_INFO)
    for key in params:
        if key not in PARAMETER_INFO:
            raise ConfigError(f"params: unknown key {key!r}; accepted keys: {accepted}")
    missing = [key for key in PARAMETER_INFO if key not in params]
    if missing:
        raise ConfigError(f"params: missing keys {missing}; all of {accepted} are required")
    out: dict[str, float] = {}
    for key, info in PARAMETER_INFO.items():
        raw = params[key]
        if isinstance(raw, bool) or not isinstance(raw, numbers.Real):
            raise ConfigError(
                f"params[{key!r}] = {raw!r} is not a real number; accepted: {info.range_text()} "
                f"({info.description})"
            )
        value = float(raw)
        if not (math.isfinite(value) and info.accepts(value)):
            raise ConfigError(
                f"params[{key!r}] = {value!r} is out of range; accepted: {info.range_text()} "
                f"({info.description})"
            )
        out[key] = value
    for body, (kxx, kyy, kzz, kxz) in _BODY_INERTIA.items():
        ixz = out[kxz] if kxz else 0.0
        tensor = np.array([[out[kxx], 0.0, ixz], [0.0, out[kyy], 0.0], [ixz, 0.0, out[kzz]]])
        principal = np.linalg.eigvalsh(tensor)
        slack = _INERTIA_RTOL * max(float(np.trace(tensor)), np.finfo(float).tiny)
        names = ", ".join(f"{k}={out[k]!r}" for k in dict.fromkeys((kxx, kyy, kzz, kxz)) if k)
        if principal[0] < -slack:
            raise ConfigError(
                f"params: inertia of body {body} ({names}) has a negative principal moment "
                f"{principal[0]!r} kg m^2; accepted: principal moments >= 0"
            )
        # Physical rigid bodies satisfy I1 + I2 >= I3 for their principal moments.
        if principal[0] + principal[1] < principal[2] - slack:
            raise ConfigError(
                f"params: inertia of body {body} ({names}) has principal moments "
                f"{principal.tolist()} kg m^2 violating the triangle inequality I1 + I2 >= I3"
            )
    return out


def _as_floats(matrix: np.ndarray) -> np.ndarray:
    """Strip `uncertainties` numbers (if any) to a read-only float array."""
    arr = np.asarray(matrix)
    if arr.dtype == object:
        arr = np.vectorize(lambda x: getattr(x, "nominal_value", x), otypes=[float])(arr)
    arr = np.array(arr, dtype=float)
    arr.setflags(write=False)
    return arr


def _speeds(v: object) -> tuple[np.ndarray, bool]:
    """Speeds as a 1-D float array and whether ``v`` was a scalar."""
    try:
        arr = np.asarray(v, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"v must be a real speed or 1-D array of speeds in m/s, got {v!r}") from exc
    if arr.ndim > 1:
        raise ModelError(f"v must be a scalar or a 1-D array of speeds in m/s, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"v must be finite (m/s), got {v!r}")
    return np.atleast_1d(arr), arr.ndim == 0


class CriticalSpeeds(NamedTuple):
    """Stability boundaries of the benchmark bicycle, in m/s.

    Attributes
    ----------
    weave : float
        Lowest speed at which the weave pair's real part crosses zero from
        positive to negative (the weave mode becomes stable).
    capsize : float
        Lowest speed above which the real capsize eigenvalue becomes positive.
        The bicycle is self-stable on ``(weave, capsize)`` when
        ``weave < capsize``.
    """

    weave: float
    capsize: float


@dataclass(frozen=True)
class WhippleBenchmark:
    """Linearized Whipple bicycle, Meijaard et al. (2007), eq. (5.3).

    Build it with `whipple_benchmark`; constructing it directly requires all
    26 parameters.

    Parameters
    ----------
    params : mapping of str to float
        All 26 parameters of `PARAMETER_INFO`, SI units.

    Attributes
    ----------
    params : mapping of str to float
        Read-only, validated parameters in Table 1 order.

    Raises
    ------
    ConfigError
        On an unknown or missing key, a non-real value, a value outside its
        range (masses, radii, wheelbase and gravity > 0, |lam| < pi/2,
        diagonal inertias >= 0, no NaN/inf), or a body inertia with a negative
        principal moment or violating I1 + I2 >= I3.
    """

    params: Mapping[str, float]
    _M: np.ndarray = field(init=False, repr=False, compare=False)
    _C1: np.ndarray = field(init=False, repr=False, compare=False)
    _K0: np.ndarray = field(init=False, repr=False, compare=False)
    _K2: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        from bicycleparameters.bicycle import benchmark_par_to_canonical

        values = _validated(self.params)
        object.__setattr__(self, "params", MappingProxyType(values))
        # benchmark_par_to_canonical writes IRzz and IFzz into its argument:
        # hand it a throw-away copy.
        matrices = benchmark_par_to_canonical(dict(values))
        for name, matrix in zip(("_M", "_C1", "_K0", "_K2"), matrices):
            object.__setattr__(self, name, _as_floats(matrix))

    def __hash__(self) -> int:
        return hash(tuple(self.params.items()))

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return the speed-independent canonical matrices of eq. (5.3).

        Returns
        -------
        M : ndarray, shape (2, 2)
            Mass matrix, kg m^2 (rows/columns: phi, delta).
        C1 : ndarray, shape (2, 2)
            Damping per unit speed, kg m (multiplied by ``v`` in m/s).
        K0 : ndarray, shape (2, 2)
            Gravity stiffness per unit gravity, kg m (multiplied by ``g``).
        K2 : ndarray, shape (2, 2)
            Stiffness per unit speed squared, kg (multiplied by ``v**2``).

        Notes
        -----
        The arrays are read-only.  They do not depend on speed, so this takes
        no ``v``; `state_matrix` assembles them at a speed.
        """
        return self._M, self._C1, self._K0, self._K2

    def state_matrix(self, v: float | np.ndarray) -> np.ndarray:
        """Return the state matrix A of ``xdot = A x + B f``.

        Parameters
        ----------
        v : float or array_like, shape (n,)
            Forward speed(s), m/s.

        Returns
        -------
        A : ndarray, shape (4, 4) or (n, 4, 4)
            For ``x = [phi, delta, phidot, deltadot]`` (rad, rad/s):
            ``A = [[0, I], [-M^-1 (g K0 + v^2 K2), -v M^-1 C1]]``, units 1/s^2
            in the lower-left, 1/s in the lower-right block.

        Raises
        ------
        ModelError
            If ``v`` is not finite or not at most 1-D.
        """
        speeds, scalar = _speeds(v)
        g = self.params["g"]
        minv_k0 = np.linalg.solve(self._M, self._K0)
        minv_k2 = np.linalg.solve(self._M, self._K2)
        minv_c1 = np.linalg.solve(self._M, self._C1)
        a = np.zeros((speeds.size, 4, 4))
        a[:, 0, 2] = a[:, 1, 3] = 1.0
        a[:, 2:, :2] = -(g * minv_k0 + speeds[:, None, None] ** 2 * minv_k2)
        a[:, 2:, 2:] = -speeds[:, None, None] * minv_c1
        return a[0] if scalar else a

    def input_matrix(self) -> np.ndarray:
        """Return the input matrix B of ``xdot = A x + B f``.

        Returns
        -------
        B : ndarray, shape (4, 2)
            ``[[0], [M^-1]]`` for ``f = [T_phi, T_delta]`` (N m), units
            1/(kg m^2); independent of speed.
        """
        return np.vstack((np.zeros((2, 2)), np.linalg.inv(self._M)))

    def eigenvalues(self, v: float | np.ndarray) -> np.ndarray:
        """Return the eigenvalues of `state_matrix` at speed(s) ``v``.

        Parameters
        ----------
        v : float or array_like, shape (n,)
            Forward speed(s), m/s.

        Returns
        -------
        ndarray of complex, shape (4,) or (n, 4)
            Eigenvalues in 1/s, each row sorted by ascending real part, then
            ascending imaginary part (``numpy.sort_complex``); a conjugate pair
            has identical real parts, so its negative-imaginary member comes
            first.  The order is by value, not by mode: it does not follow a
            mode through the weave-capsize bifurcation.
        """
        a = self.state_matrix(v)
        eig = np.linalg.eigvals(a).astype(complex)
        eig = np.sort_complex(eig.reshape(-1, 4))
        return eig[0] if a.ndim == 2 else eig

    def _mode_parts(self, v: float) -> tuple[float, float]:
        """Real part of the weave pair and the capsize eigenvalue at speed v.

        NaN when the spectrum is not one complex pair plus two real roots
        (e.g. below the bifurcation speed, where all four are real).
        """
        eig = self.eigenvalues(v)
        is_real = eig.imag == 0.0  # LAPACK returns exact zeros for real roots
        if int(is_real.sum()) != 2:
            return math.nan, math.nan
        weave = float(eig[~is_real].real.max())
        capsize = float(eig[is_real].real.max())  # castering is the other, far left
        return weave, capsize

    def critical_speeds(
        self, *, v_max: float = 20.0, n_scan: int = 401, xtol: float = 1e-14
    ) -> CriticalSpeeds:
        """Return the weave and capsize speeds.

        A scan of ``n_scan`` speeds on ``[0, v_max]`` brackets the first sign
        change of each mode; `scipy.optimize.brentq` then locates it on the
        eigenvalue real part itself.

        Parameters
        ----------
        v_max : float, optional
            Upper end of the scanned speed range, m/s.
        n_scan : int, optional
            Number of bracketing speeds; their spacing only has to separate
            distinct crossings, it does not limit the accuracy.
        xtol : float, optional
            Absolute tolerance of `brentq`, m/s (its relative tolerance is
            the default 4 eps).

        Returns
        -------
        CriticalSpeeds
            ``weave`` and ``capsize``, m/s.

        Raises
        ------
        ConfigError
            If ``v_max <= 0``, ``n_scan < 3`` or ``xtol <= 0``.
        ModelError
            If no weave (stabilizing) or capsize (destabilizing) crossing lies
            in ``[0, v_max]``.
        """
        positive("v_max", v_max, unit="m/s")
        integer("n_scan", n_scan, minimum=3)
        positive("xtol", xtol, unit="m/s")
        grid = np.linspace(0.0, float(v_max), int(n_scan))
        parts = np.array([self._mode_parts(v) for v in grid])
        found = []
        for column, (name, stabilizing) in enumerate((("weave", True), ("capsize", False))):
            values = parts[:, column]
            for k in range(grid.size - 1):
                lo, hi = values[k], values[k + 1]
                if not (math.isfinite(lo) and math.isfinite(hi)):
                    continue
                crosses = (lo > 0.0 >= hi) if stabilizing else (lo < 0.0 <= hi)
                if crosses:
                    if hi == 0.0:
                        found.append(float(grid[k + 1]))
                        break
                    root = brentq(
                        lambda s, c=column: self._mode_parts(s)[c],
                        grid[k], grid[k + 1], xtol=xtol, maxiter=200,
                    )
                    found.append(float(root))
                    break
            else:
                raise ModelError(
                    f"no {name} speed in [0, {v_max:g}] m/s: the {name} eigenvalue never "
                    f"{'stabilizes' if stabilizing else 'destabilizes'} there; "
                    "raise v_max or check the parameters"
                )
        return CriticalSpeeds(weave=found[0], capsize=found[1])


def whipple_benchmark(params: Mapping[str, float] | None = None) -> WhippleBenchmark:
    """Build the Meijaard et al. (2007) benchmark bicycle.

    Parameters
    ----------
    params : mapping of str to float, optional
        Overrides of some of the 26 Table 1 parameters (names and units in
        `PARAMETER_INFO`); the rest keep their benchmark values.  Not mutated.

    Returns
    -------
    WhippleBenchmark

    Raises
    ------
    ConfigError
        On an unknown key (the message lists the accepted keys) or a
        non-physical value (see `WhippleBenchmark`).

    Examples
    --------
    >>> from singletrack.models.whipple import whipple_benchmark
    >>> bike = whipple_benchmark()
    >>> round(bike.critical_speeds().weave, 6)
    4.292383
    >>> heavy = whipple_benchmark({"mB": 100.0})
    """
    values = benchmark_parameters()
    if params is not None:
        if not isinstance(params, Mapping):
            raise ConfigError(f"params must be a mapping of parameter names to numbers or None, got {params!r}")
        unknown = [key for key in params if key not in PARAMETER_INFO]
        if unknown:
            raise ConfigError(
                f"params: unknown key {unknown[0]!r}; accepted keys: {', '.join(PARAMETER_INFO)}"
            )
        values.update(params)
    return WhippleBenchmark(values)
